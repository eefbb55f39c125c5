"""``record_episode``: one episode through the one rollout, its frames saved as a video.

The frames are the env's own ``render()`` (``ubvms_gym.viz.render.Renderer``), written by
``ubvms_gym.viz.video.save_video``.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from ubvms_gym.eval.rollout import PolicyLike, rollout
from ubvms_gym.viz.video import save_video, video_path


def record_episode(
    env: gym.Env | Callable[[], gym.Env],
    policy: PolicyLike,
    path: str | os.PathLike[str],
    max_steps: int | None = None,
    seed: int | None = 0,
) -> Path:
    """Run one episode with ``policy`` and save its frames as a video; returns the path written.

    ``env`` is a single env made with ``render_mode="rgb_array"``, or a function making one (then
    closed afterwards). ``policy`` as in ``ubvms_gym.eval.rollout.rollout``, which runs the episode and calls
    ``render()`` after the reset and every step. The video plays at the env's
    ``metadata["render_fps"]`` (real time); MP4 when imageio-ffmpeg is installed (``render`` extra),
    else an animated GIF (see ``save_video``).
    """
    video_path(path)  # a folder is refused before the episode runs
    owned = not isinstance(env, gym.Env)
    e: Any = env() if owned else env  # type: ignore[operator]  # a function making an env when owned
    try:
        if e.render_mode != "rgb_array":
            raise ValueError(f"record_episode needs an env made with render_mode='rgb_array', got {e.render_mode!r}")
        frames: list[np.ndarray] = []
        rollout(e, policy, [seed], max_steps=max_steps, on_step=lambda *_: frames.append(e.render()))
        fps = e.metadata.get("render_fps") or round(1.0 / e.unwrapped.config.control_period)
        return save_video(frames, path, fps)
    finally:
        if owned:
            e.close()


__all__ = ["record_episode"]
