"""The model's joint order: the nine actuated joints of the HSR-like robot, named as on the Toyota HSR."""

from typing import Final

JOINT_NAMES: Final[tuple[str, ...]] = (
    "torso_lift_joint",
    "arm_lift_joint",
    "arm_flex_joint",
    "arm_roll_joint",
    "wrist_flex_joint",
    "wrist_roll_joint",
    "head_pan_joint",
    "head_tilt_joint",
    "hand_motor_joint",
)
"""Order of the 9 joint positions in every frame vector, dataset array and model input."""

TWIST_FIELDS: Final[tuple[str, ...]] = ("linear.x", "linear.y", "angular.z")
"""Order of the 3 base-velocity components (m/s, m/s, rad/s) in the robot base frame."""

IMAGE_HEIGHT: Final[int] = 120
IMAGE_WIDTH: Final[int] = 160
IMAGE_CHANNELS: Final[int] = 3
IMAGE_ENCODING: Final[str] = "rgb8"

OBSERVATION_PERIOD_S: Final[float] = 0.3
"""Sampling period of observations (paper, section 2.2)."""
