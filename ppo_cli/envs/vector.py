"""Vectorized env copies: ``[E, A, ...]`` arrays, same-step autoreset and episode statistics.

When a copy's episode ends, ``final_obs`` / ``final_state`` hold the observation that ended it
(for bootstrapping truncated agents) and ``obs`` already holds the first observation of the
next episode, as in Stable-Baselines3's VecEnv.
"""

from __future__ import annotations

import dataclasses
import io
import logging
import multiprocessing as mp
import os
import pickle
import traceback
import weakref
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import EzPickle

from ppo_cli.envs.spaces import numpy_actions
from ppo_cli.envs.types import ARRAYS, AgentEnv, Episode, VecStep
from ppo_cli.errors import RemoteError

log = logging.getLogger(__name__)


def concat_steps(steps: Sequence[VecStep], offsets: Sequence[int]) -> VecStep:
    """The workers' steps as one; ``offsets[k]``: the index of worker ``k``'s first copy."""
    arrays = {name: np.concatenate([getattr(s, name) for s in steps]) for name in ARRAYS}
    episodes = [dataclasses.replace(e, index=e.index + int(lo))
                for s, lo in zip(steps, offsets, strict=True) for e in s.episodes]
    return VecStep(**arrays, episodes=episodes)


class SyncVectorEnv:
    """All env copies in this process."""

    def __init__(self, envs: Sequence[AgentEnv]):
        self.envs = list(envs)
        first = self.envs[0]
        self.num_envs = len(self.envs)
        self.agents = first.agents
        self.num_agents = len(first.agents)
        self.obs_dim = first.obs_dim
        self.obs_dims = first.obs_dims
        self.state_dim = first.state_dim
        self.state_space = getattr(first, "state_space", None)  # see spaces.state_space
        self.observation_spaces = first.observation_spaces
        self.action_spaces = first.action_spaces
        self.has_action_mask = first.has_action_mask
        self.action_mask: np.ndarray | None = None  # [E, A, n] after reset() / step()
        self._returns = np.zeros((self.num_envs, self.num_agents), dtype=np.float64)
        self._lengths = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self, seeds: Sequence[int | None]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        out = [env.reset(seed=s) for env, s in zip(self.envs, seeds, strict=True)]
        self._returns[:] = 0.0
        self._lengths[:] = 0
        obs, state, alive = zip(*out, strict=True)
        self._gather_masks()
        return np.stack(obs), np.stack(state), np.stack(alive)

    def _gather_masks(self) -> None:
        if self.has_action_mask:
            self.action_mask = np.stack([env.action_mask for env in self.envs])  # type: ignore[misc]

    def step(self, actions: Sequence[np.ndarray]) -> VecStep:
        """``actions[i]``: agent ``i``'s actions ``[E, ...]``."""
        actions = numpy_actions(actions)
        E, A = self.num_envs, self.num_agents
        obs = np.empty((E, A, self.obs_dim), dtype=np.float32)
        state = np.empty((E, self.state_dim), dtype=np.float32)
        alive = np.empty((E, A), dtype=bool)
        reward = np.empty((E, A), dtype=np.float32)
        terminated = np.empty((E, A), dtype=bool)
        truncated = np.empty((E, A), dtype=bool)
        done = np.zeros(E, dtype=bool)
        final_obs = np.empty_like(obs)  # every row is written below
        final_state = np.empty_like(state)
        episodes: list[Episode] = []
        for i, env in enumerate(self.envs):
            s = env.step([x[i] for x in actions])
            reward[i], terminated[i], truncated[i] = s.reward, s.terminated, s.truncated
            final_obs[i] = s.obs if s.final_obs is None else s.final_obs
            final_state[i] = s.state if s.final_state is None else s.final_state
            self._returns[i] += s.reward
            self._lengths[i] += 1
            if s.done:
                done[i] = True
                episodes.append(Episode(
                    return_sum=float(self._returns[i].sum()),
                    return_mean=float(self._returns[i].mean()),
                    length=int(self._lengths[i]),
                    returns=self._returns[i].copy(),
                    index=i,
                    terminated=bool(s.terminated.any()),
                ))
                self._returns[i] = 0.0
                self._lengths[i] = 0
                obs[i], state[i], alive[i] = env.reset()
            else:
                obs[i], state[i], alive[i] = s.obs, s.state, s.alive
        self._gather_masks()
        return VecStep(obs, state, alive, reward, terminated, truncated,
                       final_obs, final_state, done, episodes)

    def close(self) -> None:
        for env in self.envs:
            env.close()


def _is_display(value: Any) -> bool:
    return type(value).__module__.split(".")[0] == "pygame"


def _rebuild(cls: Any, state: dict[str, Any]) -> Any:
    obj = cls.__new__(cls)
    obj.__dict__.update(state)
    return obj


# the pickled bytes of each space that has no random generator yet, by id (with a weak
# reference to tell a later object at the same address apart)
_space_bytes: dict[int, tuple[weakref.ref[Any], bytes]] = {}
_LEAF_SPACES = (gym.spaces.Box, gym.spaces.Discrete, gym.spaces.MultiDiscrete,
                gym.spaces.MultiBinary)


def _pickled_space(space: Any) -> bytes:
    key = id(space)
    held = _space_bytes.get(key)
    if held is None or held[0]() is not space:
        blob = pickle.dumps(space, protocol=pickle.HIGHEST_PROTOCOL)
        _space_bytes[key] = (weakref.ref(space, lambda _: _space_bytes.pop(key, None)), blob)
        return blob
    return held[1]


class _StatePickler(pickle.Pickler):
    """Pickles objects as they stand: an env that pickles as its constructor's arguments
    (Gymnasium's ``EzPickle``: mpe2's scenarios, Box2D and MuJoCo envs) is kept with its
    attributes instead, so that the copy is in the same episode at the same step (a render
    surface it holds is left out: training does not render). A space that has never drawn a
    sample (no random generator: nothing in it changes) is pickled once and its bytes reused,
    as the envs are pickled at each iteration's end and their spaces cost more than their
    state."""

    def reducer_override(self, obj: Any) -> Any:
        if isinstance(obj, _LEAF_SPACES) and getattr(obj, "_np_random", 0) is None:
            return pickle.loads, (_pickled_space(obj),)
        if isinstance(obj, EzPickle) and hasattr(obj, "__dict__"):
            state = {k: None if _is_display(v) else v for k, v in vars(obj).items()}
            return _rebuild, (type(obj), state)
        return NotImplemented


def dumps_state(obj: Any) -> bytes:
    """``obj`` pickled as it stands (:class:`_StatePickler`)."""
    buffer = io.BytesIO()
    _StatePickler(buffer, protocol=pickle.HIGHEST_PROTOCOL).dump(obj)
    return buffer.getvalue()


_warned: list[bool] = []  # the warning is given once per process


def env_state(venv: Any) -> bytes | None:
    """The env copies' state (their episodes in flight and random generators) as bytes, so
    that a resumed run continues the very episodes a stopped one was playing; None where the
    envs cannot be pickled (a resume then starts new episodes). A vector env may define
    ``get_state`` / ``set_state``; otherwise its attributes are pickled."""
    try:
        get = getattr(venv, "get_state", None)
        return get() if get is not None else dumps_state(venv.__dict__)
    except Exception as e:  # an env holding a handle, a lock, a lambda: no snapshot
        if not _warned:
            _warned.append(True)
            log.warning(f"ppo-train: the envs cannot be saved in checkpoints ({type(e).__name__}:"
                        f" {e}); a resumed run starts new episodes")
        return None


def set_env_state(venv: Any, blob: bytes) -> None:
    """Put back what :func:`env_state` returned (same env config and number of copies)."""
    put = getattr(venv, "set_state", None)
    if put is not None:
        put(blob)
    else:
        venv.__dict__.update(pickle.loads(blob))


_ERROR = "ppo_cli.worker-error"


def _worker(conn: Connection, make: Callable[[], AgentEnv], n: int) -> None:
    import signal
    import threading

    from ppo_cli.interrupts import SIGNALS

    if threading.current_thread() is threading.main_thread():  # a worker process
        for signum in SIGNALS:  # a signal to the process group: the parent stops, closes us
            signal.signal(signum, signal.SIG_IGN)
    venv = SyncVectorEnv([make() for _ in range(n)])
    conn.send((venv.agents, venv.obs_dim, venv.obs_dims, venv.state_dim, venv.state_space,
               venv.observation_spaces, venv.action_spaces, venv.has_action_mask))
    try:
        while True:
            cmd, data = conn.recv()
            if cmd == "close":
                venv.close()
                break
            try:
                if cmd == "get_state":
                    answer: Any = env_state(venv)
                elif cmd == "set_state":
                    set_env_state(venv, data)
                    answer = None
                elif cmd in ("step", "reset"):
                    answer = venv.step(data) if cmd == "step" else venv.reset(data)
                else:
                    raise ValueError(f"unknown worker command {cmd!r}")
            except Exception as e:  # the parent raises it, with this traceback
                conn.send((_ERROR, (f"{type(e).__name__}: {e}", traceback.format_exc())))
            else:
                conn.send((answer, venv.action_mask))
    except (EOFError, KeyboardInterrupt):
        pass
    finally:
        conn.close()


class SubprocVectorEnv:
    """Env copies split over worker processes, each stepping its share in lockstep."""

    def __init__(self, make: Callable[[], AgentEnv], num_envs: int, num_workers: int | None):
        workers = min(num_envs, num_workers or os.cpu_count() or 1)
        sizes = [len(c) for c in np.array_split(np.arange(num_envs), workers)]
        self._bounds = np.cumsum([0, *sizes])
        ctx = mp.get_context("spawn")
        self._conns: list[Connection] = []
        self._procs = []
        for n in sizes:
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_worker, args=(child, make, n), daemon=True)
            proc.start()
            child.close()
            self._conns.append(parent)
            self._procs.append(proc)
        info = [c.recv() for c in self._conns]
        (self.agents, self.obs_dim, self.obs_dims, self.state_dim, self.state_space,
         self.observation_spaces, self.action_spaces, self.has_action_mask) = info[0]
        self.action_mask: np.ndarray | None = None
        self.num_envs = num_envs
        self.num_agents = len(self.agents)

    def _chunks(self, values: Sequence[Any]) -> list[Any]:
        return [values[a:b] for a, b in zip(self._bounds[:-1], self._bounds[1:], strict=True)]

    def reset(self, seeds: Sequence[int | None]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        for conn, chunk in zip(self._conns, self._chunks(list(seeds)), strict=True):
            conn.send(("reset", chunk))
        out = self._receive()
        return tuple(np.concatenate(x) for x in zip(*out, strict=True))  # type: ignore[return-value]

    def _receive(self) -> list[Any]:
        """Each worker's answer; keeps the action masks that came with them. An exception in
        a worker is raised here as a RemoteError with the worker's traceback."""
        answers, masks = zip(*[c.recv() for c in self._conns], strict=True)
        for answer, detail in zip(answers, masks, strict=True):
            if isinstance(answer, str) and answer == _ERROR:
                raise RemoteError(*detail)
        self.action_mask = np.concatenate(masks) if self.has_action_mask else None
        return list(answers)

    def get_state(self) -> bytes | None:
        """Each worker's :func:`env_state` (None if any worker's envs cannot be pickled)."""
        for conn in self._conns:
            conn.send(("get_state", None))
        states = self._receive()
        return None if any(s is None for s in states) else pickle.dumps(states)

    def set_state(self, blob: bytes) -> None:
        for conn, state in zip(self._conns, pickle.loads(blob), strict=True):
            conn.send(("set_state", state))
        self._receive()

    def step(self, actions: Sequence[np.ndarray]) -> VecStep:
        actions = numpy_actions(actions)
        for conn, lo, hi in zip(self._conns, self._bounds[:-1], self._bounds[1:], strict=True):
            conn.send(("step", [x[lo:hi] for x in actions]))
        return concat_steps(self._receive(), [int(b) for b in self._bounds[:-1]])

    def close(self) -> None:
        for conn in self._conns:
            try:
                conn.send(("close", None))
            except (BrokenPipeError, OSError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.terminate()
