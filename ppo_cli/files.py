"""Files a run writes, written atomically: a temp file in the same folder, fsync, rename."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any


def atomic_write(path: Path, write: Callable[[IO[Any]], None], binary: bool = True) -> None:
    """``write`` into a temp file in the same folder, fsync, then rename over ``path``; a
    failed write leaves ``path`` as it was and no temp file behind."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    try:
        os.fchmod(fd, 0o666 & ~umask)  # mkstemp's 0600 -> what open() would have made
        with os.fdopen(fd, "wb" if binary else "w") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def read_json(path: Path) -> dict[str, Any] | None:
    """A JSON object from ``path``; None where the file is missing, torn or not an object."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def write_json(path: Path, data: dict[str, Any]) -> None:
    """JSON (indented, with a final newline), written atomically (:func:`atomic_write`)."""

    def dump(f: IO[Any]) -> None:
        json.dump(data, f, indent=2)
        f.write("\n")

    atomic_write(path, dump, binary=False)


def output_path(out: Path, suffix: str, own: tuple[str, ...]) -> Path:
    """``out`` with ``suffix``: a tool's ``--out`` names its files without their suffixes, so
    ``suffix`` is added (``lr_0.001`` -> ``lr_0.001.png``, not ``lr_0.png``), and replaces
    only one of the tool's own suffixes ``own`` given with it (``plot.png`` -> ``plot.svg``)."""
    base = out.with_suffix("") if out.suffix in own else out
    return base.with_name(base.name + suffix)
