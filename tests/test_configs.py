"""Every env x algo preset composes, passes the typed schema and validates."""

from __future__ import annotations

import pytest

from ppo_cli.cli import presets
from tests.conftest import compose_cfg

ENVS = presets("env")
ALGOS = presets("algo")
# presets that need a value from the command line
REQUIRED = {"gym": ["env.id=Acrobot-v1"], "pettingzoo": ["env.id=mpe2.simple_v3"]}


@pytest.mark.parametrize("algo", ALGOS)
@pytest.mark.parametrize("env", ENVS)
def test_preset_composes_and_validates(env: str, algo: str) -> None:
    cfg = compose_cfg([f"env={env}", f"algo={algo}", *REQUIRED.get(env, [])])
    assert cfg.env.name == env
    assert cfg.algo.name == algo
    assert cfg.num_iterations >= 1


def test_presets_exist() -> None:
    assert {"cartpole", "cartpole_v0", "gym"} <= set(ENVS)
    assert {"ppo", "a2c"} <= set(ALGOS)


def test_tuned_files_name_existing_presets() -> None:
    for name in presets("tuned"):
        algo, _, env = name.partition("_")
        assert algo in ALGOS and env in ENVS, name


def test_command_line_overrides_win_over_tuned_values() -> None:
    cfg = compose_cfg(["env=cartpole", "algo=ppo", "algo.lr=0.123", "seed=7"])
    assert cfg.algo.lr == 0.123
    assert cfg.seed == 7


def test_a2c_is_unclipped_single_step() -> None:
    cfg = compose_cfg(["algo=a2c"])
    assert cfg.algo.clip_coef is None
    assert cfg.algo.update_epochs == 1 and cfg.algo.num_minibatches == 1


def test_env_kwargs_accept_new_keys_without_plus() -> None:
    cfg = compose_cfg(["env=pettingzoo", "env.id=mpe2.simple_reference_v3",
                       "env.kwargs.max_cycles=25"])
    assert cfg.env.kwargs == {"max_cycles": 25}
    cfg = compose_cfg(["env=simple_spread", "env.kwargs.N=4"])
    assert cfg.env.kwargs["N"] == 4 and cfg.env.kwargs["max_cycles"] == 25
