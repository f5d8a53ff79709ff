"""Recording episodes of a policy as video: frames from the env's ``rgb_array`` render, written
with imageio (MP4 through imageio-ffmpeg where it is installed, else GIF)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ppo_cli.envs.types import AgentEnv
from ppo_cli.errors import ConfigError
from ppo_cli.evaluate import Policy, memory_of


def record(policy: Policy, env: AgentEnv, episodes: int, seed: int,
           max_frames: int = 10_000, max_steps: int | None = None) -> list[np.ndarray]:
    """Frames ``[H, W, 3]`` uint8 of ``episodes`` episodes (episode ``j`` reset with
    ``seed + j``, as in :func:`ppo_cli.evaluate.evaluate`), the first frame of each included,
    each to its end or to ``max_steps`` steps, where the evaluation cuts it."""
    frames: list[np.ndarray] = []

    def grab() -> None:
        frames.append(_rgb(env.render()))

    memory = memory_of(policy)
    if memory is not None:
        memory.begin(1)
        memory.acting([0])
    for j in range(episodes):
        obs = env.reset(seed=seed + j)[0]
        if memory is not None:
            memory.restart([0])
        grab()
        steps = 0
        while len(frames) < max_frames:
            mask = env.action_mask[None] if env.has_action_mask else None  # type: ignore[index]
            actions = policy(obs[None], mask)
            step = env.step([a[0] for a in actions])
            steps += 1
            grab()
            if step.done or steps == max_steps:
                break
            obs = step.obs
    return frames


def record_batch(policy: Policy, venv: Any, episodes: int, seed: int,
                 max_frames: int = 10_000, max_steps: int | None = None) -> list[np.ndarray]:
    """Frames of episodes ``0 .. episodes - 1`` of a batched env's evaluation (VMAS), the
    very episodes :func:`ppo_cli.evaluate.evaluate_batch` plays: episode ``j`` is the first
    episode of copy ``j % B`` after the batch is reset with ``seed + j // B``. Its frames are
    that copy's, from the reset to the step that ends it (rendered before the copy is reset
    for its next episode), or to ``max_steps`` steps, where the evaluation cuts an episode
    (``eval.max_episode_steps``); the other copies step beside it, as in the evaluation."""
    B = venv.num_envs
    frames: list[np.ndarray] = []
    memory = memory_of(policy)
    for j in range(episodes):
        copy = j % B

        def grab(copy: int = copy) -> None:
            frames.append(_rgb(venv.render(copy)))

        obs = venv.reset([seed + j // B])[0]
        if memory is not None:
            memory.begin(B)
            memory.acting(range(B))
        grab()
        venv.on_step = grab
        try:
            steps = 0
            while len(frames) < max_frames:
                step = venv.step(policy(obs, None))
                steps += 1
                if any(e.index == copy for e in step.episodes) or steps == max_steps:
                    break
                if memory is not None:
                    memory.restart([e.index for e in step.episodes])
                obs = step.obs
        finally:
            venv.on_step = None
    return frames


def _rgb(frame: Any) -> np.ndarray:
    if not isinstance(frame, np.ndarray) or frame.ndim != 3:
        raise ConfigError("video: the env's render() gave no RGB frame (is render_mode "
                          "rgb_array supported by this env?)")
    return np.ascontiguousarray(frame[..., :3], dtype=np.uint8)


def is_blank(frames: list[np.ndarray]) -> bool:
    """All frames one colour (the black frames the seed paper got from MPE)."""
    first = frames[0].reshape(-1, frames[0].shape[-1])[0]
    return all(bool((f == first).all()) for f in frames)


def has_ffmpeg() -> bool:
    try:
        import imageio_ffmpeg

        imageio_ffmpeg.get_ffmpeg_exe()
    except Exception:
        return False
    return True


def suffix() -> str:
    """``.mp4`` where imageio-ffmpeg's ffmpeg is present, else ``.gif``."""
    return ".mp4" if has_ffmpeg() else ".gif"


def write(frames: list[np.ndarray], path: Path, fps: int) -> Path:
    """Write ``path`` (MP4 or GIF, by its suffix)."""
    try:
        import imageio.v3 as iio
    except ImportError:
        raise ConfigError("video=true: needs imageio; install the extra: "
                          "pip install 'ppo_cli[video]'") from None
    path.parent.mkdir(parents=True, exist_ok=True)
    if path.suffix == ".mp4":
        # even sizes for H.264; macro_block_size=1 keeps the frames' own size where they are
        h, w = frames[0].shape[:2]
        frames = [f[: h - h % 2, : w - w % 2] for f in frames]
        iio.imwrite(path, np.stack(frames), fps=fps, codec="libx264", macro_block_size=1,
                    plugin="FFMPEG")
    else:
        iio.imwrite(path, np.stack(frames), duration=1000 / fps, loop=0, extension=".gif")
    return path
