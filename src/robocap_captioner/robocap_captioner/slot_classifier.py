"""Non-neural captioners: one classifier per slot (action, object, place) and a sentence template.

Three models. Two read whole recorded episodes (joints [T,9], base twist [T,3], camera images [T,H,W,3]) and are
offline only (evaluation); one reads what a closed action carries and also captions live:

- `reference`: the plain classifier every variant is read against (issue 15). Hand-made per-episode statistics
  (`summary_features`: joints and twist at 5 points in time, their mean/std/min/max, the length, and per-channel
  colour histograms of the camera over the episode's thirds), one extremely-randomized tree ensemble per slot,
  the template. Nothing neural, nothing tuned to object identity.
- `slots_image` (beyond the paper, offline): the same trees for action and place; the object from a *grasp
  signature* (`grasp_signature`: the gripper's narrowest opening, which is the object's width, and the mean colour
  of the image centre on the frame before the gripper closes, when the object fills the hand camera) by the
  nearest training episode, trained and asked only for actions that have an object (slot-aware).
- `slots` (beyond the paper, live): the same design on the action's standardised 22-d frames (9 joints, 3 twist,
  the frame encoder's 10-d CAE embedding; `ClosedAction.features`): `frame_summary` for action and place,
  `frame_grasp_signature` (narrowest gripper opening and the CAE embedding of the frame before the gripper
  closes) for the object. It needs the frame encoder it was fitted with, so it ships in a model bundle beside it
  (robocap_captioner.model_bundle). Options for homes unlike the training ones (issue 15's held-out layouts, chosen
  on tuning layouts; off by default): SlotConfig.object_signature `held`, `odometry`, `object_whiten` (the object
  signatures compared by their within-object Mahalanobis distance, `within_class_whitening`) and `place_view` (the
  frame at the farthest point of the dead-reckoned base path, `frame_place_view`, among the action/place features).

All are deterministic given the seed. A model's arrays and metadata (`SlotModel.artifact` / `slot_model_from`) are
safetensors + JSON, no pickle (the trees as arrays); prediction runs from those arrays
(`TreeEnsemble.predict_proba`), so a saved model answers exactly as the fitted one.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from safetensors.numpy import load_file, save_file

from robocap_data.domain import ActionKind, has_object
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY
from robocap_msgs_py.config import setting, validate
from robocap_segmenter.frame_features import NUM_JOINTS, NUM_TWIST

SLOT_VARIANTS: Final[tuple[str, ...]] = ("reference", "slots_image", "slots")
"""`reference`: the plain slot classifier row; `slots_image` and `slots`: the variant beyond the paper, on images
(offline) and on the 22-d frames a closed action carries (live)."""
FRAME_VARIANTS: Final[tuple[str, ...]] = ("slots",)
"""The variants that read standardised frames [T, 22] (what `ClosedAction.features` carries), not whole episodes."""
SLOT_MODEL_FORMAT: Final[str] = "robocap-slot-model/2"
_OLD_FORMATS: Final[dict[str, dict[str, str]]] = {"robocap-slot-model/1": {"slots": "slots_image"}}
"""Older formats and how their variant names map (format 1's image-based `slots` is now `slots_image`)."""
HAND_JOINT: Final[int] = 8
"""Index of hand_motor_joint (the gripper opening) in the joint vector."""
EMBEDDING_START: Final[int] = NUM_JOINTS + NUM_TWIST
"""First column of the CAE embedding in a standardised frame."""
CLOSING_STEP: Final[float] = 0.05
"""A per-frame fall of the gripper opening larger than this (rad) is the gripper closing on an object."""
GRIP_RESOLUTION: Final[float] = 0.01
"""`slots` measures the grasp width in units of this (rad) beside the unit-variance CAE embedding, so the width
decides the nearest grasp and the embedding only between objects of about the same width (chosen on seed 0)."""
_TIME_POINTS: Final[tuple[float, ...]] = (0.0, 0.25, 0.5, 0.75, 1.0)
OBJECT_SIGNATURES: Final[tuple[str, ...]] = ("closing", "held")
"""`slots`' object signature: `closing` (the default) the width in GRIP_RESOLUTION units and the embedding of the
frame before the grip closes, nearest training episode; `held` the width in HELD_GRIP_RESOLUTION units and the mean
embedding of the frames that hold the object, nearest object centroid (more robust to objects of one kind in other
shades and sizes, issue 15's held-out layouts; chosen on tuning layouts 501-560, never on the evaluation ones)."""
HELD_GRIP_RESOLUTION: Final[float] = 0.03
"""`held` signature: the width unit (rad), chosen on the tuning layouts."""
HELD_MARGIN: Final[float] = 0.05
"""`held` signature: frames whose gripper opening is within this of its narrowest (rad) hold the object."""
ODOMETRY_PERIOD_S: Final[float] = 0.3
"""Frame period the odometry features integrate the twist over (the observation period)."""
ODOMETRY_WIDTH: Final[int] = 17
"""Numbers `frame_odometry` adds: the farthest point (x, y, yaw), its distance and bearing, 4 poses in time."""
OBJECT_SHRINKAGE: Final[float] = 0.25
"""`object_whiten`: the pooled within-object covariance is shrunk this far towards its diagonal (0: none, 1: only
the per-dimension variances); chosen on the tuning layouts 501-560 (0.1-0.5 gave the same object accuracy)."""
TwistStats = tuple[tuple[float, float, float], tuple[float, float, float]]
"""(mean, std) of the standardizer's 3 twist columns, which turn standardised twist back into m/s and rad/s."""

Slots = tuple[str, str | None, str]


@dataclass(frozen=True)
class SlotConfig:
    """The slot classifiers' settings."""

    n_estimators: int = setting(300, "Trees per slot ensemble", range=(1, 5000))
    colour_bins: int = setting(8, "Colour histogram bins per channel and third of the episode", range=(2, 64))
    seed: int = setting(0, "Seed of the tree ensembles", range=(0, 2**32 - 1))
    object_signature: str = setting("closing", "slots: how the object is recognised (see OBJECT_SIGNATURES): closing "
                                               "(the frame before the grip closes, nearest episode) or held (the "
                                               "frames holding it, nearest object centroid)",
                                    choices=OBJECT_SIGNATURES)
    odometry: bool = setting(False, "slots: add the base path dead-reckoned from the twist (in the start pose's "
                                    "frame: where the robot went, so where the place is) to the action and place "
                                    "features")
    object_whiten: bool = setting(False, "slots: compare object signatures by the Mahalanobis distance of the "
                                         "training objects' pooled within-object covariance (shrunk by "
                                         "OBJECT_SHRINKAGE), so the width and each embedding dimension count by how "
                                         "much they vary within one object, not by their units")
    place_view: bool = setting(False, "slots: also add the whole frame (joints, twist, camera embedding) at the "
                                      "farthest point of the dead-reckoned base path (what the robot saw where it "
                                      "went) to the action and place features; needs odometry")

    def __post_init__(self) -> None:
        validate(self)
        if self.place_view and not self.odometry:
            raise ValueError("place_view: needs odometry (the farthest point of the dead-reckoned path)")


SLOT_FLAGS: Final[dict[str, str]] = {"odometry": "odometry", "whiten": "object_whiten", "view": "place_view"}
"""Option words of a `slots` variant spec and the SlotConfig flag each sets."""


BEST_SLOTS: Final[str] = "slots:held+odometry+whiten+view"
"""The `slots` options chosen on the tuning layouts 501-560 (docs/results/eval/heldout_layouts), as a variant spec."""
DEFAULT_SLOT_ROWS: Final[tuple[str, ...]] = ("reference", "slots_image", "slots", BEST_SLOTS)
"""The non-neural rows of the report (`evaluate --slot-variants`)."""


def parse_variant(token: str) -> tuple[str, dict[str, Any]]:
    """(variant, SlotConfig options) of a variant spec (`--slot-variants`, `--heldout-variants`, `learning_curve
    --variants`): 'slots:held' -> ('slots', {'object_signature': 'held'}), 'slots:held+odometry+whiten+view' ->
    ('slots', {'object_signature': 'held', 'odometry': True, 'object_whiten': True, 'place_view': True}) (see
    SLOT_FLAGS); a seq2seq variant ('implicit') takes no options. ValueError for an unknown one."""
    from robocap_captioner.seq2seq import VARIANTS

    variant, _, options = token.partition(":")
    parts = [p for p in options.split("+") if p]
    signatures = [p for p in parts if p not in SLOT_FLAGS]
    if variant not in (*VARIANTS, *SLOT_VARIANTS):
        raise ValueError(f"unknown variant {variant!r}; choose from {[*VARIANTS, *SLOT_VARIANTS]}")
    if len(signatures) > 1 or any(s not in OBJECT_SIGNATURES for s in signatures) or len(set(parts)) != len(parts) \
            or (parts and variant not in FRAME_VARIANTS):
        raise ValueError(f"{token!r}: only {'/'.join(FRAME_VARIANTS)} takes options, an object signature "
                         f"({', '.join(OBJECT_SIGNATURES)}) and/or {', '.join(SLOT_FLAGS)}, e.g. "
                         "slots:held+odometry")
    found: dict[str, Any] = {"object_signature": signatures[0]} if signatures else {}
    found.update({SLOT_FLAGS[p]: True for p in parts if p in SLOT_FLAGS})
    try:
        SlotConfig(**found)
    except ValueError as e:
        raise ValueError(f"{token!r}: {e}") from None
    return variant, found


def slot_spec(spec: str) -> tuple[str, SlotConfig]:
    """(slot variant, its SlotConfig) of a non-neural row's spec (`parse_variant`); ValueError for a spec that is not
    one of SLOT_VARIANTS (with options)."""
    variant, options = parse_variant(spec)
    if variant not in SLOT_VARIANTS:
        raise ValueError(f"slot variant: {spec!r} is not one of {list(SLOT_VARIANTS)} (with options)")
    return variant, SlotConfig(**options)


# ----------------------------------------------------------------------------------------------------------
# Features


def _check(joints: npt.NDArray[Any], twist: npt.NDArray[Any], images: npt.NDArray[Any]) -> int:
    t = int(joints.shape[0])
    if t < 1 or joints.ndim != 2 or joints.shape[1] <= HAND_JOINT or twist.shape != (t, 3) \
            or images.ndim != 4 or images.shape[0] != t or images.shape[3] != 3:
        raise ValueError(f"episode arrays: expected joints [T,>={HAND_JOINT + 1}], twist [T,3], images [T,H,W,3] with "
                         f"T >= 1, got {joints.shape}, {twist.shape}, {images.shape}")
    return t


def summary_features(joints: npt.NDArray[Any], twist: npt.NDArray[Any], images: npt.NDArray[Any],
                     colour_bins: int = 8) -> npt.NDArray[np.float64]:
    """The reference row's per-episode statistics (see the module docstring)."""
    t = _check(joints, twist, images)
    motion = np.concatenate([joints, twist], axis=1).astype(np.float64)
    points = [motion[min(t - 1, round(p * (t - 1)))] for p in _TIME_POINTS]
    hists = []
    for a, b in ((0, t // 3), (t // 3, 2 * t // 3), (2 * t // 3, t)):
        pixels = images[a:max(b, a + 1)].reshape(-1, 3)[::7]
        for c in range(3):
            h, _ = np.histogram(pixels[:, c], bins=colour_bins, range=(0, 256))
            hists.append(h / max(1, h.sum()))
    return np.concatenate([*points, motion.mean(0), motion.std(0), motion.min(0), motion.max(0), [float(t)],
                           *hists])


def grasp_signature(joints: npt.NDArray[Any], images: npt.NDArray[Any]) -> npt.NDArray[np.float64]:
    """(narrowest gripper opening, mean R, G, B in [0, 1] of the image centre on the frame before the gripper
    closes most steeply; the first frame when it never closes, e.g. an action that starts holding the object)."""
    hand = joints[:, HAND_JOINT].astype(np.float64)
    steps = np.diff(hand)
    closing = int(np.argmin(steps)) if steps.size and steps.min() < -0.05 else 0
    h, w = images.shape[1:3]
    centre = images[closing, h // 4:3 * h // 4, w // 4:3 * w // 4].reshape(-1, 3).astype(np.float64)
    return np.concatenate([[hand.min()], centre.mean(0) / 255.0])


def _check_frames(frames: npt.NDArray[Any]) -> npt.NDArray[np.float64]:
    f = np.asarray(frames, np.float64)
    if f.ndim != 2 or f.shape[0] < 1 or f.shape[1] <= EMBEDDING_START:
        raise ValueError(f"frames: expected [T, >{EMBEDDING_START}] with T >= 1, got {list(f.shape)}")
    if not np.isfinite(f).all():
        raise ValueError("frames: contain NaN or infinite values")
    return f


def frame_summary(frames: npt.NDArray[Any]) -> npt.NDArray[np.float64]:
    """`slots`' per-action statistics of standardised frames [T, D]: the frame at 5 points in time, the mean, std,
    min and max of every column, and the length."""
    f = _check_frames(frames)
    t = f.shape[0]
    points = [f[min(t - 1, round(p * (t - 1)))] for p in _TIME_POINTS]
    return np.concatenate([*points, f.mean(0), f.std(0), f.min(0), f.max(0), [float(t)]])


def frame_grasp_signature(frames: npt.NDArray[Any], hand_std: float,
                          signature: str = "closing") -> npt.NDArray[np.float64]:
    """(narrowest gripper opening in GRIP_RESOLUTION units, CAE embedding of the frame before the gripper closes
    most steeply; the first frame when it never falls by more than CLOSING_STEP in one frame). `hand_std` is the
    standardizer's std of the gripper column, which turns its standardised values back into radians. With
    signature `held`: (narrowest opening in HELD_GRIP_RESOLUTION units, mean embedding of the frames whose opening
    is within HELD_MARGIN of the narrowest)."""
    f = _check_frames(frames)
    if not np.isfinite(hand_std) or hand_std <= 0:
        raise ValueError(f"hand_std: must be finite and > 0, got {hand_std}")
    if signature not in OBJECT_SIGNATURES:
        raise ValueError(f"signature: expected one of {list(OBJECT_SIGNATURES)}, got {signature!r}")
    hand = f[:, HAND_JOINT] * float(hand_std)  # rad, relative to the training mean
    if signature == "held":
        held = hand <= hand.min() + HELD_MARGIN
        return np.concatenate([[hand.min() / HELD_GRIP_RESOLUTION], f[held, EMBEDDING_START:].mean(0)])
    steps = np.diff(hand)
    closing = int(np.argmin(steps)) if steps.size and steps.min() < -CLOSING_STEP else 0
    return np.concatenate([[hand.min() / GRIP_RESOLUTION], f[closing, EMBEDDING_START:]])


def _dead_reckon(f: npt.NDArray[np.float64], twist: TwistStats) -> npt.NDArray[np.float64]:
    """[T, 3] (x, y, yaw) of the base after each frame, integrated from the un-standardised twist columns."""
    mean, std = (np.asarray(v, np.float64) for v in twist)
    tw = f[:, NUM_JOINTS:NUM_JOINTS + NUM_TWIST] * std + mean
    yaw = np.cumsum(tw[:, 2]) * ODOMETRY_PERIOD_S
    x = np.cumsum((tw[:, 0] * np.cos(yaw) - tw[:, 1] * np.sin(yaw)) * ODOMETRY_PERIOD_S)
    y = np.cumsum((tw[:, 0] * np.sin(yaw) + tw[:, 1] * np.cos(yaw)) * ODOMETRY_PERIOD_S)
    return np.stack([x, y, yaw], axis=1)


def frame_place_view(frames: npt.NDArray[Any], twist: TwistStats) -> npt.NDArray[np.float64]:
    """The standardised frame [D] (joints, twist, CAE embedding) at the farthest point from the start of the base
    path dead-reckoned as in `frame_odometry` (the first such frame): what the robot saw where it went, which is
    where the place is (chosen on the tuning layouts: it helps `bring`, whose path ends back at the user)."""
    f = _check_frames(frames)
    path = _dead_reckon(f, twist)
    return f[int(np.argmax(np.hypot(path[:, 0], path[:, 1])))].copy()


def frame_odometry(frames: npt.NDArray[Any], twist: TwistStats) -> npt.NDArray[np.float64]:
    """The base path dead-reckoned from standardised frames' twist (base frame vx, vy, wz, un-standardised with
    `twist`), in the frame of the first pose: the farthest point from the start (x, y, yaw), its distance and
    bearing, and the pose at 1/4, 1/2, 3/4 and the end of the action (ODOMETRY_WIDTH numbers)."""
    path = _dead_reckon(_check_frames(frames), twist)
    x, y = path[:, 0], path[:, 1]
    dist = np.hypot(x, y)
    far = path[int(np.argmax(dist))]
    t = path.shape[0]
    poses = [path[min(t - 1, round(q * (t - 1)))] for q in (0.25, 0.5, 0.75, 1.0)]
    return np.concatenate([far, [dist.max(), math.atan2(far[1], far[0])], *poses])


def within_class_whitening(points: npt.NDArray[Any], labels: Sequence[str],
                           shrinkage: float = OBJECT_SHRINKAGE) -> npt.NDArray[np.float64]:
    """[d, d] lower-triangular L with L L^T = S^-1, S the pooled within-class covariance of `points` [n, d] (each
    point minus its label's mean, over n - classes degrees of freedom) shrunk by `shrinkage` towards its diagonal:
    the Euclidean distance of `x @ L` is the Mahalanobis distance of `x`. Dimensions that vary within no class get
    a small variance floor (1e-6 of the mean variance, or 1 when nothing varies), so L always exists."""
    x = np.asarray(points, np.float64)
    if x.ndim != 2 or x.shape[0] != len(labels) or x.shape[0] < 1 or not np.isfinite(x).all():
        raise ValueError(f"points: expected finite [n, d] for {len(labels)} labels, got {list(x.shape)}")
    if not 0.0 <= shrinkage <= 1.0:
        raise ValueError(f"shrinkage: expected 0..1, got {shrinkage}")
    names = sorted(set(labels))
    index = np.asarray([names.index(v) for v in labels])
    means = np.stack([x[index == k].mean(0) for k in range(len(names))])
    resid = x - means[index]
    dof = max(1, x.shape[0] - len(names))
    cov = resid.T @ resid / dof
    cov = (1.0 - shrinkage) * cov + shrinkage * np.diag(np.diag(cov))
    mean_var = float(np.trace(cov)) / cov.shape[0]
    cov = cov + (1e-6 * mean_var if mean_var > 0 else 1.0) * np.eye(cov.shape[0])
    return np.linalg.cholesky(np.linalg.inv(cov))  # type: ignore[no-any-return]


# ----------------------------------------------------------------------------------------------------------
# Tree ensembles as arrays


@dataclass(frozen=True, eq=False)
class TreeEnsemble:
    """A fitted sklearn tree ensemble classifier exported to arrays (all trees' nodes concatenated)."""

    classes: tuple[str, ...]
    roots: npt.NDArray[np.int64]
    """[n_trees] index of each tree's root node."""
    left: npt.NDArray[np.int64]
    right: npt.NDArray[np.int64]
    feature: npt.NDArray[np.int64]
    threshold: npt.NDArray[np.float64]
    value: npt.NDArray[np.float64]
    """[nodes, n_classes] class fractions at each node."""

    @staticmethod
    def fit(x: npt.NDArray[np.float64], y: Sequence[str], n_estimators: int, seed: int) -> TreeEnsemble:
        from sklearn.ensemble import ExtraTreesClassifier

        clf = ExtraTreesClassifier(n_estimators=n_estimators, random_state=seed).fit(x, list(y))
        roots, left, right, feature, threshold, value = [], [], [], [], [], []
        offset = 0
        for est in clf.estimators_:
            tr = est.tree_
            n = tr.node_count
            roots.append(offset)
            leaf = tr.children_left < 0
            left.append(np.where(leaf, -1, tr.children_left + offset))
            right.append(np.where(leaf, -1, tr.children_right + offset))
            feature.append(np.where(leaf, 0, tr.feature))
            threshold.append(tr.threshold.astype(np.float64))
            v = tr.value[:, 0, :].astype(np.float64)
            value.append(v / np.maximum(v.sum(axis=1, keepdims=True), 1e-12))
            offset += n
        return TreeEnsemble(tuple(str(c) for c in clf.classes_), np.asarray(roots, np.int64),
                            np.concatenate(left).astype(np.int64), np.concatenate(right).astype(np.int64),
                            np.concatenate(feature).astype(np.int64), np.concatenate(threshold),
                            np.concatenate(value), int(x.shape[1]))

    input_width: int = 0
    """Number of input columns the ensemble was fitted on."""

    def predict_proba(self, x: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """[n, n_classes] mean of the trees' class fractions (as sklearn's predict_proba)."""
        x = np.atleast_2d(np.asarray(x, np.float64))
        nodes = np.broadcast_to(self.roots, (x.shape[0], self.roots.size)).copy()
        rows = np.arange(x.shape[0])[:, None]
        while True:
            inner = self.left[nodes] >= 0
            if not inner.any():
                break
            go_left = x[rows, self.feature[nodes]] <= self.threshold[nodes]
            nxt = np.where(go_left, self.left[nodes], self.right[nodes])
            nodes = np.where(inner, nxt, nodes)
        return self.value[nodes].mean(axis=1)  # type: ignore[no-any-return]

    def predict(self, x: npt.NDArray[np.float64]) -> list[str]:
        return [self.classes[int(i)] for i in np.argmax(self.predict_proba(x), axis=1)]

    def arrays(self, prefix: str) -> dict[str, npt.NDArray[Any]]:
        out = {f"{prefix}.{k}": getattr(self, k) for k in ("roots", "left", "right", "feature", "threshold", "value")}
        out[f"{prefix}.input_width"] = np.asarray([self.input_width], np.int64)
        return out

    @staticmethod
    def from_arrays(arrays: dict[str, npt.NDArray[Any]], prefix: str, classes: Sequence[str]) -> TreeEnsemble:
        """The ensemble of `arrays` (prefix `prefix.`), checked: ValueError unless the nodes form trees whose
        children, features and class fractions fit (so prediction can neither index out of range nor loop)."""
        roots, left, right, feature, threshold, value = (np.asarray(arrays[f"{prefix}.{k}"]) for k in
                                                         ("roots", "left", "right", "feature", "threshold", "value"))
        width_arr = arrays.get(f"{prefix}.input_width")
        n = left.shape[0] if left.ndim == 1 else -1
        ints = all(a.ndim == 1 and np.issubdtype(a.dtype, np.integer) for a in (roots, left, right, feature))
        if not (ints and n > 0 and right.shape == feature.shape == threshold.shape == (n,) and roots.size >= 1
                and value.shape == (n, len(classes)) and len(classes) >= 1):
            raise ValueError(f"{prefix}: tree arrays of shapes {[list(np.shape(a)) for a in (roots, left, value)]} "
                             f"do not fit together and {len(classes)} classes")
        if not (np.isfinite(threshold).all() and np.isfinite(value).all()):
            raise ValueError(f"{prefix}: NaN or infinite thresholds or class fractions")
        inner = left >= 0
        idx = np.arange(n)
        # Children after their parent (as sklearn numbers them): every path ends, no cycles.
        if (roots.min() < 0 or roots.max() >= n or (inner & ((left <= idx) | (left >= n) | (right <= idx)
                                                             | (right >= n))).any() or (~inner & (right >= 0)).any()):
            raise ValueError(f"{prefix}: node links out of range or not after their parent")
        width = int(width_arr.reshape(-1)[0]) if width_arr is not None and width_arr.size == 1 else \
            int(feature[inner].max(initial=-1)) + 1
        if feature[inner].size and (feature[inner].min() < 0 or feature[inner].max() >= width):
            raise ValueError(f"{prefix}: split features outside the {width} input columns")
        return TreeEnsemble(tuple(str(c) for c in classes), roots.astype(np.int64), left.astype(np.int64),
                            right.astype(np.int64), feature.astype(np.int64), threshold.astype(np.float64),
                            value.astype(np.float64), width)


# ----------------------------------------------------------------------------------------------------------
# The model


@dataclass(frozen=True, eq=False)
class SlotModel:
    """Per-slot classifiers and the template (see the module docstring)."""

    variant: str
    config: SlotConfig
    action: TreeEnsemble
    place: TreeEnsemble
    object_trees: TreeEnsemble | None
    """reference: object ensemble on the summary features (with 'none' for go_to_see)."""
    object_points: npt.NDArray[np.float64] | None
    """slots, slots_image: [n, d] grasp signatures of the training episodes with an object."""
    object_labels: tuple[str, ...] = ()
    hand_std: float = 1.0
    """slots: the frame encoder's standardizer std of the gripper column (see `frame_grasp_signature`)."""
    twist_stats: TwistStats | None = None
    """slots with config.odometry: the standardizer's twist (mean, std) (see `frame_odometry`)."""
    object_transform: npt.NDArray[np.float64] | None = None
    """slots with config.object_whiten: [d, d] `within_class_whitening` of the training signatures; object_points
    are stored already multiplied by it, a signature is multiplied by it before the nearest point is looked up."""

    @property
    def reads_frames(self) -> bool:
        """Whether the model reads standardised frames [T, D] (`predict_frames`) rather than whole episodes."""
        return self.variant in FRAME_VARIANTS

    @property
    def input_dim(self) -> int:
        """Width of the frames it reads (0 for the episode variants)."""
        extra = ODOMETRY_WIDTH if self.config.odometry else 0
        per_column = len(_TIME_POINTS) + 4 + (1 if self.config.place_view else 0)
        return (self.action.input_width - 1 - extra) // per_column if self.reads_frames else 0

    def predict(self, joints: npt.NDArray[Any], twist: npt.NDArray[Any], images: npt.NDArray[Any]) -> Slots:
        """(action, object | None, place) of one recorded episode (the episode variants)."""
        if self.reads_frames:
            raise ValueError(f"variant {self.variant!r} reads standardised frames: use predict_frames")
        return self.predict_features(*episode_features(joints, twist, images, self.config))

    def predict_frames(self, frames: npt.NDArray[Any]) -> Slots:
        """(action, object | None, place) of one action's standardised frames [T, D] (the frame variants)."""
        return self.predict_features(*self.frame_features(frames))

    def frame_features(self, frames: npt.NDArray[Any]) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        """(frame_summary, frame_grasp_signature) of one action's frames, checked against the model's width."""
        if not self.reads_frames:
            raise ValueError(f"variant {self.variant!r} reads whole episodes (with images): use predict")
        f = _check_frames(frames)
        if f.shape[1] != self.input_dim:
            raise ValueError(f"frames: expected [T, {self.input_dim}], got {list(f.shape)}")
        return frame_features(f, self.hand_std, self.config.object_signature, self.twist_stats,
                              self.config.place_view)

    def predict_features(self, summary: npt.NDArray[np.float64], grasp: npt.NDArray[np.float64]) -> Slots:
        """(action, object | None, place) from an episode's (summary, grasp signature) features."""
        return self.predict_scored(summary, grasp)[0]

    def predict_scored(self, summary: npt.NDArray[np.float64],
                       grasp: npt.NDArray[np.float64]) -> tuple[Slots, float]:
        """The slots and the mean log-probability of the tree ensembles' choices (action, place, and the object
        for `reference`; the nearest-neighbour object has no probability)."""
        x = np.asarray(summary, np.float64)[None]
        pa, pp = self.action.predict_proba(x)[0], self.place.predict_proba(x)[0]
        kind, place = self.action.classes[int(np.argmax(pa))], self.place.classes[int(np.argmax(pp))]
        chosen = [float(pa.max()), float(pp.max())]
        obj: str | None = None
        if has_object(kind):
            if self.object_trees is not None:
                proba = self.object_trees.predict_proba(x)[0]
                named = [(float(proba[i]), -i, c) for i, c in enumerate(self.object_trees.classes) if c != "none"]
                if named:
                    best = max(named)
                    obj = best[2]
                    chosen.append(best[0])
            elif self.object_points is not None and len(self.object_labels):
                g = np.asarray(grasp, np.float64)
                if self.object_transform is not None:
                    g = g @ self.object_transform
                d = np.linalg.norm(self.object_points - g[None], axis=1)
                obj = self.object_labels[int(np.argmin(d))]
        return (kind, obj, place), float(np.mean(np.log(np.maximum(chosen, 1e-12))))

    def caption(self, joints: npt.NDArray[Any], twist: npt.NDArray[Any], images: npt.NDArray[Any]) -> str:
        return template_caption(*self.predict(joints, twist, images))

    def caption_frames(self, frames: npt.NDArray[Any]) -> str:
        return template_caption(*self.predict_frames(frames))

    def num_parameters(self) -> int:
        """Tree nodes of all ensembles plus the stored grasp-signature numbers."""
        trees = [self.action, self.place] + ([self.object_trees] if self.object_trees is not None else [])
        points = 0 if self.object_points is None else int(self.object_points.size)
        return sum(int(t.left.size) for t in trees) + points

    def artifact(self) -> tuple[dict[str, npt.NDArray[Any]], dict[str, Any]]:
        """(arrays for a safetensors file, JSON-able metadata): everything `slot_model_from` needs."""
        arrays = {**self.action.arrays("action"), **self.place.arrays("place")}
        config: dict[str, Any] = {"n_estimators": self.config.n_estimators, "colour_bins": self.config.colour_bins,
                                  "seed": self.config.seed}
        if self.config.object_signature != "closing":  # only then: a default model's files stay as they were
            config["object_signature"] = self.config.object_signature
        if self.config.odometry:
            config["odometry"] = True
        if self.config.object_whiten:
            config["object_whiten"] = True
        if self.config.place_view:
            config["place_view"] = True
        meta: dict[str, Any] = {"format": SLOT_MODEL_FORMAT, "variant": self.variant, "config": config,
                                "action_classes": list(self.action.classes), "place_classes": list(self.place.classes),
                                "hand_std": self.hand_std}
        if self.object_trees is not None:
            arrays.update(self.object_trees.arrays("object"))
            meta["object_classes"] = list(self.object_trees.classes)
        if self.object_points is not None:
            arrays["object_points"] = self.object_points
            meta["object_labels"] = list(self.object_labels)
        if self.object_transform is not None:
            arrays["object_transform"] = self.object_transform
        if self.twist_stats is not None:
            meta["twist_mean"], meta["twist_std"] = (list(v) for v in self.twist_stats)
        return {k: np.ascontiguousarray(v) for k, v in arrays.items()}, meta

    def save(self, directory: str | Path) -> None:
        """slot_model.safetensors (arrays) + slot_model.json (classes, config, variant)."""
        root = Path(directory)
        root.mkdir(parents=True, exist_ok=True)
        arrays, meta = self.artifact()
        save_file(arrays, str(root / "slot_model.safetensors"))
        (root / "slot_model.json").write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")


def slot_model_from(arrays: dict[str, npt.NDArray[Any]], meta: dict[str, Any]) -> SlotModel:
    """The model of `SlotModel.artifact`'s arrays and metadata; ValueError (or KeyError, TypeError) on bad ones:
    unknown format or variant, missing arrays, or arrays that do not fit together."""
    fmt = meta.get("format")
    if fmt != SLOT_MODEL_FORMAT and fmt not in _OLD_FORMATS:
        raise ValueError(f"format {fmt!r:.60}, expected {SLOT_MODEL_FORMAT!r}")
    variant = meta["variant"]
    variant = _OLD_FORMATS.get(fmt, {}).get(variant, variant)
    if variant not in SLOT_VARIANTS:
        raise ValueError(f"variant {variant!r:.40}, expected one of {list(SLOT_VARIANTS)}")
    config = SlotConfig(**meta["config"])
    trees = None
    if "object_classes" in meta:
        trees = TreeEnsemble.from_arrays(arrays, "object", meta["object_classes"])
    points = arrays.get("object_points")
    labels = tuple(str(v) for v in meta.get("object_labels", ()))
    if variant != "reference" and (points is None or points.ndim != 2 or points.shape[0] != len(labels)):
        raise ValueError(f"object_points: {None if points is None else list(points.shape)} for {len(labels)} labels")
    hand_std = float(meta.get("hand_std", 1.0))
    if not np.isfinite(hand_std) or hand_std <= 0:
        raise ValueError(f"hand_std: must be finite and > 0, got {hand_std}")
    twist: TwistStats | None = None
    if config.odometry:
        mean, std = (tuple(float(v) for v in meta[k]) for k in ("twist_mean", "twist_std"))
        if len(mean) != NUM_TWIST or len(std) != NUM_TWIST or not all(np.isfinite([*mean, *std])) or min(std) <= 0:
            raise ValueError(f"twist_mean/twist_std: expected {NUM_TWIST} finite numbers each (std > 0)")
        twist = (mean, std)  # type: ignore[assignment]
    transform = arrays.get("object_transform")
    if transform is not None and (not config.object_whiten or points is None
                                  or transform.shape != (points.shape[1], points.shape[1])
                                  or not np.isfinite(transform).all()):
        raise ValueError(f"object_transform: {None if transform is None else list(transform.shape)} for "
                         f"object_whiten={config.object_whiten} and object points "
                         f"{None if points is None else list(points.shape)}")
    model = SlotModel(variant, config, TreeEnsemble.from_arrays(arrays, "action", meta["action_classes"]),
                      TreeEnsemble.from_arrays(arrays, "place", meta["place_classes"]), trees,
                      None if points is None else points.astype(np.float64), labels, hand_std, twist,
                      None if transform is None else transform.astype(np.float64))
    if model.reads_frames and (model.input_dim <= EMBEDDING_START or model.object_points is None
                               or model.object_points.shape[1] != model.input_dim - EMBEDDING_START + 1):
        raise ValueError(f"trees read {model.action.input_width} numbers and object points have "
                         f"{None if points is None else points.shape[1]}: not a frame model's sizes")
    return model


def load_slot_model(directory: str | Path) -> SlotModel:
    """A model written by `SlotModel.save`; ValueError naming the file on a bad one."""
    root = Path(directory)
    try:
        meta = json.loads((root / "slot_model.json").read_text(encoding="utf-8"))
        return slot_model_from(load_file(str(root / "slot_model.safetensors")), meta)
    except (OSError, KeyError, TypeError, ValueError, json.JSONDecodeError) as exc:
        raise ValueError(f"{root}: not a slot model ({exc})") from None


def episode_features(joints: npt.NDArray[Any], twist: npt.NDArray[Any], images: npt.NDArray[Any],
                     config: SlotConfig = SlotConfig()) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(summary_features, grasp_signature) of one episode (the episode variants' inputs)."""
    return summary_features(joints, twist, images, config.colour_bins), grasp_signature(joints, images)


def fit_slot_model(features: Sequence[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]],
                   truths: Sequence[Slots], variant: str, config: SlotConfig = SlotConfig(),
                   hand_std: float = 1.0, twist_stats: TwistStats | None = None) -> SlotModel:
    """Fit `variant` on the training episodes' (summary, grasp signature) features and their truths: for
    `reference` and `slots_image` their `episode_features`, for `slots` the `frame_features` of their standardised
    frames with `hand_std` (which the model keeps, to compute the same features when it predicts; with
    config.odometry also `twist_stats`)."""
    if variant not in SLOT_VARIANTS:
        raise ValueError(f"variant: expected one of {list(SLOT_VARIANTS)}, got {variant!r}")
    if variant in FRAME_VARIANTS and config.odometry and twist_stats is None:
        raise ValueError("config.odometry: give twist_stats (the standardizer's twist mean and std)")
    if len(features) != len(truths) or not features:
        raise ValueError(f"features and truths: {len(features)} episodes, {len(truths)} truths (need >= 1 each)")
    x = np.stack([f[0] for f in features])
    kinds = [str(ActionKind(t[0]).value) for t in truths]
    action = TreeEnsemble.fit(x, kinds, config.n_estimators, config.seed)
    place = TreeEnsemble.fit(x, [t[2] for t in truths], config.n_estimators, config.seed + 1)
    if variant == "reference":
        objects = TreeEnsemble.fit(x, [t[1] or "none" for t in truths], config.n_estimators, config.seed + 2)
        return SlotModel(variant, config, action, place, objects, None)
    with_object = [i for i, t in enumerate(truths) if t[1] is not None and has_object(t[0])]
    width = int(np.asarray(features[0][1]).size)
    points = np.stack([features[i][1] for i in with_object]) if with_object else np.zeros((0, width))
    labels = tuple(str(truths[i][1]) for i in with_object)
    transform = None
    if variant in FRAME_VARIANTS and config.object_whiten and labels:
        transform = within_class_whitening(points, labels)
        points = points @ transform
    if variant in FRAME_VARIANTS and config.object_signature == "held" and labels:
        names = sorted(set(labels))  # one centroid per object
        points = np.stack([points[[j for j, n in enumerate(labels) if n == name]].mean(0) for name in names])
        labels = tuple(names)
    return SlotModel(variant, config, action, place, None, points.astype(np.float64), labels, float(hand_std),
                     twist_stats if variant in FRAME_VARIANTS and config.odometry else None, transform)


def frame_features(frames: npt.NDArray[Any], hand_std: float, signature: str = "closing",
                   twist_stats: TwistStats | None = None,
                   place_view: bool = False) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(frame_summary, frame_grasp_signature) of one action's standardised frames (the `slots` inputs); with
    `twist_stats`, the summary is followed by `frame_odometry`, and with `place_view` then by `frame_place_view`."""
    summary = frame_summary(frames)
    if place_view and twist_stats is None:
        raise ValueError("place_view: give twist_stats (the standardizer's twist mean and std)")
    if twist_stats is not None:
        summary = np.concatenate([summary, frame_odometry(frames, twist_stats)])
        if place_view:
            summary = np.concatenate([summary, frame_place_view(frames, twist_stats)])
    return summary, frame_grasp_signature(frames, hand_std, signature)


# ----------------------------------------------------------------------------------------------------------
# Template

_TEMPLATES: Final[dict[str, str]] = {
    "bring": "bring the {o} from the {p}",
    "put": "put the {o} on the {p}",
    "pick_up": "pick up the {o} from the {p}",
    "drop": "drop the {o} from the {p}",
    "go_to_see": "go to see the {p}",
}


def template_caption(kind: str, object_name: str | None, place: str) -> str:
    """One sentence naming the slots with the vocabulary's canonical phrases ("bring the cup from the table")."""
    p = DEFAULT_VOCABULARY.place_words(place).phrases[0]
    o = DEFAULT_VOCABULARY.object_phrases(object_name)[0] if object_name is not None else "object"
    return _TEMPLATES[ActionKind(kind).value].format(o=o, p=p)
