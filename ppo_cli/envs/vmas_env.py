"""VMAS adapter: a batch of VMAS scenario copies as one ``[E, A, ...]`` tensor env.

VMAS (https://github.com/proroklab/VectorizedMultiAgentSimulator) simulates ``num_envs``
copies of a scenario in one set of PyTorch tensors, on the CPU or a GPU. The adapter hands the
trainer those tensors as they are, on the env's device: no per-copy Python loop and no numpy
round trip. Copies whose episode ended are reset where VMAS reports them done (all at once with
one batched reset when every copy ended together, as at the ``max_steps`` horizon); an episode
cut off at ``env.max_episode_steps`` is truncated, and the trainer bootstraps it from
``final_obs``.

Agents are VMAS's policy agents in order; all are present at every step. The global state is
the concatenation of the agents' observations (VMAS scenarios have no state of their own).
"""

from __future__ import annotations

import contextlib
import difflib
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from ppo_cli.envs.spaces import check_action_space, check_obs_space
from ppo_cli.envs.types import Episode, Step, VecStep
from ppo_cli.errors import ConfigError

# env.kwargs keys that configure VMAS's Environment rather than the scenario
ENV_KEYS = ("continuous_actions",)


def scenarios() -> list[str]:
    """The scenario names VMAS ships (``navigation``, ``balance``, ``simple_spread``, ...)."""
    import vmas

    root = Path(vmas.__file__).parent / "scenarios"
    return sorted(p.stem for p in root.rglob("*.py")
                  if not p.stem.startswith("_") and "debug" not in p.parts)


def _gymnasium_space(space: Any, where: str) -> gym.Space[Any]:
    """A VMAS (gym 0.26) space as the gymnasium space the rest of ppo_cli reads."""
    name = type(space).__name__
    if name == "Box":
        return gym.spaces.Box(np.asarray(space.low, np.float32), np.asarray(space.high, np.float32),
                              dtype=np.float32)
    if name == "Discrete":
        return gym.spaces.Discrete(int(space.n))
    if name == "MultiDiscrete":
        return gym.spaces.MultiDiscrete(np.asarray(space.nvec))
    raise ConfigError(f"{where}: space {space} is not supported (Box observations; Discrete, "
                      "MultiDiscrete or Box actions)")


def make_vmas(scenario: str, kwargs: dict[str, Any], num_envs: int, max_steps: int | None,
              device: torch.device | str, seed: int = 0) -> Any:
    """A VMAS Environment, or one clear line: the package missing, an unknown scenario, kwargs
    the scenario rejects or leaves unused, no horizon."""
    try:
        import vmas
    except ImportError as e:
        raise ConfigError(f"env.family='vmas': {e}; install the extra: "
                          "pip install 'ppo_cli[vmas]'") from None
    known = scenarios()
    if scenario not in known:
        near = difflib.get_close_matches(scenario, known, n=3)
        hint = f"did you mean {', '.join(near)}? " if near else ""
        raise ConfigError(f"env.id={scenario!r}: not a VMAS scenario ({hint}VMAS has "
                          f"{', '.join(known)})")
    if max_steps is None:
        raise ConfigError(f"env.max_episode_steps=None: VMAS scenario {scenario!r} needs a "
                          "horizon; give env.max_episode_steps=<steps> (the presets use 100)")
    env_kwargs = {k: kwargs[k] for k in ENV_KEYS if k in kwargs}
    scenario_kwargs = {k: v for k, v in kwargs.items() if k not in ENV_KEYS}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            env = vmas.make_env(scenario, num_envs=num_envs, device=device, seed=seed,
                                max_steps=max_steps, terminated_truncated=True,
                                continuous_actions=bool(env_kwargs.get("continuous_actions",
                                                                       False)),
                                **scenario_kwargs)
        except Exception as e:
            what = f"{type(e).__name__}: {e}".splitlines()[0]
            raise ConfigError(f"env.id={scenario!r} with env.kwargs={kwargs!r}: the VMAS "
                              f"scenario failed to build ({what})") from None
    unused = [str(w.message) for w in caught if "not used by the scenario" in str(w.message)]
    if unused:
        raise ConfigError(f"env.kwargs={scenario_kwargs!r}: VMAS scenario {scenario!r} does not "
                          f"take some of them ({unused[0].split(' passed')[0]})")
    return env


class VmasVectorEnv:
    """``num_envs`` copies of a VMAS scenario, stepped as one batch on ``device``; arrays are
    torch tensors (the :class:`~ppo_cli.envs.vector.VectorEnv` interface otherwise)."""

    has_action_mask = False
    action_mask = None

    def __init__(self, scenario: str, kwargs: dict[str, Any], num_envs: int,
                 max_steps: int | None, device: torch.device | str = "cpu",
                 autoreset: bool = True):
        self.device = torch.device(device)
        self.autoreset = autoreset  # off: ended copies stay as they ended, until reset()
        # called after each step, before ended copies are reset (a video's frame of the end)
        self.on_step: Any = None
        try:
            from vmas.simulator.environment import Environment
        except ImportError:
            self._shared: list[Any] = []  # make_vmas says what to install
        else:
            self._shared = Environment.vmas_random_state
        self._state = list(self._shared)
        self._cuda_state = (torch.cuda.get_rng_state(self.device)
                            if self.device.type == "cuda" else None)
        with self._own_rng():
            self.env = make_vmas(scenario, kwargs, num_envs, max_steps, self.device)
        self.num_envs = num_envs
        self.agents = [a.name for a in self.env.agents]
        self.num_agents = len(self.agents)
        self.observation_spaces: dict[str, gym.Space[Any]] = {}
        self.action_spaces: dict[str, gym.Space[Any]] = {}
        self.obs_dims: list[int] = []
        for name, obs_space, act_space in zip(self.agents, self.env.observation_space.spaces,
                                              self.env.action_space.spaces, strict=True):
            where = f"env.id={scenario!r} agent {name!r}"
            self.observation_spaces[name] = _gymnasium_space(obs_space, where)
            self.action_spaces[name] = _gymnasium_space(act_space, where)
            if not isinstance(self.observation_spaces[name], gym.spaces.Box):
                raise ConfigError(f"{where}: observation space {obs_space} is not supported")
            self.obs_dims.append(check_obs_space(self.observation_spaces[name], where))
            check_action_space(self.action_spaces[name], where)
        self.obs_dim = max(self.obs_dims)
        self.state_dim = sum(self.obs_dims)
        self._bounds = {}
        for i, space in enumerate(self.action_spaces.values()):
            if isinstance(space, gym.spaces.Box):
                self._bounds[i] = (torch.as_tensor(space.low, device=self.device),
                                   torch.as_tensor(space.high, device=self.device))
        E, A = num_envs, self.num_agents
        self._returns = torch.zeros((E, A), dtype=torch.float64, device=self.device)
        self._lengths = torch.zeros(E, dtype=torch.long, device=self.device)
        self._alive = torch.ones((E, A), dtype=torch.bool, device=self.device)

    @contextlib.contextmanager
    def _own_rng(self) -> Iterator[None]:
        """This env's own random stream for VMAS's calls. VMAS keeps one (CPU torch, numpy,
        random) state for every env of the process, and on a GPU draws from the device's
        default generator, which the policy samples from too: without this, an evaluation
        env's seeded reset would reseed the training env's episodes, and on a GPU the
        policy's exploration."""
        outer = list(self._shared)
        self._shared[:] = self._state
        outer_cuda = None
        if self._cuda_state is not None:
            outer_cuda = torch.cuda.get_rng_state(self.device)
            torch.cuda.set_rng_state(self._cuda_state, self.device)
        try:
            yield
        finally:
            self._state = list(self._shared)
            self._shared[:] = outer
            if outer_cuda is not None:
                self._cuda_state = torch.cuda.get_rng_state(self.device)
                torch.cuda.set_rng_state(outer_cuda, self.device)

    def _arrays(self, obs: Sequence[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(obs ``[E, A, D]``, padded on the right where agents' widths differ; state
        ``[E, S]``)."""
        state = torch.cat(list(obs), dim=-1)
        if all(d == self.obs_dim for d in self.obs_dims):
            return state.view(self.num_envs, self.num_agents, self.obs_dim), state
        padded = torch.zeros((self.num_envs, self.num_agents, self.obs_dim), device=self.device)
        for i, o in enumerate(obs):
            padded[:, i, :o.shape[-1]] = o
        return padded, state

    def _observe(self) -> list[torch.Tensor]:
        return list(self.env.get_from_scenario(get_observations=True, get_rewards=False,
                                               get_infos=False, get_dones=False)[0])

    def reset(self, seeds: Sequence[int | None]
              ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Reset every copy; VMAS seeds the whole batch with ``seeds[0]``."""
        with self._own_rng():
            obs = self.env.reset(seed=seeds[0])
        self._returns.zero_()
        self._lengths.zero_()
        o, s = self._arrays(obs)
        return o, s, self._alive

    def env_actions(self, actions: Sequence[Any]) -> list[torch.Tensor]:
        """The trainer's per-agent actions ``[E, ...]`` as VMAS takes them: float tensors
        ``[E, size]`` on the env's device, Box actions clipped to their bounds."""
        out = []
        for i, x in enumerate(actions):
            x = torch.as_tensor(x, device=self.device)
            if i in self._bounds:
                low, high = self._bounds[i]
                x = torch.maximum(torch.minimum(x.float(), high), low)
            out.append(x.reshape(self.num_envs, -1).float())
        return out

    def step(self, actions: Sequence[Any]) -> VecStep:
        with self._own_rng():
            return self._step(self.env_actions(actions))

    def _step(self, actions: list[torch.Tensor]) -> VecStep:
        obs, rew, term, trunc, _ = self.env.step(actions)
        reward = torch.stack(list(rew), dim=-1)
        terminated = term.bool()
        truncated = trunc.bool() & ~terminated
        done = terminated | truncated
        final_obs, final_state = self._arrays(obs)
        self._returns += reward
        self._lengths += 1
        episodes: list[Episode] = []
        next_obs, next_state = final_obs, final_state
        index = done.nonzero()[:, 0]
        if len(index):
            returns, lengths = self._returns[index].cpu().numpy(), self._lengths[index].cpu()
            for k, i in enumerate(index.tolist()):
                episodes.append(Episode(return_sum=float(returns[k].sum()),
                                        return_mean=float(returns[k].mean()),
                                        length=int(lengths[k]), returns=returns[k].copy(),
                                        index=i, terminated=bool(terminated[i])))
            self._returns[index] = 0.0
            self._lengths[index] = 0
        if self.on_step is not None:
            self.on_step()
        if len(index) and self.autoreset:
            if len(index) == self.num_envs:
                self.env.reset(return_observations=False)
            else:
                for i in index.tolist():
                    self.env.reset_at(i, return_observations=False)
            next_obs, next_state = self._arrays(self._observe())
        A = self.num_agents
        return VecStep(obs=next_obs, state=next_state, alive=self._alive, reward=reward,
                       terminated=terminated[:, None].expand(-1, A),
                       truncated=truncated[:, None].expand(-1, A), final_obs=final_obs,
                       final_state=final_state, done=done, episodes=episodes)

    def render(self, index: int = 0) -> Any:
        """Copy ``index`` as an RGB frame ``[H, W, 3]``."""
        with self._own_rng():
            return self.env.render(mode="rgb_array", env_index=index)

    def get_state(self) -> None:
        """A VMAS scenario holds lambdas and classes loaded from files, which do not pickle:
        its envs are not saved in checkpoints, and a resumed run starts new episodes."""
        return None

    def close(self) -> None:
        if getattr(self.env, "viewer", None) is not None:
            self.env.viewer.close()


class VmasEnv:
    """One VMAS scenario copy (a batch of one, on the CPU) in the
    :class:`~ppo_cli.envs.types.AgentEnv` interface: what the checkpoint loader and
    ``make_env`` callers use. Training, evaluation and its video use :class:`VmasVectorEnv`."""

    has_env_state = False
    has_action_mask = False
    action_mask: np.ndarray | None = None

    def __init__(self, scenario: str, kwargs: dict[str, Any], max_steps: int | None):
        kwargs = dict(kwargs)
        self._render_mode = kwargs.pop("render_mode", None)
        # no reset inside step(): an ended episode's last frame is still there to render
        self.batch = VmasVectorEnv(scenario, kwargs, 1, max_steps, autoreset=False)
        b = self.batch
        self.agents, self.obs_dim, self.obs_dims, self.state_dim = (
            b.agents, b.obs_dim, b.obs_dims, b.state_dim)
        self.observation_spaces, self.action_spaces = b.observation_spaces, b.action_spaces

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        obs, state, alive = self.batch.reset([seed])
        return obs[0].numpy(), state[0].numpy(), alive[0].numpy()

    def step(self, actions: Sequence[np.ndarray]) -> Step:
        s = self.batch.step([np.asarray(a)[None] for a in actions])
        done = bool(s.done[0])
        final_obs, final_state = s.final_obs[0].numpy(), s.final_state[0].numpy()
        return Step(obs=final_obs, state=final_state, alive=s.alive[0].numpy(),
                    reward=s.reward[0].numpy(), terminated=s.terminated[0].numpy(),
                    truncated=s.truncated[0].numpy(), done=done)

    def render(self) -> Any:
        return self.batch.render(0)

    def close(self) -> None:
        self.batch.close()
