"""The HSR-like robot in a pybullet client: joint control, joint/twist read-out, hand camera, grasping.

The base is driven through the virtual joints odom_x, odom_y (world-frame prismatic) and odom_t (yaw) of the
URDF; everything moves by motor control with the physics stepping, nothing of the robot is teleported except
in reset() (episode setup).
"""

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import numpy.typing as npt
from pybullet_utils import bullet_client

from robocap_msgs_py.arrays import FloatArray
from robocap_msgs_py.frame_layout import JOINT_NAMES
from robocap_sim.catalog import GraspableObject

URDF_PATH: Final[Path] = Path(__file__).resolve().parent / "urdf" / "hsr_like.urdf"
BASE_JOINT_NAMES: Final[tuple[str, ...]] = ("odom_x", "odom_y", "odom_t")
MIRROR_FINGER_JOINT: Final[str] = "hand_r_finger_joint"
"""Right finger joint; the code drives it with the hand_motor_joint set-point (not one of the 9 joints)."""
HAND_LINK: Final[str] = "wrist_roll_link"
CAMERA_LINK: Final[str] = "hand_camera_frame"
FINGER_LINKS: Final[tuple[str, str]] = ("hand_l_finger_link", "hand_r_finger_link")
COMMAND_SIZE: Final[int] = len(BASE_JOINT_NAMES) + len(JOINT_NAMES)
"""A full set-point vector: base (x, y, yaw) followed by the 9 joints in JOINT_NAMES order."""
J: Final[dict[str, int]] = {name: 3 + i for i, name in enumerate(JOINT_NAMES)}
"""Index of each named joint in a set-point vector."""


@dataclass(frozen=True)
class Geometry:
    """Dimensions of hsr_like.urdf the planner needs (m); keep in sync with the URDF."""

    base_radius: float = 0.215
    shoulder_x: float = 0.15
    """arm_flex_joint ahead of the base centre."""
    shoulder_z0: float = 0.40
    """arm_flex_joint height at arm_lift_joint = 0."""
    lift_max: float = 0.69
    arm_length: float = 0.40
    """arm_flex_joint to wrist_flex_joint."""
    wrist_to_camera: float = 0.094
    """wrist_flex_joint to hand_camera_frame along the hand axis."""
    camera_tilt: float = 0.45
    """The camera looks this much (rad) above the hand axis, towards the hand's -x (image up)."""
    hand_to_grasp: float = 0.155
    """wrist_roll_link frame to the grasp point between the fingers, along the hand axis."""
    wrist_roll_offset: float = 0.03
    """wrist_flex_joint to the wrist_roll_link frame along the hand axis."""
    finger_pivot_z: float = 0.07
    """Finger pivots ahead of the wrist_roll_link frame."""
    finger_pivot_y: float = 0.03
    finger_half_thickness: float = 0.006
    finger_open: float = 1.2
    """hand_motor_joint when the hand is wide open."""
    finger_closed: float = -0.25
    """hand_motor_joint when the hand is closed on nothing."""

    @property
    def wrist_to_grasp(self) -> float:
        """wrist_flex_joint to the grasp point along the hand axis."""
        return self.wrist_roll_offset + self.hand_to_grasp


GEOMETRY: Final[Geometry] = Geometry()


def finger_angle_for_width(width: float, geometry: Geometry = GEOMETRY) -> float:
    """hand_motor_joint at which the finger inner faces are `width` apart at the grasp point."""
    s = geometry.hand_to_grasp - geometry.finger_pivot_z  # grasp point along the finger
    half = width / 2
    # solve pivot_y + s sin(t) - half_thickness cos(t) = half by bisection (monotonic on the range)
    lo, hi = geometry.finger_closed, geometry.finger_open
    for _ in range(40):
        mid = (lo + hi) / 2
        if geometry.finger_pivot_y + s * math.sin(mid) - geometry.finger_half_thickness * math.cos(mid) < half:
            lo = mid
        else:
            hi = mid
    return (lo + hi) / 2


def object_signed_distance(obj: GraspableObject, point_local: FloatArray) -> float:
    """Signed distance (m, negative inside) from a point in the object's frame to the object's surface."""
    x, y, z = (abs(float(v)) for v in point_local)
    if obj.shape == "box":
        q = np.array([x, y, z]) - np.asarray(obj.dimensions, dtype=np.float64)
        return float(np.linalg.norm(np.maximum(q, 0.0)) + min(float(q.max()), 0.0))
    if obj.shape == "sphere":
        return math.sqrt(x * x + y * y + z * z) - obj.dimensions[0]
    r, h = obj.dimensions
    dr, dz = math.hypot(x, y) - r, z - h / 2
    return math.hypot(max(dr, 0.0), max(dz, 0.0)) + min(max(dr, dz), 0.0)


# nominal motor force/torque limits and position gains per joint name
_FORCES: Final[dict[str, float]] = {
    "odom_x": 4000.0, "odom_y": 4000.0, "odom_t": 1500.0,
    "torso_lift_joint": 800.0, "arm_lift_joint": 1500.0, "arm_flex_joint": 400.0, "arm_roll_joint": 150.0,
    "wrist_flex_joint": 150.0, "wrist_roll_joint": 150.0, "head_pan_joint": 30.0, "head_tilt_joint": 30.0,
    "hand_motor_joint": 8.0, MIRROR_FINGER_JOINT: 8.0,
}


class Robot:
    """The robot body in one client, with set-point control and sensing."""

    def __init__(self, client: bullet_client.BulletClient, *, image_width: int, image_height: int,
                 camera_fov_deg: float) -> None:
        self._p = client
        self.body = int(client.loadURDF(str(URDF_PATH), basePosition=(0.0, 0.0, 0.0), useFixedBase=True))
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        for i in range(client.getNumJoints(self.body)):
            info = client.getJointInfo(self.body, i)
            self.joint_index[info[1].decode()] = i
            self.link_index[info[12].decode()] = i
        missing = [n for n in (*BASE_JOINT_NAMES, *JOINT_NAMES, MIRROR_FINGER_JOINT) if n not in self.joint_index]
        if missing:
            raise ValueError(f"{URDF_PATH}: joints {missing} missing")
        self._control_names = (*BASE_JOINT_NAMES, *JOINT_NAMES, MIRROR_FINGER_JOINT)
        self._control_idx = [self.joint_index[n] for n in self._control_names]
        self._forces = [_FORCES[n] for n in self._control_names]
        self._kp = [0.3] * len(self._control_names)
        self._kd = [1.0] * len(self._control_names)
        self._joint_idx = [self.joint_index[n] for n in JOINT_NAMES]
        self._base_idx = [self.joint_index[n] for n in BASE_JOINT_NAMES]
        self.hand_link = self.link_index[HAND_LINK]
        self.camera_link = self.link_index[CAMERA_LINK]
        self.finger_links = tuple(self.link_index[n] for n in FINGER_LINKS)
        self.image_width, self.image_height = image_width, image_height
        self._projection = client.computeProjectionMatrixFOV(
            fov=camera_fov_deg, aspect=image_width / image_height, nearVal=0.01, farVal=8.0)
        self.held: str | None = None
        self._held_body = -1
        self._constraint = -1
        self._no_collide_body = -1
        for idx in range(client.getNumJoints(self.body)):
            client.changeDynamics(self.body, idx, lateralFriction=1.0)

    # ----------------------------------------------------------------------------------------- control
    def reset(self, command: FloatArray) -> None:
        """Teleport base and joints to a set-point vector at rest (setup only) and hold it."""
        for name, value in zip((*BASE_JOINT_NAMES, *JOINT_NAMES), command, strict=True):
            self._p.resetJointState(self.body, self.joint_index[name], float(value), 0.0)
        self._p.resetJointState(self.body, self.joint_index[MIRROR_FINGER_JOINT], float(command[J["hand_motor_joint"]]),
                                0.0)
        self.command(command, np.zeros(COMMAND_SIZE))

    def command(self, position: FloatArray, velocity: FloatArray) -> None:
        """Send a set-point (base x, y, yaw + 9 joints) and its feed-forward velocity to the motors."""
        hand = J["hand_motor_joint"]
        targets = [float(v) for v in position] + [float(position[hand])]
        velocities = [float(v) for v in velocity] + [float(velocity[hand])]
        self._p.setJointMotorControlArray(
            self.body, self._control_idx, self._p.POSITION_CONTROL, targetPositions=targets,
            targetVelocities=velocities, forces=self._forces, positionGains=self._kp, velocityGains=self._kd)

    # ----------------------------------------------------------------------------------------- sensing
    def joint_positions(self) -> FloatArray:
        """The 9 joint positions in JOINT_NAMES order (rad or m)."""
        states = self._p.getJointStates(self.body, self._joint_idx)
        return np.array([s[0] for s in states], dtype=np.float64)

    def base_pose(self) -> FloatArray:
        """Base (x, y, yaw) in the world frame."""
        states = self._p.getJointStates(self.body, self._base_idx)
        return np.array([s[0] for s in states], dtype=np.float64)

    def base_twist(self) -> FloatArray:
        """Observed base velocity (vx, vy, wz) in the base frame."""
        states = self._p.getJointStates(self.body, self._base_idx)
        yaw = states[2][0]
        vx, vy, wz = (s[1] for s in states)
        c, s = math.cos(yaw), math.sin(yaw)
        return np.array([c * vx + s * vy, -s * vx + c * vy, wz], dtype=np.float64)

    def link_frame(self, link: int) -> tuple[FloatArray, FloatArray]:
        """World position and 3x3 rotation of a link's URDF frame."""
        state = self._p.getLinkState(self.body, link, computeForwardKinematics=1)
        rot = np.asarray(self._p.getMatrixFromQuaternion(state[5]), dtype=np.float64).reshape(3, 3)
        return np.asarray(state[4], dtype=np.float64), rot

    def grasp_point(self) -> FloatArray:
        """World position of the point between the fingertips where grasped objects sit."""
        pos, rot = self.link_frame(self.hand_link)
        return pos + rot[:, 2] * GEOMETRY.hand_to_grasp

    # ----------------------------------------------------------------------------------------- camera
    def camera_view_matrix(self) -> tuple[float, ...]:
        """View matrix of the hand camera: at hand_camera_frame, looking along its +z (out of the hand,
        tilted by GEOMETRY.camera_tilt), image up = the frame's -x."""
        pos, rot = self.link_frame(self.camera_link)
        forward, up = rot[:, 2], -rot[:, 0]
        return tuple(self._p.computeViewMatrix(cameraEyePosition=pos.tolist(),
                                               cameraTargetPosition=(pos + forward).tolist(),
                                               cameraUpVector=up.tolist()))

    @property
    def projection_matrix(self) -> tuple[float, ...]:
        return tuple(self._projection)

    def _render(self, width: int, height: int, view: tuple[float, ...], projection: tuple[float, ...],
                with_mask: bool) -> tuple[npt.NDArray[np.uint8], npt.NDArray[np.int32] | None]:
        flags = 0 if with_mask else self._p.ER_NO_SEGMENTATION_MASK
        _, _, rgba, _, seg = self._p.getCameraImage(
            width, height, viewMatrix=view, projectionMatrix=projection, renderer=self._p.ER_TINY_RENDERER,
            shadow=0, lightDirection=(0.4, 0.3, 1.0), flags=flags)
        image = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)[:, :, :3].copy()
        mask = np.asarray(seg, dtype=np.int32).reshape(height, width) if with_mask else None
        return image, mask

    def camera_image(self) -> npt.NDArray[np.uint8]:
        """RGB image [H, W, 3] of the arm-tip camera."""
        image, _ = self._render(self.image_width, self.image_height, self.camera_view_matrix(),
                                self.projection_matrix, with_mask=False)
        return image

    def camera_segmentation(self) -> npt.NDArray[np.int32]:
        """Body-id mask [H, W] of the arm-tip camera (-1 where nothing is hit); for tests and checks."""
        _, mask = self._render(self.image_width, self.image_height, self.camera_view_matrix(),
                               self.projection_matrix, with_mask=True)
        assert mask is not None
        return mask

    def render_third_person(self, width: int, height: int,
                            avoid_xy: tuple[float, float] = (0.0, 0.0),
                            room_half: float = 3.0) -> npt.NDArray[np.uint8]:
        """RGB image [height, width, 3] from a camera beside and behind the robot looking at its hand: of the
        two sides, the one inside the room (|x|, |y| <= room_half) farther from avoid_xy (the user)."""
        x, y, yaw = self.base_pose()
        hand, _ = self.link_frame(self.camera_link)
        target = np.array([(x + 2 * hand[0]) / 3, (y + 2 * hand[1]) / 3, 0.6])
        best: tuple[float, npt.NDArray[np.float64]] | None = None
        for side in (1.0, -1.0):
            view_yaw = yaw + side * math.radians(125.0)
            eye = np.array([target[0] + 2.1 * math.cos(view_yaw), target[1] + 2.1 * math.sin(view_yaw), 1.7])
            eye[:2] = np.clip(eye[:2], -room_half, room_half)
            score = math.hypot(eye[0] - avoid_xy[0], eye[1] - avoid_xy[1])
            if best is None or score > best[0]:
                best = (score, eye)
        assert best is not None
        view = tuple(self._p.computeViewMatrix(best[1].tolist(), target.tolist(), [0.0, 0.0, 1.0]))
        projection = tuple(self._p.computeProjectionMatrixFOV(fov=60.0, aspect=width / height, nearVal=0.05,
                                                              farVal=20.0))
        image, _ = self._render(width, height, view, projection, with_mask=False)
        return image

    # ----------------------------------------------------------------------------------------- grasping
    def object_in_gripper(self, obj: GraspableObject, body: int, tolerance: float = 0.015) -> bool:
        """Whether the grasp point lies inside the object (within tolerance) and both fingers touch it."""
        grasp = self.grasp_point()
        pos, orn = self._p.getBasePositionAndOrientation(body)
        rot = np.asarray(self._p.getMatrixFromQuaternion(orn), dtype=np.float64).reshape(3, 3)
        if object_signed_distance(obj, rot.T @ (grasp - np.asarray(pos))) > tolerance:
            return False
        for link in self.finger_links:
            if not self._p.getClosestPoints(self.body, body, 0.012, linkIndexA=link, linkIndexB=-1):
                return False
        return True

    def attach(self, name: str, body: int) -> None:
        """Hold an object rigidly in the hand from its current relative pose (fixed constraint)."""
        if self.held is not None:
            raise RuntimeError(f"robot already holds {self.held!r}; cannot also attach {name!r}")
        p = self._p
        hand = p.getLinkState(self.body, self.hand_link, computeForwardKinematics=1)
        obj_pos, obj_orn = p.getBasePositionAndOrientation(body)
        inv_pos, inv_orn = p.invertTransform(hand[0], hand[1])
        rel_pos, rel_orn = p.multiplyTransforms(inv_pos, inv_orn, obj_pos, obj_orn)
        self.set_object_collisions(body, enabled=False)
        p.changeDynamics(body, -1, activationState=p.ACTIVATION_STATE_WAKE_UP)
        self._constraint = int(p.createConstraint(
            self.body, self.hand_link, body, -1, p.JOINT_FIXED, jointAxis=(0, 0, 0), parentFramePosition=rel_pos,
            childFramePosition=(0, 0, 0), parentFrameOrientation=rel_orn, childFrameOrientation=(0, 0, 0, 1)))
        p.changeConstraint(self._constraint, maxForce=300.0)
        self.held, self._held_body = name, body

    def try_grasp(self, obj: GraspableObject, body: int) -> bool:
        """Attach the object if the closed fingers really hold it; returns whether it was grasped."""
        if self.held is None and self.object_in_gripper(obj, body):
            self.attach(obj.name, body)
            return True
        return False

    def release(self) -> str | None:
        """Remove the grasp constraint; returns the released object's name (collisions stay off until
        restore_collisions(), so the opening fingers do not kick it)."""
        name = self.held
        if self._constraint >= 0:
            self._p.removeConstraint(self._constraint)
            self._p.changeDynamics(self._held_body, -1, activationState=self._p.ACTIVATION_STATE_WAKE_UP)
        self._constraint, self.held, self._held_body = -1, None, -1
        return name

    def set_object_collisions(self, body: int, *, enabled: bool) -> None:
        """Enable or disable collisions between the robot and one object."""
        for link in range(-1, self._p.getNumJoints(self.body)):
            self._p.setCollisionFilterPair(self.body, body, link, -1, 1 if enabled else 0)
        self._no_collide_body = -1 if enabled else body

    def restore_collisions(self) -> None:
        """Re-enable collisions with a released object (once the hand has moved away from it)."""
        if self._no_collide_body >= 0 and self._no_collide_body != self._held_body:
            self.set_object_collisions(self._no_collide_body, enabled=True)
