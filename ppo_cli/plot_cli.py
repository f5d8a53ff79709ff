"""``ppo-plot``: curves over seeds and a final-score table, from run dirs' own files.

    ppo-plot RUN_OR_SWEEP_DIR... [--tag eval/episode_return_sum] [--by KEY,...]
             [--x step|time] [--smooth 0.6] [--out PATH] [--title TEXT]

Runs are grouped into configurations by their presets and the overrides in which they differ
(``seed`` never separates them), or by ``--by``; a configuration is named by its presets
(``algo=ppo env=cartpole``; the env and algo presets always, the others where runs differ)
and those overrides (``algo.lr=0.002``), as :mod:`ppo_cli.runs` reads them (run.json, else
Hydra's ``.hydra`` files). Each configuration is drawn as the mean over its seeds with a 95%
bootstrap confidence band (scipy). The table gives, per configuration, the final evaluation's
mean, std and interquartile mean over seeds, with a bootstrap interval for the IQM. Scalars
are read with TensorBoard's event reader (:mod:`ppo_cli.runs`).
"""

from __future__ import annotations

import argparse
import functools
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from ppo_cli import runs
from ppo_cli.commands import argv_of
from ppo_cli.commands import fail as command_fail
from ppo_cli.config import EXECUTION_KEYS
from ppo_cli.errors import ConfigError
from ppo_cli.files import output_path

# keys that never tell configurations apart
IGNORED = ("seed", "hydra", *EXECUTION_KEYS)
# the config groups whose preset names a configuration: env and algo always, the others where
# runs differ (``tuned`` follows from algo and env; a ``tuned=`` override is shown as one)
PRESETS = ("algo", "env", "experiment", "hparams_search", "model")
ALWAYS = ("algo", "env")
DEFAULT_TAG = "eval/episode_return_sum"
OWN_SUFFIXES = (".png", ".svg", ".md")  # what --out may name a file of this tool's with


@dataclass
class Run:
    path: Path
    overrides: dict[str, str]
    presets: dict[str, str] = field(default_factory=dict)  # {group: preset}, chosen ones only
    series: list[tuple[float, float]] = field(default_factory=list)  # (x, value)
    last: float | None = None  # the tag's last value
    final: float | None = None  # the final evaluation (summary.json); None: unfinished
    random: float | None = None


def fail(message: str) -> NoReturn:
    command_fail("ppo-plot", message)


def _overrides(path: Path) -> dict[str, str]:
    out = {}
    for o in runs.read_overrides(path):
        key, _, value = o.lstrip("+~").partition("=")
        out[key] = value
    return out


def _presets(path: Path, overrides: dict[str, str]) -> dict[str, str]:
    """The run's chosen presets of :data:`PRESETS` (none for a group left empty); for a run
    with no record of its composition, its preset overrides."""
    presets: dict[str, str | None] = dict(runs.read_presets(path)) or {
        k: v for k, v in overrides.items() if k in PRESETS}
    return {k: v for k, v in presets.items() if k in PRESETS and v not in (None, "null")}


@functools.lru_cache(maxsize=256)
def _composed(path: Path) -> Any:
    """The run's composed config (``.hydra/config.yaml``, whose interpolations resolve as the
    run's did), None without one."""
    from omegaconf import OmegaConf

    from ppo_cli.config import register_resolvers

    register_resolvers()
    cfg_file = path / ".hydra" / "config.yaml"
    return OmegaConf.load(cfg_file) if cfg_file.is_file() else None


def _config_value(path: Path, key: str, scalar: bool = False) -> str | None:
    """``key`` of the run's composed config (``.hydra/config.yaml``, else its summary); with
    ``scalar``, None for a mapping or a list."""
    from omegaconf import Container, OmegaConf

    cfg = _composed(path)
    if cfg is not None:
        value = OmegaConf.select(cfg, key)
        if value is not None:
            return None if scalar and isinstance(value, Container) else str(value)
    if (path / "summary.json").is_file():
        value = runs.read_summary(path).get(key)
        if value is not None:
            return None if scalar and isinstance(value, dict | list) else str(value)
    return None


def label_keys(found: list[Run], by: list[str] | None) -> list[str]:
    """The keys that name the configurations: ``--by``'s, else the env and algo presets, the
    other presets in which the runs differ, then the overrides in which they differ (the
    execution keys and ``seed`` aside)."""
    if by:
        for key in by:
            if not any(key in r.overrides or key in r.presets
                       or _config_value(r.path, key) is not None for r in found):
                raise ConfigError(f"--by {key}: no run has this key")
        return by
    groups = [g for g in PRESETS if any(g in r.presets for r in found)
              and (g in ALWAYS or len({r.presets.get(g) for r in found}) > 1)]
    keys = sorted({k for r in found for k in r.overrides})
    keys = [k for k in keys if not k.startswith(IGNORED) and k not in PRESETS
            and len({r.overrides.get(k) for r in found}) > 1]
    # an override that some runs give and the others have as it is tells nothing
    return groups + [k for k in keys if len({value(r, k) for r in found}) > 1]


def value(run: Run, key: str, by: bool = False) -> str | None:
    """What a label shows for ``key``: a group's preset name, the run's override, else the
    value in its composed config; None where the run has none (or, but for ``--by``, only a
    mapping or a list)."""
    if key in PRESETS and key in run.presets:
        return run.presets[key]
    if key in run.overrides:
        return run.overrides[key]
    return None if key in PRESETS else _config_value(run.path, key, scalar=not by)


def label(run: Run, keys: list[str], by: bool = False) -> str:
    """``key=value`` for each of ``keys`` (:func:`value`); a key the run has no value for is
    left out of its label, but for ``--by`` keys (asked for: ``-``)."""
    parts = []
    for k in keys:
        v = value(run, k, by)
        if v is not None or by:
            parts.append(f"{k}={v if v is not None else '-'}")
    return " ".join(parts) or "all runs"


def ema(values: np.ndarray, weight: float) -> np.ndarray:
    """TensorBoard's smoothing: an exponential moving average, debiased at the start."""
    if weight <= 0:
        return values
    out, last, norm = np.empty_like(values), 0.0, 0.0
    for i, v in enumerate(values):
        last = weight * last + (1 - weight) * v
        norm = weight * norm + (1 - weight)
        out[i] = last / norm
    return out


def run_seconds(walls: np.ndarray, every_wall: np.ndarray, starts: list[float]
                ) -> np.ndarray:
    """The run's own clock at the event times ``walls``: seconds since it started (its first
    process's start where run.json has it, else its first event of any tag), without the
    time it lay stopped between a process's last event and the next process's start (a
    kill and a resume). ``every_wall``: the wall times of all of the run's events."""
    every_wall = np.sort(every_wall)
    first = float(every_wall[0]) if every_wall.size else float(walls[0])
    origin = min(starts[0], first) if starts else first
    out = walls - origin
    for start in starts[1:]:
        before = every_wall[every_wall < start]
        if before.size:
            out = out - np.where(walls >= start, start - float(before[-1]), 0.0)
    return np.maximum(out, 0.0)


def load(paths: list[Path], tag: str, x: str, smooth: float) -> list[Run]:
    found = runs.find_runs(paths)
    if not found:
        raise ConfigError(f"{' '.join(map(str, paths))}: no run dirs with TensorBoard events")
    out: list[Run] = []
    tags: set[str] = set()
    for path in found:
        events = runs.read_scalar_events(path)
        tags.update(events)
        if tag not in events:
            continue
        overrides = _overrides(path)
        run = Run(path, overrides, _presets(path, overrides))
        steps, walls, values = (np.array(v, dtype=float) for v in zip(*events[tag], strict=True))
        xs = steps if x == "step" else run_seconds(
            walls, np.array([w for series in events.values() for _, w, _ in series]),
            runs.attempt_starts(path))
        run.series = list(zip(xs.tolist(), ema(values, smooth).tolist(), strict=True))
        run.last = float(values[-1])
        if runs.is_finished(path):  # an interrupted run has no final evaluation
            summary = runs.read_summary(path)
            final, rand = final_of(summary["final_eval"], tag), final_of(
                summary["random_policy"], tag)
            if final is not None:
                run.final, run.random = final, rand
        out.append(run)
    if not out:
        some = ", ".join(sorted(tags)[:12])
        raise ConfigError(f"--tag {tag}: no run has this scalar (runs have: {some})")
    return out


def final_of(evaluation: dict[str, Any], tag: str) -> float | None:
    """The figure of a final evaluation (``summary.json``) that an ``eval/`` tag plots:
    ``eval/episode_return_sum`` -> the return summed over agents, ``..._mean`` -> averaged
    over them, ``eval/<group>/...`` -> the group's; None for other tags."""
    parts = tag.split("/")
    if parts[0] != "eval" or not parts[-1].startswith("episode_return_"):
        return None
    kind = parts[-1].removeprefix("episode_")  # return_sum / return_mean
    if len(parts) == 3:
        group = (evaluation.get("groups") or {}).get(parts[1])
        return None if group is None else float(group[kind])
    return float(evaluation["return_mean"] if kind == "return_sum"
                 else evaluation["episode_return_mean"]["mean"])


def band(curves: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """95% bootstrap confidence band of the mean over seeds (rows), per column."""
    from scipy.stats import bootstrap

    if curves.shape[0] < 2:
        return curves[0], curves[0]
    res = bootstrap((curves,), np.mean, axis=0, vectorized=True, n_resamples=2000,
                    confidence_level=0.95, method="percentile", rng=rng)
    return res.confidence_interval.low, res.confidence_interval.high


def iqm(x: np.ndarray, axis: int = -1) -> Any:
    from scipy.stats import trim_mean

    return trim_mean(x, 0.25, axis=axis)


def scores(members: list[Run]) -> tuple[list[float], bool]:
    """A configuration's score per run, all of one kind: the final evaluations where every
    run has one (True), else every run's last value of the tag (False), so that a 100-episode
    final evaluation and a 10-episode periodic one are never averaged together."""
    if all(r.final is not None for r in members):
        return [float(r.final) for r in members], True  # type: ignore[arg-type]
    return [float(r.last) for r in members], False  # type: ignore[arg-type]


def scored_by(groups: dict[str, list[Run]], tag: str) -> str:
    """What the table's scores are, for its heading."""
    finals = [scores(m)[1] for m in groups.values()]
    if all(finals):
        return "the final evaluation of each run (summary.json)"
    if not any(finals):
        return f"the last value of {tag}"
    return (f"the final evaluation of each run (summary.json); {LAST_MARK} the last value of "
            f"{tag} of each run, where a run of the configuration has no final evaluation")


LAST_MARK = "*"  # marks a configuration scored by the tag's last values


def final_table(groups: dict[str, list[Run]], rng: np.random.Generator) -> list[str]:
    """Markdown: per configuration, the final evaluation over seeds, best first (or the
    tag's last values, marked where the others have final evaluations)."""
    from scipy.stats import bootstrap

    rows = []
    mixed = len({scores(m)[1] for m in groups.values()}) > 1
    for name, members in groups.items():
        values, final = scores(members)
        x = np.array(values, dtype=float)
        if len(x) >= 2 and np.ptp(x) > 0:
            ci = bootstrap((x,), iqm, vectorized=True, n_resamples=2000, method="percentile",
                           rng=rng).confidence_interval
            interval = f"[{ci.low:.2f}, {ci.high:.2f}]"
        else:
            interval = "-"
        rand = [r.random for r in members if r.random is not None]
        random_cell = f"{np.mean(rand):.2f}" if final and len(rand) == len(members) else "-"
        name = f"{name} {LAST_MARK}" if mixed and not final else name
        rows.append((float(x.mean()), f"| {name} | {len(x)} | {x.mean():.2f} | {x.std():.2f} | "
                                      f"{iqm(x):.2f} | {interval} | {random_cell} |"))
    rows.sort(key=lambda r: -r[0])
    head = ["| configuration | seeds | mean | std | IQM | IQM 95% CI | random policy |",
            "|---|---|---|---|---|---|---|"]
    return head + [r[1] for r in rows]


def plot(groups: dict[str, list[Run]], tag: str, x: str, title: str, out: Path,
         rng: np.random.Generator) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2), dpi=110)
    for name, members in groups.items():
        end = min(r.series[-1][0] for r in members)
        grid = np.unique(np.concatenate([[p[0] for p in r.series] for r in members]))
        grid = grid[grid <= end]
        curves = np.stack([np.interp(grid, *np.array(r.series).T) for r in members])
        low, high = band(curves, rng)
        (line,) = ax.plot(grid, curves.mean(0), label=f"{name} ({len(members)} seeds)", lw=1.8)
        if len(members) > 1:
            ax.fill_between(grid, low, high, color=line.get_color(), alpha=0.2, lw=0)
    ax.set_xlabel("env steps" if x == "step" else "wall time (s)")
    ax.set_ylabel(tag)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    written = []
    for suffix in (".png", ".svg"):
        path = output_path(out, suffix, OWN_SUFFIXES)
        fig.savefig(path)
        written.append(path)
    plt.close(fig)
    return written


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="ppo-plot", description=__doc__.split("\n\n")[0])
    p.add_argument("dirs", nargs="+", type=Path, help="run dirs or sweep dirs holding runs")
    p.add_argument("--tag", default=DEFAULT_TAG, help=f"scalar to plot (default {DEFAULT_TAG})")
    p.add_argument("--by", default=None, help="config keys or preset groups that name a "
                   "configuration (default: the env and algo presets, the other presets and "
                   "the overrides in which the runs differ, seed aside)")
    p.add_argument("--x", choices=("step", "time"), default="step",
                   help="x axis: env steps or wall time")
    p.add_argument("--smooth", type=float, default=0.0,
                   help="TensorBoard-style EMA weight in [0, 1) (default 0: none)")
    p.add_argument("--out", type=Path, default=None,
                   help="output path without suffix (default: <first dir>/plots/<tag>)")
    p.add_argument("--title", default=None)
    p.add_argument("--seed", type=int, default=0, help="seed of the bootstrap")
    args = p.parse_args(argv_of(argv))
    _composed.cache_clear()  # run dirs as they are now
    try:
        if not 0 <= args.smooth < 1:
            raise ConfigError(f"--smooth {args.smooth}: must be in [0, 1)")
        for d in args.dirs:
            if not d.is_dir():
                raise ConfigError(f"{d}: not a directory")
        found = load(args.dirs, args.tag, args.x, args.smooth)
        by = args.by.split(",") if args.by else None
        keys = label_keys(found, by)
        groups: dict[str, list[Run]] = {}
        for run in found:
            groups.setdefault(label(run, keys, by=by is not None), []).append(run)
    except ConfigError as e:
        fail(str(e))
    rng = np.random.default_rng(args.seed)
    out = args.out or args.dirs[0] / "plots" / re.sub(r"[^\w.-]+", "_", args.tag)
    title = args.title or f"{args.tag} (mean over seeds, 95% bootstrap CI)"
    try:
        written = plot(groups, args.tag, args.x, title, out, rng)
        table = final_table(groups, rng)
    except ImportError as e:
        fail(f"{e}; install the extra: pip install 'ppo_cli[plot]'")
    what = scored_by(groups, args.tag)
    text = "\n".join([f"Final score per configuration: {what}, over seeds.", "", *table, ""])
    md = output_path(out, ".md", OWN_SUFFIXES)
    md.write_text(text)
    print(text)
    print(f"wrote {', '.join(str(p) for p in [*written, md])}")


if __name__ == "__main__":
    main()
