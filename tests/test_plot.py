"""ppo-plot: curves over seeds with a bootstrap band and a final-score table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ppo_cli.plot_cli import ema, final_of, iqm
from tests.conftest import run_cli, run_tool

TINY = ["total_timesteps=2048", "env.num_envs=4", "algo.num_steps=64", "eval.every=2",
        "eval.episodes=2", "eval.final_episodes=3", "checkpoint.every=0", "progress=false"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """Two configurations (algo.lr) x two seeds, through a real multirun."""
    root = tmp_path_factory.mktemp("sweep")
    p = run_cli(["-m", "seed=1,2", "algo.lr=2.5e-4,1e-3", *TINY,
                 f"hydra.sweep.dir={root / 'sw'}"], root)
    assert p.returncode == 0, p.stderr
    return root / "sw"


def finals(sweep: Path, lr: str) -> list[float]:
    out = []
    for summary in sweep.glob("*/summary.json"):
        if f"algo.lr={lr}" in summary.parent.name:
            out.append(json.loads(summary.read_text())["final_eval"]["return_mean"])
    return out


def test_plot_and_table_over_seeds(sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "fig"
    p = run_tool("ppo-plot", [str(sweep), "--out", str(out), "--smooth", "0.5"], tmp_path)
    assert p.returncode == 0, p.stderr
    for suffix in (".png", ".svg", ".md"):
        assert out.with_suffix(suffix).stat().st_size > 1000 or suffix == ".md"
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = out.with_suffix(".md").read_text()
    rows = [r for r in table.splitlines() if r.startswith("| algo.lr=")]
    assert len(rows) == 2  # one per configuration; the seeds are pooled
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        lr = cells[0].removeprefix("algo.lr=")
        x = finals(sweep, lr)
        assert len(x) == 2 and cells[1] == "2"
        assert float(cells[2]) == pytest.approx(np.mean(x), abs=0.006)
        assert float(cells[3]) == pytest.approx(np.std(x), abs=0.006)
    means = [float(r.split("|")[3]) for r in rows]
    assert means == sorted(means, reverse=True)  # best first
    assert "algo.lr=0.001 (2 seeds)" in out.with_suffix(".svg").read_text()


def test_any_tag_against_wall_time_and_by_key(sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "ent"
    p = run_tool("ppo-plot", [str(sweep), "--tag", "losses/entropy", "--x", "time",
                              "--by", "seed", "--out", str(out)], tmp_path)
    assert p.returncode == 0, p.stderr
    text = out.with_suffix(".md").read_text()
    assert "| seed=1 | 2 |" in text and "| seed=2 | 2 |" in text  # grouped by seed instead
    assert "wall time (s)" in out.with_suffix(".svg").read_text()


def test_bad_input(sweep: Path, tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    cases = [
        ([str(tmp_path / "empty")], "no run dirs with TensorBoard events"),
        ([str(tmp_path / "nope")], "not a directory"),
        ([str(sweep), "--by", "algo.nothing"], "--by algo.nothing: no run has this key"),
        ([str(sweep), "--tag", "eval/nothing"], "--tag eval/nothing: no run has this scalar"),
        ([str(sweep), "--smooth", "1.5"], "--smooth 1.5: must be in [0, 1)"),
    ]
    for args, needle in cases:
        p = run_tool("ppo-plot", [*args, "--out", str(tmp_path / "x")], tmp_path)
        assert p.returncode == 2, (args, p.stderr)
        (line,) = p.stderr.strip().splitlines()
        assert needle in line
    assert not list(tmp_path.glob("x.*"))


def test_ema_matches_tensorboard_smoothing() -> None:
    v = np.array([1.0, 2.0, 3.0])
    # debiased EMA: the first value is kept, later ones lean on the past
    np.testing.assert_allclose(ema(v, 0.5), [1.0, (0.25 + 1.0) / 0.75,
                                             (0.125 + 0.5 + 1.5) / 0.875])
    np.testing.assert_array_equal(ema(v, 0.0), v)


def test_iqm_is_the_mean_of_the_middle_half() -> None:
    assert iqm(np.array([0.0, 1.0, 2.0, 3.0, 100.0, -100.0, 4.0, 5.0])) == pytest.approx(2.5)


def test_the_table_reads_the_final_figure_the_tag_plots() -> None:
    final = {"return_mean": -60.0, "episode_return_mean": {"mean": -20.0, "std": 1.0},
             "groups": {"adversary": {"return_sum": 5.0, "return_mean": 2.5}}}
    assert final_of(final, "eval/episode_return_sum") == -60.0
    assert final_of(final, "eval/episode_return_mean") == -20.0
    assert final_of(final, "eval/adversary/episode_return_mean") == 2.5
    assert final_of(final, "eval/nobody/episode_return_sum") is None
    assert final_of(final, "losses/entropy") is None
