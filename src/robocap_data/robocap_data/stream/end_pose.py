"""Which still poses end an action: a small model learned from training segments, stored in the model bundle.

Stillness alone cannot tell the end of an action from a pause inside it (releasing an object, looking at a place)
without waiting longer than any such pause (the hold time, 3 s). The pose tells them apart: an action ends with the
robot in the pose it travels and rests in, a pause inside one is held with the arm at work. The model is two
diagonal Gaussians over the joint positions (gripper included): the still frames that end a training segment
(after its last motion, or its last frame) and the still frames inside one (motion follows). A still frame is an
end pose when it is more likely under the first than under the second and not far from the first (the bound is
the training ends' largest distance, with a margin) and the robot is as still as at the training ends (a robot that
has ended its action rests; one between two moves of an action, in the same pose, still creeps: its largest joint
change per frame and base speed are learned from the frames at least two frames after a training segment's last
motion, with a margin). Fitting is closed form: deterministic and milliseconds.

robocap_data.stream.boundaries uses it (when a bundle has one) to close an action after a short stillness in an end
pose, and to sync at once when a stream is joined with the robot at rest; stillness for the hold time stays the
fallback, and an executive's boundary hints the most precise source.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from robocap_msgs_py.arrays import FloatArray

SECTION: Final[str] = "end_pose_model"
"""The model's section in a bundle manifest (optional: a bundle without it closes actions by stillness only)."""
FORMAT: Final[str] = "robocap-end-pose-model"
FORMAT_VERSION: Final[int] = 1
VARIANCE_FLOOR: Final[float] = 0.01 ** 2
"""Smallest per-joint variance (rad^2 or m^2): a joint that never moved in training still tolerates settling noise."""
BOUND_MARGIN: Final[float] = 3.0
"""The accepted distance to the end poses is this times the largest one among the training ends."""
MAX_JOINTS: Final[int] = 256
REST_MARGIN: Final[float] = 10.0
"""The accepted motion at rest is this times the largest one at the training ends."""
REST_FLOOR: Final[float] = 1e-6
"""Smallest accepted motion at rest (rad or m per frame, m/s or rad/s): datasets store float32 positions."""



def moving_flags(joints: npt.ArrayLike, twist: npt.ArrayLike, joint_tolerance: float,
                 twist_tolerance: float) -> npt.NDArray[np.bool_]:
    """Per frame, whether the robot moved since the frame before (the first frame: False); the same rule as
    robocap_data.stream.boundaries.is_moving."""
    j = np.asarray(joints, dtype=np.float64)
    t = np.asarray(twist, dtype=np.float64)
    out = np.zeros(len(j), dtype=bool)
    if len(j) > 1:
        out[1:] = (np.max(np.abs(np.diff(j, axis=0)), axis=1) > joint_tolerance) | (
            np.max(np.abs(t[1:]), axis=1) > twist_tolerance)
    return out


@dataclass(frozen=True, eq=False)
class EndPoseModel:
    """Two diagonal Gaussians over joint positions (end of an action vs pause inside one) and a distance bound."""

    end_mean: FloatArray
    end_var: FloatArray
    pause_mean: FloatArray
    pause_var: FloatArray
    end_bound: float
    """Largest mean squared standardized distance to the end poses that is still accepted as one."""
    rest_joint_change: float
    """Largest per-frame joint change of a robot at rest (rad or m)."""
    rest_twist: float
    """Largest base speed component of a robot at rest (m/s or rad/s)."""
    trained_on: Mapping[str, int]
    """How many segments, end frames and pause frames it was fitted on."""

    def __post_init__(self) -> None:
        n = self.end_mean.shape[0] if self.end_mean.ndim == 1 else -1
        if not 1 <= n <= MAX_JOINTS:
            raise ValueError(f"end_mean: expected 1..{MAX_JOINTS} joints, got shape {list(self.end_mean.shape)}")
        for name in ("end_mean", "end_var", "pause_mean", "pause_var"):
            value = getattr(self, name)
            if value.shape != (n,):
                raise ValueError(f"{name}: expected shape [{n}], got {list(value.shape)}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"{name}: contains NaN or infinite values")
        for name in ("end_var", "pause_var"):
            if not np.all(getattr(self, name) > 0.0):
                raise ValueError(f"{name}: variances must be > 0")
        for name in ("end_bound", "rest_joint_change", "rest_twist"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name}: must be finite and > 0, got {value!r}")

    @property
    def joints(self) -> int:
        return int(self.end_mean.shape[0])

    def _distance(self, x: FloatArray) -> float:
        return float(np.mean((x - self.end_mean) ** 2 / self.end_var))

    def log_odds(self, joints: npt.ArrayLike) -> float:
        """log p(pose | end) - log p(pose | pause inside an action)."""
        x = np.asarray(joints, dtype=np.float64)

        def log_pdf(mean: FloatArray, var: FloatArray) -> float:
            return float(-0.5 * np.sum((x - mean) ** 2 / var + np.log(var)))

        return log_pdf(self.end_mean, self.end_var) - log_pdf(self.pause_mean, self.pause_var)

    def is_end_pose(self, joints: npt.ArrayLike) -> bool:
        """Whether a still robot in this pose has ended its action (False for a pose of another length)."""
        x = np.asarray(joints, dtype=np.float64)
        if x.shape != (self.joints,) or not np.all(np.isfinite(x)):
            return False
        return self.log_odds(x) > 0.0 and self._distance(x) <= self.end_bound

    def is_at_rest(self, previous_joints: npt.ArrayLike, joints: npt.ArrayLike, twist: npt.ArrayLike) -> bool:
        """Whether the robot rests (no more motion than at the training ends) in an end pose."""
        a = np.asarray(previous_joints, dtype=np.float64)
        b = np.asarray(joints, dtype=np.float64)
        if a.shape != b.shape or not self.is_end_pose(b):
            return False
        t = np.asarray(twist, dtype=np.float64)
        return (float(np.max(np.abs(b - a))) <= self.rest_joint_change
                and (t.size == 0 or float(np.max(np.abs(t))) <= self.rest_twist))

    def to_dict(self) -> dict[str, Any]:
        return {"format": FORMAT, "format_version": FORMAT_VERSION,
                "end_mean": [float(v) for v in self.end_mean], "end_var": [float(v) for v in self.end_var],
                "pause_mean": [float(v) for v in self.pause_mean], "pause_var": [float(v) for v in self.pause_var],
                "end_bound": float(self.end_bound), "rest_joint_change": float(self.rest_joint_change),
                "rest_twist": float(self.rest_twist), "trained_on": dict(self.trained_on)}

    @classmethod
    def from_dict(cls, data: object) -> EndPoseModel:
        """Read a model back; ValueError naming the field on anything malformed."""
        if not isinstance(data, dict):
            raise ValueError(f"expected an object, got {type(data).__name__}")
        if data.get("format") != FORMAT:
            raise ValueError(f"format: expected {FORMAT!r}, got {data.get('format')!r:.60}")
        if data.get("format_version") != FORMAT_VERSION or isinstance(data.get("format_version"), bool):
            raise ValueError(f"format_version: this robocap reads {FORMAT_VERSION}, got "
                             f"{data.get('format_version')!r:.40}")

        def vector(name: str) -> FloatArray:
            value = data.get(name)
            if not isinstance(value, list) or not 1 <= len(value) <= MAX_JOINTS or not all(
                    isinstance(v, int | float) and not isinstance(v, bool) for v in value):
                raise ValueError(f"{name}: expected a list of 1..{MAX_JOINTS} numbers")
            return np.array(value, dtype=np.float64)

        def number(name: str) -> float:
            value = data.get(name)
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise ValueError(f"{name}: expected a number, got {value!r:.40}")
            return float(value)

        trained = data.get("trained_on", {})
        if not isinstance(trained, dict) or not all(
                isinstance(k, str) and isinstance(v, int) and not isinstance(v, bool) for k, v in trained.items()):
            raise ValueError("trained_on: expected an object of integer counts")
        try:
            return cls(vector("end_mean"), vector("end_var"), vector("pause_mean"), vector("pause_var"),
                       number("end_bound"), number("rest_joint_change"), number("rest_twist"), dict(trained))
        except OverflowError as exc:
            raise ValueError(str(exc)) from None


def fit_end_pose_model(segments: Sequence[tuple[npt.ArrayLike, npt.ArrayLike]], joint_tolerance: float,
                       twist_tolerance: float) -> EndPoseModel:
    """Fit the model on training segments, each (joints [T, J], twist [T, 3]) of one whole action. End frames: the
    still frames after the segment's last motion (its last frame if it ends moving); pause frames: still frames
    with motion after them. The motion at rest: the largest at least two frames after the last motion (the
    stillness tolerances if no segment has such frames). ValueError if there are no segments or no pause frames."""
    rest_change: list[float] = []
    rest_speed: list[float] = []
    ends: list[FloatArray] = []
    pauses: list[FloatArray] = []
    for i, (joints, twist) in enumerate(segments):
        j = np.asarray(joints, dtype=np.float64)
        t = np.asarray(twist, dtype=np.float64)
        if j.ndim != 2 or len(j) == 0 or t.shape != (len(j), 3) or not np.all(np.isfinite(j)):
            raise ValueError(f"segment {i}: expected finite joints [T, J] and twist [T, 3] with T >= 1")
        moving = moving_flags(j, t, joint_tolerance, twist_tolerance)
        last = int(np.flatnonzero(moving)[-1]) if moving.any() else 0
        tail = [k for k in range(last + 1, len(j))]
        ends.extend(j[tail] if tail else j[-1:])
        pauses.extend(j[k] for k in range(1, last) if not moving[k])
        for k in range(last + 2, len(j)):
            rest_change.append(float(np.max(np.abs(j[k] - j[k - 1]))))
            rest_speed.append(float(np.max(np.abs(t[k]))))
    if not ends:
        raise ValueError("segments: none given")
    if not pauses:
        raise ValueError("segments: no still frame inside any action to learn pauses from")
    e, p = np.stack(ends), np.stack(pauses)
    if e.shape[1] != p.shape[1] or any(np.asarray(s[0]).shape[1] != e.shape[1] for s in segments):
        raise ValueError("segments: joint counts differ")
    end_var = np.maximum(e.var(axis=0), VARIANCE_FLOOR)
    pause_var = np.maximum(p.var(axis=0), VARIANCE_FLOOR)
    end_mean = e.mean(axis=0)
    bound = BOUND_MARGIN * float(np.max(np.mean((e - end_mean) ** 2 / end_var, axis=1)))
    def rest(values: list[float], tolerance: float) -> float:
        return min(max(REST_MARGIN * max(values), REST_FLOOR), tolerance) if values else tolerance

    return EndPoseModel(end_mean, end_var, p.mean(axis=0), pause_var, max(bound, 1.0),
                        rest(rest_change, joint_tolerance), rest(rest_speed, twist_tolerance),
                        {"segments": len(segments), "end_frames": len(e), "pause_frames": len(p),
                         "rest_frames": len(rest_change)})
