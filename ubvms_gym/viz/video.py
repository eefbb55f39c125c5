"""Videos: ``save_video`` writes frames (MP4, else an animated GIF).

``ubvms_gym.eval.video.record_episode`` runs an episode and records its frames (the viz layer runs
no episodes; the old name here still works, with a DeprecationWarning, until 0.3).
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from PIL import Image

from ubvms_gym import _compat
from ubvms_gym.io import atomic_save, short


def video_path(path: str | os.PathLike[str]) -> Path:
    """The file a video to ``path`` is written to: ``path`` ending in ``.gif`` or ``.mp4``, else
    ``path`` + ``.mp4``; ValueError if ``path`` is a folder (a video named for it would go beside it)."""
    given = Path(path)
    path = given if given.suffix.lower() in (".gif", ".mp4") else given.with_name(given.name + ".mp4")
    for p in dict.fromkeys((given, path)):  # the name given, and the name written (NAME.mp4)
        if p.is_dir():
            raise ValueError(f"{p}: is a folder; give the video's file name (e.g. {p / 'episode.mp4'})")
    return path


def save_video(frames: Sequence[np.ndarray], path: str | os.PathLike[str], fps: float) -> Path:
    """Write uint8 frames as a video at ``fps`` frames/s; returns the path written.

    Frames are uint8 RGB (H, W, 3), RGBA (H, W, 4; the alpha is dropped) or grayscale (H, W),
    written as gray RGB; all of one size. ``fps`` is a finite number > 0. Anything else (a float or
    bool frame, another shape, mixed sizes) raises ValueError naming the frame, before anything is
    written. A ``.gif`` path is written as an animated GIF with Pillow. A ``.mp4`` path is written as H.264 MP4
    through ``imageio-ffmpeg`` (installed with the ``render`` extra's moviepy); any other name gets
    ``.mp4`` appended. Without imageio-ffmpeg the MP4 becomes an animated GIF (suffix ``.gif``) and a
    warning says so. The video is written atomically (``ubvms_gym.io.atomic_save``): a failed or
    killed write leaves no file under the final name and an existing video untouched.
    """
    path = video_path(path)
    if isinstance(fps, bool) or not isinstance(fps, (int, float, np.integer, np.floating)) or not 0 < fps < math.inf:
        raise ValueError(f"save_video: fps must be a finite number > 0, got {short(fps)}")
    if len(frames) == 0:
        raise ValueError("save_video needs at least one frame")
    arrays = [_rgb(f, k) for k, f in enumerate(frames)]
    for k, a in enumerate(arrays):
        if a.shape != arrays[0].shape:
            raise ValueError(
                f"save_video: frame {k} is {a.shape[1]}x{a.shape[0]}, frame 0 {arrays[0].shape[1]}x{arrays[0].shape[0]}; all frames must be one size"
            )
    if path.suffix.lower() == ".mp4":
        try:
            import imageio_ffmpeg  # noqa: F401
        except ImportError:
            gym.logger.warn(f'no imageio-ffmpeg (pip install "ubvms-gym[render]"); writing a GIF instead of {path}')
            path = path.with_suffix(".gif")
        else:
            return atomic_save(path, lambda tmp: _write_mp4(arrays, tmp, fps))
    images = [Image.fromarray(a) for a in arrays]
    duration = max(20, round(1000.0 / fps))
    return atomic_save(
        path,
        lambda tmp: images[0].save(
            tmp, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0
        ),
    )


def _rgb(frame: np.ndarray, k: int) -> np.ndarray:
    """Frame ``k`` as a C-contiguous uint8 (H, W, 3) array; ValueError naming it if it is not a frame."""
    a = np.asarray(frame)
    if a.dtype != np.uint8:
        # A float frame's scale (0-1 or 0-255) and its NaNs cannot be guessed: converting is the caller's.
        raise ValueError(
            f"save_video: frame {k} has dtype {a.dtype}, not uint8 (0-255); convert it, e.g. "
            "(np.clip(f, 0, 1) * 255).astype(np.uint8) for a float frame in [0, 1]"
        )
    if a.ndim == 2:
        a = np.repeat(a[:, :, None], 3, axis=2)  # grayscale: the same value in R, G and B
    if a.ndim != 3 or a.shape[2] not in (3, 4) or a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"save_video: frame {k} has shape {a.shape}; a frame is (H, W, 3), (H, W, 4) or (H, W)")
    return np.ascontiguousarray(a[:, :, :3])


def _write_mp4(arrays: list[np.ndarray], path: str, fps: float) -> None:
    """H.264 MP4 of the frames through imageio-ffmpeg (sizes padded to even for yuv420p)."""
    import imageio_ffmpeg

    h, w = arrays[0].shape[:2]
    he, we = h + h % 2, w + w % 2
    writer = imageio_ffmpeg.write_frames(path, (we, he), fps=fps, macro_block_size=1,
                                         output_params=["-crf", "23"], ffmpeg_log_level="error")  # fmt: skip
    writer.send(None)
    for a in arrays:
        if (he, we) != a.shape[:2]:
            a = np.pad(a, ((0, he - a.shape[0]), (0, we - a.shape[1]), (0, 0)), mode="edge")
        writer.send(a)
    writer.close()


def __getattr__(name: str) -> Any:
    # ``record_episode`` runs an episode, so it lives in ``ubvms_gym.eval.video`` now.
    return _compat.moved_name(__name__, name)


__all__ = ["save_video", "video_path"]
