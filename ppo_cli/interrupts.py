"""Stops that keep the work: SIGINT, SIGTERM and a cluster's warning signals.

For the length of a run, :class:`Interrupts` takes over SIGINT (Ctrl-C), SIGTERM (``docker
stop``, ``timeout``, a scheduler) and SIGUSR1 / SIGUSR2 (SLURM's ``--signal``, submitit's
preemption signal). The first signal only marks the run: the trainer checks the mark at its
safe points (every env step, every minibatch) and raises :class:`Interrupted` there; the run
then writes last.pt as it stood at the end of its last whole iteration, a summary.json with
``status: "interrupted"``, and the command exits 128 + the signal's number (130 for SIGINT,
143 for SIGTERM). A second signal raises :class:`Abort` at once, wherever the process is.

Where a handler was installed before (submitit's preemption handler in a SLURM job), the
command calls it after the run has saved (:meth:`Interrupts.chain`): submitit then requeues
the job, and the requeued job resumes from last.pt.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
import threading
import time
from types import FrameType
from typing import Any

log = logging.getLogger(__name__)

SIGNALS = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGUSR1", "SIGUSR2")
                if hasattr(signal, name))


def signal_name(signum: int) -> str:
    return signal.Signals(signum).name


def exit_code(signum: int) -> int:
    """The shell's convention for a process ended by a signal: 128 + its number."""
    return 128 + signum


class Interrupted(BaseException):  # noqa: N818 (like KeyboardInterrupt: not an error)
    """A run stopped on a signal at a safe point. ``step``: the env step its last.pt holds;
    ``summary``: what it wrote to summary.json (set once it is written)."""

    def __init__(self, signum: int, step: int | None = None):
        super().__init__(signal_name(signum))
        self.signum, self.step = signum, step
        self.summary: dict[str, Any] | None = None
        self.checkpoint: Any = None

    def __reduce__(self) -> Any:  # a launcher's worker hands it to the sweep's process
        return type(self), (self.signum, self.step)

    @property
    def exit_code(self) -> int:
        return exit_code(self.signum)


class Abort(BaseException):  # noqa: N818
    """A second signal: stop at once, without the safe point."""

    def __init__(self, signum: int):
        super().__init__(signal_name(signum))
        self.signum = signum

    def __reduce__(self) -> Any:
        return type(self), (self.signum,)

    @property
    def exit_code(self) -> int:
        return exit_code(self.signum)


def children() -> list[int]:
    """The pids of this process's child processes (Linux's /proc; [] where there is none)."""
    me, out = os.getpid(), []
    try:
        names = os.listdir("/proc")
    except OSError:
        return []
    for name in names:
        if not name.isdigit():
            continue
        try:
            with open(f"/proc/{name}/stat") as f:
                if int(f.read().rsplit(")", 1)[1].split()[1]) == me:
                    out.append(int(name))
        except (OSError, ValueError, IndexError):
            continue
    return out


class Interrupts:
    """The run's stop mark, and (as a context manager, in the main thread) its signal
    handlers; the handlers that were there before are put back on exit.

    ``request(signum)`` marks the run from code (another thread, a test) as a signal would.
    """

    def __init__(self, signals: tuple[int, ...] = SIGNALS, prog: str = "ppo-train",
                 grace_s: float = 0.0, quiet: tuple[int, ...] = (), forward: bool = False):
        self.signals, self.prog = signals, prog
        # pass each signal on to this process's children: a sweep's launcher workers
        # (joblib's), which a SIGTERM to the sweep's process alone (kill, docker stop) misses
        self.forward = forward
        self.signum: int | None = None
        self.previous: dict[int, Any] = {}
        # a second signal within grace_s of the first is the same stop: under torchrun, a
        # Ctrl-C reaches each rank from the terminal and again from torchrun, which forwards it
        self.grace_s = grace_s
        self._first_at = 0.0
        # signals marked without the notice line (under torchrun, the SIGTERM it sends every
        # rank when one fails or it is stopped: the run's last line says what happened)
        self.quiet = quiet

    # -- the mark ---------------------------------------------------------------------------

    def request(self, signum: int = signal.SIGINT) -> None:
        if self.signum is None:
            self.signum = signum

    def check(self) -> None:
        """At a safe point: raise :class:`Interrupted` if a stop was asked."""
        if self.signum is not None:
            raise Interrupted(self.signum)

    # -- the handlers -------------------------------------------------------------------------

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        if self.forward:
            for pid in children():
                with contextlib.suppress(OSError):
                    os.kill(pid, signum)
        if self.signum is not None:
            if time.monotonic() - self._first_at < self.grace_s:
                return
            raise Abort(signum)
        self.signum, self._first_at = signum, time.monotonic()
        if signum in self.quiet:
            return
        line = (f"{self.prog}: {signal_name(signum)}: stopping at the next safe point; send it "
                "again to stop at once")
        try:
            print(line, file=sys.stderr, flush=True)
        except RuntimeError:  # the signal came while stderr was being written (a progress bar)
            os.write(2, (line + "\n").encode())

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():
            for signum in self.signals:
                self.previous[signum] = signal.signal(signum, self._handle)
        return self

    def __exit__(self, *exc: object) -> None:
        for signum, handler in self.previous.items():
            signal.signal(signum, handler)

    def chain(self, signum: int) -> None:
        """Call the handler that was installed before ours for ``signum`` (a Python function:
        submitit's checkpoint-and-requeue in a SLURM job), if any."""
        handler = self.previous.get(signum)
        if isinstance(getattr(handler, "__self__", None), Interrupts):
            return  # a sweep's own mark (ppo-train's process around its jobs): not a requeue
        if callable(handler) and handler is not signal.default_int_handler:
            handler(signum, None)
