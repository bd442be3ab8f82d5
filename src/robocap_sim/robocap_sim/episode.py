"""Plain data the simulator produces: action specs, observations, ground truth, whole episodes."""

from dataclasses import dataclass
from enum import StrEnum

import numpy as np
import numpy.typing as npt


class ActionKind(StrEnum):
    """The five actions of the paper's dataset."""

    BRING = "bring"
    PUT = "put"
    PICK_UP = "pick_up"
    DROP = "drop"
    GO_TO_SEE = "go_to_see"


ACTION_KINDS: tuple[ActionKind, ...] = tuple(ActionKind)


@dataclass(frozen=True)
class ActionSpec:
    """What the executive is asked to do, with its natural variation."""

    kind: ActionKind
    object_name: str | None
    """Object handled (catalog name); None for go_to_see."""
    place: str
    """The place the caption talks about: where the object is picked from (bring, pick_up, drop),
    where it is put (put), or what is looked at (go_to_see)."""
    speed: float = 1.0
    """Multiplier of nominal base and arm speeds (about 0.7 to 1.3)."""
    approach_angle: float = 0.0
    """Offset (rad) of the approach direction to the place, around its nominal approach."""


@dataclass(frozen=True)
class Observation:
    """One sample of the robot, taken every observation period of simulated time."""

    t: float
    """Simulated time (s) since the simulator started."""
    joints: npt.NDArray[np.float64]
    """[9] joint positions in JOINT_NAMES order (rad or m)."""
    twist: npt.NDArray[np.float64]
    """[3] observed base velocity (vx, vy, wz) in the base frame."""
    image: npt.NDArray[np.uint8]
    """[120, 160, 3] RGB image of the arm-tip camera."""


@dataclass(frozen=True)
class GroundTruth:
    """What the robot actually did during one action; the slots captions are scored against."""

    kind: ActionKind
    object_name: str | None
    place: str
    start_time: float
    """Simulated time (s) of the first observation of the action."""
    end_time: float
    """Simulated time (s) of the last observation of the action."""

    def to_dict(self) -> dict[str, object]:
        return {
            "kind": self.kind.value,
            "object_name": self.object_name,
            "place": self.place,
            "start_time": self.start_time,
            "end_time": self.end_time,
        }

    @staticmethod
    def from_dict(data: dict[str, object]) -> "GroundTruth":
        obj = data["object_name"]
        return GroundTruth(
            kind=ActionKind(str(data["kind"])),
            object_name=None if obj is None else str(obj),
            place=str(data["place"]),
            start_time=float(data["start_time"]),  # type: ignore[arg-type]
            end_time=float(data["end_time"]),  # type: ignore[arg-type]
        )


@dataclass(frozen=True)
class EpisodeRecording:
    """All observations of one action, stacked, plus its ground truth."""

    joints: npt.NDArray[np.float32]
    """[T, 9]"""
    twist: npt.NDArray[np.float32]
    """[T, 3]"""
    image: npt.NDArray[np.uint8]
    """[T, 120, 160, 3]"""
    times: npt.NDArray[np.float64]
    """[T] simulated time of each observation (s)."""
    ground_truth: GroundTruth
    seed: int
