"""What a robot did, as data: the five actions of the paper's dataset, the ground truth captions are scored
against, and the stacked observations of one action."""

from dataclasses import dataclass
from enum import StrEnum
from typing import Final

import numpy as np
import numpy.typing as npt


class ActionKind(StrEnum):
    """The five actions of the paper's dataset."""

    BRING = "bring"
    PUT = "put"
    PICK_UP = "pick_up"
    DROP = "drop"
    GO_TO_SEE = "go_to_see"


ACTION_KINDS: Final[tuple[ActionKind, ...]] = tuple(ActionKind)


def has_object(kind: ActionKind | str) -> bool:
    """Whether an action of this kind handles an object (go_to_see only looks at a place)."""
    return str(getattr(kind, "value", kind)) != ActionKind.GO_TO_SEE.value


@dataclass(frozen=True)
class GroundTruth:
    """What the robot actually did during one action; the slots captions are scored against."""

    kind: ActionKind
    object_name: str | None
    """The object handled; None for go_to_see."""
    place: str
    """The place the caption talks about: where the object is picked from (bring, pick_up, drop), where it is put
    (put), or what is looked at (go_to_see)."""
    start_time: float
    """Time (s) of the first observation of the action."""
    end_time: float
    """Time (s) of the last observation of the action."""

    @property
    def slots(self) -> tuple[str, str | None, str]:
        """(kind, object_name, place)."""
        return self.kind.value, self.object_name, self.place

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
    """[T, joints]"""
    twist: npt.NDArray[np.float32]
    """[T, twist components]"""
    image: npt.NDArray[np.uint8]
    """[T, H, W, 3]"""
    times: npt.NDArray[np.float64]
    """[T] time of each observation (s)."""
    ground_truth: GroundTruth
    seed: int
