"""``ppo-summary``: one row per job of a sweep, and the configurations over seeds.

    ppo-summary SWEEP_DIR [--out PATH]

Reads only the job dirs' own files (``summary.json``, ``status.json``, Hydra's
``.hydra/overrides.yaml``) through :mod:`ppo_cli.runs`; prints Markdown and writes
``<out>.csv`` and ``<out>.md`` (default ``SWEEP_DIR/summary``).
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path
from typing import Any

from ppo_cli import runs
from ppo_cli.commands import argv_of, fail
from ppo_cli.config import EXECUTION_KEYS
from ppo_cli.files import output_path

COLUMNS = ("job", "overrides", "status", "final_mean", "final_std", "best_eval", "env_steps",
           "wall_time_s", "sps", "error")
OWN_SUFFIXES = (".csv", ".md")  # the files it writes, which --out may name with one of them
# overrides that do not tell configurations apart
HIDDEN = ("hydra.", *EXECUTION_KEYS)


def job_dirs(sweep: Path) -> list[Path]:
    """The dirs below ``sweep`` that hold a job: its status, its summary, or the record its
    training writes when it starts (a job killed mid-run has that alone; a job dir may be
    nested where an override value holds a ``/``); not MLflow's local store (``mlruns``,
    whose runs keep a copy of summary.json)."""
    found = {p.parent for name in ("status.json", "summary.json", runs.RECORD)
             for p in sweep.rglob(name) if "mlruns" not in p.relative_to(sweep).parts}
    return sorted(found - {sweep})


def row(job: Path, sweep: Path) -> dict[str, Any]:
    from ppo_cli.sweeps import read_status

    status = read_status(job) or {}
    overrides = [o for o in (status.get("overrides") or runs.read_overrides(job))
                 if not o.startswith(HIDDEN)]
    state = status.get("status", "unfinished")
    if state == "running":
        from ppo_cli.locks import holder

        # a job whose process holds its dir runs; one that no process holds was killed
        state = "running" if holder(job) is not None else "unfinished"
    out: dict[str, Any] = {"job": str(job.relative_to(sweep)), "overrides": " ".join(overrides),
                           "status": state, "error": status.get("error", "")}
    # a refused job's dir holds a run of another config: its figures are not this job's
    if runs.is_finished(job) and out["status"] != "refused":
        s = runs.read_summary(job)
        out.update(status="finished", final_mean=s["final_eval"]["return_mean"],
                   final_std=s["final_eval"]["return_std"],
                   best_eval=(s["best_eval"] or {}).get("return_mean"),
                   env_steps=s["total_timesteps"], wall_time_s=s["wall_time_s"], sps=s["sps"])
    out["_config"] = " ".join(o for o in overrides if not o.startswith("seed=")) or "(defaults)"
    return out


def fmt(value: Any) -> str:
    if value is None or value == "":
        return "-"
    return f"{value:.2f}" if isinstance(value, float) else str(value)


def tables(rows: list[dict[str, Any]]) -> list[str]:
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(fmt(r.get(c)) for c in COLUMNS) + " |" for r in rows]
    configs: dict[str, list[float]] = {}
    counts: dict[str, int] = {}
    for r in rows:
        counts[r["_config"]] = counts.get(r["_config"], 0) + 1
        if r.get("final_mean") is not None:
            configs.setdefault(r["_config"], []).append(r["final_mean"])
    ranked = sorted(counts, key=lambda c: -statistics.mean(configs[c]) if c in configs
                    else float("inf"))
    lines += ["", "| configuration | jobs | finished | final mean | std over seeds |",
              "|---|---|---|---|---|"]
    for c in ranked:
        x = configs.get(c, [])
        lines.append(f"| {c} | {counts[c]} | {len(x)} | "
                     f"{fmt(statistics.mean(x)) if x else '-'} | "
                     f"{fmt(statistics.pstdev(x)) if len(x) > 1 else '-'} |")
    return lines


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="ppo-summary", description=__doc__.split("\n\n")[0])
    p.add_argument("sweep", type=Path, help="a sweep dir (hydra.sweep.dir)")
    p.add_argument("--out", type=Path, default=None,
                   help="output path without suffix (default: SWEEP/summary)")
    args = p.parse_args(argv_of(argv))
    if not args.sweep.is_dir():
        fail("ppo-summary", f"{args.sweep}: not a directory")
    rows = [row(j, args.sweep) for j in job_dirs(args.sweep)]
    if not rows:
        fail("ppo-summary", f"{args.sweep}: no job dirs (run dirs or status.json)")
    out = args.out or args.sweep / "summary"
    out.parent.mkdir(parents=True, exist_ok=True)
    csv_path, md_path = (output_path(out, suffix, OWN_SUFFIXES) for suffix in OWN_SUFFIXES)
    with csv_path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    text = "\n".join(tables(rows)) + "\n"
    md_path.write_text(text)
    print(text, end="")
    print(f"wrote {csv_path}, {md_path}")


if __name__ == "__main__":
    main()
