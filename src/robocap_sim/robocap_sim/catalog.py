"""What exists in the simulated home: places and graspable objects, their geometry and colour.

`DEFAULT_HOME` is the one home of the paper (the module constants PLACES, OBJECTS, ... are its parts);
`home_layout(layout_seed)` draws a held-out variant of it: furniture moved, resized and a little higher or lower,
objects of each kind in another shade, size and surface texture (stripes, checks or dots over their colour).
Pure Python and numpy.

The words people use for them are data of robocap_data (language/home_vocabulary.yaml), keyed by the same names;
a test checks that both name the same objects and places.
"""

import colorsys
import functools
import math
import operator
from dataclasses import dataclass, replace
from typing import Final

import numpy as np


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


TEXTURE_PATTERNS: Final[tuple[str, ...]] = ("stripes", "checker", "dots")
TEXTURE_SIZE: Final[int] = 64
"""Side of a texture image (texels); pybullet wraps it once over each face of a primitive."""


@dataclass(frozen=True)
class Texture:
    """A surface pattern over an object's colour: the pattern's dark texels are (1 - contrast) as bright."""

    pattern: str
    """One of TEXTURE_PATTERNS."""
    period: int
    """Texels per repeat of the pattern, in [2, TEXTURE_SIZE]."""
    contrast: float
    """In (0, 1): how much darker the dark texels are."""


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
    texture: Texture | None = None
    """None: plain colour (every object of the default home)."""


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

DEFAULT_HOME_SEED: Final[int] = -1
"""layout_seed meaning the default home (for settings that cannot be None, as ROS parameters)."""
WALL_INNER: Final[float] = 3.3
"""Half span of the walls (m); robocap_sim.world.WALL_HALF_SPAN is this value."""
WALL_CLEARANCE: Final[float] = 0.1
"""Least free gap between furniture and a wall (m)."""
PLACE_GAP: Final[float] = 0.6
"""Least free gap between two places (m): room for the robot base between them."""
USER_CLEARANCE: Final[float] = 1.4
"""Least distance from the user to a place's approach edge (m): room for the robot to stand in front of it."""
MAX_SHIFT: Final[float] = 0.35
"""Largest move of a place's centre along each axis in a drawn layout (m)."""
SIZE_SCALE: Final[tuple[float, float]] = (0.8, 1.25)
HEIGHT_SHIFT: Final[float] = 0.04
"""Largest change of a raised surface's height in a drawn layout (m)."""
OBJECT_SCALE: Final[tuple[float, float]] = (0.85, 1.15)
HUE_SHIFT: Final[float] = 0.05
"""Largest hue change of an object's colour (fraction of the colour circle: 0.05 = 18 degrees)."""
SATURATION_SCALE: Final[tuple[float, float]] = (0.75, 1.1)
VALUE_SCALE: Final[tuple[float, float]] = (0.75, 1.05)
TEXTURE_CHANCE: Final[float] = 0.75
"""Share of a drawn layout's objects that get a texture (the rest stay plain)."""
TEXTURE_PERIODS: Final[tuple[int, ...]] = (8, 16, 32)
TEXTURE_CONTRAST: Final[tuple[float, float]] = (0.2, 0.5)
MAX_GRIP_WIDTH: Final[float] = 0.15
"""Widest horizontal extent an object may have (m): the open hand (0.22 m) must pass it with 6 cm to spare."""


class HomeLayoutError(ValueError):
    """A home layout is invalid: the message names the place or object and what is wrong."""


@dataclass(frozen=True)
class HomeLayout:
    """Everything that can differ between homes: the places, the objects and where the user stands."""

    places: tuple[Place, ...]
    objects: tuple[GraspableObject, ...]
    user_xy: tuple[float, float]
    layout_seed: int | None = None
    """The seed it was drawn from (None: the default home)."""

    @functools.cached_property
    def place_by_name(self) -> dict[str, Place]:
        return {p.name: p for p in self.places}

    @functools.cached_property
    def object_by_name(self) -> dict[str, GraspableObject]:
        return {o.name: o for o in self.objects}


DEFAULT_HOME: Final[HomeLayout] = HomeLayout(PLACES, OBJECTS, USER_XY)
"""The home of the paper, exactly the module constants above."""


def _approach_axis(place: Place, user_xy: tuple[float, float]) -> int:
    """0 when the place faces the user with an x edge (|dx| >= |dy|), 1 with a y edge (as world.place_frame)."""
    dx, dy = user_xy[0] - place.center_xy[0], user_xy[1] - place.center_xy[1]
    return 0 if abs(dx) >= abs(dy) else 1


def _edge_distance(place: Place, user_xy: tuple[float, float]) -> float:
    """Distance from the user to the place's approach edge, along its normal (m)."""
    axis = _approach_axis(place, user_xy)
    return abs(user_xy[axis] - place.center_xy[axis]) - place.size_xy[axis] / 2


def _footprint(obj: GraspableObject) -> float:
    """Widest horizontal extent of an object standing upright (m)."""
    if obj.shape == "box":
        return 2 * math.hypot(obj.dimensions[0], obj.dimensions[1])
    return 2 * obj.dimensions[0]


def validate_home(home: HomeLayout) -> None:
    """HomeLayoutError unless the home is one the robot's scripts can work in: the default's names, the user where
    the routes expect them, places inside the walls, apart, facing the user with the default's edge and far enough
    from them, objects graspable."""
    if home.user_xy != USER_XY:
        raise HomeLayoutError(f"user_xy: must be {USER_XY} (the routes around the user assume it), got {home.user_xy}")
    names = [p.name for p in home.places]
    if names != [p.name for p in PLACES]:
        raise HomeLayoutError(f"places: must be {[p.name for p in PLACES]} in that order, got {names}")
    if [o.name for o in home.objects] != [o.name for o in OBJECTS]:
        raise HomeLayoutError(f"objects: must be {[o.name for o in OBJECTS]} in that order, "
                              f"got {[o.name for o in home.objects]}")
    for place, default in zip(home.places, PLACES, strict=True):
        where = f"place {place.name!r}"
        values = (*place.center_xy, *place.size_xy, place.height, *place.color_rgba)
        if not all(math.isfinite(v) for v in values):
            raise HomeLayoutError(f"{where}: geometry must be finite, got {place}")
        if min(place.size_xy) < 0.3:
            raise HomeLayoutError(f"{where}: size_xy {place.size_xy} must be at least 0.3 m each way")
        if (place.height <= 0.0) != (default.height <= 0.0) or not (0.0 <= place.height <= 1.0):
            allowed = "0" if default.height <= 0 else "in (0, 1] m"
            raise HomeLayoutError(f"{where}: height {place.height} must stay {allowed}")
        for axis in (0, 1):
            outer = abs(place.center_xy[axis]) + place.size_xy[axis] / 2
            if outer > WALL_INNER - WALL_CLEARANCE:
                raise HomeLayoutError(f"{where}: reaches {outer:.3f} m along {'xy'[axis]}, beyond the walls' "
                                      f"{WALL_INNER - WALL_CLEARANCE:.2f} m")
        if _approach_axis(place, home.user_xy) != _approach_axis(default, USER_XY):
            raise HomeLayoutError(f"{where}: centre {place.center_xy} must face the user with the same edge as in "
                                  "the default home")
        distance = _edge_distance(place, home.user_xy)
        if distance < USER_CLEARANCE:
            raise HomeLayoutError(f"{where}: approach edge {distance:.3f} m from the user, nearer than "
                                  f"{USER_CLEARANCE} m")
    for i, a in enumerate(home.places):
        for b in home.places[i + 1:]:
            gaps = [abs(a.center_xy[k] - b.center_xy[k]) - (a.size_xy[k] + b.size_xy[k]) / 2 for k in (0, 1)]
            if max(gaps) < PLACE_GAP:
                raise HomeLayoutError(f"places {a.name!r} and {b.name!r}: {max(gaps):.3f} m apart, less than "
                                      f"{PLACE_GAP} m")
    for obj, default_obj in zip(home.objects, OBJECTS, strict=True):
        where = f"object {obj.name!r}"
        if obj.shape != default_obj.shape or len(obj.dimensions) != len(default_obj.dimensions):
            raise HomeLayoutError(f"{where}: must stay a {default_obj.shape} with {len(default_obj.dimensions)} "
                                  f"dimensions, got {obj.shape} {obj.dimensions}")
        if not all(math.isfinite(v) and v > 0.0 for v in obj.dimensions) or not obj.mass > 0.0:
            raise HomeLayoutError(f"{where}: dimensions and mass must be finite and > 0, got {obj.dimensions}, "
                                  f"{obj.mass}")
        if not all(0.0 <= c <= 1.0 for c in obj.color_rgba):
            raise HomeLayoutError(f"{where}: color_rgba {obj.color_rgba} must lie in [0, 1]")
        t = obj.texture
        if t is not None and (t.pattern not in TEXTURE_PATTERNS or not 2 <= t.period <= TEXTURE_SIZE
                              or not 0.0 < t.contrast < 1.0):
            raise HomeLayoutError(f"{where}: texture {t} must have a pattern in {list(TEXTURE_PATTERNS)}, a period in "
                                  f"[2, {TEXTURE_SIZE}] and a contrast in (0, 1)")
        if _footprint(obj) > MAX_GRIP_WIDTH:
            raise HomeLayoutError(f"{where}: {_footprint(obj):.3f} m wide, more than the hand's {MAX_GRIP_WIDTH} m")


def _varied_color(rgba: tuple[float, float, float, float], rng: np.random.Generator) -> tuple[float, float, float,
                                                                                             float]:
    """The colour in another shade of its kind: hue, saturation and brightness jittered (alpha kept)."""
    h, s, v = colorsys.rgb_to_hsv(*rgba[:3])
    h = (h + float(rng.uniform(-HUE_SHIFT, HUE_SHIFT))) % 1.0
    s = min(s * float(rng.uniform(*SATURATION_SCALE)), 1.0)
    v = min(v * float(rng.uniform(*VALUE_SCALE)), 1.0)
    r, g, b = colorsys.hsv_to_rgb(h, s, v)
    return (round(r, 6), round(g, 6), round(b, 6), rgba[3])


def _draw(rng: np.random.Generator, layout_seed: int) -> HomeLayout:
    places = []
    for place in PLACES:
        cx, cy = (c + float(rng.uniform(-MAX_SHIFT, MAX_SHIFT)) for c in place.center_xy)
        sx, sy = (s * float(rng.uniform(*SIZE_SCALE)) for s in place.size_xy)
        dh = float(rng.uniform(-HEIGHT_SHIFT, HEIGHT_SHIFT))
        height = place.height + dh if place.height > 0.0 else 0.0
        places.append(replace(place, center_xy=(round(cx, 4), round(cy, 4)), size_xy=(round(sx, 4), round(sy, 4)),
                              height=round(height, 4), color_rgba=_varied_color(place.color_rgba, rng)))
    objects = []
    for obj in OBJECTS:
        scale = float(rng.uniform(*OBJECT_SCALE))
        objects.append(replace(obj, dimensions=tuple(round(d * scale, 4) for d in obj.dimensions),
                               color_rgba=_varied_color(obj.color_rgba, rng)))
    return HomeLayout(tuple(places), tuple(objects), USER_XY, layout_seed)


def _with_textures(home: HomeLayout, layout_seed: int) -> HomeLayout:
    """The home with its objects' textures drawn, from a stream of their own (the geometry and colours of a layout
    seed are those drawn before there were textures)."""
    rng = np.random.default_rng([layout_seed, 1])
    objects = []
    for obj in home.objects:
        textured = float(rng.uniform()) < TEXTURE_CHANCE
        pattern = TEXTURE_PATTERNS[int(rng.integers(len(TEXTURE_PATTERNS)))]
        period = TEXTURE_PERIODS[int(rng.integers(len(TEXTURE_PERIODS)))]
        contrast = round(float(rng.uniform(*TEXTURE_CONTRAST)), 4)
        objects.append(replace(obj, texture=Texture(pattern, period, contrast)) if textured else obj)
    return replace(home, objects=tuple(objects))


def texture_image(texture: Texture) -> np.ndarray:
    """The texture as a [TEXTURE_SIZE, TEXTURE_SIZE, 3] uint8 grey image (255 on the bright texels), which the
    renderer multiplies with the object's colour."""
    y, x = np.mgrid[0:TEXTURE_SIZE, 0:TEXTURE_SIZE]
    half = texture.period / 2
    if texture.pattern == "stripes":
        dark = (x % texture.period) < half
    elif texture.pattern == "checker":
        dark = ((x // half) + (y // half)) % 2 == 1
    elif texture.pattern == "dots":
        cx, cy = x % texture.period - half, y % texture.period - half
        dark = cx * cx + cy * cy < (0.35 * texture.period) ** 2
    else:
        raise ValueError(f"texture pattern {texture.pattern!r}: expected one of {list(TEXTURE_PATTERNS)}")
    grey = np.where(dark, round(255 * (1.0 - texture.contrast)), 255).astype(np.uint8)
    return np.repeat(grey[:, :, None], 3, axis=2)


def home_layout(layout_seed: int | None) -> HomeLayout:
    """The home of a layout seed: DEFAULT_HOME for None or DEFAULT_HOME_SEED (-1); else a valid layout drawn with
    numpy's default_rng(layout_seed) (redrawn until valid; the same seed always gives the same home)."""
    if layout_seed is None or (type(layout_seed) is int and layout_seed == DEFAULT_HOME_SEED):
        return DEFAULT_HOME
    try:
        if isinstance(layout_seed, bool):
            raise TypeError
        seed = operator.index(layout_seed)
    except TypeError:
        raise HomeLayoutError(f"layout_seed={layout_seed!r}: must be an int >= 0, or None / -1 for the default "
                              "home") from None
    if seed < 0:
        raise HomeLayoutError(f"layout_seed={layout_seed!r}: must be an int >= 0, or None / -1 for the default home")
    rng = np.random.default_rng(seed)
    problem: HomeLayoutError | None = None
    for _ in range(100):
        home = _with_textures(_draw(rng, seed), seed)
        try:
            validate_home(home)
        except HomeLayoutError as e:
            problem = e
            continue
        return home
    raise HomeLayoutError(f"layout_seed={seed}: no valid layout in 100 draws (last: {problem})")
