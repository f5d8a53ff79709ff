"""ppo_cli: PPO and MAPPO for Gymnasium and PettingZoo envs, driven by Hydra configs."""

__version__ = "0.1.0"
