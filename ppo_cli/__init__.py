"""ppo_cli: PPO and MAPPO for Gymnasium and PettingZoo envs, driven by Hydra configs.

``ppo_cli.run(overrides, run_dir=...)`` trains from Python what ``ppo-train`` trains from the
command line (:mod:`ppo_cli.api`).
"""

from ppo_cli.api import run

__version__ = "0.1.0"
__all__ = ["__version__", "run"]
