"""K-means vector quantisation of frame vectors (paper section 3.1: k = 150, chosen by the elbow method).

Elbow method: fit K-means for every k in ``k_range`` and pick the "knee" of the inertia curve with the kneedle rule
(Satopaa et al. 2011, without smoothing): normalise k and inertia to [0, 1] and take the point that lies farthest
below the straight chord joining the first and last points.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from robocap_msgs_py.config import ConfigError, setting, validate
from robocap_segmenter.errors import SegmenterInputError, SegmenterStateError

DEFAULT_K_RANGE: tuple[int, ...] = tuple(range(10, 301, 10))


@dataclass(frozen=True)
class KMeansConfig:
    """Number of clusters (paper: 150) or None to choose it by the elbow method over ``k_range``."""

    k: int | None = setting(150, "K-means classes (paper: 150)", range=(2, 100_000), none_means="elbow", ros=False)
    k_range: tuple[int, ...] = setting(DEFAULT_K_RANGE, "Candidates of the elbow method, at least 3, strictly "
                                                        "increasing", range=(1, None))
    n_init: int = setting(4, "K-means++ restarts; the run with the lowest inertia is kept", range=(1, 100))
    max_iter: int = setting(300, "Most Lloyd iterations per restart", range=(1, 100_000))
    seed: int = setting(0, "Seed of the K-means++ initialisation", range=(0, 2**32 - 1), derived=True)

    def __post_init__(self) -> None:
        validate(self)
        if len(self.k_range) < 3 or any(b <= a for a, b in pairwise(self.k_range)):
            raise ConfigError("k_range", f"must be >= 3 strictly increasing integers, got {list(self.k_range)}")


def _check_x(x: npt.ArrayLike, dim: int | None = None) -> npt.NDArray[np.float64]:
    a = np.asarray(x)
    if a.ndim != 2 or (dim is not None and a.shape[1] != dim):
        want = f"[T, {dim}]" if dim is not None else "[N, D]"
        raise SegmenterInputError(f"X: expected shape {want}, got {list(a.shape)}")
    a = np.ascontiguousarray(a, dtype=np.float64)
    if not np.isfinite(a).all():
        row = int(np.argwhere(~np.isfinite(a))[0][0])
        raise SegmenterInputError(f"X: row {row} is not finite")
    return a


def fit_kmeans(x: npt.ArrayLike, k: int, seed: int, n_init: int = 4, max_iter: int = 300) -> npt.NDArray[np.float64]:
    """K-means++ / Lloyd (scikit-learn) on frames [N, D] (as float64); returns centroids float64 [k, D]."""
    from sklearn.cluster import KMeans  # here, not at the top: the nodes only assign (1.5 s less start-up)

    a = _check_x(x)
    if not 1 <= k <= a.shape[0]:
        raise SegmenterInputError(f"k = {k} must be between 1 and the number of frames ({a.shape[0]})")
    km = KMeans(n_clusters=k, n_init=n_init, max_iter=max_iter, random_state=seed).fit(a)
    return np.asarray(km.cluster_centers_, dtype=np.float64)


def elbow_curve(x: npt.ArrayLike, ks: Sequence[int], seed: int, n_init: int = 4, max_iter: int = 300,
                progress: bool = True) -> list[float]:
    """K-means inertia (sum of squared distances to the nearest centroid) for each k in ``ks``."""
    from sklearn.cluster import KMeans

    a = _check_x(x)
    out: list[float] = []
    for k in tqdm(list(ks), desc="elbow k-means", disable=not progress):
        if not 1 <= k <= a.shape[0]:
            raise SegmenterInputError(f"ks: k = {k} must be between 1 and the number of frames ({a.shape[0]})")
        km = KMeans(n_clusters=k, n_init=n_init, max_iter=max_iter, random_state=seed).fit(a)
        out.append(float(km.inertia_))
    return out


def choose_k_by_elbow(ks: Sequence[int], inertias: Sequence[float]) -> int:
    """Kneedle: the k whose normalised point lies farthest below the chord from the first to the last point.

    Ties go to the smaller k; a curve with no point below the chord (straight or concave) gives ``ks[0]``.
    """
    k_arr = np.asarray(ks, dtype=np.float64)
    y = np.asarray(inertias, dtype=np.float64)
    if k_arr.ndim != 1 or y.shape != k_arr.shape or k_arr.size < 3:
        raise SegmenterInputError(f"ks and inertias must be 1-d of the same length >= 3, got {k_arr.shape} "
                                  f"and {y.shape}")
    if np.any(np.diff(k_arr) <= 0) or not np.isfinite(y).all():
        raise SegmenterInputError("ks must be strictly increasing and inertias finite")
    xn = (k_arr - k_arr[0]) / (k_arr[-1] - k_arr[0])
    span = y.max() - y.min()
    if span <= 0:
        return int(ks[0])
    yn = (y - y.min()) / span
    # Vertical distance below the chord; proportional to the perpendicular distance (fixed chord slope).
    below = yn[0] + (yn[-1] - yn[0]) * xn - yn
    i = int(np.argmax(below))
    return int(ks[i]) if below[i] > 0 else int(ks[0])


class NearestCentroidQuantizer:
    """Assigns each frame to its nearest centroid (squared Euclidean, float64; ties -> lowest index).

    Same labels as ``sklearn.cluster.KMeans.predict`` with the same centroids. The distance of each frame is computed
    on its own (no matrix product), so a frame gets the same label whether it comes alone or in a batch.
    """

    def __init__(self, centroids: npt.ArrayLike, chunk_size: int = 2048) -> None:
        c = np.ascontiguousarray(np.asarray(centroids, dtype=np.float64))
        if c.ndim != 2 or c.shape[0] < 1 or c.shape[1] < 1:
            raise SegmenterStateError(f"centroids: expected shape [k, D] with k, D >= 1, got {list(c.shape)}")
        if not np.isfinite(c).all():
            raise SegmenterStateError("centroids: contain non-finite values")
        c.setflags(write=False)
        self.centroids = c
        self.chunk_size = max(1, int(chunk_size))

    @property
    def k(self) -> int:
        return int(self.centroids.shape[0])

    @property
    def dim(self) -> int:
        return int(self.centroids.shape[1])

    def predict(self, x: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Cluster id int64 [T] of each frame of [T, D]."""
        a = _check_x(x, self.dim)
        out = np.empty(a.shape[0], dtype=np.int64)
        c = self.centroids
        for s in range(0, a.shape[0], self.chunk_size):
            diff = a[s:s + self.chunk_size, None, :] - c[None, :, :]
            d2 = np.add.reduce(diff * diff, axis=2)
            out[s:s + self.chunk_size] = np.argmin(d2, axis=1)
        return out
