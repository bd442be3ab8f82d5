"""What exists in the simulated home: places and graspable objects, their geometry and colour.

The words people use for them are data of robocap_data (language/home_vocabulary.yaml), keyed by the same names;
a test checks that both name the same objects and places.
"""

from dataclasses import dataclass
from typing import Final


@dataclass(frozen=True)
class Place:
    """A surface of the home where objects rest or that the robot can look at."""

    name: str
    center_xy: tuple[float, float]
    """Centre of the surface in the world frame (m)."""
    size_xy: tuple[float, float]
    """Extent of the surface (m)."""
    height: float
    """Height of the top surface (m); 0 for the floor."""
    color_rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class GraspableObject:
    """A small object the robot can pick up, built from one pybullet primitive."""

    name: str
    shape: str
    """One of 'box', 'sphere', 'cylinder'."""
    dimensions: tuple[float, ...]
    """box: half extents (x, y, z); sphere: (radius,); cylinder: (radius, height). Metres."""
    color_rgba: tuple[float, float, float, float]
    mass: float


PLACES: Final[tuple[Place, ...]] = (
    Place("living_room_floor", (0.0, 2.2), (1.6, 1.2), 0.0, (0.55, 0.45, 0.35, 1.0)),
    Place("table", (2.2, 0.0), (0.9, 0.7), 0.72, (0.6, 0.35, 0.15, 1.0)),
    Place("kitchen_counter", (0.0, -2.2), (1.2, 0.6), 0.9, (0.85, 0.85, 0.8, 1.0)),
    Place("bedroom_shelf", (-2.2, 0.0), (0.4, 1.0), 0.6, (0.3, 0.3, 0.6, 1.0)),
)

OBJECTS: Final[tuple[GraspableObject, ...]] = (
    GraspableObject("toy_dog", "box", (0.05, 0.03, 0.035), (0.9, 0.75, 0.45, 1.0), 0.15),
    GraspableObject("teapot", "sphere", (0.055,), (0.95, 0.95, 0.95, 1.0), 0.4),
    GraspableObject("cup", "cylinder", (0.035, 0.09), (0.1, 0.4, 0.9, 1.0), 0.15),
    GraspableObject("sauce_bottle", "cylinder", (0.025, 0.18), (0.8, 0.1, 0.1, 1.0), 0.3),
    GraspableObject("apple", "sphere", (0.04,), (0.2, 0.8, 0.1, 1.0), 0.2),
    GraspableObject("can", "cylinder", (0.033, 0.12), (0.95, 0.8, 0.1, 1.0), 0.35),
    GraspableObject("ornament", "box", (0.03, 0.03, 0.06), (0.7, 0.2, 0.8, 1.0), 0.2),
    GraspableObject("blocks", "box", (0.04, 0.04, 0.04), (1.0, 0.5, 0.0, 1.0), 0.25),
)

USER_XY: Final[tuple[float, float]] = (0.0, 0.0)
"""Where the user stands; the robot starts each action near here and brings objects here."""

PLACE_BY_NAME: Final[dict[str, Place]] = {p.name: p for p in PLACES}
OBJECT_BY_NAME: Final[dict[str, GraspableObject]] = {o.name: o for o in OBJECTS}
