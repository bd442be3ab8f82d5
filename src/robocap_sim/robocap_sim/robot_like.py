"""The simulator's robot-like publishing: its observations turned into the streams a real robot publishes.

The simulator observes the robot every period (0.3 s). A real robot publishes each sensor at its own rate with its
own stamps. `RobotLikeStreams` takes consecutive observations and returns, for the time between them, the samples
such a robot would publish:

- joint states at `joint_rate_hz` (50 Hz): the model's joints interpolated linearly between the two observations,
  plus `extra_joints` (wheels, head, fingers), all in an order shuffled per message (or, with `joint_order`
  fixed, one shuffled order for the whole run, as robot drivers publish them);
- odometry at the joint rate, stamped like the joint states: the observation's base velocity over the period it
  covers (what the simulator observed over that period);
- camera frames at `camera_rate_hz` (15 Hz) on the camera's own clock (an offset and jitter, drawn from the seed):
  each shows the latest render at or before its stamp (the simulator renders once per observation), scaled up to
  `image_width` x `image_height` by pixel replication (so an area-averaging resize back to 160x120 gives the render
  itself) and in `encoding` (bgr8 or rgb8), or JPEG-compressed (`image_transport` compressed);
- with `drop_probability`, any sample is left out (on the seed).

Joint-state stamps fall on the observation times too (15 samples per 0.3 s), so a resampler ticking every 0.3 s
sees the observations' joints and twists exactly; the camera is what differs, as on a real robot. Pure numpy.
"""

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from robocap_msgs_py.arrays import FloatArray
from robocap_msgs_py.config import ConfigError, setting, validate
from robocap_msgs_py.frame_layout import JOINT_NAMES

EXTRA_JOINTS = ("base_l_drive_wheel_joint", "base_r_drive_wheel_joint", "head_camera_joint",
                "hand_l_spring_proximal_joint", "hand_r_spring_proximal_joint")
"""Joints a real HSR also publishes that the model does not read."""


@dataclass(frozen=True)
class RobotLikeConfig:
    """How the simulator publishes in robot-like mode."""

    joint_rate_hz: float = setting(50.0, "Joint states (and odometry) per second of simulated time; a multiple of "
                                         "the observation rate", unit="Hz", range=(1.0, 1000.0))
    camera_rate_hz: float = setting(15.0, "Camera frames per second of simulated time, on the camera's own clock",
                                    unit="Hz", range=(0.5, 120.0))
    camera_jitter_s: float = setting(0.004, "Uniform jitter of each camera stamp around its nominal time", unit="s",
                                     range=(0.0, 0.02))
    image_width: int = setting(640, "Camera image width (the render scaled up by an integer factor)",
                               range=(160, 3840))
    image_height: int = setting(480, "Camera image height", range=(120, 2160))
    encoding: str = setting("bgr8", "Camera image encoding (raw images)", choices=("bgr8", "rgb8"))
    image_transport: str = setting("raw", "Camera as sensor_msgs/Image (hand_camera/image_raw) or JPEG "
                                          "CompressedImage (hand_camera/image_raw/compressed)",
                                   choices=("raw", "compressed"))
    drop_probability: float = setting(0.0, "Chance that any one sample is not published", range=(0.0, 0.5))
    seed: int = setting(0, "Seed of the joint order, camera clock, jitter and drops", range=(0, 2**31 - 1))
    joint_order: str = setting("per_message", "Joint names shuffled afresh in every JointState (per_message: the "
                                              "hardest case for a subscriber), or one shuffled order for the whole "
                                              "run (fixed: as joint_state_broadcaster and joint_state_publisher "
                                              "publish)", choices=("per_message", "fixed"))

    def __post_init__(self) -> None:
        validate(self)
        if self.image_width % 160 or self.image_height % 120 or self.image_width // 160 != self.image_height // 120:
            raise ConfigError("image_width", f"{self.image_width}x{self.image_height} must be the 160x120 render "
                                             "scaled by one integer factor (e.g. 640x480)")


@dataclass(frozen=True)
class JointSample:
    stamp_ns: int
    names: tuple[str, ...]
    positions: FloatArray
    twist: FloatArray
    """The base velocity (vx, vy, wz) the odometry published with this stamp carries."""


@dataclass(frozen=True)
class CameraSample:
    stamp_ns: int
    pixels: npt.NDArray[np.uint8]
    """[image_height, image_width, 3] in `encoding`'s channel order."""
    encoding: Literal["bgr8", "rgb8"]


@dataclass
class RobotLikeStreams:
    """Robot-like samples between consecutive observations (see the module docstring)."""

    period_ns: int
    config: RobotLikeConfig = field(default_factory=RobotLikeConfig)

    def __post_init__(self) -> None:
        steps = self.period_ns * self.config.joint_rate_hz / 1e9
        if abs(steps - round(steps)) > 1e-6 or round(steps) < 1:
            raise ConfigError("joint_rate_hz", f"{self.config.joint_rate_hz:g} Hz must give a whole number of "
                                               f"samples per {self.period_ns / 1e9:g} s observation period")
        self._steps = round(steps)
        self._rng = np.random.default_rng(self.config.seed)
        self._camera_period_ns = round(1e9 / self.config.camera_rate_hz)
        self._camera_offset_ns = int(self._rng.integers(0, self._camera_period_ns))
        self._next_camera: int | None = None
        self._last: tuple[int, FloatArray, npt.NDArray[np.uint8]] | None = None
        self._renders: list[tuple[int, npt.NDArray[np.uint8]]] = []
        self._fixed_names = self._shuffled_names() if self.config.joint_order == "fixed" else None

    def _kept(self) -> bool:
        return self.config.drop_probability == 0.0 or bool(self._rng.random() >= self.config.drop_probability)

    def _names(self) -> tuple[str, ...]:
        return self._fixed_names if self._fixed_names is not None else self._shuffled_names()

    def _shuffled_names(self) -> tuple[str, ...]:
        names = [*JOINT_NAMES, *EXTRA_JOINTS]
        self._rng.shuffle(names)
        return tuple(names)

    def _joint_sample(self, stamp_ns: int, joints: FloatArray, twist: FloatArray) -> JointSample:
        names = self._names()
        values = dict(zip(JOINT_NAMES, joints, strict=True))
        extra = dict(zip(EXTRA_JOINTS, self._rng.uniform(-1.0, 1.0, len(EXTRA_JOINTS)), strict=True))
        positions = np.array([values[n] if n in values else extra[n] for n in names], dtype=np.float64)
        return JointSample(stamp_ns, names, positions, np.asarray(twist, dtype=np.float64))

    def _scaled(self, image: npt.NDArray[np.uint8]) -> npt.NDArray[np.uint8]:
        factor = self.config.image_width // image.shape[1]
        big = np.repeat(np.repeat(image, factor, axis=0), factor, axis=1)
        return np.ascontiguousarray(big[:, :, ::-1] if self.config.encoding == "bgr8" else big)

    def add(self, stamp_ns: int, joints: FloatArray, twist: FloatArray,
            image: npt.NDArray[np.uint8]) -> tuple[list[JointSample], list[CameraSample]]:
        """The next observation (stamp, joints [9], twist [3], render [120, 160, 3] rgb8): the joint/odometry and
        camera samples with stamps in (previous observation, this one], in stamp order."""
        joint_samples: list[JointSample] = []
        if self._last is None:
            candidates = [self._joint_sample(stamp_ns, joints, twist)]
            self._next_camera = stamp_ns - self._camera_period_ns + self._camera_offset_ns
        else:
            t0, j0, _ = self._last
            candidates = []
            for i in range(1, self._steps + 1):
                t = t0 + (stamp_ns - t0) * i // self._steps
                at = joints if i == self._steps else j0 + (joints - j0) * (i / self._steps)  # exact at the end
                candidates.append(self._joint_sample(t, at, twist))
        joint_samples = [s for s in candidates if self._kept()]
        self._renders = [*self._renders[-1:], (stamp_ns, image)]
        self._last = (stamp_ns, np.asarray(joints, dtype=np.float64), image)
        cameras: list[CameraSample] = []
        assert self._next_camera is not None
        while self._next_camera <= stamp_ns:
            nominal = self._next_camera
            self._next_camera += self._camera_period_ns
            jitter = round(self._rng.uniform(-1.0, 1.0) * self.config.camera_jitter_s * 1e9)
            stamp = min(nominal + jitter, stamp_ns)
            shown = [img for t, img in self._renders if t <= stamp]
            if not shown or not self._kept():
                continue
            cameras.append(CameraSample(stamp, self._scaled(shown[-1]),
                                        "bgr8" if self.config.encoding == "bgr8" else "rgb8"))
        return joint_samples, cameras
