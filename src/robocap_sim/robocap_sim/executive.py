"""Scripted motion primitives and the five actions of the HSR-like robot.

An action script is a generator of trajectories (set-point vectors over time: base x, y, yaw followed by the 9
joints in JOINT_NAMES order). The simulator tracks each trajectory with the motors while stepping the physics,
and resumes the script afterwards, so every decision (where the object is now, whether the fingers hold it)
uses the state the motion really reached. Grasping and releasing happen between two trajectories through the
robot's fixed-constraint grasp; objects are never teleported during an action.

Each action starts and ends with the arm in a travel pose whose hand camera looks ahead and down (or at the
held object), so the images show where the robot goes and what it carries.
"""

import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Final, Protocol

import numpy as np
import numpy.typing as npt

from robocap_data.domain import ActionKind
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_sim.catalog import OBJECT_BY_NAME, PLACE_BY_NAME, PLACES, GraspableObject
from robocap_sim.config import SimConfig
from robocap_sim.episode import ActionSpec
from robocap_sim.robot import GEOMETRY, J, Robot, finger_angle_for_width
from robocap_sim.world import (
    KEEP_OUT_CENTER,
    KEEP_OUT_RADIUS,
    PLACE_FRAMES,
    USER_BODY_RADIUS,
    USER_TRAY_CENTER,
    USER_TRAY_HEIGHT,
    USER_TRAY_SIZE,
    WALL_HALF_SPAN,
    PlaceFrame,
    World,
    footprint_radius,
    upright_half_height,
)

FloatArray = npt.NDArray[np.float64]

MIN_JERK_PEAK: Final[float] = 1.875
"""Peak speed of a minimum-jerk profile relative to the average speed."""
JOINT_SPEEDS: Final[dict[str, float]] = {
    "torso_lift_joint": 0.2, "arm_lift_joint": 0.4, "arm_flex_joint": 1.0, "arm_roll_joint": 1.2,
    "wrist_flex_joint": 1.4, "wrist_roll_joint": 1.6, "head_pan_joint": 1.5, "head_tilt_joint": 1.5,
    "hand_motor_joint": 1.5,
}
"""Nominal peak joint speeds (m/s or rad/s) at speed factor 1."""
HAND_INDEX: Final[int] = JOINT_NAMES.index("hand_motor_joint")
HOLD_SQUEEZE: Final[float] = 0.03
"""How much further than the object's width the fingers are commanded to close (rad)."""
HEAD_HEIGHT: Final[float] = 0.99
"""Head camera height above the floor at torso lift 0 (m)."""
STRAIGHT_DOWN: Final[float] = math.pi / 2
DIRECT_MOVE_MAX: Final[float] = 0.6
"""Shorter base moves are done holonomically (no turn towards the direction of travel)."""
PALM_CLEARANCE: Final[float] = 0.07
"""Tall objects are grasped at most this far below their top, so the palm stays above them (m)."""
EMPTY_TRAVEL_HAND: Final[float] = 0.75
"""hand_motor_joint while travelling empty: open enough that the fingers frame the camera image."""
TRAVEL_BLEND: Final[float] = 0.8
"""Largest yaw offset (rad) from the direction of travel blended in or out while driving."""
ROUTE_RADIUS: Final[float] = KEEP_OUT_RADIUS + 0.2
"""Radius of the arc routes take around the user (from KEEP_OUT_CENTER, m)."""
TRAY_APPROACH_YAW: Final[float] = math.atan2(-1.0, 1.0) + math.pi
"""The robot faces the user's tray from the south-east."""


# --------------------------------------------------------------------------------------------- trajectories
class Trajectory(Protocol):
    """Set-points over time; the simulator samples it at the control rate."""

    @property
    def duration(self) -> float: ...

    def at(self, t: float) -> FloatArray: ...


def min_jerk(tau: float) -> float:
    """Minimum-jerk progress 0..1 for normalised time tau in [0, 1]."""
    tau = min(max(tau, 0.0), 1.0)
    return tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))


RAMP: Final[float] = 0.25
"""Fraction of a drive spent speeding up (and again slowing down) in the cruise profile."""
CRUISE_PEAK: Final[float] = 1.0 / (1.0 - RAMP)
"""Peak speed of the cruise profile relative to the average speed."""


def cruise(tau: float) -> float:
    """Progress 0..1 of a drive: smooth (cosine) speed-up, constant cruise, smooth slow-down."""
    tau = min(max(tau, 0.0), 1.0)
    r = RAMP
    vmax = CRUISE_PEAK

    def ramp_distance(x: float) -> float:  # distance covered x into a ramp of length r
        return vmax * (x / 2 - r / (2 * math.pi) * math.sin(math.pi * x / r))

    if tau < r:
        return ramp_distance(tau)
    if tau > 1.0 - r:
        return 1.0 - ramp_distance(1.0 - tau)
    return ramp_distance(r) + vmax * (tau - r)


@dataclass(frozen=True, eq=False)
class JointMove:
    """Straight minimum-jerk move of all set-points (base and joints) from start to goal."""

    start: FloatArray
    goal: FloatArray
    duration: float

    def at(self, t: float) -> FloatArray:
        return self.start + (self.goal - self.start) * min_jerk(t / self.duration)


class PathMove:
    """Base drive along a densely sampled path with a cruise arc-length profile, yaw given per sample, joints
    held."""

    def __init__(self, points: FloatArray, yaws: FloatArray, joints: FloatArray, duration: float) -> None:
        self.points, self.yaws, self.joints = points, yaws, joints
        self._seg = np.diff(points, axis=0)
        self._cum = np.concatenate([[0.0], np.cumsum(np.hypot(self._seg[:, 0], self._seg[:, 1]))])
        self.duration = duration

    def at(self, t: float) -> FloatArray:
        cum = self._cum
        s = cruise(t / self.duration) * cum[-1]
        i = int(min(max(np.searchsorted(cum, s, side="right") - 1, 0), len(self._seg) - 1))
        frac = 0.0 if cum[i + 1] <= cum[i] else (s - cum[i]) / (cum[i + 1] - cum[i])
        xy = self.points[i] + frac * self._seg[i]
        yaw = self.yaws[i] + frac * (self.yaws[i + 1] - self.yaws[i])
        return np.concatenate([xy, [yaw], self.joints])


def resample_path(points: FloatArray, spacing: float) -> FloatArray:
    """The polyline resampled at (about) equal arc-length spacing, endpoints kept."""
    seg = np.diff(points, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.hypot(seg[:, 0], seg[:, 1]))])
    n = max(2, math.ceil(cum[-1] / spacing) + 1)
    s = np.linspace(0.0, cum[-1], n)
    return np.stack([np.interp(s, cum, points[:, 0]), np.interp(s, cum, points[:, 1])], axis=1)


# --------------------------------------------------------------------------------------------- geometry helpers
def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def segment_distance(c: FloatArray, a: FloatArray, b: FloatArray) -> float:
    """Distance from point c to segment ab."""
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0.0 else min(max(float((c - a) @ ab) / denom, 0.0), 1.0)
    return float(np.linalg.norm(a + t * ab - c))


def plan_route(start: FloatArray, goal: FloatArray) -> FloatArray:
    """Waypoints [N, 2] from start to goal that keep the base out of the disk around the user and the tray.

    A straight line when it clears the disk, else an arc around the disk's centre just outside it (radius
    ROUTE_RADIUS, closer to the user than to any furniture so the arm never sweeps over a surface), entered
    from the start and left towards the goal, corners cut twice (Chaikin).
    """
    center = np.asarray(KEEP_OUT_CENTER, dtype=np.float64)
    start, goal = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
    if segment_distance(center, start, goal) >= KEEP_OUT_RADIUS + 0.05:
        return np.stack([start, goal])
    r0 = max(float(np.linalg.norm(start - center)), KEEP_OUT_RADIUS + 0.05)
    r1 = max(float(np.linalg.norm(goal - center)), KEEP_OUT_RADIUS + 0.05)
    a0 = math.atan2(start[1] - center[1], start[0] - center[0])
    delta = wrap_angle(math.atan2(goal[1] - center[1], goal[0] - center[0]) - a0)
    n = max(2, math.ceil(abs(delta) / (math.pi / 12)))

    def radius(k: int) -> float:  # leave the start's radius and reach the goal's over one step each
        return ROUTE_RADIUS + (r0 - ROUTE_RADIUS) * max(0.0, 1.0 - k) + (r1 - ROUTE_RADIUS) * max(0.0, k + 1.0 - n)

    arc = [center + radius(k) * np.array([math.cos(a0 + delta * k / n), math.sin(a0 + delta * k / n)])
           for k in range(1, n)]
    points = np.stack([start, *arc, goal])
    for _ in range(2):  # Chaikin corner cutting, endpoints kept
        q = 0.75 * points[:-1] + 0.25 * points[1:]
        r = 0.25 * points[:-1] + 0.75 * points[1:]
        inner = np.stack([q, r], axis=1).reshape(-1, 2)[1:-1]
        points = np.concatenate([points[:1], inner, points[-1:]])
    return points


def rect_distance(xy: FloatArray, center: tuple[float, float], half: tuple[float, float]) -> float:
    """Distance from a point to an axis-aligned rectangle (0 inside)."""
    dx = max(abs(float(xy[0]) - center[0]) - half[0], 0.0)
    dy = max(abs(float(xy[1]) - center[1]) - half[1], 0.0)
    return math.hypot(dx, dy)


def base_is_clear(xy: FloatArray, margin: float = 0.04) -> bool:
    """Whether the robot base at xy keeps `margin` from furniture, the tray, the user and the walls."""
    r = GEOMETRY.base_radius + margin
    for place in PLACES:
        if place.height > 0.0 and rect_distance(xy, place.center_xy,
                                                (place.size_xy[0] / 2, place.size_xy[1] / 2)) < r:
            return False
    half = USER_TRAY_SIZE / 2
    if rect_distance(xy, USER_TRAY_CENTER, (half, half)) < r:
        return False
    if math.hypot(float(xy[0]), float(xy[1])) < USER_BODY_RADIUS + r:
        return False
    return bool(abs(xy[0]) <= WALL_HALF_SPAN - r and abs(xy[1]) <= WALL_HALF_SPAN - r)


def grip_width(obj: GraspableObject, rot: FloatArray, direction: FloatArray) -> float:
    """Extent (m) of an object with rotation rot along a horizontal unit direction (the finger axis)."""
    if obj.shape == "box":
        return 2.0 * float(sum(abs(direction @ rot[:, i]) * obj.dimensions[i] for i in range(3)))
    if obj.shape == "sphere":
        return 2.0 * obj.dimensions[0]
    r, h = obj.dimensions
    c = min(abs(float(direction @ rot[:, 2])), 1.0)
    return 2.0 * (c * h / 2 + r * math.sqrt(1.0 - c * c))


def choose_grip(obj: GraspableObject, rot: FloatArray, heading: float) -> tuple[float, float]:
    """(wrist_roll, width) of a top grasp across the object's narrowest horizontal extent.

    With the hand pointing straight down, the fingers close along world angle heading + pi/2 - wrist_roll.
    """
    best: tuple[float, float, float] | None = None
    for k in range(24):
        roll = -math.pi / 2 + math.pi * k / 24
        phi = heading + math.pi / 2 - roll
        width = grip_width(obj, rot, np.array([math.cos(phi), math.sin(phi), 0.0]))
        cost = width + 0.004 * abs(roll)
        if best is None or cost < best[0]:
            best = (cost, roll, width)
    assert best is not None
    return best[1], best[2]


@dataclass(frozen=True)
class ArmSolution:
    """Arm joints that put the grasp point at a height with a given hand pitch, and where it ends up."""

    lift: float
    arm_flex: float
    wrist_flex: float
    reach: float
    """Grasp point ahead of the base centre (m)."""
    grasp_z: float
    """Grasp point height actually reached (m); differs from the request only at the joint limits."""
    wrist_forward: float
    wrist_z: float


def solve_wrist(wrist_z: float) -> tuple[float, float]:
    """(arm_lift, arm angle from vertical) that put the wrist at a height, arm horizontal when possible."""
    g = GEOMETRY
    lift = wrist_z - g.shoulder_z0
    if 0.0 <= lift <= g.lift_max:
        return lift, math.pi / 2
    lift = min(max(lift, 0.0), g.lift_max)
    c = min(max((wrist_z - g.shoulder_z0 - lift) / g.arm_length, -0.95), 0.95)
    return lift, math.acos(c)


def wrist_flex_for_pitch(arm_angle: float, pitch: float) -> float:
    """wrist_flex_joint giving a hand pitch (rad below horizontal) for an arm angle from vertical, clipped."""
    return min(max(arm_angle - math.pi / 2 - pitch, -1.9), 1.2)


def solve_arm(grasp_z: float, pitch: float) -> ArmSolution:
    """Arm joints for a grasp-point height and hand pitch, with the reach they give."""
    g = GEOMETRY
    lift, a = solve_wrist(grasp_z + g.wrist_to_grasp * math.sin(pitch))
    wrist_flex = wrist_flex_for_pitch(a, pitch)
    actual_pitch = a - math.pi / 2 - wrist_flex
    wrist_forward = g.shoulder_x + g.arm_length * math.sin(a)
    wrist_z = g.shoulder_z0 + lift + g.arm_length * math.cos(a)
    return ArmSolution(lift, -a, wrist_flex, wrist_forward + g.wrist_to_grasp * math.cos(actual_pitch),
                       wrist_z - g.wrist_to_grasp * math.sin(actual_pitch), wrist_forward, wrist_z)


def aim_pitch(sol: ArmSolution, target_forward: float, target_z: float) -> float:
    """Hand pitch (below horizontal) that points the hand camera from the wrist at a target ahead of the base
    (the camera looks GEOMETRY.camera_tilt above the hand axis)."""
    return math.atan2(sol.wrist_z - target_z, max(target_forward - sol.wrist_forward, 0.02)) + GEOMETRY.camera_tilt


def arm_vector(lift: float, arm_flex: float, wrist_flex: float, wrist_roll: float, hand: float,
               head_pan: float = 0.0, head_tilt: float = -0.3) -> FloatArray:
    """The 9 joints in JOINT_NAMES order; the torso follows the arm lift at half, as on the HSR."""
    values = {
        "torso_lift_joint": lift / 2, "arm_lift_joint": lift, "arm_flex_joint": arm_flex, "arm_roll_joint": 0.0,
        "wrist_flex_joint": wrist_flex, "wrist_roll_joint": wrist_roll, "head_pan_joint": head_pan,
        "head_tilt_joint": head_tilt, "hand_motor_joint": hand,
    }
    return np.array([values[n] for n in JOINT_NAMES], dtype=np.float64)


def head_angles(base: FloatArray, torso: float, target: FloatArray) -> tuple[float, float]:
    """(head_pan, head_tilt) looking from a base pose at a world point."""
    dx, dy = float(target[0] - base[0]), float(target[1] - base[1])
    pan = wrap_angle(math.atan2(dy, dx) - float(base[2]))
    tilt = -math.atan2(HEAD_HEIGHT + torso - float(target[2]), max(math.hypot(dx, dy), 0.1))
    return min(max(pan, -1.7), 1.7), min(max(tilt, -1.5), 0.5)


@dataclass
class HoldState:
    """What the robot carries."""

    name: str
    from_place: str | None
    """Place the object was picked from (None if it was put into the hand at setup)."""
    grasp_above_bottom: float
    """Grasp point above the object's lowest point with the hand pointing down (m)."""
    hand: float
    """hand_motor_joint set-point that holds it."""


class Executive:
    """Turns ActionSpecs into trajectories for one robot in one world."""

    def __init__(self, world: World, robot: Robot, config: SimConfig) -> None:
        self.world, self.robot, self.config = world, robot, config
        self.hold: HoldState | None = None
        self.at_place: str | None = None
        """The place the robot stands at after the last action (None: near the user)."""
        self._speed = 1.0
        self._rng = np.random.default_rng(0)
        self._travel_lift, self._travel_pitch = 0.05, 0.6
        self.setpoint = self.home_setpoint()

    # ----------------------------------------------------------------------------------------- poses
    @staticmethod
    def home_base() -> FloatArray:
        """Base pose near the user, facing the tray (where every recorded episode starts)."""
        sol = solve_arm(USER_TRAY_HEIGHT + 0.08, STRAIGHT_DOWN)
        yaw = TRAY_APPROACH_YAW
        return np.array([USER_TRAY_CENTER[0] - sol.reach * math.cos(yaw),
                         USER_TRAY_CENTER[1] - sol.reach * math.sin(yaw), yaw])

    def home_setpoint(self) -> FloatArray:
        """Full set-point of the robot standing at home in the travel pose, hand empty."""
        return np.concatenate([self.home_base(), self.travel_joints()])

    def travel_joints(self, hand: float | None = None) -> FloatArray:
        """Arm folded forward with the hand camera looking ahead and down (or at the held object)."""
        a = 0.35
        if hand is None:
            hand = self.hold.hand if self.hold is not None else EMPTY_TRAVEL_HAND
        return arm_vector(self._travel_lift, -a, wrist_flex_for_pitch(a, self._travel_pitch), 0.0, hand,
                          0.0, -0.35)

    def _joints(self) -> FloatArray:
        return self.setpoint[3:].copy()

    def _base(self) -> FloatArray:
        return self.setpoint[:3].copy()

    # ----------------------------------------------------------------------------------------- primitives
    def _duration(self, delta: FloatArray, minimum: float) -> float:
        """Minimum-jerk duration of a set-point change at the current speed factor."""
        c = self.config
        t = max(math.hypot(delta[0], delta[1]) / c.base_speed, abs(delta[2]) / c.base_turn_speed)
        for i, name in enumerate(JOINT_NAMES):
            t = max(t, abs(delta[3 + i]) / (JOINT_SPEEDS[name] * c.arm_speed_scale))
        return max(MIN_JERK_PEAK * t / self._speed, minimum / self._speed)

    def move(self, joints: FloatArray | None = None, base: FloatArray | None = None,
             minimum: float = 0.6) -> Iterator[Trajectory]:
        """Minimum-jerk move of the joints and/or the base to new set-points."""
        goal = self.setpoint.copy()
        if base is not None:
            goal[:3] = base
            goal[2] = self.setpoint[2] + wrap_angle(float(base[2]) - float(self.setpoint[2]))
        if joints is not None:
            goal[3:] = joints
        traj = JointMove(self.setpoint.copy(), goal, self._duration(goal - self.setpoint, minimum))
        self.setpoint = goal
        yield traj

    def hold_still(self, duration: float) -> Iterator[Trajectory]:
        """Keep the current set-points for a while."""
        yield JointMove(self.setpoint.copy(), self.setpoint.copy(), max(duration, 1e-3))

    def travel(self, goal: FloatArray, start_joints: FloatArray | None = None,
               end_joints: FloatArray | None = None) -> Iterator[Trajectory]:
        """Drive the base to (x, y, yaw) around the user: turn in place towards the route (folding the joints to
        start_joints), follow it facing the direction of travel (blending in and out of it over at most
        TRAVEL_BLEND rad), turn in place into the goal yaw (moving the joints to end_joints). Turning happens
        only at the ends, where the base stands clear of the furniture, so the arm never sweeps over it."""
        start = self._base()
        j1 = self._joints() if start_joints is None else start_joints
        j2 = j1 if end_joints is None else end_joints
        if math.hypot(goal[0] - start[0], goal[1] - start[1]) < DIRECT_MOVE_MAX:
            if start_joints is not None:
                yield from self.move(joints=j1, minimum=0.5)
            yield from self.move(joints=j2, base=goal, minimum=0.8)
            return
        points = resample_path(plan_route(start[:2], goal[:2]), 0.04)
        seg = np.diff(points, axis=0)
        lengths = np.hypot(seg[:, 0], seg[:, 1])
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        total = float(cum[-1])
        heading = np.arctan2(seg[:, 1], seg[:, 0])
        turns = np.array([wrap_angle(float(b - a)) for a, b in itertools.pairwise(heading)])
        tangent = np.unwrap(np.concatenate([[heading[0]], heading[:-1] + turns / 2, [heading[-1]]]))
        if len(tangent) > 3:  # round off the route's corners (moving average over ~0.4 m)
            k = min(11, len(tangent) - (1 - len(tangent) % 2))
            padded = np.concatenate([np.full(k // 2, tangent[0]), tangent, np.full(k // 2, tangent[-1])])
            tangent = np.convolve(padded, np.ones(k) / k, mode="valid")
        d_start = wrap_angle(float(start[2]) - float(tangent[0]))
        d_goal = wrap_angle(float(goal[2]) - float(tangent[-1]))
        d0 = min(max(d_start, -TRAVEL_BLEND), TRAVEL_BLEND)
        d1 = min(max(d_goal, -TRAVEL_BLEND), TRAVEL_BLEND)
        # turn in place (and fold the arm) until the start yaw is within the blend of the route direction
        turned = self._base()
        turned[2] = float(start[2]) - (d_start - d0)
        yield from self.move(joints=j1, base=turned, minimum=0.4)
        tangent = tangent + (float(self.setpoint[2]) - d0 - float(tangent[0]))
        c = self.config
        ratio = c.base_speed / c.base_turn_speed
        b0, b1 = max(0.3, MIN_JERK_PEAK * abs(d0) * ratio), max(0.3, MIN_JERK_PEAK * abs(d1) * ratio)
        if b0 + b1 > total:
            b0, b1 = b0 * total / (b0 + b1), b1 * total / (b0 + b1)
        w0 = np.array([min_jerk(1.0 - s / b0) for s in cum])
        w1 = np.array([min_jerk(1.0 - (total - s) / b1) for s in cum])
        yaws = tangent + d0 * w0 + d1 * w1
        rate = float(np.max(np.abs(np.diff(yaws)) / np.maximum(lengths, 1e-6)))  # rad per metre
        duration = max(CRUISE_PEAK * total * max(1.0 / c.base_speed, rate / c.base_turn_speed) / self._speed, 1.0)
        traj = PathMove(points, yaws, j1.copy(), duration)
        self.setpoint = traj.at(duration)
        yield traj
        # turn in place into the goal yaw while moving the joints to end_joints
        yield from self.move(joints=j2, base=goal, minimum=0.4)

    def to_travel_pose(self, minimum: float = 0.8) -> Iterator[Trajectory]:
        """Fold the arm into the travel pose."""
        yield from self.move(joints=self.travel_joints(), minimum=minimum)

    def _approach_base(self, target: FloatArray, reach: float, yaw: float) -> FloatArray:
        return np.array([target[0] - reach * math.cos(yaw), target[1] - reach * math.sin(yaw), yaw])

    def _clear_yaw(self, target: FloatArray, reach: float, nominal: float, offset: float) -> float:
        """Approach yaw nominal+offset, shrinking the offset until the base (and its retreat) is clear."""
        for scale in (1.0, 0.75, 0.5, 0.25, 0.0):
            yaw = nominal + offset * scale
            base = self._approach_base(target, reach, yaw)
            if base_is_clear(base[:2]) and base_is_clear(self._approach_base(target, reach + 0.35, yaw)[:2]):
                return yaw
        return nominal

    # ----------------------------------------------------------------------------------------- manipulation
    def pick(self, name: str, place: str, approach_offset: float) -> Iterator[Trajectory]:
        """Approach an object on a place, come down on it from above, close the fingers, grasp, lift."""
        obj = OBJECT_BY_NAME[name]
        frame = PLACE_FRAMES[place]
        surface = frame.place.height
        rng = self._rng
        pos, orn = self.world.object_pose(name)
        top = self.world.object_top(name)
        grasp_z = min(max(pos[2], top - PALM_CLEARANCE, surface + 0.032), top - 0.01)
        pre_z = max(grasp_z + 0.12, surface + 0.24) + float(rng.uniform(0.0, 0.03))
        grasp_sol = solve_arm(grasp_z, STRAIGHT_DOWN)
        pre_sol = solve_arm(pre_z, STRAIGHT_DOWN)
        yaw = self._clear_yaw(pos, max(grasp_sol.reach, pre_sol.reach), frame.approach_yaw, approach_offset)
        stage_d = float(rng.uniform(0.3, 0.4))
        pre_base = self._approach_base(pos, pre_sol.reach, yaw)
        grasp_base = self._approach_base(pos, grasp_sol.reach, yaw)
        stage_base = self._approach_base(pos, pre_sol.reach + stage_d, yaw)
        rot = matrix_from_quaternion(orn)
        roll, width = choose_grip(obj, rot, yaw)
        open_hand = min(finger_angle_for_width(width + 0.06), GEOMETRY.finger_open)
        close_hand = finger_angle_for_width(width) - HOLD_SQUEEZE

        # drive there; on the last turn raise the hand, camera aimed at the object
        pan, tilt = head_angles(stage_base, pre_sol.lift / 2, pos)
        pitch = aim_pitch(pre_sol, pre_sol.reach + stage_d, pos[2])
        aim = arm_vector(pre_sol.lift, pre_sol.arm_flex, wrist_flex_for_pitch(-pre_sol.arm_flex, pitch),
                         roll, open_hand, pan, tilt)
        yield from self.travel(stage_base, start_joints=self.travel_joints(), end_joints=aim)
        # drive in while turning the hand down above the object
        pan, tilt = head_angles(pre_base, pre_sol.lift / 2, pos)
        yield from self.move(arm_vector(pre_sol.lift, pre_sol.arm_flex, pre_sol.wrist_flex, roll, open_hand, pan, tilt),
                             base=pre_base, minimum=1.2)
        # come down, close the fingers, grasp
        pan, tilt = head_angles(grasp_base, grasp_sol.lift / 2, pos)
        down = arm_vector(grasp_sol.lift, grasp_sol.arm_flex, grasp_sol.wrist_flex, roll, open_hand, pan, tilt)
        yield from self.move(down, base=grasp_base, minimum=1.0)
        closed = down.copy()
        closed[HAND_INDEX] = close_hand
        yield from self.move(closed, minimum=0.8)
        yield from self.hold_still(0.2)
        body = self.world.object_ids[name]
        hand = close_hand
        if self.robot.try_grasp(obj, body):
            bottom = self.world.object_bottom(name)
            hand = close_hand + HOLD_SQUEEZE - 0.01
            self.hold = HoldState(name, place, float(self.robot.grasp_point()[2]) - bottom, hand)
        # lift it
        lift_z = max(grasp_z + 0.15, surface + 0.24 + (grasp_z - self.world.object_bottom(name)))
        lift_sol = solve_arm(lift_z, STRAIGHT_DOWN)
        lift_base = self._approach_base(pos, lift_sol.reach, yaw)
        up = arm_vector(lift_sol.lift, lift_sol.arm_flex, lift_sol.wrist_flex, roll, hand, pan, tilt)
        yield from self.move(up, base=lift_base, minimum=1.0)

    def place_held(self, target: FloatArray, surface: float, nominal_yaw: float,
                   approach_offset: float) -> Iterator[Trajectory]:
        """Carry the held object above a target xy on a surface, lower it onto it, release, retract."""
        hold = self.hold
        drop = hold.grasp_above_bottom if hold is not None else 0.05
        hand = hold.hand if hold is not None else 0.1
        rng = self._rng
        place_z = surface + drop + 0.012
        pre_z = max(place_z + 0.10, surface + 0.24 + drop)
        place_sol = solve_arm(place_z, STRAIGHT_DOWN)
        pre_sol = solve_arm(pre_z, STRAIGHT_DOWN)
        yaw = self._clear_yaw(target, max(place_sol.reach, pre_sol.reach), nominal_yaw, approach_offset)
        stage_d = float(rng.uniform(0.3, 0.4))
        pre_base = self._approach_base(target, pre_sol.reach, yaw)
        place_base = self._approach_base(target, place_sol.reach, yaw)
        stage_base = self._approach_base(target, pre_sol.reach + stage_d, yaw)
        roll = float(self.setpoint[J["wrist_roll_joint"]])
        tgt3 = np.array([target[0], target[1], surface])

        pan, tilt = head_angles(stage_base, pre_sol.lift / 2, tgt3)
        pitch = aim_pitch(pre_sol, pre_sol.reach + stage_d, surface)
        aim = arm_vector(pre_sol.lift, pre_sol.arm_flex, wrist_flex_for_pitch(-pre_sol.arm_flex, pitch),
                         roll, hand, pan, tilt)
        yield from self.travel(stage_base, start_joints=self.travel_joints(), end_joints=aim)
        pan, tilt = head_angles(pre_base, pre_sol.lift / 2, tgt3)
        yield from self.move(arm_vector(pre_sol.lift, pre_sol.arm_flex, pre_sol.wrist_flex, roll, hand, pan, tilt),
                             base=pre_base, minimum=1.2)
        lowered = arm_vector(place_sol.lift, place_sol.arm_flex, place_sol.wrist_flex, roll, hand, pan, tilt)
        yield from self.move(lowered, base=place_base, minimum=1.0)
        yield from self.hold_still(0.2)
        self.robot.release()
        self.hold = None
        opened = lowered.copy()
        opened[HAND_INDEX] = min(hand + 0.45, GEOMETRY.finger_open)
        yield from self.move(opened, minimum=0.6)
        up_sol = solve_arm(place_z + 0.12, STRAIGHT_DOWN)
        up = arm_vector(up_sol.lift, up_sol.arm_flex, up_sol.wrist_flex, roll, opened[HAND_INDEX], pan, tilt)
        yield from self.move(up, base=self._approach_base(target, up_sol.reach, yaw), minimum=0.8)
        yield from self.move(base=stage_base, minimum=1.0)
        yield from self.to_travel_pose()
        self.robot.restore_collisions()

    def drop_held(self, place: str) -> Iterator[Trajectory]:
        """Back away from the place with the held object, raise it over the floor and let it fall."""
        frame = PLACE_FRAMES[place]
        rng = self._rng
        drop_z = min(max(frame.place.height + 0.3, 0.75), 1.15) + float(rng.uniform(0.0, 0.1))
        sol = solve_arm(drop_z, STRAIGHT_DOWN)
        retreat = self._drop_base(frame, sol.reach, float(rng.uniform(0.0, 0.1)))
        yaw = float(retreat[2])
        hand = self.hold.hand if self.hold is not None else 0.1
        roll = float(self.setpoint[J["wrist_roll_joint"]])
        fwd = np.array([retreat[0] + sol.reach * math.cos(yaw), retreat[1] + sol.reach * math.sin(yaw), 0.0])
        pan, tilt = head_angles(retreat, sol.lift / 2, fwd)
        raised = arm_vector(sol.lift, sol.arm_flex, sol.wrist_flex, roll, hand, pan, tilt)
        yield from self.move(raised, base=retreat, minimum=1.5)
        yield from self.hold_still(float(rng.uniform(0.3, 0.6)))
        self.robot.release()
        self.hold = None
        opened = raised.copy()
        opened[HAND_INDEX] = GEOMETRY.finger_open
        yield from self.move(opened, minimum=0.4)
        yield from self.hold_still(1.2)
        yield from self.to_travel_pose()
        self.robot.restore_collisions()

    def _drop_base(self, frame: PlaceFrame, reach: float, extra: float) -> FloatArray:
        """Base pose, backed away from the place (or sideways if needed), from which the hand `reach` ahead is
        over the floor at least 0.1 m (plus the object's radius, plus `extra`) outside the place's edge."""
        base = self._base()
        yaw = float(base[2])
        heading = np.array([math.cos(yaw), math.sin(yaw)])
        side = np.array(frame.tangent)
        radius = footprint_radius(OBJECT_BY_NAME[self.hold.name]) if self.hold is not None else 0.05
        outside = 0.1 + radius + extra
        for k in range(30):
            for lateral in (0.0, 0.25, -0.25, 0.5, -0.5):
                xy = base[:2] - 0.05 * k * heading + lateral * side
                if frame.to_local(xy + reach * heading)[1] <= -outside and base_is_clear(xy):
                    return np.array([xy[0], xy[1], yaw])
        return base

    # ----------------------------------------------------------------------------------------- setup
    def setup_hold(self, name: str) -> None:
        """Put an object into the gripper of the robot standing in the travel pose (episode setup for put;
        never called during an action)."""
        if self.hold is not None:
            self.robot.release()
            self.robot.restore_collisions()
            self.hold = None
        obj = OBJECT_BY_NAME[name]
        half = upright_half_height(obj)
        top_offset = half  # grasp near the top, as pick() does: grasp point above the centre
        above_center = max(min(top_offset - PALM_CLEARANCE, top_offset - 0.01), 0.0)
        width = 2 * (min(obj.dimensions[0], obj.dimensions[1]) if obj.shape == "box" else obj.dimensions[0])
        hand = finger_angle_for_width(width) - HOLD_SQUEEZE
        self.setpoint[3:] = self.travel_joints(hand=hand + HOLD_SQUEEZE - 0.01)
        self.robot.reset(self.setpoint)
        gp = self.robot.grasp_point()
        _, hrot = self.robot.link_frame(self.robot.hand_link)
        hz, hy = hrot[:, 2], hrot[:, 1]
        oz = -hz
        if obj.shape == "box" and obj.dimensions[1] < obj.dimensions[0]:
            oy = hy
            ox = np.cross(oy, oz)
        else:
            ox = hy
            oy = np.cross(oz, ox)
        rot = np.stack([ox, oy, oz], axis=1)
        quat = _quaternion_from_matrix(rot)
        center = gp + hz * above_center
        self.world.set_object_pose(name, center, quat)
        self.robot.attach(name, self.world.object_ids[name])
        self.hold = HoldState(name, None, above_center + half, hand + HOLD_SQUEEZE - 0.01)

    # ----------------------------------------------------------------------------------------- actions
    def script(self, spec: ActionSpec, rng: np.random.Generator) -> Iterator[Trajectory]:
        """All trajectories of one action (a generator; state is read when it resumes)."""
        self._rng = rng
        self._speed = spec.speed
        self._travel_lift = float(rng.uniform(0.02, 0.1))
        self._travel_pitch = float(rng.uniform(0.55, 0.7))
        kind = spec.kind
        if kind is ActionKind.GO_TO_SEE:
            yield from self._go_to_see(spec)
        elif kind is ActionKind.PUT:
            yield from self._put(spec)
        elif kind is ActionKind.BRING:
            yield from self._bring(spec)
        elif kind is ActionKind.PICK_UP:
            yield from self._pick_up(spec)
        elif kind is ActionKind.DROP:
            yield from self._drop(spec)
        else:  # pragma: no cover - exhaustive
            raise ValueError(f"unknown action kind {kind!r}")

    def _ensure_held(self, spec: ActionSpec) -> Iterator[Trajectory]:
        assert spec.object_name is not None
        if self.hold is None or self.hold.name != spec.object_name:
            yield from self.pick(spec.object_name, spec.place, spec.approach_angle)
            self.at_place = spec.place

    def _bring(self, spec: ActionSpec) -> Iterator[Trajectory]:
        yield from self._ensure_held(spec)
        yield from self.move(base=self._retreat(0.3), minimum=1.0)
        rng = self._rng
        target = np.asarray(USER_TRAY_CENTER) + rng.uniform(-0.03, 0.03, size=2)
        yield from self.place_held(target, USER_TRAY_HEIGHT, TRAY_APPROACH_YAW, float(rng.uniform(-0.1, 0.1)))
        self.at_place = None

    def _pick_up(self, spec: ActionSpec) -> Iterator[Trajectory]:
        yield from self._ensure_held(spec)
        yield from self.move(base=self._retreat(float(self._rng.uniform(0.2, 0.35))), minimum=1.0)
        yield from self.to_travel_pose()
        yield from self.hold_still(float(self._rng.uniform(1.0, 2.0)))
        self.at_place = spec.place

    def _drop(self, spec: ActionSpec) -> Iterator[Trajectory]:
        if self.hold is not None and self.at_place != spec.place:
            frame = PLACE_FRAMES[spec.place]
            sol = solve_arm(frame.place.height + 0.3, STRAIGHT_DOWN)
            u = float(self._rng.uniform(-0.5, 0.5)) * frame.edge_half_length
            spot = np.asarray(frame.to_world(u, 0.1))
            yield from self.travel(self._approach_base(spot, sol.reach, frame.approach_yaw + spec.approach_angle))
        yield from self._ensure_held(spec)
        yield from self.drop_held(spec.place)
        self.at_place = spec.place

    def _put(self, spec: ActionSpec) -> Iterator[Trajectory]:
        assert spec.object_name is not None
        if self.hold is None or self.hold.name != spec.object_name:
            raise RuntimeError(f"put {spec.object_name!r}: the robot must hold it when the action starts")
        obj = OBJECT_BY_NAME[spec.object_name]
        place = PLACE_BY_NAME[spec.place]
        spot = self.world.sample_spot(place.name, obj, self._rng, exclude=obj.name, tries=200)
        frame = PLACE_FRAMES[place.name]
        target = np.asarray(spot if spot is not None else frame.to_world(0.0, 0.12), dtype=np.float64)
        yield from self.place_held(target, place.height, frame.approach_yaw, spec.approach_angle)
        self.at_place = place.name

    def _go_to_see(self, spec: ActionSpec) -> Iterator[Trajectory]:
        frame = PLACE_FRAMES[spec.place]
        surface = frame.place.height
        rng = self._rng
        u = float(rng.uniform(-0.45, 0.45)) * frame.edge_half_length
        target = np.array([*frame.to_world(u, float(rng.uniform(0.1, 0.2))), surface])
        distance = float(rng.uniform(0.85, 0.95))
        yaw = self._clear_yaw(target, distance, frame.approach_yaw, spec.approach_angle)
        base = self._approach_base(target, distance, yaw)
        lift, a = solve_wrist(surface + float(rng.uniform(0.45, 0.55)))
        sol = ArmSolution(lift, -a, 0.0, 0.0, 0.0, GEOMETRY.shoulder_x + GEOMETRY.arm_length * math.sin(a),
                          GEOMETRY.shoulder_z0 + lift + GEOMETRY.arm_length * math.cos(a))
        pitch = aim_pitch(sol, distance, surface)
        pan, tilt = head_angles(base, lift / 2, target)
        look = arm_vector(lift, -a, wrist_flex_for_pitch(a, pitch), 0.0, 0.3, pan, tilt)
        yield from self.travel(base, start_joints=self.travel_joints(), end_joints=look)
        yield from self.hold_still(self.config.look_hold_s + float(rng.uniform(-0.2, 0.4)))
        # look along the place: turn the base a little to one side, then to the other, then back
        sweep = float(rng.uniform(0.15, 0.25)) * (1.0 if rng.uniform() < 0.5 else -1.0)
        for offset in (sweep, -sweep, 0.0):
            turned = base.copy()
            turned[2] = yaw + offset
            yield from self.move(base=turned, minimum=1.2)
        yield from self.to_travel_pose(minimum=1.0)
        self.at_place = spec.place

    def _retreat(self, distance: float) -> FloatArray:
        base = self._base()
        yaw = float(base[2])
        out = np.array([base[0] - distance * math.cos(yaw), base[1] - distance * math.sin(yaw), yaw])
        return out if base_is_clear(out[:2]) else base


def matrix_from_quaternion(q: FloatArray) -> FloatArray:
    """3x3 rotation matrix of a quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _quaternion_from_matrix(rot: FloatArray) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a proper rotation matrix."""
    m = rot
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0:
        s = math.sqrt(trace + 1.0) * 2
        return ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    i = int(np.argmax([m[0, 0], m[1, 1], m[2, 2]]))
    if i == 0:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        return (0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s, (m[2, 1] - m[1, 2]) / s)
    if i == 1:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        return ((m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s, (m[0, 2] - m[2, 0]) / s)
    s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
    return ((m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s, (m[1, 0] - m[0, 1]) / s)

