"""Third-person videos of episodes (what the crowd workers watched), written with OpenCV."""

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import numpy.typing as npt

from robocap_data.dataset.format import VIDEO_FPS


def write_video(path: Path, frames: Sequence[npt.NDArray[np.uint8]] | npt.NDArray[np.uint8],
                fps: float = VIDEO_FPS) -> None:
    """Write RGB uint8 frames [H, W, 3] as an MPEG-4 Part 2 ('mp4v') video with OpenCV."""
    import cv2  # imported here: only videos need OpenCV

    if len(frames) == 0:
        raise ValueError(f"{path}: video: no frames to write")
    first = np.asarray(frames[0])
    if first.ndim != 3 or first.shape[2] != 3 or first.dtype != np.uint8:
        raise ValueError(f"{path}: video: frames must be uint8 [H, W, 3], got {first.dtype} {first.shape}")
    height, width = first.shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*"mp4v"), float(fps), (width, height))
    if not writer.isOpened():
        raise OSError(f"{path}: video: OpenCV could not open an mp4v writer (FFmpeg backend missing?)")
    try:
        for frame in frames:
            arr = np.asarray(frame)
            if arr.shape != first.shape or arr.dtype != np.uint8:
                raise ValueError(f"{path}: video: frame shape {arr.shape} differs from the first {first.shape}")
            writer.write(np.ascontiguousarray(arr[:, :, ::-1]))  # OpenCV wants BGR
    finally:
        writer.release()
