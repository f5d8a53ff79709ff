"""env.wrappers: Gymnasium wrappers from config, in order, and one line for each bad entry."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ppo_cli.config import EnvConfig
from ppo_cli.envs import make_env
from ppo_cli.errors import ConfigError
from tests.conftest import run_cli, tiny_cartpole

KEEP = "ppo_cli.envs.wrappers.KeepObservation"


def cartpole(*wrappers: object) -> EnvConfig:
    return EnvConfig(id="CartPole-v1", wrappers=list(wrappers))


def test_wrappers_apply_in_order_with_their_kwargs() -> None:
    env = make_env(cartpole({"_target_": KEEP, "indices": [0, 2, 3]},
                            {"_target_": KEEP, "indices": [2]}))  # the angular velocity
    assert env.obs_dim == 1
    env.close()
    plain, wrapped = make_env(cartpole()), make_env(cartpole(
        "gymnasium.wrappers.TimeAwareObservation"))
    assert wrapped.obs_dim == plain.obs_dim + 1
    np.testing.assert_array_equal(wrapped.reset(seed=3)[0][0, :4], plain.reset(seed=3)[0][0])
    plain.close()
    wrapped.close()


@pytest.mark.parametrize(("spec", "message"), [
    ("gymnasium.wrappers.NoSuchWrapper",
     "env.wrappers[0]='gymnasium.wrappers.NoSuchWrapper': module 'gymnasium.wrappers' has no "
     "attribute 'NoSuchWrapper'"),
    ("nosuchpackage.Wrapper",
     "env.wrappers[0]='nosuchpackage.Wrapper': cannot import module 'nosuchpackage'"),
    ("numpy.ndarray", "env.wrappers[0]='numpy.ndarray': <class 'numpy.ndarray'> is not a "
                      "gymnasium.Wrapper"),
    ({"_target_": KEEP, "index": [0]}, "env.wrappers[0]='ppo_cli.envs.wrappers.KeepObservation' "
                                       "with {'index': [0]}: the wrapper failed to build"),
    ({"_target_": KEEP, "indices": [7]}, "indices=[7] outside the 4 entries"),
    ({"indices": [0]}, "env.wrappers[0]={'indices': [0]}: must be a wrapper class path or"),
    ("TimeAwareObservation", "give the wrapper's module too"),
])
def test_a_bad_wrapper_is_one_line_naming_it(spec: object, message: str) -> None:
    with pytest.raises(ConfigError) as e:
        make_env(cartpole(spec))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_wrappers_outside_gymnasium_or_with_native_vectorization_are_refused() -> None:
    with pytest.raises(ConfigError, match=r"env.wrappers: wrappers wrap env.family=gymnasium "
                                          r"\(Gymnasium wrappers\) or pettingzoo \(SuperSuit's\) "
                                          "envs, not vmas"):
        tiny_cartpole(**{"env.family": "vmas", "env.id": "navigation",
                         "env.wrappers": [KEEP]})
    with pytest.raises(ConfigError, match="not with env.vectorization=native"):
        tiny_cartpole(**{"env.vectorization": "native", "env.wrappers": [KEEP]})
    with pytest.raises(ConfigError, match=r"env.wrappers\[1\]=3: must be a wrapper class path"):
        tiny_cartpole(**{"env.wrappers": [KEEP, 3]})


def test_a_bad_wrapper_on_the_command_line_is_one_line_before_training(tmp_path: Path) -> None:
    run = tmp_path / "run"
    r = run_cli(["env=gym", "env.id=CartPole-v1", "env.wrappers=[gymnasium.wrappers.Nope]",
                 f"hydra.run.dir={run}"], cwd=tmp_path)
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1].startswith(
        "ppo-train: error: env.wrappers[0]='gymnasium.wrappers.Nope'")
    assert not (run / "checkpoints").exists()
