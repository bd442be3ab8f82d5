"""Motion maths of the HSR-like robot: set-point trajectories (minimum jerk, cruise), routes around the user,
base clearance, grasp widths, the arm's inverse kinematics and head aiming. Pure functions of numbers; the action
scripts that use them are robocap_sim.executive."""

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Protocol

import numpy as np

from robocap_msgs_py.arrays import FloatArray
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_sim.catalog import PLACES, GraspableObject, Place
from robocap_sim.robot import GEOMETRY
from robocap_sim.world import (
    KEEP_OUT_CENTER,
    KEEP_OUT_RADIUS,
    USER_BODY_RADIUS,
    USER_TRAY_CENTER,
    USER_TRAY_SIZE,
    WALL_HALF_SPAN,
)

HEAD_HEIGHT: Final[float] = 0.99
"""Head camera height above the floor at torso lift 0 (m)."""
ROUTE_RADIUS: Final[float] = KEEP_OUT_RADIUS + 0.2
"""Radius of the arc routes take around the user (from KEEP_OUT_CENTER, m)."""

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


def base_is_clear(xy: FloatArray, margin: float = 0.04, places: Sequence[Place] = PLACES) -> bool:
    """Whether the robot base at xy keeps `margin` from furniture (of `places`: the default home's unless told), the
    tray, the user and the walls."""
    r = GEOMETRY.base_radius + margin
    for place in places:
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




def matrix_from_quaternion(q: FloatArray) -> FloatArray:
    """3x3 rotation matrix of a quaternion (x, y, z, w)."""
    x, y, z, w = (float(v) for v in q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_from_matrix(rot: FloatArray) -> tuple[float, float, float, float]:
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
