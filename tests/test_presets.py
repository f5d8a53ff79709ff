"""Every env preset builds with the installed packages, resets with a seed and steps.

An upstream rename (mpe2 1.2's simple_spread_v4, PettingZoo 1.28's multiwalker_v10) must fail
here, in CI, not for a user. CI installs every extra a preset needs, so nothing is skipped.
"""

from __future__ import annotations

import numpy as np
import pytest

from ppo_cli.cli import config_dir, presets
from ppo_cli.envs import make_env
from tests.conftest import compose_cfg

# the open presets need an id from the command line: the README's examples
EXAMPLE_IDS = {"gym": "Acrobot-v1", "pettingzoo": "mpe2.simple_reference_v3", "vmas": "navigation",
               "aec": "pettingzoo.classic.tictactoe_v3"}


def test_every_env_preset_is_covered() -> None:
    names = presets("env")
    assert len(names) == len(list((config_dir() / "env").glob("*.yaml"))) >= 12
    assert {"simple_spread", "simple_tag", "multiwalker"} <= set(names)


@pytest.mark.parametrize("name", presets("env"))
def test_env_preset_builds_resets_and_steps(name: str) -> None:
    overrides = [f"env={name}"]
    if name in EXAMPLE_IDS:
        overrides.append(f"env.id={EXAMPLE_IDS[name]}")
    cfg = compose_cfg(overrides).env
    env = make_env(cfg)
    try:
        obs, state, alive = env.reset(seed=3)
        assert obs.shape[0] == len(env.agents)
        # every agent is present; in a turn-based game, the one whose move it is
        assert alive.sum() == 1 if cfg.family == "aec" else alive.all()
        assert np.isfinite(obs).all() and np.isfinite(state).all()
        for i, space in enumerate(env.action_spaces.values()):
            space.seed(3 + i)
        again, _, _ = make_env(cfg).reset(seed=3)
        np.testing.assert_array_equal(obs, again)  # the seed reaches the env
        for _ in range(5):
            masks = env.action_mask if env.has_action_mask else None
            step = env.step([space.sample(None if masks is None else
                                          masks[i, :space.n].astype(np.int8))
                             for i, space in enumerate(env.action_spaces.values())])
            assert step.obs.shape == obs.shape and step.reward.shape == (len(env.agents),)
            assert np.isfinite(step.reward).all()
            if step.done:
                env.reset(seed=4)
    finally:
        env.close()
