"""Rollout collection: ``algo.num_steps`` env steps of every env copy.

Each step: the learners act, the env steps, rewards are scaled (``algo.norm_reward``), the
observations that truncated trajectories are kept to bootstrap from, and the learners receive
the next observation. The env outputs of one rollout ``[T, E, A]`` live here on the run's
device; each learner keeps its own model inputs and outputs. An env that raises becomes the
run's one-line error with the last checkpoint (:meth:`ppo_cli.session.Run.env_failed`).
"""

from __future__ import annotations

from typing import Any

import torch

from ppo_cli.envs.types import Episode
from ppo_cli.envs.vector import env_state, set_env_state
from ppo_cli.policy import as_tensor, joint_actions
from ppo_cli.session import Run


class Rollout:
    """The env side of one rollout: rewards and end flags ``[T, E, A]``, done ``[T, E]``."""

    def __init__(self, run: Run):
        self.run = run
        T, E, A = run.cfg.algo.num_steps, run.num_envs, run.envs.num_agents
        device = run.device
        self.rewards = torch.zeros((T, E, A), device=device)
        self.terms = torch.zeros((T, E, A), dtype=torch.bool, device=device)
        self.truncs = torch.zeros((T, E, A), dtype=torch.bool, device=device)
        self.dones = torch.zeros((T, E), dtype=torch.bool, device=device)
        # the agents acting at each step, kept where a group's team reward takes in other
        # groups' agents (GroupLearner.team: algo.parameter_sharing=none); else None
        self.present = (torch.zeros((T, E, A), dtype=torch.bool, device=device)
                        if any(g.team is not None for g in run.learners) else None)
        self.alive: Any = None
        self.obs: Any = None  # the envs' last observations, as they gave them
        self._snapshot: tuple[int, dict[str, Any] | None] | None = None  # (env step, snapshot)
        self._envs_saved = run.cfg.checkpoint.envs  # off, or once the envs failed to pickle
        run.rollout = self

    @property
    def flags(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(rewards, terminated, truncated, done): what the learners' update reads."""
        return self.rewards, self.terms, self.truncs, self.dones

    def reset(self) -> None:
        """Reset every env copy (seeds that differ per copy and per resumed iteration) and hand
        the first observations to the learners; a resumed run whose checkpoint holds the envs
        (:meth:`snapshot`) continues their episodes instead."""
        run = self.run
        if run.env_snapshot is not None:
            self.restore(run.env_snapshot)
            return
        seeds = [run.cfg.seed + i + 7919 * run.start_iteration  # a rank's copies: its own
                 for i in range(run.env_offset, run.env_offset + run.num_envs)]
        try:
            obs, state, self.alive = run.envs.reset(seeds)
        except Exception as e:
            raise run.env_failed(e, "reset()") from e
        self.obs = obs
        if run.selfplay is not None:
            run.selfplay.draw(range(run.num_envs))
        for learner in run.learners:
            learner.receive(obs, state, self.alive, run.envs.action_mask)

    def snapshot(self) -> dict[str, Any] | None:
        """The envs between two iterations (:func:`~ppo_cli.envs.vector.env_state`) and what
        the learners hold of their last observation; None where the envs cannot be pickled
        or ``checkpoint.envs`` is off. Taken once per env step count: the envs only step here,
        so the saves and the mark at one iteration's end share it."""
        step = self.run.global_step
        if self._snapshot is None or self._snapshot[0] != step:
            self._snapshot = (step, self._take_snapshot())
        return self._snapshot[1]

    def _take_snapshot(self) -> dict[str, Any] | None:
        if not self._envs_saved:
            return None
        envs = env_state(self.run.envs)
        if envs is None:  # they will not pickle at a later iteration either: not tried again
            self._envs_saved = False
            return None
        return {"envs": envs, "alive": _copy(self.alive), "obs": _copy(self.obs),
                "learners": {g.group.name: g.carry() for g in self.run.learners}}

    def restore(self, snap: dict[str, Any]) -> None:
        """Continue from :meth:`snapshot` (the learners' normalizers are not updated again)."""
        run = self.run
        try:
            set_env_state(run.envs, snap["envs"])
        except Exception as e:
            raise run.env_failed(e, "restoring the saved envs") from e
        self.alive, self.obs = snap["alive"], snap.get("obs")
        for learner in run.learners:
            learner.set_carry(snap["learners"][learner.group.name])

    def collect(self) -> list[Episode]:
        """One rollout; returns the training episodes that ended in it. A stop asked
        (:class:`~ppo_cli.interrupts.Interrupts`) is taken before each env step."""
        run, episodes = self.run, []
        for t in range(run.cfg.algo.num_steps):
            run.interrupts.check()
            actions = joint_actions(run.learners, [g.act(t) for g in run.learners],
                                    run.envs.num_agents)
            if run.selfplay is not None:  # a game's seats that a past snapshot plays
                run.selfplay.play(t, actions, self.obs, run.envs.action_mask)
            try:
                step = run.envs.step(actions)
            except Exception as e:
                raise run.env_failed(e, "step()") from e
            run.global_step += run.cfg.env.num_envs  # every rank's copies stepped
            if self.present is not None:
                self.present[t] = as_tensor(self.alive, run.device)
            self._store(t, step)
            episodes += step.episodes
        run.merge_rollout_statistics()
        return episodes

    def _store(self, t: int, step: Any) -> None:
        run, device = self.run, self.run.device
        # numpy arrays (Python envs) are wrapped without a copy on the CPU; a VMAS env's
        # tensors are on the device already
        reward, trunc = as_tensor(step.reward, device), as_tensor(step.truncated, device)
        self.rewards[t], self.terms[t], self.truncs[t], self.dones[t] = (
            reward, as_tensor(step.terminated, device), trunc, as_tensor(step.done, device))
        ended = self.terms[t] | self.truncs[t] | self.dones[t][:, None]
        if run.reward_scaler is not None:
            self.rewards[t] = run.reward_scaler(reward, as_tensor(self.alive, device), ended)
        for learner in run.learners:
            if trunc[:, learner.sel].any():
                learner.bootstrap(t, step.final_obs, step.final_state)
            learner.receive(step.obs, step.state, step.alive, run.envs.action_mask, ended)
        self.alive, self.obs = step.alive, step.obs
        if run.selfplay is not None:
            run.selfplay.draw(torch.nonzero(self.dones[t]).flatten().tolist())


def _copy(x: Any) -> Any:
    return x.clone() if isinstance(x, torch.Tensor) else (None if x is None else x.copy())
