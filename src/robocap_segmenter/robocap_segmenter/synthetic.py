"""Synthetic arm-camera-like images (a coloured shape on a shaded background) for tests and benchmarks."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from robocap_msgs_py.frame_layout import IMAGE_HEIGHT, IMAGE_WIDTH

OBJECT_COLOURS: tuple[tuple[float, float, float], ...] = (
    (0.9, 0.75, 0.45),   # toy dog
    (0.95, 0.95, 0.95),  # teapot
    (0.1, 0.4, 0.9),     # cup
    (0.8, 0.1, 0.1),     # sauce bottle
    (0.2, 0.8, 0.1),     # apple
    (0.95, 0.8, 0.1),    # can
    (0.7, 0.2, 0.8),     # ornament
    (1.0, 0.5, 0.0),     # blocks
)
"""Object colours of the sim catalog (robocap_sim.catalog.OBJECTS), in the same order."""

BACKGROUND_COLOURS: tuple[tuple[float, float, float], ...] = (
    (0.55, 0.45, 0.35), (0.6, 0.35, 0.15), (0.85, 0.85, 0.8), (0.3, 0.3, 0.6), (0.7, 0.7, 0.7),
)
"""Floor, table, counter, shelf and wall colours."""


def coloured_shapes(n: int, seed: int, empty_fraction: float = 0.0,
                    min_radius: int = 8, max_radius: int = 40) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int64]]:
    """``n`` uint8 images [n,120,160,3] and labels [n] (object colour index, -1 for no object).

    Each image is a vertical gradient between two background colours with pixel noise, plus (unless empty) one disc
    or rectangle of an object colour at a random position and size, shaded by a random brightness in [0.8, 1].
    """
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:IMAGE_HEIGHT, 0:IMAGE_WIDTH].astype(np.float32)
    bg = np.asarray(BACKGROUND_COLOURS, dtype=np.float32)
    obj = np.asarray(OBJECT_COLOURS, dtype=np.float32)
    images = np.empty((n, IMAGE_HEIGHT, IMAGE_WIDTH, 3), dtype=np.uint8)
    labels = np.full(n, -1, dtype=np.int64)
    ramp = (yy / (IMAGE_HEIGHT - 1))[..., None]
    for i in range(n):
        top, bottom = bg[rng.integers(len(bg))], bg[rng.integers(len(bg))]
        img = top * (1 - ramp) + bottom * ramp
        if rng.random() >= empty_fraction:
            label = int(rng.integers(len(obj)))
            labels[i] = label
            r = float(rng.integers(min_radius, max_radius + 1))
            cy, cx = rng.uniform(0, IMAGE_HEIGHT), rng.uniform(0, IMAGE_WIDTH)
            if rng.random() < 0.5:
                mask = (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
            else:
                mask = (np.abs(yy - cy) <= r) & (np.abs(xx - cx) <= 0.6 * r)
            img[mask] = obj[label] * rng.uniform(0.8, 1.0)
        img = img + rng.normal(0.0, 0.02, size=img.shape).astype(np.float32)
        images[i] = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    return images, labels
