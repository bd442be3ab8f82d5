"""Plain data of the simulator itself: what the executive is asked to do, and one observation tick.

(What it produces for everyone else, ground truth and whole episodes, is robocap_data.domain.)
"""

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from robocap_data.domain import ActionKind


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
