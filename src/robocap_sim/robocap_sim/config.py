"""Configuration of the pybullet home simulator (one frozen, validated dataclass)."""

from dataclasses import dataclass

from robocap_data.domain import ACTION_KINDS, ActionKind
from robocap_msgs_py.config import ConfigError, fmt, setting, validate
from robocap_msgs_py.frame_layout import IMAGE_HEIGHT, IMAGE_WIDTH, OBSERVATION_PERIOD_S


@dataclass(frozen=True)
class SimConfig:
    """Parameters of HomeSimulator; defaults follow the paper (0.3 s observations, 160x120 images). The ROS node
    exposes period_s, action_mix, idle_between_actions_s and layout_seed as parameters (ros=True); the rest is for
    offline use."""

    period_s: float = setting(OBSERVATION_PERIOD_S, "Observation period in simulated seconds (paper: 0.3)", unit="s",
                              range=(0.0, 10.0), open=(True, False))
    physics_hz: int = setting(240, "Physics steps per simulated second; period_s * physics_hz must be whole",
                              range=(30, 2000), ros=False)
    control_substeps: int = setting(4, "Physics steps between two updates of the joint and base set-points (4: 60 "
                                       "Hz control at 240 Hz), at most the steps of one period", range=(1, 2000),
                                    ros=False)
    solver_iterations: int = setting(30, "Constraint-solver iterations per physics step (pybullet "
                                         "numSolverIterations)", range=(1, 500), ros=False)
    image_width: int = setting(IMAGE_WIDTH, "Hand camera image width", unit="px", range=(8, 4096), ros=False)
    image_height: int = setting(IMAGE_HEIGHT, "Hand camera image height", unit="px", range=(8, 4096), ros=False)
    camera_fov_deg: float = setting(65.0, "Vertical field of view of the arm-tip (hand) camera", unit="deg",
                                    range=(10.0, 150.0), ros=False)
    action_mix: tuple[float, float, float, float, float] = setting(
        (1.0, 1.0, 1.0, 1.0, 1.0), "Relative weights of bring, put, pick_up, drop, go_to_see (one at least > 0)",
        range=(0.0, None))
    speed_range: tuple[float, float] = setting((0.7, 1.3), "Range (low, high) of the per-action speed factor that "
                                                           "multiplies nominal base and arm speeds",
                                               range=(0.2, 3.0), ros=False)
    approach_angle_max: float = setting(0.3, "Largest offset of the approach direction around the nominal one",
                                        unit="rad", range=(0.0, 0.5), ros=False)
    idle_between_actions_s: float = setting(
        4.0, "Simulated seconds the robot holds still between two actions in endless use; longer than the "
             "segmenter's hold_time_s (3 s), so that stillness alone separates actions", unit="s",
        range=(0.0, 600.0), live=True)
    base_speed: float = setting(0.55, "Nominal peak base speed at speed factor 1", unit="m/s", range=(0.05, 2.0),
                                ros=False)
    base_turn_speed: float = setting(1.4, "Nominal peak base turn rate at speed factor 1", unit="rad/s",
                                     range=(0.1, 5.0), ros=False)
    arm_speed_scale: float = setting(1.0, "Multiplier of the nominal arm joint speeds", range=(0.1, 5.0), ros=False)
    look_hold_s: float = setting(2.0, "How long go_to_see keeps the camera on the place", unit="s",
                                 range=(0.0, 30.0), ros=False)
    settle_s: float = setting(0.5, "Physics settling time after building the world, before the clock starts (not "
                                   "observed)", unit="s", range=(0.0, 10.0), ros=False)
    walls: bool = setting(True, "Build low walls around the home (background for the camera)", ros=False)
    layout_seed: int = setting(-1, "Home layout: -1 the default home of the paper; a seed >= 0 a drawn variant "
                                   "(furniture moved and resized, objects in other shades, sizes and textures; "
                                   "robocap_sim.catalog.home_layout)", range=(-1, 2**31 - 1))

    def __post_init__(self) -> None:
        validate(self)
        steps = self.period_s * self.physics_hz
        if abs(steps - round(steps)) > 1e-6:
            raise ConfigError("physics_hz", f"period_s*physics_hz = {steps!r} must be a whole number of physics steps "
                                            f"per period (period_s {fmt(self.period_s)})")
        if self.control_substeps > round(steps):
            raise ConfigError("control_substeps", f"must be at most the {round(steps)} physics steps of a period, "
                                                  f"got {self.control_substeps}")
        if sum(self.action_mix) <= 0.0:
            raise ConfigError("action_mix", f"at least one weight must be > 0 "
                                            f"({', '.join(k.value for k in ACTION_KINDS)}), got {fmt(self.action_mix)}")
        low, high = self.speed_range
        if high < low:
            raise ConfigError("speed_range[1]", f"must be >= speed_range[0] ({fmt(low)}), got {fmt(high)}")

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
