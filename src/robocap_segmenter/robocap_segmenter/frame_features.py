"""One vector per observation: joints (9), base twist (3) and image embedding (10), and its standardisation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
import torch

from robocap_segmenter.errors import SegmenterInputError, SegmenterStateError

NUM_JOINTS = 9
NUM_TWIST = 3
DEFAULT_EMBEDDING_DIM = 10
FRAME_DIM = NUM_JOINTS + NUM_TWIST + DEFAULT_EMBEDDING_DIM
"""22: joints (JOINT_NAMES order), twist (vx, vy, wz), CAE embedding."""

MIN_STD = 1e-8
"""Standard deviations below this (constant features) are replaced by 1 so they stay finite."""


def _check_2d(name: str, x: npt.ArrayLike, cols: int | None) -> npt.NDArray[np.float64]:
    a = np.asarray(x)
    if a.ndim != 2 or (cols is not None and a.shape[1] != cols):
        want = f"[T, {cols}]" if cols is not None else "[T, D]"
        raise SegmenterInputError(f"{name}: expected shape {want}, got {list(a.shape)}")
    if not np.issubdtype(a.dtype, np.number) or np.issubdtype(a.dtype, np.complexfloating):
        raise SegmenterInputError(f"{name}: expected real numbers, got dtype {a.dtype}")
    bad = ~np.isfinite(a)
    if bad.any():
        row, col = (int(v) for v in np.argwhere(bad)[0])
        raise SegmenterInputError(f"{name}: row {row}, column {col} is not finite ({a[row, col]!r})")
    return a.astype(np.float64, copy=False)


def build_frame_vectors(joints: npt.ArrayLike, twist: npt.ArrayLike,
                        embedding: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """Concatenate joints [T,9], twist [T,3] and embedding [T,E] into float32 [T, 12+E] (22 for E=10)."""
    j = _check_2d("joints", joints, NUM_JOINTS)
    t = _check_2d("twist", twist, NUM_TWIST)
    e = _check_2d("embedding", embedding, None)
    if not (j.shape[0] == t.shape[0] == e.shape[0]):
        raise SegmenterInputError(
            f"joints, twist and embedding must have the same number of frames T, got "
            f"{j.shape[0]}, {t.shape[0]} and {e.shape[0]}")
    return np.concatenate([j, t, e], axis=1).astype(np.float32)


@dataclass(frozen=True, eq=False)
class Standardizer:
    """Per-column ``(x - mean) / std``; fit on the training split only."""

    mean: npt.NDArray[np.float64]
    std: npt.NDArray[np.float64]

    def __post_init__(self) -> None:
        mean = np.asarray(self.mean, dtype=np.float64).copy()
        std = np.asarray(self.std, dtype=np.float64).copy()
        if mean.ndim != 1 or std.shape != mean.shape or mean.size == 0:
            raise SegmenterStateError(
                f"Standardizer: mean and std must be 1-d of the same non-zero length, got {list(mean.shape)} "
                f"and {list(std.shape)}")
        if not (np.isfinite(mean).all() and np.isfinite(std).all() and (std > 0).all()):
            raise SegmenterStateError("Standardizer: mean must be finite and std finite and > 0")
        mean.setflags(write=False)
        std.setflags(write=False)
        object.__setattr__(self, "mean", mean)
        object.__setattr__(self, "std", std)

    @property
    def dim(self) -> int:
        return int(self.mean.shape[0])

    @classmethod
    def fit(cls, x: npt.ArrayLike) -> Standardizer:
        """Column mean and (population) std of training frames [N, D]; constant columns get std 1."""
        a = _check_2d("X", x, None)
        if a.shape[0] < 1:
            raise SegmenterInputError("X: need at least one frame to fit a Standardizer")
        mean = a.mean(axis=0)
        std = a.std(axis=0)
        std = np.where(std < MIN_STD, 1.0, std)
        return cls(mean=mean, std=std)

    def transform(self, x: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """Standardise frames [T, D] -> float32 [T, D] (elementwise, so batch and single frames agree)."""
        a = _check_2d("X", x, self.dim)
        return ((a - self.mean) / self.std).astype(np.float32)

    def to_tensors(self) -> dict[str, torch.Tensor]:
        """{"mean", "std"} as float64 tensors for safetensors."""
        return {"mean": torch.from_numpy(self.mean.copy()), "std": torch.from_numpy(self.std.copy())}

    @classmethod
    def from_tensors(cls, tensors: dict[str, torch.Tensor]) -> Standardizer:
        """Inverse of ``to_tensors``."""
        try:
            mean, std = tensors["mean"], tensors["std"]
        except KeyError as exc:
            raise SegmenterStateError(f"Standardizer: missing tensor {exc.args[0]!r}") from exc
        return cls(mean=mean.detach().cpu().double().numpy(), std=std.detach().cpu().double().numpy())
