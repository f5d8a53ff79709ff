"""Loading envs by name: ``pkg.module:attr`` class and factory paths, and what an installed
package has instead of an env version it lacks.

Env modules and ids carry a version (``mpe2.simple_spread_v3``, ``CartPole-v0``) that upstream
bumps in minor releases; when the one a user asked for is gone, the error names the installed
package version and the versions it does have.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import pkgutil
import re
from types import ModuleType
from typing import Any

from ppo_cli.errors import ConfigError


def load_module(name: str, key: str, value: str, hint: str = "") -> ModuleType:
    """Import module ``name`` for the config entry ``key=value``; where it does not import, a
    ConfigError naming them: the installed package's other versions of a ``name_vN``, or the
    import error (with ``hint`` after it)."""
    try:
        return importlib.import_module(name)
    except ImportError as e:
        other = sibling_modules(name) or absent_module(name, e)
        if other:
            raise ConfigError(f"{key}={value!r}: {other}") from None
        which = "" if value == name else f" {name!r}"
        raise ConfigError(f"{key}={value!r}: cannot import module{which} ({e}){hint}") from None


def module_attr(module_name: str, attr: str, key: str, value: str) -> Any:
    """``module_name.attr`` for the config entry ``key=value``; a ConfigError naming them where
    the module does not import or has no such attribute (SuperSuit raises an ImportError for
    an old ``name_vN``: its message is kept)."""
    module = load_module(module_name, key, value)
    try:
        return getattr(module, attr)
    except (AttributeError, ImportError) as e:
        why = "" if isinstance(e, AttributeError) or "cannot import name" in str(e) else (
            f" ({e})")
        raise ConfigError(f"{key}={value!r}: module {module_name!r} has no attribute "
                          f"{attr!r}{why}") from None


def import_attr(path: str, key: str) -> Any:
    """Resolve ``"pkg.module:name"``; raise ConfigError naming ``key`` when it does not exist."""
    module_name, _, attr = path.partition(":")
    return module_attr(module_name, attr, key, path)


def construction_error(env_id: str, kwargs: dict[str, Any], e: Exception) -> ConfigError:
    """Any error from an env's constructor, as one line naming the env and its kwargs."""
    what = f"{type(e).__name__}: {e}".splitlines()[0]
    return ConfigError(f"env.id={env_id!r} with env.kwargs={kwargs!r}: the env failed to "
                       f"build ({what})")


def package_version(module_name: str) -> str:
    """``"mpe2 1.2.0"`` for any module of the installed distribution (its top-level name)."""
    top = module_name.split(".")[0]
    dists = importlib.metadata.packages_distributions().get(top, [top])
    try:
        return f"{dists[0]} {importlib.metadata.version(dists[0])}"
    except importlib.metadata.PackageNotFoundError:
        return top


def submodules(package_path: str) -> list[str] | None:
    """The names of the modules in package ``package_path``; None where it does not import."""
    try:
        package = importlib.import_module(package_path)
    except ImportError:
        return None
    return [n for _, n, _ in pkgutil.iter_modules(getattr(package, "__path__", []))]


def sibling_modules(module_path: str) -> str | None:
    """For ``pkg.name_vN`` that does not exist: ``"pkg 1.2.0 has name_v4, not v3"`` where the
    package has other versions of ``name``; else None."""
    parent, _, leaf = module_path.rpartition(".")
    m = re.fullmatch(r"(\w+)_v(\d+)", leaf)
    names = submodules(parent) if parent and m else None
    if names is None or m is None:
        return None
    found = sorted((n for n in names if re.fullmatch(rf"{re.escape(m[1])}_v\d+", n)
                    and n != leaf), key=lambda n: int(n.rsplit("_v", 1)[1]))
    if not found:
        return None
    return f"{package_version(parent)} has {', '.join(found)}, not v{m[2]}"


def absent_module(module_path: str, error: ImportError) -> str | None:
    """For ``pkg.sub.name`` that the installed package lacks (``pkg.sub`` imports; not a
    dependency of the module that is missing, which an extra installs): ``"pettingzoo 1.28.0
    has no pettingzoo.sisl.waterworld_v4 (pettingzoo.sisl has multiwalker_v10,
    pursuit_v6)"``; else None."""
    parent = module_path.rpartition(".")[0]
    if not parent or not isinstance(error, ModuleNotFoundError) or error.name != module_path:
        return None
    names = submodules(parent)
    if names is None:
        return None
    names = [n for n in names if not n.startswith("_")]
    versioned = sorted(n for n in names if re.fullmatch(r"\w+_v\d+", n))
    has = ", ".join(versioned or sorted(names)) or "no modules"
    return f"{package_version(parent)} has no {module_path} ({parent} has {has})"


def sibling_ids(env_id: str) -> str | None:
    """For a Gymnasium id ``Name-vN`` that is not registered: ``"gymnasium 1.4.0 has Name-v0,
    Name-v1, not v2"`` where other versions of ``Name`` are registered; else None."""
    import gymnasium as gym

    try:
        namespace, name, version = gym.envs.registration.parse_env_id(env_id)
    except gym.error.Error:
        return None
    found = sorted((spec for spec in gym.registry.values()
                    if spec.name == name and spec.namespace == namespace and spec.id != env_id),
                   key=lambda spec: spec.version or -1)
    if version is None or not found:
        return None
    return (f"{package_version('gymnasium')} has {', '.join(s.id for s in found)}, "
            f"not v{version}")


def env_factory(env_id: str, names: tuple[str, ...], extras: dict[str, str], missing: str
                ) -> Any:
    """The env constructor that ``env.id`` names: a ``pkg.module:factory`` path, or a module's
    first attribute of ``names``; an id under a prefix of ``extras`` names that extra where
    the module does not import, and ``missing`` is the error where it has none of ``names``."""
    if ":" in env_id:
        return import_attr(env_id, "env.id")
    extra = next((x for prefix, x in extras.items() if env_id.startswith(prefix)), None)
    hint = f"; install the extra: pip install 'ppo_cli[{extra}]'" if extra else ""
    module = load_module(env_id, "env.id", env_id, hint)
    factory = next((getattr(module, n) for n in names if getattr(module, n, None)), None)
    if factory is None:
        raise ConfigError(f"env.id={env_id!r}: {missing}")
    return factory
