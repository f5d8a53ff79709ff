"""Where a training run's time goes: env steps, acting, the update, logging, evaluation.

    python benchmarks/time_parts.py [--out outputs/bench_time_parts] [NAME ...]

Trains each case (``cartpole``, ``simple_spread``, ``vmas_navigation``; all by default) through
:func:`ppo_cli.run`, one after another, with timers around the trainer's parts, and prints a
Markdown table of the seconds and shares of the run's wall time:

- *env*: the vector env's ``step`` calls of the rollouts;
- *acting*: the rest of the rollouts (the policy's forward pass and sampling, normalization,
  the rollout storage, reward scaling);
- *update*: GAE and the PPO epochs (the critic's values of the rollout included);
- *logging*: the loggers and the copy of the run kept at each iteration's end (what a stop
  writes) and the checkpoints;
- *evaluation*: the periodic evaluations and the final ones (the random policy's included);
- *other*: building the envs, the networks and the loggers, and the rest.
"""

from __future__ import annotations

import argparse
import shutil
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

CASES = {
    "cartpole": ["env=cartpole", "total_timesteps=100000"],
    "simple_spread": ["algo=mappo", "env=simple_spread", "total_timesteps=50000"],
    "vmas_navigation": ["algo=mappo", "env=vmas_navigation", "total_timesteps=120000"],
}


class Timers:
    """Seconds spent in wrapped methods, by part. A call made inside another timed call
    counts in its own part only where ``inside`` names the part it is in (the env steps of the
    rollout, not those of an evaluation); its time is then taken out of the outer part."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = defaultdict(float)
        self.undo: list[Callable[[], None]] = []
        self.stack: list[str] = []

    def wrap(self, owner: Any, name: str, part: str, inside: str | None = None) -> None:
        original = getattr(owner, name)
        seconds, stack = self.seconds, self.stack

        def timed(*args: Any, **kwargs: Any) -> Any:
            outer = stack[-1] if stack else None
            if stack and (inside is None or outer != inside):
                return original(*args, **kwargs)  # inside another part: that part's time
            stack.append(part)
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                stack.pop()
                elapsed = time.perf_counter() - start
                seconds[part] += elapsed
                if outer is not None:
                    seconds[outer] -= elapsed

        setattr(owner, name, timed)
        self.undo.append(lambda: setattr(owner, name, original))

    def restore(self) -> None:
        for undo in reversed(self.undo):
            undo()
        self.undo.clear()


def profile(overrides: list[str], run_dir: Path) -> dict[str, float]:
    import ppo_cli
    from ppo_cli import loggers, rollout, session
    from ppo_cli.envs import gymnasium_env, vector, vmas_env
    from ppo_cli.learner import GroupLearner

    timers = Timers()
    for cls in (vector.SyncVectorEnv, vector.SubprocVectorEnv,
                gymnasium_env.GymnasiumNativeVectorEnv, vmas_env.VmasVectorEnv):
        timers.wrap(cls, "step", "env", inside="acting")
    timers.wrap(rollout.Rollout, "collect", "acting")
    timers.wrap(GroupLearner, "update", "update")
    timers.wrap(loggers.Loggers, "log", "logging")
    timers.wrap(session.Run, "mark", "logging")
    timers.wrap(session.Run, "evaluate", "evaluation")
    if run_dir.exists():
        shutil.rmtree(run_dir)
    start = time.perf_counter()
    try:
        ppo_cli.run([*overrides, "progress=false"], run_dir)
    finally:
        timers.restore()
    wall = time.perf_counter() - start
    s = timers.seconds
    # a checkpoint save marks the run too (Run.save calls mark): counted once, as logging
    parts = {"env": s["env"], "acting": s["acting"], "update": s["update"],
             "logging": s["logging"], "evaluation": s["evaluation"]}
    parts["other"] = wall - sum(parts.values())
    parts["wall"] = wall
    return parts


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("cases", nargs="*", help=f"any of {', '.join(CASES)} (default: all)")
    p.add_argument("--out", type=Path, default=Path("outputs/bench_time_parts"))
    args = p.parse_args()
    unknown = [c for c in args.cases if c not in CASES]
    if unknown:
        p.error(f"unknown case {unknown[0]!r} (known: {', '.join(CASES)})")
    args.cases = args.cases or list(CASES)
    cols = ("env", "acting", "update", "logging", "evaluation", "other")
    lines = ["| run | env steps | wall (s) | " + " | ".join(cols) + " |",
             "|---|---|---|" + "---|" * len(cols)]
    for name in args.cases:
        overrides = CASES[name]
        t = profile(overrides, args.out / name)
        steps = next(o for o in overrides if o.startswith("total_timesteps=")).split("=")[1]
        cells = [f"{t[c]:.1f} s ({100 * t[c] / t['wall']:.0f}%)" for c in cols]
        lines.append(f"| `{' '.join(o for o in overrides if not o.startswith('total_'))}` | "
                     f"{steps} | {t['wall']:.1f} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    print("\n".join(lines))


if __name__ == "__main__":
    main()
