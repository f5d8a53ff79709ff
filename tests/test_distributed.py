"""Data-parallel training (ppo_cli.distributed): two ranks take the steps one process takes on
their rows together; their statistics merge to one process's; under torchrun only rank 0
writes, a resume keeps the ranks, and bad launches get one line.

The collectives need processes of their own: the unit checks run two gloo ranks through
torch.multiprocessing (one start for all of them), the end-to-end ones run torchrun.
"""

from __future__ import annotations

import copy
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest
import torch

from ppo_cli.config import AlgoConfig
from ppo_cli.distributed import PeerLost, SharedSum, World
from ppo_cli.errors import ConfigError, RunError
from ppo_cli.normalization import RunningMeanStd
from ppo_cli.update import Batch, ppo_update
from tests.conftest import REPO, run_cli
from tests.test_update_reference import _batch

N = 96  # rows of the whole batch; rank r holds rows r * N/2 .. (r + 1) * N/2 - 1


class Probe(torch.optim.SGD):
    """Records the gradients each step would apply, and steps nothing."""

    def __init__(self, params: Any):
        super().__init__(params, lr=0.0)
        self.seen: list[torch.Tensor] = []

    def step(self, closure: Any = None) -> None:  # type: ignore[override]
        self.seen.append(torch.cat([p.grad.reshape(-1).clone()
                                    for g in self.param_groups for p in g["params"]]))


def rows(batch: Batch, part: slice) -> Batch:
    return Batch(**{k: (v[part] if isinstance(v, torch.Tensor) else v)
                    for k, v in batch.__dict__.items()})


def lopsided(batch: Batch) -> Batch:
    """Rank 0's rows far from the old policy, rank 1's at it: its own KL is far below the
    whole batch's."""
    b = copy.deepcopy(batch)
    with torch.no_grad():
        agent, _ = _batch(N, 0)
        b.logprobs[N // 2:] = agent.dist(b.actor_in[N // 2:]).log_prob(b.actions[N // 2:])
        b.logprobs[:N // 2] -= 1.0
    return b


ALGOS = {
    "norm_adv": AlgoConfig(update_epochs=2, num_minibatches=1, max_grad_norm=1e9,
                           clip_vloss=True, ent_coef=0.05),
    "raw_adv": AlgoConfig(update_epochs=1, num_minibatches=1, max_grad_norm=1e9,
                          norm_adv=False),
    # the whole batch's KL is under the target, rank 0's own is over it
    "target_kl": AlgoConfig(update_epochs=2, num_minibatches=1, max_grad_norm=1e9,
                            target_kl=0.4),
}


def updates(batch: Batch, world: World | None) -> dict[str, list[torch.Tensor]]:
    out = {}
    for name, algo in ALGOS.items():
        agent, _ = _batch(N, 0)
        b = lopsided(batch) if name == "target_kl" else batch
        if world is not None:
            b = rows(b, slice(world.rank * N // 2, (world.rank + 1) * N // 2))
        opt = Probe(agent.parameters())
        ppo_update(agent, opt, b, algo, 0.2, torch.Generator().manual_seed(0), None, world)
        out[name] = opt.seen
    return out


def statistics(world: World | None) -> list[tuple[torch.Tensor, torch.Tensor, float]]:
    """Two rounds of data (rank r's rows of each), merged after each."""
    out = []
    rms = RunningMeanStd((3,))
    gen = torch.Generator().manual_seed(5)
    data = [torch.randn(40, 3, generator=gen) * 4 + 2, torch.randn(24, 3, generator=gen) - 7]
    if world is not None:
        world.track([rms])
    for x in data:
        # unequal shares: rank 0 has 3/4 of the rows
        part = x if world is None else (x[:3 * len(x) // 4] if world.rank == 0
                                        else x[3 * len(x) // 4:])
        rms.update(part)
        if world is not None:
            world.merge([rms])
        out.append((rms.mean.clone(), rms.var.clone(), rms.count))
    return out


def sums(world: World) -> dict[str, torch.Tensor]:
    """Sums of rank-dependent tensors: float32 and float64, one past the shared slot's size
    (it goes through gloo), a scalar, and a non-contiguous one."""
    gen = torch.Generator().manual_seed(world.rank)
    big = SharedSum.SLOT_BYTES // 4 + 1
    return {"f32": world.sum(torch.randn(7, 5, generator=gen)),
            "f64": world.sum(torch.randn(33, generator=gen, dtype=torch.float64)),
            "big": world.sum(torch.full((big,), float(world.rank + 1))),
            "scalar": world.sum(torch.tensor(float(world.rank) + 0.25)),
            "strided": world.sum(torch.arange(12.0).reshape(3, 4).t() * (world.rank + 1))}


def rank_main(rank: int, store: str, out_dir: str) -> None:
    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"file://{store}", rank=rank, world_size=2)
    world = World(rank=rank, size=2, local_size=2)  # as torchrun says: both on this machine
    _, batch = _batch(N, 1)
    out = {"gloo": {"updates": updates(batch, world), "statistics": statistics(world),
                    "any": [world.agree(rank == 1), world.agree(False)], "sums": sums(world)}}
    if SharedSum.supported():
        fallocate = os.posix_fallocate  # a full /dev/shm: no segment, on either rank

        def full(*args: Any) -> None:
            raise OSError(28, "No space left on device")

        os.posix_fallocate = full
        try:
            no_room = SharedSum.open(world) is None
        finally:
            os.posix_fallocate = fallocate
        world.local_sum = SharedSum.open(world)
        assert world.local_sum is not None
        out["shared"] = {"updates": updates(batch, world), "statistics": statistics(world),
                         "any": [world.agree(rank == 1), world.agree(False)], "sums": sums(world),
                         "count": world.local_sum.count, "no_room": no_room}
        try:  # one rank's sum of 3 values, the other's of 4
            world.sum(torch.ones(3 + rank))
        except RunError as e:
            out["shared"]["mismatch"] = str(e)
        if rank == 0:  # rank 1 leaves without its part: rank 0's wait sees it gone
            start = time.monotonic()
            try:
                world.sum(torch.ones(3))
            except PeerLost as e:
                out["shared"]["lost"] = (str(e), time.monotonic() - start)
        world.local_sum.close()
    torch.save(out, Path(out_dir) / f"rank{rank}.pt")
    if rank == 0:
        dist.destroy_process_group()


@pytest.fixture(scope="module")
def two_ranks(tmp_path_factory: pytest.TempPathFactory) -> list[dict[str, Any]]:
    out = tmp_path_factory.mktemp("ranks")
    spawn(rank_main, out, 2)
    return [torch.load(out / f"rank{r}.pt", weights_only=False) for r in (0, 1)]


def spawn(main: Any, out: Path, ranks: int) -> None:
    """``main(rank, store, out)`` on ``ranks`` processes of one gloo group, to their end.
    Ranks that disagree on their collectives (one stops, one waits) hang: fail instead."""
    import torch.multiprocessing as mp

    context = mp.spawn(main, args=(str(out / "store"), str(out)), nprocs=ranks, join=False)
    deadline = time.monotonic() + 120
    while not context.join(timeout=5):
        if time.monotonic() > deadline:
            for p in context.processes:
                p.kill()
            pytest.fail(f"the {ranks} ranks did not finish in 120 s (a collective one skipped?)")


def three_main(rank: int, store: str, out_dir: str) -> None:
    """Three ranks, 400 sums through the shared segment, each after a random pause of up to
    0.3 ms (so that ranks run ahead of one another and the slots are reused at once), of
    tensors whose size and kind change from one sum to the next."""
    import random

    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"file://{store}", rank=rank, world_size=3)
    world = World(rank=rank, size=3, local_size=3)
    world.local_sum = SharedSum.open(world)
    assert world.local_sum is not None
    pause = random.Random(rank)
    got = []
    for i in range(400):
        time.sleep(pause.random() * 3e-4)
        dtype = (torch.float32, torch.float64, torch.int64)[i % 3]
        got.append(world.sum(torch.full((1 + i % 7,), i * 10 + rank + 1, dtype=dtype)))
    world.local_sum.close()
    torch.save(got, Path(out_dir) / f"three{rank}.pt")
    dist.barrier()
    dist.destroy_process_group()


def alone_main(rank: int, store: str, out_dir: str) -> None:
    """Rank 0 works alone for 2 s, twice the collectives' timeout, while rank 1 waits
    to agree: over gloo, then through shared memory with beats every 0.1 s; then once more
    without beats, where rank 1's wait fails."""
    import datetime

    import torch.distributed as dist

    from ppo_cli import distributed

    distributed.BEAT_S, distributed.TIMEOUT_S = 0.1, 1
    dist.init_process_group("gloo", init_method=f"file://{store}", rank=rank, world_size=2,
                            timeout=datetime.timedelta(seconds=1))
    world = World(rank=rank, size=2, local_size=2)
    got: list[Any] = []

    def work(seconds: float) -> None:
        with world.alone():
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                world.beat()
                time.sleep(0.01)

    for transport in ("gloo", "shared", "no beats"):
        if transport == "shared":
            world.local_sum = SharedSum.open(world)
        if transport == "no beats":
            distributed.BEAT_S = 100.0
        try:
            if rank == 0:
                work(2.0)
            got.append(world.agree(rank == 1))
        except PeerLost as e:
            got.append(str(e))
    torch.save(got, Path(out_dir) / f"alone{rank}.pt")


@pytest.mark.slow
def test_the_ranks_wait_for_the_main_ranks_evaluations_past_the_collectives_timeout(
        tmp_path: Path) -> None:
    """The main rank evaluates alone while the others wait: its beats keep each collective
    of their wait inside the timeout, however long it evaluates, and every rank then gets
    the stop that any rank asked for. Without beats the wait fails at the timeout."""
    if not SharedSum.supported():
        pytest.skip("shared-memory sums: Linux on x86-64")
    spawn(alone_main, tmp_path, 2)
    rank1 = torch.load(tmp_path / "alone1.pt", weights_only=False)
    assert torch.load(tmp_path / "alone0.pt", weights_only=False)[:2] == [True, True]
    assert rank1[:2] == [True, True]
    assert "stopped answering" in rank1[2], rank1


TRANSPORTS = ["gloo", pytest.param("shared", marks=pytest.mark.skipif(
    not SharedSum.supported(), reason="shared-memory sums: Linux on x86-64"))]


@pytest.mark.slow
@pytest.mark.parametrize("transport", TRANSPORTS)
@pytest.mark.parametrize("name", list(ALGOS))
def test_two_ranks_take_the_steps_of_one_process_on_their_rows_together(
        two_ranks: list[dict[str, Any]], name: str, transport: str) -> None:
    """Every minibatch step's gradients, summed over the ranks, are the one-process gradients
    of the concatenated rows: the loss means and the advantages' normalization over both
    ranks' rows (one fifth of the rows are masked, unequally), the target_kl stop decided on
    the whole batch's KL. The same through gloo and through shared memory."""
    _, batch = _batch(N, 1)
    want = updates(batch, None)[name]
    assert len(want) == (1 if name == "raw_adv" else 2)
    for rank in two_ranks:
        got = rank[transport]["updates"][name]
        assert len(got) == len(want)
        for g, w in zip(got, want, strict=True):
            torch.testing.assert_close(g, w, rtol=1e-5, atol=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_merged_statistics_are_those_of_all_the_ranks_data(
        two_ranks: list[dict[str, Any]], transport: str) -> None:
    want = statistics(None)
    for rank in two_ranks:
        assert rank[transport]["any"] == [True, False]
        for (m, v, c), (wm, wv, wc) in zip(rank[transport]["statistics"], want, strict=True):
            torch.testing.assert_close(m, wm)
            torch.testing.assert_close(v, wv)
            assert c == pytest.approx(wc)


@pytest.mark.slow
@pytest.mark.parametrize("transport", TRANSPORTS)
def test_each_rank_gets_the_same_sum_of_every_kind_of_tensor(
        two_ranks: list[dict[str, Any]], transport: str) -> None:
    """float32 and float64, a scalar, a non-contiguous tensor, and one past the shared slot:
    each rank's sum is the sum of what the ranks gave, to the bit the same on both, in the
    tensor's shape and dtype."""
    gens = [torch.Generator().manual_seed(r) for r in (0, 1)]
    f32 = [torch.randn(7, 5, generator=g) for g in gens]
    f64 = [torch.randn(33, generator=g, dtype=torch.float64) for g in gens]
    want = {"f32": f32[0] + f32[1], "f64": f64[0] + f64[1],
            "big": torch.full((SharedSum.SLOT_BYTES // 4 + 1,), 3.0),
            "scalar": torch.tensor(1.5), "strided": torch.arange(12.0).reshape(3, 4).t() * 3}
    first, second = (r[transport]["sums"] for r in two_ranks)
    for key, value in want.items():
        torch.testing.assert_close(first[key], value, rtol=0, atol=0, msg=key)
        assert torch.equal(first[key], second[key]), key


@pytest.mark.slow
def test_shared_memory_sums_are_used_and_a_rank_gone_is_seen_at_once(
        two_ranks: list[dict[str, Any]]) -> None:
    """The shared-memory runs summed through the segment (not gloo) on both ranks alike;
    rank 0, left alone in a sum when rank 1 ended, stops with one line within seconds; and
    where /dev/shm has too little room, neither rank takes a segment."""
    if not SharedSum.supported():
        pytest.skip("shared-memory sums: Linux on x86-64")
    assert [r["shared"]["no_room"] for r in two_ranks] == [True, True]
    assert [r["shared"].get("mismatch") for r in two_ranks] == [
        "the 2 ranks gave one sum tensors of different sizes or kinds ([3, 4], "
        "['float32', 'float32'])"] * 2
    counts = [r["shared"]["count"] for r in two_ranks]
    # the updates' steps and statistics, the flags, and all of the sums but the big one
    assert counts[0] == counts[1] > 10
    message, seconds = two_ranks[0]["shared"]["lost"]
    assert message == "another rank of the 2 stopped: its process ended during a collective"
    assert seconds < 10


def test_a_run_that_cannot_be_split_among_the_ranks_is_named() -> None:
    world = World(rank=0, size=4)
    with pytest.raises(ConfigError, match=r"^env.num_envs=2: fewer env copies than the 4 "):
        world.check(2, 16, 1)
    with pytest.raises(ConfigError, match=r"^env.num_envs=6: the 4 ranks .* a multiple of 4$"):
        world.check(6, 16, 1)
    with pytest.raises(ConfigError, match=r"^algo.num_minibatches=3: must divide each rank's "
                                          r"env.num_envs / 4 \* algo.num_steps = 16$"):
        world.check(8, 8, 3)
    world.check(8, 8, 4)
    World().check(1, 3, 1)  # one process: nothing to split
    # a recurrent policy: 2 ranks of 2 copies x 16 steps in sequences of 16, 2 sequences each
    # (the run's 4 would pass the one-process check; the ranks' minibatches would be empty)
    with pytest.raises(ConfigError, match=r"^algo.num_minibatches=4: a recurrent policy's "
                                          r".* = 2$"):
        World(rank=0, size=2).check(4, 16, 4, chunk=16)
    World(rank=0, size=2).check(4, 16, 2, chunk=16)
    World(rank=0, size=2).check(4, 16, 4)  # no recurrent layer: rows, not sequences


# -- under torchrun ----------------------------------------------------------------------------

TINY = ["env.num_envs=4", "algo.num_steps=32", "eval.every=2", "eval.episodes=2",
        "eval.final_episodes=3", "eval.best_episodes=2", "eval.num_envs=2", "checkpoint.every=2",
        "progress=false"]


def torchrun(args: list[str], cwd: Path, ranks: int = 2, timeout: float = 240
             ) -> subprocess.CompletedProcess:
    script = Path(sys.executable).parent / "ppo-train"
    launcher = Path(sys.executable).parent / "torchrun"
    env = {**os.environ, "HYDRA_FULL_ERROR": "0", "PYTHONPATH": str(REPO),
           "OMP_NUM_THREADS": "1"}
    cmd = [str(launcher), "--standalone", f"--nproc-per-node={ranks}", "--no-python",
           str(script), *args]
    return subprocess.run(cmd, cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env=env)


needs_torchrun = pytest.mark.skipif(
    not (Path(sys.executable).parent / "ppo-train").exists()
    or shutil.which("torchrun", path=str(Path(sys.executable).parent)) is None,
    reason="needs the installed ppo-train and torchrun scripts")


@pytest.mark.e2e
@needs_torchrun
def test_torchrun_trains_one_run_that_rank_0_alone_writes_and_resumes(tmp_path: Path) -> None:
    run = tmp_path / "run"
    out = torchrun([*TINY, "total_timesteps=512", f"hydra.run.dir={run}"], tmp_path)
    assert out.returncode == 0, out.stderr[-3000:]
    assert "on 2 ranks of 2 env copies each" in out.stdout
    assert out.stdout.count("final evaluation over 3 episodes") == 1  # rank 0's line alone
    summary = json.loads((run / "summary.json").read_text())
    assert summary["total_timesteps"] == 512 and summary["num_iterations"] == 4
    assert len(list(run.glob("events.out.tfevents.*"))) == 1
    record = json.loads((run / "run.json").read_text())
    assert [a["ranks"] for a in record["attempts"]] == [2]
    last = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    assert last["world_size"] == 2 and last["config"]["env"]["num_envs"] == 4
    # one process cannot continue it: its env copies and streams are split in two
    alone = run_cli([f"resume={run}", "total_timesteps=1024"], tmp_path)
    assert alone.returncode == 2
    assert alone.stderr.strip() == (
        f"ppo-train: error: resume={str(run)!r}: the run was trained on 2 rank(s) (world_size "
        "in its last.pt), this process is 1; resume it under torchrun with "
        "--nproc-per-node (x nodes) = 2")
    again = torchrun([f"resume={run}", "total_timesteps=1024"], tmp_path)
    assert again.returncode == 0, again.stderr[-3000:]
    summary = json.loads((run / "summary.json").read_text())
    assert summary["total_timesteps"] == 1024 and summary["num_iterations"] == 8
    record = json.loads((run / "run.json").read_text())
    assert [a["status"] for a in record["attempts"]] == ["finished", "finished"]


@pytest.mark.e2e
@needs_torchrun
def test_torchrun_with_more_ranks_than_env_copies_gets_one_line(tmp_path: Path) -> None:
    out = torchrun([*TINY, "env.num_envs=1", "total_timesteps=256",
                    f"hydra.run.dir={tmp_path / 'run'}"], tmp_path)
    assert out.returncode != 0
    ours = [line for line in out.stderr.splitlines() if line.startswith("ppo-train")]
    assert ours == ["ppo-train: error: env.num_envs=1: fewer env copies than the 2 ranks "
                    "torchrun started; give at least 2, or start fewer ranks"]
    assert not (tmp_path / "run").exists()


@pytest.mark.e2e
@needs_torchrun
def test_a_rank_that_dies_stops_the_run_with_last_pt_intact(tmp_path: Path) -> None:
    run = tmp_path / "run"
    out = torchrun([*TINY, "env=gym", "env.id=tests.envs_for_tests:DyingChainEnv",
                    "env.kwargs.die_at=150", "env.kwargs.rank=1", "env.max_episode_steps=20",
                    "total_timesteps=2048", f"hydra.run.dir={run}"], tmp_path)
    assert out.returncode != 0
    ours = [line for line in out.stderr.splitlines() if line.startswith("ppo-train")]
    assert len(ours) == 1, out.stderr[-3000:]
    # the ranks share this machine: their sums go through shared memory (SharedSum), whose
    # wait sees the process gone; across machines, gloo's connection closes
    gone = "process ended" if SharedSum.supported() else "connection closed"
    assert ours[0].startswith((f"ppo-train: error: another rank of the 2 stopped: its {gone} "
                               "during a collective; traceback in",
                               "ppo-train: stopped at env step")), ours
    assert f"last checkpoint {run}/checkpoints/last.pt" in ours[0], ours
    if "error" in ours[0]:  # continued on as many ranks
        assert ours[0].endswith(f"(continue with: torchrun --nproc-per-node=2 --no-python "
                                f"ppo-train resume={run})"), ours
    last = torch.load(run / "checkpoints" / "last.pt", weights_only=False)
    # rank 1's copies die at their 150th step, in the 5th iteration of 32 steps
    assert last["iteration"] == 4 and last["global_step"] == 512


def test_a_stopped_data_parallel_run_says_to_continue_it_under_torchrun(
        monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    from ppo_cli import cli
    from ppo_cli.interrupts import Interrupted

    stop = Interrupted(2, step=800)
    stop.checkpoint = tmp_path / "checkpoints" / "last.pt"
    monkeypatch.setattr(cli, "WORLD", World(rank=0, size=2))
    assert cli.stopped_line(stop, tmp_path) == (
        f"ppo-train: stopped at env step 800 (SIGINT); last checkpoint {stop.checkpoint}; "
        f"continue with: torchrun --nproc-per-node=2 --no-python ppo-train resume={tmp_path}")
    monkeypatch.setattr(cli, "WORLD", World(rank=0, size=6, local_size=2))  # 3 machines of 2
    assert cli.resume_command(tmp_path) == (
        f"torchrun --nnodes=3 --nproc-per-node=2 --no-python ppo-train resume={tmp_path}")
    # the other ranks give no notice of a signal; the main rank only of its own (torchrun's
    # SIGTERM is not the user's)
    import signal

    assert set(cli.ranks_interrupts(main=False)["quiet"]) >= {signal.SIGINT, signal.SIGTERM}
    assert cli.ranks_interrupts()["quiet"] == (signal.SIGTERM,)


def test_a_signal_torchrun_forwards_after_the_terminals_is_the_same_stop(
        capsys: pytest.CaptureFixture[str]) -> None:
    import signal

    from ppo_cli.interrupts import Abort, Interrupts

    ranks = Interrupts(grace_s=60.0, quiet=(signal.SIGTERM,))
    ranks._handle(signal.SIGINT, None)
    ranks._handle(signal.SIGINT, None)  # within the grace: the same stop, no Abort
    assert ranks.signum == signal.SIGINT
    assert capsys.readouterr().err.count("stopping at the next safe point") == 1
    quiet = Interrupts(grace_s=60.0, quiet=(signal.SIGTERM,))
    quiet._handle(signal.SIGTERM, None)
    assert quiet.signum == signal.SIGTERM and capsys.readouterr().err == ""
    alone = Interrupts()  # one process: a second signal stops at once
    alone._handle(signal.SIGINT, None)
    with pytest.raises(Abort):
        alone._handle(signal.SIGINT, None)


def test_each_ranks_share_and_advantages_are_those_of_all_the_ranks_rows() -> None:
    """The data-parallel step's arithmetic, in this process: two ranks' moments summed (what
    the collective does) normalize each rank's advantages as the one-process update
    normalizes the concatenated rows, and each rank's share is its part of the masked rows."""
    from ppo_cli.update import normalize, rank_moments, ranks_step

    gen = torch.Generator().manual_seed(0)
    adv = torch.randn(20, generator=gen) * 0.3 + 1.5  # a variance below 1
    mask = (torch.rand(20, generator=gen) > 0.25).float()
    one = World()  # one rank: its collective sum is the identity
    cut = 13
    ranks = [(adv[:cut], mask[:cut]), (adv[cut:], mask[cut:])]
    moments = sum(rank_moments(one, [part])[0] for part in ranks)
    assert isinstance(moments, torch.Tensor) and moments.dtype == torch.float64
    torch.testing.assert_close(moments[0], mask.sum().double())
    whole = normalize(adv, mask)
    shares = []
    for (a, m), rows in zip(ranks, (slice(0, cut), slice(cut, None)), strict=True):
        got, share = ranks_step(a, m, moments, norm_adv=True)
        torch.testing.assert_close(got, whole[rows])
        raw, same = ranks_step(a, m, moments, norm_adv=False)
        assert raw is a and same == share
        shares.append(share)
    torch.testing.assert_close(torch.stack(shares),
                               torch.stack([m.sum() for _, m in ranks]) / mask.sum())


@pytest.mark.slow
def test_three_ranks_running_ahead_of_one_another_each_get_every_sum(
        tmp_path: Path) -> None:
    """The shared slots under reuse at once: every rank's every sum is 3 * (10 i) + 6, in its
    size and kind, whichever rank came first."""
    if not SharedSum.supported():
        pytest.skip("shared-memory sums: Linux on x86-64")
    spawn(three_main, tmp_path, 3)
    for rank in range(3):
        got = torch.load(tmp_path / f"three{rank}.pt", weights_only=False)
        for i, t in enumerate(got):
            dtype = (torch.float32, torch.float64, torch.int64)[i % 3]
            assert torch.equal(t, torch.full((1 + i % 7,), 30 * i + 6, dtype=dtype)), (rank, i)
