"""Non-neural captioners: one classifier per slot (action, object, place) and a sentence template.

Two models on whole episodes (joints [T,9], base twist [T,3], camera images [T,H,W,3]):

- `reference`: the plain classifier every variant is read against (issue 15). Hand-made per-episode statistics
  (`summary_features`: joints and twist at 5 points in time, their mean/std/min/max, the length, and per-channel
  colour histograms of the camera over the episode's thirds), one extremely-randomized tree ensemble per slot,
  the template. Nothing neural, nothing tuned to object identity.
- `slots` (beyond the paper): the same trees for action and place; the object from a *grasp signature*
  (`grasp_signature`: the gripper's narrowest opening, which is the object's width, and the mean colour of the
  image centre on the frame before the gripper closes, when the object fills the hand camera) by the nearest
  training episode, trained and asked only for actions that have an object (slot-aware).

Both are deterministic given the seed. `SlotModel.save` / `load_slot_model` write safetensors + JSON (the trees as
arrays, no pickle); prediction runs from those arrays (`TreeEnsemble.predict_proba`), so a saved model answers
exactly as the fitted one. The camera images are needed: the segmenter's closed actions carry the 22-d frame
features, not the images, so these models are offline only (evaluation), not live.
"""

from __future__ import annotations

import json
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

SLOT_VARIANTS: Final[tuple[str, ...]] = ("reference", "slots")
"""`reference`: the plain slot classifier row; `slots`: the variant beyond the paper."""
SLOT_MODEL_FORMAT: Final[str] = "robocap-slot-model/1"
HAND_JOINT: Final[int] = 8
"""Index of hand_motor_joint (the gripper opening) in the joint vector."""
_TIME_POINTS: Final[tuple[float, ...]] = (0.0, 0.25, 0.5, 0.75, 1.0)

Slots = tuple[str, str | None, str]


@dataclass(frozen=True)
class SlotConfig:
    """The slot classifiers' settings."""

    n_estimators: int = setting(300, "Trees per slot ensemble", range=(1, 5000))
    colour_bins: int = setting(8, "Colour histogram bins per channel and third of the episode", range=(2, 64))
    seed: int = setting(0, "Seed of the tree ensembles", range=(0, 2**32 - 1))

    def __post_init__(self) -> None:
        validate(self)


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
                            np.concatenate(value))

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
        return {f"{prefix}.{k}": getattr(self, k) for k in ("roots", "left", "right", "feature", "threshold", "value")}

    @staticmethod
    def from_arrays(arrays: dict[str, npt.NDArray[Any]], prefix: str, classes: Sequence[str]) -> TreeEnsemble:
        return TreeEnsemble(tuple(classes), *(arrays[f"{prefix}.{k}"] for k in
                                              ("roots", "left", "right", "feature", "threshold", "value")))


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
    """slots: [n, 4] grasp signatures of the training episodes with an object."""
    object_labels: tuple[str, ...] = ()

    def predict(self, joints: npt.NDArray[Any], twist: npt.NDArray[Any], images: npt.NDArray[Any]) -> Slots:
        """(action, object | None, place) of one episode."""
        return self.predict_features(*episode_features(joints, twist, images, self.config))

    def predict_features(self, summary: npt.NDArray[np.float64], grasp: npt.NDArray[np.float64]) -> Slots:
        """(action, object | None, place) from an episode's `episode_features`."""
        x = np.asarray(summary, np.float64)[None]
        kind = self.action.predict(x)[0]
        place = self.place.predict(x)[0]
        obj: str | None = None
        if has_object(kind):
            if self.object_trees is not None:
                proba = self.object_trees.predict_proba(x)[0]
                named = [(float(proba[i]), -i, c) for i, c in enumerate(self.object_trees.classes) if c != "none"]
                obj = max(named)[2] if named else None
            elif self.object_points is not None and len(self.object_labels):
                d = np.linalg.norm(self.object_points - np.asarray(grasp, np.float64)[None], axis=1)
                obj = self.object_labels[int(np.argmin(d))]
        return kind, obj, place

    def caption(self, joints: npt.NDArray[Any], twist: npt.NDArray[Any], images: npt.NDArray[Any]) -> str:
        return template_caption(*self.predict(joints, twist, images))

    def save(self, directory: str | Path) -> None:
        """slot_model.safetensors (arrays) + slot_model.json (classes, config, variant)."""
        root = Path(directory)
        root.mkdir(parents=True, exist_ok=True)
        arrays = {**self.action.arrays("action"), **self.place.arrays("place")}
        meta: dict[str, Any] = {"format": SLOT_MODEL_FORMAT, "variant": self.variant,
                                "config": {"n_estimators": self.config.n_estimators,
                                           "colour_bins": self.config.colour_bins, "seed": self.config.seed},
                                "action_classes": list(self.action.classes), "place_classes": list(self.place.classes)}
        if self.object_trees is not None:
            arrays.update(self.object_trees.arrays("object"))
            meta["object_classes"] = list(self.object_trees.classes)
        if self.object_points is not None:
            arrays["object_points"] = self.object_points
            meta["object_labels"] = list(self.object_labels)
        save_file({k: np.ascontiguousarray(v) for k, v in arrays.items()}, str(root / "slot_model.safetensors"))
        (root / "slot_model.json").write_text(json.dumps(meta, indent=1) + "\n", encoding="utf-8")


def load_slot_model(directory: str | Path) -> SlotModel:
    """A model written by `SlotModel.save`; ValueError naming the file on a bad one."""
    root = Path(directory)
    try:
        meta = json.loads((root / "slot_model.json").read_text(encoding="utf-8"))
        arrays = load_file(str(root / "slot_model.safetensors"))
        if meta.get("format") != SLOT_MODEL_FORMAT:
            raise ValueError(f"format {meta.get('format')!r}, expected {SLOT_MODEL_FORMAT!r}")
        config = SlotConfig(**meta["config"])
        trees = None
        if "object_classes" in meta:
            trees = TreeEnsemble.from_arrays(arrays, "object", meta["object_classes"])
        return SlotModel(meta["variant"], config, TreeEnsemble.from_arrays(arrays, "action", meta["action_classes"]),
                         TreeEnsemble.from_arrays(arrays, "place", meta["place_classes"]), trees,
                         arrays.get("object_points"), tuple(meta.get("object_labels", ())))
    except (OSError, KeyError, TypeError, ValueError, json.JSONDecodeError) as exc:
        raise ValueError(f"{root}: not a slot model ({exc})") from None


def episode_features(joints: npt.NDArray[Any], twist: npt.NDArray[Any], images: npt.NDArray[Any],
                     config: SlotConfig = SlotConfig()) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """(summary_features, grasp_signature) of one episode."""
    return summary_features(joints, twist, images, config.colour_bins), grasp_signature(joints, images)


def fit_slot_model(features: Sequence[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]],
                   truths: Sequence[Slots], variant: str, config: SlotConfig = SlotConfig()) -> SlotModel:
    """Fit `variant` ('reference' or 'slots') on the `episode_features` of training episodes and their truths."""
    if variant not in SLOT_VARIANTS:
        raise ValueError(f"variant: expected one of {list(SLOT_VARIANTS)}, got {variant!r}")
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
    points = np.stack([features[i][1] for i in with_object]) if with_object else np.zeros((0, 4))
    return SlotModel(variant, config, action, place, None, points, tuple(str(truths[i][1]) for i in with_object))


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
