"""The five actions of the HSR-like robot, scripted (the motion maths they use: robocap_sim.motion).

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
from typing import Final

import numpy as np

from robocap_data.domain import ActionKind
from robocap_msgs_py.arrays import FloatArray
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_sim.config import SimConfig
from robocap_sim.episode import ActionSpec
from robocap_sim.motion import (
    CRUISE_PEAK,
    ArmSolution,
    JointMove,
    PathMove,
    Trajectory,
    aim_pitch,
    arm_vector,
    base_is_clear,
    choose_grip,
    head_angles,
    matrix_from_quaternion,
    min_jerk,
    plan_route,
    quaternion_from_matrix,
    resample_path,
    solve_arm,
    solve_wrist,
    wrap_angle,
    wrist_flex_for_pitch,
)
from robocap_sim.robot import GEOMETRY, J, Robot, finger_angle_for_width
from robocap_sim.world import (
    USER_TRAY_CENTER,
    USER_TRAY_HEIGHT,
    PlaceFrame,
    World,
    footprint_radius,
    upright_half_height,
)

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
STRAIGHT_DOWN: Final[float] = math.pi / 2
DIRECT_MOVE_MAX: Final[float] = 0.6
"""Shorter base moves are done holonomically (no turn towards the direction of travel)."""
PALM_CLEARANCE: Final[float] = 0.07
"""Tall objects are grasped at most this far below their top, so the palm stays above them (m)."""
EMPTY_TRAVEL_HAND: Final[float] = 0.75
"""hand_motor_joint while travelling empty: open enough that the fingers frame the camera image."""
TRAVEL_BLEND: Final[float] = 0.8
"""Largest yaw offset (rad) from the direction of travel blended in or out while driving."""
TRAY_APPROACH_YAW: Final[float] = math.atan2(-1.0, 1.0) + math.pi
"""The robot faces the user's tray from the south-east."""


# --------------------------------------------------------------------------------------------- trajectories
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

    def _clear(self, xy: FloatArray) -> bool:
        """Whether the base at xy stands clear of this home's furniture, the tray, the user and the walls."""
        return base_is_clear(xy, places=self.world.home.places)

    def _approach_base(self, target: FloatArray, reach: float, yaw: float) -> FloatArray:
        return np.array([target[0] - reach * math.cos(yaw), target[1] - reach * math.sin(yaw), yaw])

    def _clear_yaw(self, target: FloatArray, reach: float, nominal: float, offset: float) -> float:
        """Approach yaw nominal+offset, shrinking the offset until the base (and its retreat) is clear."""
        for scale in (1.0, 0.75, 0.5, 0.25, 0.0):
            yaw = nominal + offset * scale
            base = self._approach_base(target, reach, yaw)
            if self._clear(base[:2]) and self._clear(self._approach_base(target, reach + 0.35, yaw)[:2]):
                return yaw
        return nominal

    # ----------------------------------------------------------------------------------------- manipulation
    def pick(self, name: str, place: str, approach_offset: float) -> Iterator[Trajectory]:
        """Approach an object on a place, come down on it from above, close the fingers, grasp, lift."""
        obj = self.world.home.object_by_name[name]
        frame = self.world.place_frames[place]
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
        frame = self.world.place_frames[place]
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
        radius = footprint_radius(self.world.home.object_by_name[self.hold.name]) if self.hold is not None else 0.05
        outside = 0.1 + radius + extra
        for k in range(30):
            for lateral in (0.0, 0.25, -0.25, 0.5, -0.5):
                xy = base[:2] - 0.05 * k * heading + lateral * side
                if frame.to_local(xy + reach * heading)[1] <= -outside and self._clear(xy):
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
        obj = self.world.home.object_by_name[name]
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
        quat = quaternion_from_matrix(rot)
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
            frame = self.world.place_frames[spec.place]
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
        obj = self.world.home.object_by_name[spec.object_name]
        place = self.world.home.place_by_name[spec.place]
        spot = self.world.sample_spot(place.name, obj, self._rng, exclude=obj.name, tries=200)
        frame = self.world.place_frames[place.name]
        target = np.asarray(spot if spot is not None else frame.to_world(0.0, 0.12), dtype=np.float64)
        yield from self.place_held(target, place.height, frame.approach_yaw, spec.approach_angle)
        self.at_place = place.name

    def _go_to_see(self, spec: ActionSpec) -> Iterator[Trajectory]:
        frame = self.world.place_frames[spec.place]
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
        return out if self._clear(out[:2]) else base
