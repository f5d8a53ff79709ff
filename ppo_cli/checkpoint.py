"""Checkpoints: everything needed to continue a run, written atomically.

A checkpoint is a ``torch.save`` dict with ``format``, ``config`` (the resolved config as plain
data), ``groups`` (per group of agents sharing a network: ``agents``, ``model``,
``optimizer``, ``value_norm``, ``obs_norm``), ``reward_scaler``, ``iteration``,
``global_step``, ``rng``, ``progress`` (evaluation history, best and reached), ``agents`` and
``envs`` (the env copies' episodes in flight, pickled, so that a resume continues them; None
where the envs cannot be pickled), so a tool can read it without knowing how the run was
made. Format 2 added ``groups``; ``envs`` is read where present.
"""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from ppo_cli.errors import ConfigError
from ppo_cli.files import atomic_write

FORMAT = "ppo_cli.checkpoint/2"


def rng_state() -> dict[str, Any]:
    return {
        "python": random.getstate(),
        "numpy": np.random.get_state(),
        "torch": torch.get_rng_state(),
    }


def set_rng_state(state: dict[str, Any]) -> None:
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])


def save(path: Path, payload: dict[str, Any]) -> None:
    """Write a checkpoint atomically (:func:`atomic_write`)."""
    atomic_write(path, lambda f: torch.save({"format": FORMAT, **payload}, f))


def load(path: Path) -> dict[str, Any]:
    """Load a checkpoint; ConfigError naming the file when it is missing or unreadable."""
    if not path.is_file():
        raise ConfigError(f"resume: no checkpoint at {path}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as e:  # a torn or foreign file: any unpickling error
        raise ConfigError(f"resume: cannot read checkpoint {path} ({type(e).__name__})") from None
    if not isinstance(data, dict) or not str(data.get("format", "")).startswith("ppo_cli."):
        raise ConfigError(f"resume: {path} is not a ppo_cli checkpoint")
    if data["format"] != FORMAT:
        raise ConfigError(f"resume: {path} is a {data['format']} checkpoint; this version "
                          f"reads {FORMAT}")
    return data
