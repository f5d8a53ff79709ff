"""Reading a finished (or running) run directory: summary, checkpoint config, scalars.

What later tools (plots, evaluation, transfer) need, without knowing how the run was made.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any


def read_summary(run_dir: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((Path(run_dir) / "summary.json").read_text())
    return data


def read_scalars(run_dir: Path) -> dict[str, list[tuple[int, float]]]:
    """Every TensorBoard scalar of a run: ``{tag: [(step, value), ...]}`` in step order.

    Uses TensorBoard's own event reader, which drops the events that a resumed run
    superseded (the writer's ``purge_step``).
    """
    from tensorboard.backend.event_processing.event_accumulator import (
        SCALARS,
        EventAccumulator,
    )

    acc = EventAccumulator(str(run_dir), size_guidance={SCALARS: 0})
    acc.Reload()
    return {tag: [(e.step, e.value) for e in acc.Scalars(tag)] for tag in acc.Tags()[SCALARS]}
