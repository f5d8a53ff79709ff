"""ppo-plot: curves over seeds with a bootstrap band and a final-score table."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from ppo_cli.plot_cli import Run, _presets, ema, final_of, iqm, label, label_keys
from tests.conftest import run_cli, run_tool

TINY = ["total_timesteps=2048", "env.num_envs=4", "algo.num_steps=64", "eval.every=2",
        "eval.episodes=2", "eval.final_episodes=3", "eval.best_episodes=2", "checkpoint.every=0",
        "progress=false"]


@pytest.fixture(scope="module")
def sweep(tmp_path_factory) -> Path:
    """Two configurations (algo.lr) x two seeds, through a real multirun."""
    root = tmp_path_factory.mktemp("sweep")
    p = run_cli(["-m", "seed=1,2", "algo.lr=2.5e-4,1e-3", *TINY,
                 f"hydra.sweep.dir={root / 'sw'}"], root)
    assert p.returncode == 0, p.stderr
    return root / "sw"


@pytest.fixture(scope="module")
def a2c_run(tmp_path_factory) -> Path:
    """One run of another algo preset, without an algo.lr override (nor an env one)."""
    root = tmp_path_factory.mktemp("a2c")
    p = run_cli(["algo=a2c", *TINY, f"hydra.run.dir={root / 'a2c'}"], root)
    assert p.returncode == 0, p.stderr
    return root / "a2c"


def table_rows(md: Path) -> dict[str, list[str]]:
    """The table's rows, ``{configuration: [the other cells]}``."""
    rows = {}
    for line in md.read_text().splitlines()[4:]:
        if line.startswith("| "):
            name, *cells = (c.strip() for c in line.strip("|").split("|"))
            rows[name] = cells
    return rows


def finals(sweep: Path, lr: str) -> list[float]:
    out = []
    for summary in sweep.glob("*/summary.json"):
        if f"algo.lr={lr}" in summary.parent.name:
            out.append(json.loads(summary.read_text())["final_eval"]["return_mean"])
    return out


@pytest.mark.slow
def test_plot_and_table_over_seeds(sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "fig"
    p = run_tool("ppo-plot", [str(sweep), "--out", str(out), "--smooth", "0.5"], tmp_path)
    assert p.returncode == 0, p.stderr
    for suffix in (".png", ".svg", ".md"):
        assert out.with_suffix(suffix).stat().st_size > 1000 or suffix == ".md"
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = out.with_suffix(".md").read_text()
    rows = [r for r in table.splitlines() if r.startswith("| algo=ppo env=cartpole algo.lr=")]
    assert len(rows) == 2  # one per configuration; the seeds are pooled
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        lr = cells[0].removeprefix("algo=ppo env=cartpole algo.lr=")
        x = finals(sweep, lr)
        assert len(x) == 2 and cells[1] == "2"
        assert float(cells[2]) == pytest.approx(np.mean(x), abs=0.006)
        assert float(cells[3]) == pytest.approx(np.std(x), abs=0.006)
    means = [float(r.split("|")[3]) for r in rows]
    assert means == sorted(means, reverse=True)  # best first
    assert "algo=ppo env=cartpole algo.lr=0.001 (2 seeds)" in out.with_suffix(".svg").read_text()


@pytest.mark.slow
def test_labels_name_the_presets_and_the_overrides_that_differ(sweep: Path, a2c_run: Path,
                                                               tmp_path: Path) -> None:
    out = tmp_path / "fig"
    p = run_tool("ppo-plot", [str(sweep), str(a2c_run), "--out", str(out)], tmp_path)
    assert p.returncode == 0, p.stderr
    # the sweep's runs name no algo preset on their command line, the a2c run no algo.lr:
    # each is named by its presets, and by the learning rate it trained with
    names = ["algo=ppo env=cartpole algo.lr=0.00025", "algo=ppo env=cartpole algo.lr=0.001",
             "algo=a2c env=cartpole algo.lr=0.0007"]
    rows = table_rows(out.with_suffix(".md"))
    assert sorted(rows) == sorted(names)
    assert [rows[n][0] for n in names] == ["2", "2", "1"]  # seeds pooled, as before
    assert sum(f"| {n} |" in p.stdout for n in names) == 3  # the printed table too
    svg = out.with_suffix(".svg").read_text()
    for n, seeds in zip(names, (2, 2, 1), strict=True):
        assert f"<!-- {n} ({seeds} seeds) -->" in svg  # the legend
    # two runs alike in everything but the seed and the learning rate: only the latter shows
    (a,), (b,) = sweep.glob("0_algo.lr=0.00025,*seed=1,*"), sweep.glob("3_algo.lr=0.001,*seed=2,*")
    out = tmp_path / "lr"
    p = run_tool("ppo-plot", [str(a), str(b), "--out", str(out)], tmp_path)
    assert p.returncode == 0, p.stderr
    assert sorted(table_rows(out.with_suffix(".md"))) == names[:2]


@pytest.mark.slow
def test_by_a_preset_group_names_the_preset(sweep: Path, a2c_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "fig"
    p = run_tool("ppo-plot", [str(sweep), str(a2c_run), "--by", "algo,algo.groups", "--out",
                              str(out)], tmp_path)
    assert p.returncode == 0, p.stderr
    rows = table_rows(out.with_suffix(".md"))  # (a mapping: asked for, so shown)
    assert {n: c[0] for n, c in rows.items()} == {"algo=ppo algo.groups={}": "4",
                                                  "algo=a2c algo.groups={}": "1"}


@pytest.mark.slow
def test_labels_come_from_the_runs_record(a2c_run: Path, tmp_path: Path) -> None:
    """run.json's presets and overrides win over Hydra's files (and name a run without them)."""
    import shutil

    from ppo_cli import provenance, runs

    copy = tmp_path / "copy"
    shutil.copytree(a2c_run, copy)
    shutil.rmtree(copy / ".hydra")
    (copy / "run.json").unlink()  # the trainer's record; this test writes its own
    presets = runs.read_presets(a2c_run)
    assert presets["algo"] == "a2c" and presets["model"] == "mlp"
    provenance.start(copy, device="cpu", threads=1, presets=presets,
                     overrides=[*runs.read_overrides(a2c_run), "seed=7", "algo.ent_coef=0.01"])
    provenance.end(copy, "finished")  # the copied summary.json is this record's run's
    out = tmp_path / "fig"
    p = run_tool("ppo-plot", [str(copy), str(a2c_run), "--out", str(out)], tmp_path)
    assert p.returncode == 0, p.stderr
    # the seed differs too, and never names a configuration; the run without the override
    # shows the value it trained with
    assert sorted(table_rows(out.with_suffix(".md"))) == [
        "algo=a2c env=cartpole algo.ent_coef=0.0", "algo=a2c env=cartpole algo.ent_coef=0.01"]


@pytest.mark.slow
def test_any_tag_against_wall_time_and_by_key(sweep: Path, tmp_path: Path) -> None:
    out = tmp_path / "ent"
    p = run_tool("ppo-plot", [str(sweep), "--tag", "losses/entropy", "--x", "time",
                              "--by", "seed", "--out", str(out)], tmp_path)
    assert p.returncode == 0, p.stderr
    text = out.with_suffix(".md").read_text()
    assert "| seed=1 | 2 |" in text and "| seed=2 | 2 |" in text  # grouped by seed instead
    assert "wall time (s)" in out.with_suffix(".svg").read_text()


@pytest.mark.slow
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


def fake_run(root: Path, name: str, overrides: dict[str, str], config: dict,
             presets: dict | None = None) -> Run:
    """A run dir with only Hydra's files: the overrides, the composed config and (unless
    None) the presets."""
    from omegaconf import OmegaConf

    path = root / name
    (path / ".hydra").mkdir(parents=True)
    OmegaConf.save(OmegaConf.create([f"{k}={v}" for k, v in overrides.items()]),
                   path / ".hydra" / "overrides.yaml")
    OmegaConf.save(OmegaConf.create(config), path / ".hydra" / "config.yaml")
    if presets is not None:
        OmegaConf.save(OmegaConf.create({"hydra": {"runtime": {"choices": presets}}}),
                       path / ".hydra" / "hydra.yaml")
    return Run(path, overrides, _presets(path, overrides))


def labels(found: list[Run], by: list[str] | None = None) -> list[str]:
    keys = label_keys(found, by)
    return [label(r, keys, by=by is not None) for r in found]


def test_labels_leave_out_what_is_alike_and_what_is_long(tmp_path: Path) -> None:
    choices = {"env": "simple_spread", "algo": "mappo", "model": "mlp", "experiment": None,
               "tuned": "mappo_simple_spread", "hydra/launcher": "basic"}
    cfg = {"seed": 1, "algo": {"lr": 0.0007, "groups": {}}, "env": {"kwargs": {}}}
    a = fake_run(tmp_path, "a", {"seed": "1", "progress": "false"}, cfg, choices)
    b = fake_run(tmp_path, "b", {"seed": "2", "algo.groups": "{red:[agent_0]}",
                                 "env.kwargs.max_cycles": "50"}, cfg,
                 {**choices, "experiment": "paper_spread_mappo", "model": "mlp"})
    # the env and algo presets always; another where it differs (a null one is no preset);
    # overrides only where they differ, with the scalar value a run trained with (a mapping
    # is left out); never the seed nor how a run was executed
    assert labels([a, b]) == [
        "algo=mappo env=simple_spread",
        "algo=mappo env=simple_spread experiment=paper_spread_mappo "
        "algo.groups={red:[agent_0]} env.kwargs.max_cycles=50"]
    assert labels([a]) == ["algo=mappo env=simple_spread"]
    # --by keys were asked for: shown for every run, "-" where a run has none
    assert labels([a, b], ["experiment", "algo.groups"]) == [
        "experiment=- algo.groups={}", "experiment=paper_spread_mappo algo.groups={red:[agent_0]}"]


def test_a_run_without_a_record_of_its_presets_is_named_by_its_overrides(tmp_path: Path) -> None:
    a = fake_run(tmp_path, "a", {"env": "pendulum", "algo.lr": "0.001"}, {"algo": {"lr": 1e-3}})
    b = fake_run(tmp_path, "b", {"env": "cartpole", "experiment": "null"}, {"algo": {"lr": 1e-3}})
    assert a.presets == {"env": "pendulum"} and b.presets == {"env": "cartpole"}
    # algo.lr: given to one run, the same as the other's: no difference
    assert labels([a, b]) == ["env=pendulum", "env=cartpole"]
    c = fake_run(tmp_path, "c", {}, {})
    assert labels([c]) == ["all runs"]


def test_a_runs_config_value_resolves_the_presets_interpolations(tmp_path: Path) -> None:
    """``.hydra/config.yaml`` keeps simple_spread's neighbour caps as interpolations; --by
    reads them resolved, in a process where nothing composed a config before."""
    from omegaconf import OmegaConf

    from ppo_cli.plot_cli import _composed, _config_value

    (tmp_path / ".hydra").mkdir()
    (tmp_path / ".hydra" / "config.yaml").write_text(
        "env:\n  kwargs:\n    N: 4\n    num_agent_neighbors: ${ppo_cli.others:${.N}}\n")
    OmegaConf.clear_resolver("ppo_cli.others")
    _composed.cache_clear()
    assert _config_value(tmp_path, "env.kwargs.num_agent_neighbors") == "3"


def test_out_names_the_files_without_their_suffixes() -> None:
    """``--out lr_0.001`` writes lr_0.001.png (not lr_0.png, which another lr's plot would
    overwrite); one of the tool's own suffixes given with it is replaced."""
    from ppo_cli.files import output_path

    own = (".png", ".svg", ".md")
    assert output_path(Path("pl/lr_0.001"), ".png", own) == Path("pl/lr_0.001.png")
    assert output_path(Path("pl/lr_0.001"), ".md", own) == Path("pl/lr_0.001.md")
    assert output_path(Path("pl/fig.png"), ".svg", own) == Path("pl/fig.svg")
    assert output_path(Path("sum_v1.2"), ".csv", (".csv", ".md")) == Path("sum_v1.2.csv")


def test_the_time_axis_is_the_runs_own_clock() -> None:
    """``--x time``: seconds since the run started, for every tag alike (an eval tag's first
    point is not at 0), and without the hours a killed run lay stopped before its resume."""
    import numpy as np

    from ppo_cli.plot_cli import run_seconds

    every = np.array([100.0, 101.0, 102.0, 103.0, 5000.0, 5001.0])  # killed after 103
    starts = [99.0, 4999.0]  # the two processes' starts (run.json)
    evals = np.array([102.0, 5001.0])
    assert run_seconds(evals, every, starts).tolist() == [3.0, 6.0]
    assert run_seconds(every, every, starts).tolist() == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
    # a run without a record: from its first event of any tag
    assert run_seconds(evals[:1], every[:4], []).tolist() == [2.0]


def test_a_configuration_is_scored_by_one_kind_of_figure(tmp_path: Path) -> None:
    """A configuration with an unfinished run is scored by every run's last value of the tag
    (never a 100-episode final evaluation averaged with a 10-episode periodic one), and is
    marked where other configurations are scored by their final evaluations."""
    from ppo_cli.plot_cli import final_table, scored_by

    def run(last: float, final: float | None) -> Run:
        return Run(tmp_path, {}, last=last, final=final, random=None if final is None else -1.0)

    groups = {"a": [run(1.0, 10.0), run(2.0, 20.0)], "b": [run(5.0, 100.0), run(7.0, None)]}
    rng = np.random.default_rng(0)
    table = final_table(groups, rng)
    assert table[2].startswith("| a | 2 | 15.00 |") and table[2].endswith("| -1.00 |")
    assert table[3].startswith("| b * | 2 | 6.00 |") and table[3].endswith("| - |")
    what = scored_by(groups, "eval/episode_return_sum")
    assert what.startswith("the final evaluation of each run") and "* the last value" in what
    assert scored_by({"b": groups["b"]}, "x") == "the last value of x"
    assert final_table({"b": groups["b"]}, rng)[2].startswith("| b | 2 | 6.00 |")
