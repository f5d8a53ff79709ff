"""Data-parallel training across processes with torch.distributed, launched by ``torchrun``.

One run, W ranks: the run's ``env.num_envs`` env copies are split evenly among the ranks (rank
r steps copies ``r * E/W .. (r + 1) * E/W - 1``, with the seeds a one-process run gives those
copies), every rank holds the same networks, and each minibatch step all-reduces the gradients
(gloo on the CPU, NCCL on GPUs) so that every rank takes the step the one-process run would
take on the ranks' rows together: the loss terms are means over the minibatch rows of all
ranks, and advantages are normalized with the statistics of all of them. The running
statistics (observations, value targets, returns) are merged across the ranks once per
rollout. Rank 0 alone evaluates, logs and writes checkpoints and the summary; a stop (a
callback's, or a signal) is agreed at the end of each iteration.

:class:`World` is the single-process case (``size`` 1) too: then every collective is the
identity, and the trainer runs as it always has.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import platform
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ppo_cli.errors import ConfigError, RunError

if TYPE_CHECKING:  # torch is imported where a collective runs: the CLI starts without it
    import torch

    from ppo_cli.config import TrainConfig
    from ppo_cli.normalization import RunningMeanStd

# how long a collective waits for a rank that stopped answering before it fails (a rank that
# exits closes its connections, which the others see at once)
TIMEOUT_S = 300
# while the main rank works alone (its evaluations), it tells the waiting ranks every BEAT_S
# that it is still at it, so that a wait of any length keeps each collective inside TIMEOUT_S
BEAT_S = 10.0


# set to 0: every collective goes through torch.distributed, also where the ranks could share
# memory (to compare the two)
SHARED_MEMORY_VAR = "PPO_CLI_SHARED_MEMORY"


class PeerLost(RunError):
    """A collective failed: another rank of the run stopped (the collective's own error,
    where it raised one, is the cause, in the log)."""


class SharedSum:
    """The ranks' sum of a small CPU tensor through one shared-memory segment, for ranks that
    all run on one Linux x86-64 machine.

    Why: a gloo message between two processes, sent right after a step's compute, takes
    about a millisecond longer than one sent back to back (0.1 ms), and a training step sums
    its gradients every 1-2 ms. Here each rank writes its tensor into its own slot, raises
    its counter and waits until every counter has reached the same collective: tens of
    microseconds. Every rank adds the slots in rank order, so all get the same sum, to the
    bit. A wait spins for its first millisecond, then sleeps in growing pauses (up to 1 ms),
    so that ranks waiting for rank 0's evaluation leave the cores to it.

    Each rank has two slots of :attr:`SLOT_BYTES`, used by alternate collectives (their
    parity), with the size and kind of what each holds in the rank's line beside its
    counter. A rank enters a collective only once every rank has written the one before, so
    it is at most one collective ahead of any other, and a slot it writes was last read in
    the collective before that one.
    x86-64 keeps one core's stores in order for the others, and its loads in order, so a
    counter seen raised means its slot is written (numpy's copies are plain stores, or
    streaming ones that glibc's copy fences). A wait past :data:`TIMEOUT_S`, or a rank's
    process gone, raises :class:`PeerLost`. The segment is unlinked as soon as every rank
    holds it, so that nothing is left behind, whatever ends the run."""

    SLOT_BYTES = 1 << 21  # per rank and slot: 2 MiB, 512k float32 values
    LINE = 64  # bytes per rank's line: its counter, then the size and kind of each parity's
    DTYPES = ("float32", "float64", "int64", "int32")  # what the slots take (numpy's names)

    def __init__(self, rank: int, size: int, segment: Any, pids: list[int]) -> None:
        import numpy as np

        self.rank, self.size, self.segment, self.pids = rank, size, segment, pids
        self.count = 0  # collectives this rank has finished writing
        self.lines = np.ndarray((size, self.LINE // 8), np.int64, segment.buf, 0)

    @staticmethod
    def supported() -> bool:
        """Linux on x86-64, and not turned off with ``PPO_CLI_SHARED_MEMORY=0``."""
        return (os.environ.get(SHARED_MEMORY_VAR, "1") != "0" and sys.platform == "linux"
                and platform.machine() == "x86_64")

    @classmethod
    def usable(cls, world: World) -> bool:
        """Where :meth:`supported`, with all of the run's ranks on this machine
        (``world.local_size``, torchrun's ``LOCAL_WORLD_SIZE``)."""
        return world.active and cls.supported() and world.local_size == world.size

    @classmethod
    def open(cls, world: World) -> SharedSum | None:
        """Where every rank finds it :meth:`usable`, rank 0 makes the segment and the others
        map it (a few collectives of torch.distributed, once); None where any rank cannot
        (a rank that failed to make or map it says why)."""
        from multiprocessing import resource_tracker, shared_memory

        import torch
        import torch.distributed as dist

        def everyone(ok: bool) -> bool:
            flag = torch.tensor([1.0 if ok else 0.0])
            dist.all_reduce(flag, op=dist.ReduceOp.MIN)
            return bool(flag.item() == 1.0)

        if not everyone(cls.usable(world)):
            return None
        size = cls.LINE * world.size + 2 * world.size * cls.SLOT_BYTES
        made = None
        if world.main:
            try:
                made = shared_memory.SharedMemory(create=True, size=size)
                # tmpfs takes a segment's pages as they are first written: taken all now, a
                # full /dev/shm is an error here, not a SIGBUS in the middle of a sum
                os.posix_fallocate(made._fd, 0, size)  # type: ignore[attr-defined]
            except OSError as e:
                if made is not None:
                    made.close()
                    made.unlink()
                    made = None
                print(f"ppo-train: rank 0: no shared memory ({e}); the ranks sum through "
                      "torch.distributed", file=sys.stderr)
        name = world.share(None if made is None else made.name)
        if name is None:
            return None
        segment = made
        if segment is None:
            try:
                if sys.version_info >= (3, 13):  # the segment is rank 0's: not ours to unlink
                    segment = shared_memory.SharedMemory(name=name, track=False)
                else:
                    segment = shared_memory.SharedMemory(name=name)
                    resource_tracker.unregister(segment._name,  # type: ignore[attr-defined]
                                                "shared_memory")
            except OSError as e:
                print(f"ppo-train: rank {world.rank}: cannot map rank 0's shared memory ({e}); "
                      "the ranks sum through torch.distributed", file=sys.stderr)
        pids: list[Any] = [None] * world.size
        dist.all_gather_object(pids, os.getpid())
        held = everyone(segment is not None)
        if made is not None:
            made.unlink()
        if not held:
            if segment is not None:
                segment.close()
            return None
        channel = cls(world.rank, world.size, segment, [int(p) for p in pids])
        if world.main:
            channel.lines[:] = 0
        dist.barrier()  # the counters are zero before any rank raises its own
        return channel

    def fits(self, t: torch.Tensor) -> bool:
        """A CPU tensor of a kind the slots take (:attr:`DTYPES`) and within a slot."""
        return (t.device.type == "cpu" and str(t.dtype).removeprefix("torch.") in self.DTYPES
                and t.numel() * t.element_size() <= self.SLOT_BYTES)

    def sum_(self, t: torch.Tensor) -> torch.Tensor:
        """``t`` summed over the ranks, in place. Every rank calls it with the same size and
        kind (as every collective wants); ranks that do not get a :class:`RunError`."""
        import numpy as np
        import torch

        k = self.count + 1
        # this rank saw every rank write collective k - 1, which each did after reading
        # collective k - 2 from the slots that k (of the same parity) now takes: they are free
        mine = t.detach().contiguous().reshape(-1).numpy()
        kind = self.DTYPES.index(mine.dtype.name)
        parity = k % 2
        offset = self.LINE * self.size + parity * self.size * self.SLOT_BYTES
        slots = np.ndarray((self.size, mine.size), mine.dtype, self.segment.buf, offset,
                           strides=(self.SLOT_BYTES, mine.itemsize))
        try:
            slots[self.rank] = mine
            line = self.lines[self.rank]
            line[1 + 2 * parity], line[2 + 2 * parity] = mine.size, kind
            line[0] = k  # last: x86-64 keeps the stores in order
            self.count = k
            self._wait(k)
            sizes = self.lines[:, 1 + 2 * parity]
            kinds = self.lines[:, 2 + 2 * parity]
            if (sizes != mine.size).any() or (kinds != kind).any():
                raise RunError(f"the {self.size} ranks gave one sum tensors of different "
                               f"sizes or kinds ({sizes.tolist()}, "
                               f"{[self.DTYPES[int(i)] for i in kinds]})")
            total = slots[0].copy()
            for r in range(1, self.size):
                total += slots[r]
        finally:
            del slots  # no view of the segment outlives the call
        t.copy_(torch.from_numpy(total).reshape(t.shape))
        return t

    def _wait(self, k: int) -> None:
        """Until every rank has finished writing collective ``k``: a spin for the first
        millisecond, then pauses of 50 us doubling up to 1 ms, checking every half second
        that the ranks are alive."""
        counters = self.lines[:, 0]
        if counters.min() >= k:
            return
        start = checked = time.monotonic()
        pause = 0.0
        while counters.min() < k:
            now = time.monotonic()
            if now - start < 1e-3:
                continue
            pause = min(max(2 * pause, 5e-5), 1e-3)
            time.sleep(pause)
            if now - checked > 0.5:
                checked = now
                if not all(map(_alive, self.pids)):
                    raise PeerLost(f"another rank of the {self.size} stopped: its process "
                                   "ended during a collective")
                if now - start > TIMEOUT_S:
                    raise PeerLost(f"another rank of the {self.size} stopped answering: no "
                                   f"reply to a collective in {TIMEOUT_S} s")

    def close(self) -> None:
        del self.lines
        self.segment.close()


def _alive(pid: int) -> bool:
    """Whether process ``pid`` runs (Linux: not gone, not a zombie)."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except OSError:
        return False


def launched() -> int:
    """The number of ranks that ``torchrun`` (or any launcher setting its variables) started
    this process among; 1 outside one."""
    try:
        return int(os.environ.get("WORLD_SIZE", "1"))
    except ValueError:
        raise ConfigError(f"WORLD_SIZE={os.environ['WORLD_SIZE']!r}: not a number of "
                          "processes") from None


@dataclass
class World:
    """This process's place in the run: ``rank`` of ``size`` (``local_rank`` on its node)."""

    rank: int = 0
    size: int = 1
    local_rank: int = 0
    # ranks on this process's machine (torchrun's LOCAL_WORLD_SIZE); 0: not known
    local_size: int = 0
    # per tracked RunningMeanStd (by id): its (mean, var, count) at the last merge, which
    # every rank holds alike
    _base: dict[int, tuple[torch.Tensor, torch.Tensor, float]] = field(default_factory=dict)
    sent: bool = False  # the main rank has shared the run (or that there is none)
    # the ranks' sums through shared memory, where they share a machine (SharedSum.usable)
    local_sum: SharedSum | None = None
    _beat_at: float | None = None  # the main rank's last beat while it works alone (alone())

    @property
    def main(self) -> bool:
        """The rank that evaluates, logs and writes (the only one of a one-process run)."""
        return self.rank == 0

    @property
    def active(self) -> bool:
        return self.size > 1

    # -- collectives -------------------------------------------------------------------------

    def _lost(self) -> PeerLost:
        return PeerLost(f"another rank of the {self.size} stopped: its connection closed "
                        "during a collective")

    def _all_reduce(self, t: torch.Tensor) -> torch.Tensor:
        """``t`` summed over the ranks, in place. Two ranks on the CPU swap their tensors and
        add (one message each way: gloo's all-reduce takes several, about 4x the time of a
        swap for a small model's gradients on one machine); the sum is the same on both."""
        import torch
        import torch.distributed as dist

        if self.local_sum is not None and self.local_sum.fits(t):
            return self.local_sum.sum_(t)
        try:
            if self.size == 2 and t.device.type == "cpu":
                other = torch.empty_like(t)
                peer = 1 - self.rank
                for request in (dist.isend(t, peer), dist.irecv(other, peer)):
                    if request is not None:  # None only for a rank outside the group
                        request.wait()
                t.add_(other)
            else:
                dist.all_reduce(t)
        except Exception as e:  # a peer's connection closed (it exited or was killed)
            raise self._lost() from e
        return t

    def sum(self, t: torch.Tensor) -> torch.Tensor:
        """``t`` summed over the ranks (a new tensor; ``t`` itself where there is one rank)."""
        if not self.active:
            return t
        import torch

        return self._all_reduce(t.clone(memory_format=torch.contiguous_format))

    @contextlib.contextmanager
    def alone(self) -> Iterator[None]:
        """The main rank's work that the other ranks wait for (the evaluations), followed by
        :meth:`agree` on every rank: :meth:`beat` sends beats within it."""
        self._beat_at = time.monotonic()
        try:
            yield
        finally:
            self._beat_at = None

    def beat(self) -> None:
        """Called often within :meth:`alone` (before each evaluation step): every
        :data:`BEAT_S`, tell the ranks waiting in :meth:`agree` that the main rank is still
        at work. Nothing elsewhere, or in a one-process run."""
        if self._beat_at is None or not self.active or not self.main:
            return
        now = time.monotonic()
        if now - self._beat_at >= BEAT_S:
            import torch

            self._all_reduce(torch.tensor([1.0, 0.0]))
            self._beat_at = now

    def agree(self, flag: bool) -> bool:
        """Whether ``flag`` is true on any rank (every rank gets the same answer), once the
        main rank's work :meth:`alone` is done: until then the other ranks take its beats,
        however long it works."""
        if not self.active:
            return flag
        import torch

        while True:
            busy, raised = self._all_reduce(torch.tensor([0.0, float(flag)])).tolist()
            if busy == 0:  # the main rank's own answer: it is done
                return raised > 0

    def grads(self, params: Iterable[torch.nn.Parameter]) -> None:
        """Sum the gradients of ``params`` over the ranks, in place, as one flat buffer."""
        if not self.active:
            return
        grads = [p.grad for p in params if p.grad is not None]
        if not grads:
            return
        import torch

        flat = self._all_reduce(torch.cat([g.reshape(-1) for g in grads]))
        parts = flat.split([g.numel() for g in grads])
        torch._foreach_copy_(grads, [p.view_as(g) for p, g in zip(parts, grads, strict=True)])

    def broadcast(self, tensors: Iterable[torch.Tensor]) -> None:
        """Rank 0's values of ``tensors`` on every rank, in place."""
        if not self.active:
            return
        import torch
        import torch.distributed as dist

        for t in tensors:
            try:
                dist.broadcast(t.data if isinstance(t, torch.nn.Parameter) else t, src=0)
            except Exception as e:
                raise self._lost() from e

    def share(self, obj: Any) -> Any:
        """Rank 0's ``obj`` on every rank (any picklable object)."""
        if not self.active:
            return obj
        import torch.distributed as dist

        box = [obj if self.main else None]
        try:
            dist.broadcast_object_list(box, src=0)
        except Exception as e:
            raise self._lost() from e
        return box[0]

    # -- running statistics ------------------------------------------------------------------

    def track(self, stats: Sequence[RunningMeanStd]) -> None:
        """Rank 0's values of ``stats`` on every rank, and the base the next :meth:`merge`
        counts each rank's new data from."""
        if not self.active:
            return
        for rms in stats:
            box = self.share((rms.mean, rms.var, rms.count))
            rms.mean, rms.var, rms.count = box[0].clone(), box[1].clone(), float(box[2])
            self._base[id(rms)] = (rms.mean.clone(), rms.var.clone(), rms.count)

    def merge(self, stats: Sequence[RunningMeanStd]) -> None:
        """Each of ``stats`` as if every rank's data since the last merge had been added on one
        process: the ranks' new counts, sums and sums of squares are summed (one collective
        for all of them), and every rank then holds the same statistics."""
        if not self.active or not stats:
            return
        import torch

        parts = []
        for rms in stats:
            mean0, var0, count0 = self._base[id(rms)]
            square0 = var0 + mean0**2
            n = rms.count - count0
            parts += [torch.tensor([n], dtype=torch.float64),
                      (rms.mean * rms.count - mean0 * count0).reshape(-1),
                      ((rms.var + rms.mean**2) * rms.count - square0 * count0).reshape(-1)]
        total = self._all_reduce(torch.cat(parts))
        at = 0
        for rms in stats:
            mean0, var0, count0 = self._base[id(rms)]
            k = mean0.numel()
            n = float(total[at])
            s1, s2 = total[at + 1:at + 1 + k], total[at + 1 + k:at + 1 + 2 * k]
            at += 1 + 2 * k
            count = count0 + n
            mean = (mean0.reshape(-1) * count0 + s1) / count
            square = ((var0 + mean0**2).reshape(-1) * count0 + s2) / count
            rms.mean = mean.reshape(mean0.shape)
            rms.var = (square - mean**2).clamp(min=0.0).reshape(var0.shape)
            rms.count = count
            self._base[id(rms)] = (rms.mean.clone(), rms.var.clone(), rms.count)

    # -- the run's shares ----------------------------------------------------------------------

    def envs_of(self, num_envs: int) -> int:
        """This rank's env copies of the run's ``num_envs``."""
        return num_envs // self.size

    def check(self, num_envs: int, num_steps: int, num_minibatches: int,
              chunk: int | None = None) -> None:
        """One line for a run that cannot be split among the ranks (``chunk``: a recurrent
        policy's sequence length, whose minibatches hold whole sequences of each rank's)."""
        if not self.active:
            return
        if num_envs < self.size:
            raise ConfigError(f"env.num_envs={num_envs}: fewer env copies than the {self.size} "
                              f"ranks torchrun started; give at least {self.size}, or start "
                              "fewer ranks")
        if num_envs % self.size:
            raise ConfigError(f"env.num_envs={num_envs}: the {self.size} ranks torchrun "
                              "started each step an equal share of the env copies; give a "
                              f"multiple of {self.size}")
        rows = num_envs // self.size * num_steps
        if rows % num_minibatches:
            raise ConfigError(f"algo.num_minibatches={num_minibatches}: must divide each "
                              f"rank's env.num_envs / {self.size} * algo.num_steps = {rows}")
        sequences = num_envs // self.size * (num_steps // chunk) if chunk else None
        if sequences is not None and num_minibatches > sequences:
            raise ConfigError(f"algo.num_minibatches={num_minibatches}: a recurrent policy's "
                              f"minibatches hold whole sequences; each of the {self.size} "
                              f"ranks has env.num_envs / {self.size} * algo.num_steps / chunk "
                              f"length = {sequences}")


def check_resume(world: World, resume_from: dict[str, Any] | None, run_dir: Path) -> None:
    """A resume runs on as many ranks as the run was trained on (each rank's env copies,
    streams and share of the batch are its own)."""
    if resume_from is None:
        return
    saved = int(resume_from.get("world_size", 1))
    if saved == world.size:
        return
    here = (f"this torchrun started {world.size}" if world.active else "this process is 1")
    how = (f"under torchrun with --nproc-per-node (x nodes) = {saved}" if saved > 1
           else "without torchrun")
    raise ConfigError(f"resume={str(run_dir)!r}: the run was trained on {saved} rank(s) "
                      f"(world_size in its last.pt), {here}; resume it {how}")


def send_job(world: World, cfg: TrainConfig, run_dir: Path,
             resume_from: dict[str, Any] | None) -> None:
    """The main rank: the run the others train beside it (its config, run dir, and the
    checkpoint a resume continues from; no shared file system is needed), once the run is
    known to split among the ranks (:func:`check_resume` comes first)."""
    world.check(cfg.env.num_envs, cfg.algo.num_steps, cfg.algo.num_minibatches,
                cfg.sequence_length)
    world.sent = True
    world.share({"config": cfg.to_dict(), "run_dir": str(run_dir), "resume": resume_from})


def release(world: World) -> None:
    """The end of the main rank's command: where it shared no run (bad input, ``--cfg job``),
    the ranks waiting for one learn there is none; then every rank leaves the group."""
    try:
        if world.main and not world.sent:
            world.sent = True
            world.share(None)
    except PeerLost:
        pass  # they are gone already
    finally:
        stop(world)


def start() -> World:
    """Join the run's process group where ``torchrun`` started this process among several
    (gloo for CPU tensors, NCCL for CUDA ones where CUDA is there); a one-process World
    otherwise."""
    size = launched()
    if size <= 1:
        return World()
    import torch
    import torch.distributed as dist

    rank, local = int(os.environ["RANK"]), int(os.environ.get("LOCAL_RANK", "0"))
    if not dist.is_initialized():
        backend = "cpu:gloo,cuda:nccl" if torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend, timeout=datetime.timedelta(seconds=TIMEOUT_S))
    world = World(rank=rank, size=size, local_rank=local,
                  local_size=int(os.environ.get("LOCAL_WORLD_SIZE", "0")))
    world.local_sum = SharedSum.open(world)
    return world


def stop(world: World) -> None:
    """Leave the process group (at the end of the command)."""
    if world.local_sum is not None:
        world.local_sum.close()
        world.local_sum = None
    if world.active:
        import torch.distributed as dist

        if dist.is_initialized():
            dist.destroy_process_group()
