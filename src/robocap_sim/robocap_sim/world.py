"""The simulated home in one pybullet client: floor, walls, the catalog's places, the user, the 8 objects.

Objects rest in a *reachable band* of each place: the strip of the surface along the edge that faces the user
(the side the robot approaches from), at most BAND_DEPTH deep, with neighbours spaced along the edge so the
hand can come down on any object without touching another one.
"""

import hashlib
import math
import os
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import cv2
import numpy as np
from pybullet_utils import bullet_client

from robocap_msgs_py.arrays import FloatArray
from robocap_sim.catalog import (
    DEFAULT_HOME,
    PLACES,
    USER_XY,
    WALL_INNER,
    GraspableObject,
    HomeLayout,
    Place,
    Texture,
    texture_image,
)

BAND_DEPTH: Final[float] = 0.22
"""Deepest an object's centre may lie inside a place's approach edge (m)."""
EDGE_MARGIN: Final[float] = 0.04
"""Free margin between an object and the ends of the approach edge (m)."""
OBJECT_GAP: Final[float] = 0.08
"""Free gap between two neighbouring objects along the approach edge (m): room for the open fingers."""
FLOOR_COLOR: Final[tuple[float, float, float, float]] = (0.42, 0.42, 0.45, 1.0)
WALL_COLOR: Final[tuple[float, float, float, float]] = (0.93, 0.9, 0.72, 1.0)
WALL_HALF_SPAN: Final[float] = WALL_INNER
WALL_HEIGHT: Final[float] = 1.0
USER_BODY_RADIUS: Final[float] = 0.17
USER_HEIGHT: Final[float] = 1.15
USER_TRAY_CENTER: Final[tuple[float, float]] = (USER_XY[0] + 0.42, USER_XY[1] - 0.42)
"""A small side table beside the user where brought objects are handed over."""
USER_TRAY_SIZE: Final[float] = 0.34
USER_TRAY_HEIGHT: Final[float] = 0.45
USER_TRAY_COLOR: Final[tuple[float, float, float, float]] = (0.25, 0.6, 0.55, 1.0)
KEEP_OUT_CENTER: Final[tuple[float, float]] = (USER_XY[0] + 0.2, USER_XY[1] - 0.2)
KEEP_OUT_RADIUS: Final[float] = 0.82
"""The robot base centre stays outside this disk around the user and the tray (m)."""


@dataclass(frozen=True)
class PlaceFrame:
    """A place's approach edge: the robot approaches along -normal, objects lie in the band behind the edge."""

    place: Place
    normal: tuple[float, float]
    """Unit vector out of the surface through the approach edge (towards the user)."""
    tangent: tuple[float, float]
    """Unit vector along the approach edge."""
    edge_center: tuple[float, float]
    """Midpoint of the approach edge (m)."""
    edge_half_length: float
    depth: float
    """Extent of the surface along -normal (m)."""

    def to_world(self, u: float, d: float) -> tuple[float, float]:
        """World xy of the point u along the edge and d inside (behind) it."""
        return (self.edge_center[0] + u * self.tangent[0] - d * self.normal[0],
                self.edge_center[1] + u * self.tangent[1] - d * self.normal[1])

    def to_local(self, xy: tuple[float, float] | FloatArray) -> tuple[float, float]:
        """(u along the edge, d inside the edge) of a world xy."""
        dx, dy = float(xy[0]) - self.edge_center[0], float(xy[1]) - self.edge_center[1]
        return (dx * self.tangent[0] + dy * self.tangent[1], -(dx * self.normal[0] + dy * self.normal[1]))

    def contains_xy(self, xy: tuple[float, float] | FloatArray, margin: float = 0.0) -> bool:
        """Whether xy lies on the surface rectangle (shrunk by margin)."""
        u, d = self.to_local(xy)
        return abs(u) <= self.edge_half_length - margin and margin <= d <= self.depth - margin

    @property
    def approach_yaw(self) -> float:
        """Heading of a robot facing the place square on."""
        return math.atan2(-self.normal[1], -self.normal[0])


def place_frame(place: Place, user_xy: tuple[float, float] = USER_XY) -> PlaceFrame:
    """The approach edge of a place: the side of its rectangle that faces the user."""
    dx, dy = user_xy[0] - place.center_xy[0], user_xy[1] - place.center_xy[1]
    if abs(dx) >= abs(dy):
        normal = (math.copysign(1.0, dx), 0.0)
        half_n, half_t = place.size_xy[0] / 2, place.size_xy[1] / 2
    else:
        normal = (0.0, math.copysign(1.0, dy))
        half_n, half_t = place.size_xy[1] / 2, place.size_xy[0] / 2
    tangent = (-normal[1], normal[0])
    edge = (place.center_xy[0] + normal[0] * half_n, place.center_xy[1] + normal[1] * half_n)
    return PlaceFrame(place, normal, tangent, edge, half_t, 2 * half_n)


PLACE_FRAMES: Final[dict[str, PlaceFrame]] = {p.name: place_frame(p) for p in PLACES}
"""The approach edges of the default home (World.place_frames: those of its own home)."""


def footprint_radius(obj: GraspableObject) -> float:
    """Radius of the object's upright footprint (m)."""
    if obj.shape == "box":
        return math.hypot(obj.dimensions[0], obj.dimensions[1])
    return obj.dimensions[0]


def upright_half_height(obj: GraspableObject) -> float:
    """Height of the centre above the surface when the object stands upright (m)."""
    if obj.shape == "box":
        return obj.dimensions[2]
    if obj.shape == "sphere":
        return obj.dimensions[0]
    return obj.dimensions[1] / 2


def texture_file(texture: Texture) -> Path:
    """A PNG of the texture (pybullet loads textures from files), written once per pattern into a folder of this
    user's temporary directory (atomically: temp + os.replace, so parallel generators never read half a file)."""
    image = texture_image(texture)
    name = hashlib.sha256(image.tobytes()).hexdigest()[:16]
    folder = Path(tempfile.gettempdir()) / f"robocap-textures-{os.getuid()}"
    path = folder / f"{name}.png"
    if not path.is_file():
        folder.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=folder, suffix=".png")
        os.close(fd)
        if not cv2.imwrite(tmp, image):
            os.unlink(tmp)
            raise OSError(f"{tmp}: OpenCV could not write the texture {texture}")
        os.replace(tmp, path)
    return path


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (x, y, z, w) of a rotation about world z."""
    return (0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2))


class World:
    """Static home plus the graspable objects, built into one pybullet client (the default home unless told)."""

    def __init__(self, client: bullet_client.BulletClient, rng: np.random.Generator, *, walls: bool = True,
                 home: HomeLayout = DEFAULT_HOME) -> None:
        self._p = client
        self.home = home
        self.place_frames: dict[str, PlaceFrame] = {p.name: place_frame(p, home.user_xy) for p in home.places}
        self.place_ids: dict[str, int] = {}
        self.object_ids: dict[str, int] = {}
        self.static_ids: list[int] = []
        self._build_static(walls)
        for obj in home.objects:
            self.object_ids[obj.name] = self._make_object(obj)
        self.body_names: dict[int, str] = {v: k for k, v in self.place_ids.items()}
        self.body_names.update({v: k for k, v in self.object_ids.items()})
        self.scatter_objects(rng)

    # ----------------------------------------------------------------------------------------- building
    def _box(self, half: tuple[float, float, float], pos: tuple[float, float, float],
             rgba: tuple[float, float, float, float], *, collide: bool = True) -> int:
        p = self._p
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=half) if collide else -1
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half, rgbaColor=rgba)
        body = int(p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                                     basePosition=pos))
        p.changeDynamics(body, -1, lateralFriction=0.9)
        return body

    def _quad(self, corners: tuple[tuple[float, float, float], ...], rgba: tuple[float, float, float, float],
              collision_half: tuple[float, float, float] | None = None,
              collision_pos: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> int:
        """A flat visual rectangle (2 triangles: much cheaper for TinyRenderer than a big box) with an
        optional box collision shape."""
        p = self._p
        vis = p.createVisualShape(p.GEOM_MESH, vertices=[list(c) for c in corners], indices=[0, 1, 2, 0, 2, 3],
                                  rgbaColor=rgba)
        if collision_half is None:
            return int(p.createMultiBody(baseMass=0.0, baseVisualShapeIndex=vis, basePosition=(0.0, 0.0, 0.0)))
        col = p.createCollisionShape(p.GEOM_BOX, halfExtents=collision_half, collisionFramePosition=collision_pos)
        body = int(p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                                     basePosition=(0.0, 0.0, 0.0)))
        p.changeDynamics(body, -1, lateralFriction=0.9)
        return body

    def _build_static(self, walls: bool) -> None:
        p = self._p
        s = WALL_HALF_SPAN + 0.1
        self.floor_id = self._quad(((-s, -s, 0.0), (s, -s, 0.0), (s, s, 0.0), (-s, s, 0.0)), FLOOR_COLOR,
                                   (s, s, 0.05), (0.0, 0.0, -0.05))
        self.static_ids.append(self.floor_id)
        for place in self.home.places:
            sx, sy = place.size_xy[0] / 2, place.size_xy[1] / 2
            cx, cy = place.center_xy
            if place.height <= 0.0:
                # a rug: visual only, 2 mm above the floor so objects rest on the floor at height 0
                body = self._quad(((cx - sx, cy - sy, 0.002), (cx + sx, cy - sy, 0.002), (cx + sx, cy + sy, 0.002),
                                   (cx - sx, cy + sy, 0.002)), place.color_rgba)
            else:
                body = self._box((sx, sy, place.height / 2), (cx, cy, place.height / 2), place.color_rgba)
            self.place_ids[place.name] = body
        if walls:
            w, h = WALL_HALF_SPAN, WALL_HEIGHT
            for a, b in (((-w, w), (w, w)), ((w, w), (w, -w)), ((w, -w), (-w, -w)), ((-w, -w), (-w, w))):
                mid = ((a[0] + b[0]) / 2, (a[1] + b[1]) / 2)
                half = (abs(b[0] - a[0]) / 2 + 0.05, abs(b[1] - a[1]) / 2 + 0.05, h / 2)
                out = (math.copysign(0.05, mid[0]) if abs(mid[0]) > 0.1 else 0.0,
                       math.copysign(0.05, mid[1]) if abs(mid[1]) > 0.1 else 0.0)
                self.static_ids.append(self._quad(
                    ((a[0], a[1], 0.0), (b[0], b[1], 0.0), (b[0], b[1], h), (a[0], a[1], h)), WALL_COLOR,
                    (half[0] if out[0] == 0.0 else 0.05, half[1] if out[1] == 0.0 else 0.05, h / 2),
                    (mid[0] + out[0], mid[1] + out[1], h / 2)))
        # the user: a standing figure, and the side table where brought objects are handed over
        body_col = p.createCollisionShape(p.GEOM_CYLINDER, radius=USER_BODY_RADIUS, height=USER_HEIGHT)
        body_vis = p.createVisualShape(p.GEOM_CYLINDER, radius=USER_BODY_RADIUS, length=USER_HEIGHT,
                                       rgbaColor=(0.2, 0.3, 0.55, 1.0))
        ux, uy = self.home.user_xy
        self.user_id = int(p.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=body_col,
                                             baseVisualShapeIndex=body_vis, basePosition=(ux, uy, USER_HEIGHT / 2)))
        head_vis = p.createVisualShape(p.GEOM_SPHERE, radius=0.11, rgbaColor=(0.9, 0.75, 0.6, 1.0))
        self.static_ids += [self.user_id, int(p.createMultiBody(
            baseMass=0.0, baseVisualShapeIndex=head_vis,
            basePosition=(ux, uy, USER_HEIGHT + 0.11)))]
        h = USER_TRAY_SIZE / 2
        self.tray_id = self._box((h, h, USER_TRAY_HEIGHT / 2),
                                 (USER_TRAY_CENTER[0], USER_TRAY_CENTER[1], USER_TRAY_HEIGHT / 2), USER_TRAY_COLOR)
        self.static_ids.append(self.tray_id)

    def _make_object(self, obj: GraspableObject) -> int:
        p = self._p
        if obj.shape == "box":
            col = p.createCollisionShape(p.GEOM_BOX, halfExtents=obj.dimensions)
            vis = p.createVisualShape(p.GEOM_BOX, halfExtents=obj.dimensions, rgbaColor=obj.color_rgba)
        elif obj.shape == "sphere":
            col = p.createCollisionShape(p.GEOM_SPHERE, radius=obj.dimensions[0])
            vis = p.createVisualShape(p.GEOM_SPHERE, radius=obj.dimensions[0], rgbaColor=obj.color_rgba)
        elif obj.shape == "cylinder":
            r, h = obj.dimensions
            col = p.createCollisionShape(p.GEOM_CYLINDER, radius=r, height=h)
            vis = p.createVisualShape(p.GEOM_CYLINDER, radius=r, length=h, rgbaColor=obj.color_rgba)
        else:
            raise ValueError(f"catalog object {obj.name!r}: shape {obj.shape!r} is not box, sphere or cylinder")
        body = int(p.createMultiBody(baseMass=obj.mass, baseCollisionShapeIndex=col, baseVisualShapeIndex=vis,
                                     basePosition=(0.0, 0.0, -5.0)))
        if obj.texture is not None:  # the renderer multiplies the grey texture with the colour
            p.changeVisualShape(body, -1, textureUniqueId=p.loadTexture(str(texture_file(obj.texture))))
        # sleeping lets resting objects cost nothing per step; anything touching them wakes them up
        p.changeDynamics(body, -1, lateralFriction=0.9, spinningFriction=0.002, rollingFriction=0.002,
                         linearDamping=0.05, angularDamping=0.2,
                         activationState=p.ACTIVATION_STATE_ENABLE_SLEEPING)
        return body

    # ----------------------------------------------------------------------------------------- queries
    def object_position(self, name: str) -> FloatArray:
        """World position of an object's centre."""
        pos, _ = self._p.getBasePositionAndOrientation(self.object_ids[name])
        return np.asarray(pos, dtype=np.float64)

    def object_pose(self, name: str) -> tuple[FloatArray, FloatArray]:
        """World position and quaternion (x, y, z, w) of an object."""
        pos, orn = self._p.getBasePositionAndOrientation(self.object_ids[name])
        return np.asarray(pos, dtype=np.float64), np.asarray(orn, dtype=np.float64)

    def object_top(self, name: str) -> float:
        """Height of the object's highest point (m)."""
        _, hi = self._p.getAABB(self.object_ids[name])
        return float(hi[2])

    def object_bottom(self, name: str) -> float:
        """Height of the object's lowest point (m)."""
        lo, _ = self._p.getAABB(self.object_ids[name])
        return float(lo[2])

    def band_place_of(self, name: str) -> str | None:
        """The place whose reachable band holds the object at rest, or None (held, fallen, handed over)."""
        pos = self.object_position(name)
        for frame in self.place_frames.values():
            u, d = frame.to_local(pos)
            z_ok = frame.place.height - 0.02 <= pos[2] <= frame.place.height + 0.25
            if z_ok and abs(u) <= frame.edge_half_length and -0.01 <= d <= BAND_DEPTH + 0.03:
                return frame.place.name
        return None

    def surface_place_of(self, name: str) -> str | None:
        """The place whose surface rectangle the object rests on (anywhere on it), or None."""
        pos = self.object_position(name)
        for frame in self.place_frames.values():
            if frame.contains_xy(pos) and frame.place.height - 0.02 <= pos[2] <= frame.place.height + 0.25:
                return frame.place.name
        return None

    def on_user_tray(self, name: str) -> bool:
        """Whether the object rests on the user's tray."""
        pos = self.object_position(name)
        h = USER_TRAY_SIZE / 2 + 0.01
        return (abs(pos[0] - USER_TRAY_CENTER[0]) <= h and abs(pos[1] - USER_TRAY_CENTER[1]) <= h
                and USER_TRAY_HEIGHT - 0.01 <= pos[2] <= USER_TRAY_HEIGHT + 0.25)

    def objects_in_band(self, place: str, exclude: str | None = None) -> list[str]:
        """Names (catalog order) of the objects resting in the reachable band of a place."""
        return [o.name for o in self.home.objects if o.name != exclude and self.band_place_of(o.name) == place]

    def sample_spot(self, place: str, obj: GraspableObject, rng: np.random.Generator,
                    exclude: str | None = None, tries: int = 40) -> tuple[float, float] | None:
        """A random free xy in the reachable band of a place for obj, or None if the band is full."""
        frame = self.place_frames[place]
        radius = footprint_radius(obj)
        u_max = frame.edge_half_length - radius - EDGE_MARGIN
        d_min = radius + 0.02
        d_max = max(d_min, min(BAND_DEPTH, frame.depth - radius - 0.02))
        if u_max <= 0:
            return None
        taken: list[tuple[float, float]] = []
        for other in self.objects_in_band(place, exclude=exclude or obj.name):
            u, _ = frame.to_local(self.object_position(other))
            taken.append((u, footprint_radius(self.home.object_by_name[other])))
        for _ in range(tries):
            u = float(rng.uniform(-u_max, u_max))
            d = float(rng.uniform(d_min, d_max))
            if all(abs(u - tu) >= radius + tr + OBJECT_GAP for tu, tr in taken):
                return frame.to_world(u, d)
        return None

    def set_object_resting(self, obj: GraspableObject, xy: tuple[float, float], height: float, yaw: float) -> None:
        """Teleport an object upright onto a surface (setup and tidying only, never during an action)."""
        body = self.object_ids[obj.name]
        z = height + upright_half_height(obj) + 0.002
        self._p.resetBasePositionAndOrientation(body, (xy[0], xy[1], z), yaw_quaternion(yaw))
        self._p.resetBaseVelocity(body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.wake(obj.name)

    def wake(self, name: str) -> None:
        """Wake a sleeping object (before it is grasped, released or teleported)."""
        self._p.changeDynamics(self.object_ids[name], -1, activationState=self._p.ACTIVATION_STATE_WAKE_UP)

    def set_object_pose(self, name: str, position: FloatArray, quaternion: tuple[float, float, float, float]) -> None:
        """Teleport an object at rest (setup only, never during an action)."""
        body = self.object_ids[name]
        self._p.resetBasePositionAndOrientation(body, [float(v) for v in position], quaternion)
        self._p.resetBaseVelocity(body, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        self.wake(name)

    def place_on_random_spot(self, obj: GraspableObject, rng: np.random.Generator) -> str:
        """Put an object at a random free spot of a random place; returns the place name."""
        places = self.home.places
        order = [places[int(i)] for i in rng.permutation(len(places))]
        for place in order:
            spot = self.sample_spot(place.name, obj, rng)
            if spot is not None:
                self.set_object_resting(obj, spot, place.height, float(rng.uniform(0.0, 2 * math.pi)))
                return place.name
        raise RuntimeError(f"world: no free spot left for {obj.name!r} on any place")

    def scatter_objects(self, rng: np.random.Generator) -> None:
        """Place all catalog objects at random free spots of random places (episode setup)."""
        for obj in self.home.objects:
            self._p.resetBasePositionAndOrientation(self.object_ids[obj.name], (0.0, 0.0, -5.0 - len(obj.name)),
                                                    (0.0, 0.0, 0.0, 1.0))
        for obj in self.home.objects:
            self.place_on_random_spot(obj, rng)
