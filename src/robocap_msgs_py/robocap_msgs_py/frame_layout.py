"""What one frame of the robot is: its joints, base-velocity components, camera image and observation period.

This module is the one place the frame layout is defined. `FrameLayout` travels in every dataset and model bundle
manifest; the nodes and training derive every size from it (the frame vector is joints + twist + image embedding,
22 numbers for the defaults). The defaults are the paper's HSR: nine actuated joints named as on the Toyota HSR,
the omnidirectional base's (vx, vy, wz), a 160x120 arm-tip camera, a frame every 0.3 s.
"""

from dataclasses import dataclass
from typing import Any, Final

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
"""The HSR's nine actuated joints: the default order of joint positions in every frame vector and dataset array."""

TWIST_FIELDS: Final[tuple[str, ...]] = ("linear.x", "linear.y", "angular.z")
"""The base-velocity components (m/s, m/s, rad/s, robot base frame) of a planar base, in frame order."""

TWIST_SOURCES: Final[tuple[str, ...]] = ("twist", "odometry")
"""Where base velocity comes from: the commanded geometry_msgs/Twist, or the twist a nav_msgs/Odometry observed."""

IMAGE_HEIGHT: Final[int] = 120
IMAGE_WIDTH: Final[int] = 160
IMAGE_CHANNELS: Final[int] = 3
IMAGE_ENCODING: Final[str] = "rgb8"

OBSERVATION_PERIOD_S: Final[float] = 0.3
"""Sampling period of observations (paper, section 2.2)."""

EMBEDDING_DIM: Final[int] = 10
"""Size of the camera image's autoencoder embedding (paper, section 2.2)."""


@dataclass(frozen=True)
class FrameLayout:
    """The shape of a frame: which joints (by name, in order), which twist components and from which source, the
    image size the autoencoder reads, the embedding size and the observation period: the input schema a bundle was
    trained on. Frame vector = joints | twist | embedding."""

    joint_names: tuple[str, ...] = JOINT_NAMES
    twist_fields: tuple[str, ...] = TWIST_FIELDS
    image_height: int = IMAGE_HEIGHT
    image_width: int = IMAGE_WIDTH
    embedding_dim: int = EMBEDDING_DIM
    period_s: float = OBSERVATION_PERIOD_S
    twist_source: str = "twist"
    """Which base velocity the training data had (TWIST_SOURCES): commanded (the simulator's Twist) or observed."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "joint_names", tuple(self.joint_names))
        object.__setattr__(self, "twist_fields", tuple(self.twist_fields))
        if not self.joint_names or len(set(self.joint_names)) != len(self.joint_names):
            raise ValueError(f"joint_names: need at least one joint and no name twice, got {list(self.joint_names)}")
        if not all(isinstance(n, str) and n for n in self.joint_names):
            raise ValueError("joint_names: every name must be a non-empty string")
        if any(f not in TWIST_FIELDS for f in self.twist_fields) or len(set(self.twist_fields)) != len(
                self.twist_fields):
            raise ValueError(f"twist_fields: a subset of {list(TWIST_FIELDS)} without repeats, got "
                             f"{list(self.twist_fields)}")
        for name in ("image_height", "image_width", "embedding_dim"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= 4096:
                raise ValueError(f"{name}: an integer in [1, 4096], got {value!r}")
        if not 0.01 <= float(self.period_s) <= 10.0:
            raise ValueError(f"period_s: in [0.01, 10] s, got {self.period_s!r}")
        if self.twist_source not in TWIST_SOURCES:
            raise ValueError(f"twist_source: one of {list(TWIST_SOURCES)}, got {self.twist_source!r}")

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def num_twist(self) -> int:
        return len(self.twist_fields)

    @property
    def width(self) -> int:
        """Numbers per frame vector: joints + twist + embedding (22 for the defaults)."""
        return self.num_joints + self.num_twist + self.embedding_dim

    @property
    def image_shape(self) -> tuple[int, int, int]:
        return (self.image_height, self.image_width, IMAGE_CHANNELS)

    def to_dict(self) -> dict[str, Any]:
        return {"joint_names": list(self.joint_names), "twist_fields": list(self.twist_fields),
                "image_height": self.image_height, "image_width": self.image_width,
                "embedding_dim": self.embedding_dim, "period_s": self.period_s, "twist_source": self.twist_source}

    @classmethod
    def from_dict(cls, data: Any) -> "FrameLayout":
        """From `to_dict()`; ValueError naming the field otherwise."""
        if not isinstance(data, dict):
            raise ValueError(f"expected an object, got {type(data).__name__}")
        unknown = sorted(set(data) - set(cls.__dataclass_fields__))
        if unknown:
            raise ValueError(f"unknown fields {unknown}")
        if not isinstance(data.get("joint_names", []), list) or not isinstance(data.get("twist_fields", []), list):
            raise ValueError("joint_names and twist_fields must be lists of strings")
        return cls(**data)


DEFAULT_LAYOUT: Final[FrameLayout] = FrameLayout()
"""The HSR layout of the simulator and of the shipped bundle."""
