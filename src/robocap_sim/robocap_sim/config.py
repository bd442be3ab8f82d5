"""Configuration of the pybullet home simulator (one frozen, validated dataclass)."""

import math
from dataclasses import dataclass

from robocap_data.domain import ACTION_KINDS, ActionKind
from robocap_msgs_py.frame_layout import IMAGE_HEIGHT, IMAGE_WIDTH, OBSERVATION_PERIOD_S


def _check_range(field: str, value: float, low: float, high: float, *, low_open: bool = False) -> None:
    ok = (value > low if low_open else value >= low) and value <= high and math.isfinite(value)
    if not ok:
        bracket = "(" if low_open else "["
        raise ValueError(f"SimConfig.{field}={value!r}: must be in {bracket}{low}, {high}]")


@dataclass(frozen=True)
class SimConfig:
    """Parameters of HomeSimulator; defaults follow the paper (0.3 s observations, 160x120 images)."""

    period_s: float = OBSERVATION_PERIOD_S
    """Observation period (s) of simulated time."""
    physics_hz: int = 240
    """Physics steps per simulated second; period_s * physics_hz must be a whole number."""
    control_substeps: int = 4
    """Physics steps between two updates of the joint/base set-points (4 -> 60 Hz control at 240 Hz)."""
    solver_iterations: int = 30
    """Constraint-solver iterations per physics step (pybullet numSolverIterations)."""
    image_width: int = IMAGE_WIDTH
    image_height: int = IMAGE_HEIGHT
    camera_fov_deg: float = 65.0
    """Vertical field of view of the arm-tip (hand) camera."""
    action_mix: tuple[float, float, float, float, float] = (1.0, 1.0, 1.0, 1.0, 1.0)
    """Relative weights of the five actions, in ACTION_KINDS order (bring, put, pick_up, drop, go_to_see)."""
    speed_range: tuple[float, float] = (0.7, 1.3)
    """Range of the per-action speed factor (multiplies nominal base and arm speeds)."""
    approach_angle_max: float = 0.3
    """Largest offset (rad) of the approach direction around the nominal one."""
    idle_between_actions_s: float = 4.0
    """How long the robot holds still between two actions in endless use (ROS node, continuous streams). Longer
    than the segmenter's hold_time_s (3 s), so that stillness alone (no boundary hints) separates actions."""
    base_speed: float = 0.55
    """Nominal peak base speed (m/s) at speed factor 1."""
    base_turn_speed: float = 1.4
    """Nominal peak base turn rate (rad/s) at speed factor 1."""
    arm_speed_scale: float = 1.0
    """Multiplier of the nominal arm joint speeds."""
    look_hold_s: float = 2.0
    """How long go_to_see keeps the camera on the place (s)."""
    settle_s: float = 0.5
    """Physics settling time after building the world, before the clock starts (s, not observed)."""
    walls: bool = True
    """Build low walls around the home (background for the camera)."""

    def __post_init__(self) -> None:
        _check_range("period_s", self.period_s, 0.0, 10.0, low_open=True)
        if not isinstance(self.physics_hz, int) or not 30 <= self.physics_hz <= 2000:
            raise ValueError(f"SimConfig.physics_hz={self.physics_hz!r}: must be an int in [30, 2000]")
        steps = self.period_s * self.physics_hz
        if abs(steps - round(steps)) > 1e-6:
            raise ValueError(
                f"SimConfig.period_s*physics_hz={steps!r}: must be a whole number of physics steps per period"
            )
        if not isinstance(self.control_substeps, int) or not 1 <= self.control_substeps <= round(steps):
            raise ValueError(
                f"SimConfig.control_substeps={self.control_substeps!r}: must be an int in [1, {round(steps)}]"
            )
        if not isinstance(self.solver_iterations, int) or not 1 <= self.solver_iterations <= 500:
            raise ValueError(f"SimConfig.solver_iterations={self.solver_iterations!r}: must be an int in [1, 500]")
        for name in ("image_width", "image_height"):
            value = getattr(self, name)
            if not isinstance(value, int) or not 8 <= value <= 4096:
                raise ValueError(f"SimConfig.{name}={value!r}: must be an int in [8, 4096]")
        _check_range("camera_fov_deg", self.camera_fov_deg, 10.0, 150.0)
        if len(self.action_mix) != len(ACTION_KINDS):
            raise ValueError(
                f"SimConfig.action_mix={self.action_mix!r}: must have {len(ACTION_KINDS)} weights "
                f"({', '.join(k.value for k in ACTION_KINDS)})"
            )
        for kind, weight in zip(ACTION_KINDS, self.action_mix, strict=True):
            if not (math.isfinite(weight) and weight >= 0.0):
                raise ValueError(f"SimConfig.action_mix[{kind.value}]={weight!r}: must be finite and >= 0")
        if sum(self.action_mix) <= 0.0:
            raise ValueError(f"SimConfig.action_mix={self.action_mix!r}: at least one weight must be > 0")
        if len(self.speed_range) != 2:
            raise ValueError(f"SimConfig.speed_range={self.speed_range!r}: must be (low, high)")
        low, high = self.speed_range
        _check_range("speed_range[0]", low, 0.2, 3.0)
        _check_range("speed_range[1]", high, low, 3.0)
        _check_range("approach_angle_max", self.approach_angle_max, 0.0, 0.5)
        _check_range("idle_between_actions_s", self.idle_between_actions_s, 0.0, 600.0)
        _check_range("base_speed", self.base_speed, 0.05, 2.0)
        _check_range("base_turn_speed", self.base_turn_speed, 0.1, 5.0)
        _check_range("arm_speed_scale", self.arm_speed_scale, 0.1, 5.0)
        _check_range("look_hold_s", self.look_hold_s, 0.0, 30.0)
        _check_range("settle_s", self.settle_s, 0.0, 10.0)

    @property
    def steps_per_period(self) -> int:
        """Physics steps per observation period."""
        return round(self.period_s * self.physics_hz)

    @property
    def time_step(self) -> float:
        """Physics time step (s)."""
        return 1.0 / self.physics_hz

    def mix_weight(self, kind: ActionKind) -> float:
        """Weight of one action kind in action_mix."""
        return self.action_mix[ACTION_KINDS.index(kind)]
