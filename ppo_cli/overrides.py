"""Command-line overrides checked against the typed schema before Hydra sees them.

Hydra's own messages for a mistyped key (``Could not override 'algo.lrr'``) or a value of
the wrong type (``Error merging override algo.lr=abc``) name neither the closest real key nor
the expected type. :func:`check_overrides` does, in one line, and turns what a user obviously
means into the schema's type (``total_timesteps=1e5`` is the integer 100000).
"""

from __future__ import annotations

import types
import typing
from typing import Any

from ppo_cli.config import TrainConfig, _get, schema_types, sections, unknown_key
from ppo_cli.errors import ConfigError

# keys below these take any name: constructor arguments and explicit agent groups
OPEN = ("env.kwargs", "algo.groups", "env.obs_features", "env.state_features",
        "transfer.obs_map", "transfer.state_map", "transfer.groups")
# config groups (preset names, checked against configs/<group>/) and keys that are not runs'
GROUPS = ("env", "algo", "model", "experiment", "tuned", "hparams_search")
PASS_THROUGH = ("hydra",)


def _type_name(kind: Any) -> str:
    args = typing.get_args(kind)
    if _is_optional(kind):
        inner = next(a for a in args if a is not type(None))
        return f"{_type_name(inner)} or null"
    origin = typing.get_origin(kind)
    if origin is list:
        return f"a list of {_type_name(args[0]).removeprefix('an ').removeprefix('a ')}s"
    if origin is dict:
        return "a mapping"
    return {int: "an integer", float: "a number", bool: "true or false",
            str: "a string"}.get(kind, str(kind))


EXAMPLES = {int: 100000, float: 0.0003, bool: True, str: "name"}
# keys whose default is null
NULL_EXAMPLES = {"algo.target_kl": 0.015, "env.max_episode_steps": 500, "env.num_workers": 2,
                 "eval.target_return": 475.0,
                 "resume": "outputs/2026-12-13/21-30-00_cartpole_ppo_s1"}


# keys whose default makes a poor example (lists of names), as written on the command line
WRITTEN_EXAMPLES = {"logger": "[tensorboard,csv]", "wandb.tags": "[baseline,cartpole]",
                    "mlflow.tracking_uri": "http://localhost:5000"}


def _example(key: str, kind: Any) -> str:
    """``key=<its default>``, or a value of its type where the default is null."""
    if key in WRITTEN_EXAMPLES:
        return f"{key}={WRITTEN_EXAMPLES[key]}"
    value = _get(TrainConfig(), key)
    if value is None:
        inner = next((a for a in typing.get_args(kind) if a is not type(None)), kind)
        value = NULL_EXAMPLES.get(key, EXAMPLES.get(inner, "..."))
    return f"{key}={_render(value).strip(chr(39))}"


def _is_optional(kind: Any) -> bool:
    return (typing.get_origin(kind) in (typing.Union, types.UnionType)
            and type(None) in typing.get_args(kind))


BOOL_STRINGS = {"true", "false", "yes", "no", "on", "off"}


def coerce(key: str, value: Any, kind: Any) -> Any:
    """``value`` as the schema's ``kind`` where that is unambiguous; ConfigError otherwise."""
    if isinstance(value, str) and "${" in value:
        return value  # an interpolation: OmegaConf resolves and checks it
    declared = kind
    if _is_optional(kind):
        if value is None:
            return None
        kind = next(a for a in typing.get_args(kind) if a is not type(None))
    ok: Any = _NO
    if kind is bool:
        if isinstance(value, bool):
            ok = value
        elif isinstance(value, str) and value.lower() in BOOL_STRINGS:
            ok = value.lower() in ("true", "yes", "on")
    elif kind is int:
        if isinstance(value, int) and not isinstance(value, bool):
            ok = value
        elif isinstance(value, float) and value.is_integer():
            ok = int(value)  # 1e5
        elif isinstance(value, str) and value.replace("_", "").lstrip("-").isdigit():
            ok = int(value.replace("_", ""))
    elif kind is float:
        if isinstance(value, int | float) and not isinstance(value, bool):
            ok = float(value)
        elif isinstance(value, str):
            try:
                ok = float(value.replace("_", ""))
            except ValueError:
                pass
    elif kind is str:
        if isinstance(value, str | int | float) and not isinstance(value, bool):
            ok = str(value)
    elif typing.get_origin(kind) is list:
        if isinstance(value, list):
            inner = typing.get_args(kind)[0]
            try:
                ok = [coerce(key, v, inner) for v in value]
            except ConfigError:
                ok = _NO
    elif typing.get_origin(kind) is dict:
        if isinstance(value, dict):
            ok = value
    else:
        ok = value
    if ok is _NO:
        raise ConfigError(f"{key}={value!r}: expected {_type_name(declared)}, such as "
                          f"{_example(key, declared)}")
    return ok


_NO = object()


def _render(value: Any) -> str:
    """A value in Hydra's override syntax."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ",".join(_render(v) for v in value) + "]"
    if isinstance(value, str):
        return "'" + value.replace("\\", "\\\\").replace("'", "\\'") + "'"
    return repr(value)


def check_overrides(overrides: list[str]) -> list[str]:
    """Check each override's key and value against the schema; return the overrides with
    values turned into the schema's types (``total_timesteps=1e5`` -> ``total_timesteps=100000``).
    Group choices, ``hydra.*`` keys and keys below ``env.kwargs`` / ``algo.groups`` are left
    to Hydra and the env."""
    from hydra.core.override_parser.overrides_parser import OverridesParser
    from hydra.core.override_parser.types import ChoiceSweep, OverrideType, ValueType
    from hydra.errors import HydraException

    parser = OverridesParser.create()
    types_ = schema_types()
    known_sections = sections()
    out = []
    for text in overrides:
        try:
            o = parser.parse_override(text)
        except HydraException as e:
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise ConfigError(f"{text!r}: not an override of the form key=value ({first})"
                              ) from None
        key = o.key_or_group
        if (o.package is not None or key.split(".")[0].split("/")[0] in PASS_THROUGH
                or key in GROUPS):
            out.append(text)
            continue
        if key in OPEN and o.type != OverrideType.DEL and not isinstance(o.value(), dict):
            raise ConfigError(f"{key}={text.split('=', 1)[-1]}: expected a mapping; set "
                              f"its entries, such as {key}.<name>=<value>")
        if any(key == p or key.startswith(p + ".") for p in OPEN):
            out.append(text)
            continue
        if key not in types_:
            if key in known_sections:
                raise ConfigError(f"{key}: a section, not a key; set one of its keys, such as "
                                  f"{next(k for k in types_ if k.startswith(key + '.'))}=...")
            raise unknown_key(key)
        if o.type == OverrideType.DEL:
            out.append(text)
            continue
        kind = types_[key]
        if key == "resume" and o.value() in ("", []):
            raise ConfigError("resume='': give the run directory to continue, such as "
                              "resume=outputs/2026-12-13/21-30-00_cartpole_ppo_s1")
        # every schema key exists, so Hydra's +key (append) would fail: it means key=
        keep = o.type != OverrideType.ADD
        if o.value_type == ValueType.ELEMENT:
            value = coerce(key, o.value(), kind)
            keep = keep and value == o.value() and type(value) is type(o.value())
            out.append(text if keep else f"{key}={_render(value)}")
        elif o.value_type in (ValueType.SIMPLE_CHOICE_SWEEP, ValueType.CHOICE_SWEEP):
            sweep = o.value()
            assert isinstance(sweep, ChoiceSweep)
            values = [coerce(key, v, kind) for v in sweep.list]
            plain = o.value_type == ValueType.SIMPLE_CHOICE_SWEEP and not sweep.tags
            out.append(f"{key}={','.join(_render(v) for v in values)}" if plain else text)
        else:  # range(), interval(), glob(): Hydra expands and OmegaConf checks them
            out.append(text)
    return out
