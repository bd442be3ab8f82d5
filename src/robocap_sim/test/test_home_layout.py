"""Tests of the home layouts: the default home is today's constants, drawn homes are deterministic and valid."""

import colorsys
import dataclasses

import numpy as np
import numpy.typing as npt
import pytest

from robocap_data.domain import ActionKind
from robocap_sim.catalog import (
    DEFAULT_HOME,
    DEFAULT_HOME_SEED,
    OBJECT_BY_NAME,
    OBJECTS,
    PLACE_BY_NAME,
    PLACES,
    TEXTURE_PATTERNS,
    TEXTURE_SIZE,
    USER_XY,
    WALL_INNER,
    HomeLayout,
    HomeLayoutError,
    Texture,
    home_layout,
    texture_image,
    validate_home,
)
from robocap_sim.config import SimConfig
from robocap_sim.simulator import HomeSimulator
from robocap_sim.world import PLACE_FRAMES, WALL_HALF_SPAN, place_frame

SEEDS = range(200)


def test_default_home_is_todays_constants() -> None:
    assert home_layout(None) is DEFAULT_HOME and home_layout(DEFAULT_HOME_SEED) is DEFAULT_HOME
    assert DEFAULT_HOME.places is PLACES and DEFAULT_HOME.objects is OBJECTS and DEFAULT_HOME.user_xy == USER_XY
    assert DEFAULT_HOME.place_by_name == PLACE_BY_NAME and DEFAULT_HOME.object_by_name == OBJECT_BY_NAME
    assert PLACE_BY_NAME["table"].center_xy == (2.2, 0.0) and OBJECT_BY_NAME["cup"].color_rgba == (0.1, 0.4, 0.9, 1.0)
    assert WALL_HALF_SPAN == WALL_INNER == 3.3
    validate_home(DEFAULT_HOME)


def test_same_seed_same_home_other_seed_other_home() -> None:
    assert home_layout(7) == home_layout(7)
    assert home_layout(7) != home_layout(8)
    assert home_layout(7).layout_seed == 7


@pytest.mark.parametrize("seed", [True, 1.5, -2, "3"])
def test_bad_seeds_are_refused(seed: object) -> None:
    with pytest.raises(HomeLayoutError, match="layout_seed"):
        home_layout(seed)  # type: ignore[arg-type]


def _overlap_gap(a: tuple[float, float], sa: tuple[float, float], b: tuple[float, float],
                 sb: tuple[float, float]) -> float:
    return max(abs(a[k] - b[k]) - (sa[k] + sb[k]) / 2 for k in (0, 1))


def test_drawn_homes_are_valid() -> None:
    """200 seeds: places inside the walls, apart, facing the user as in the default home; objects vary within kind."""
    hues: dict[str, set[tuple[float, ...]]] = {o.name: set() for o in OBJECTS}
    for seed in SEEDS:
        home = home_layout(seed)
        validate_home(home)
        for place, default in zip(home.places, PLACES, strict=True):
            for k in (0, 1):
                assert abs(place.center_xy[k]) + place.size_xy[k] / 2 <= WALL_HALF_SPAN - 0.1
            assert place_frame(place).normal == PLACE_FRAMES[default.name].normal
            assert (place.height == 0.0) == (default.height == 0.0)
        for i, a in enumerate(home.places):
            for b in home.places[i + 1:]:
                assert _overlap_gap(a.center_xy, a.size_xy, b.center_xy, b.size_xy) >= 0.6
        for obj, default_obj in zip(home.objects, OBJECTS, strict=True):
            scale = obj.dimensions[0] / default_obj.dimensions[0]
            assert 0.84 <= scale <= 1.16 and obj.shape == default_obj.shape
            hues[obj.name].add(obj.color_rgba)
            h = colorsys.rgb_to_hsv(*obj.color_rgba[:3])[0]
            h0, s0, _ = colorsys.rgb_to_hsv(*default_obj.color_rgba[:3])
            if s0 > 0.3:  # a coloured object keeps its hue family (the red bottle stays reddish)
                assert min(abs(h - h0), 1 - abs(h - h0)) <= 0.051
    assert all(len(colors) == len(SEEDS) for colors in hues.values())  # no exact colour identifies an object


def test_invalid_homes_name_what_is_wrong() -> None:
    table = PLACE_BY_NAME["table"]
    moved = tuple(dataclasses.replace(p, center_xy=(1.0, 0.0)) if p is table else p for p in PLACES)
    with pytest.raises(HomeLayoutError, match="place 'table': approach edge"):
        validate_home(HomeLayout(moved, OBJECTS, USER_XY))
    wide = tuple(dataclasses.replace(p, size_xy=(2.0, 0.7)) if p is table else p for p in PLACES)
    with pytest.raises(HomeLayoutError, match="place 'table': reaches"):
        validate_home(HomeLayout(wide, OBJECTS, USER_XY))
    big = tuple(dataclasses.replace(o, dimensions=(0.1,)) if o.name == "teapot" else o for o in OBJECTS)
    with pytest.raises(HomeLayoutError, match="object 'teapot'"):
        validate_home(HomeLayout(PLACES, big, USER_XY))
    with pytest.raises(HomeLayoutError, match="user_xy"):
        validate_home(HomeLayout(PLACES, OBJECTS, (0.5, 0.0)))


def test_drawn_homes_texture_most_objects_and_the_default_home_none() -> None:
    assert all(o.texture is None for o in DEFAULT_HOME.objects)
    textures = [o.texture for seed in SEEDS for o in home_layout(seed).objects]
    textured = [t for t in textures if t is not None]
    assert 0.65 <= len(textured) / len(textures) <= 0.85  # TEXTURE_CHANCE 0.75
    assert {t.pattern for t in textured} == set(TEXTURE_PATTERNS) and len(set(textured)) > 100
    assert home_layout(7).objects == home_layout(7).objects  # the same seed, the same textures


@pytest.mark.parametrize("pattern", TEXTURE_PATTERNS)
def test_a_texture_is_grey_with_its_contrast(pattern: str) -> None:
    image = texture_image(Texture(pattern, 16, 0.4))
    assert image.shape == (TEXTURE_SIZE, TEXTURE_SIZE, 3) and image.dtype == np.uint8
    assert (image[:, :, 0] == image[:, :, 1]).all() and (image[:, :, 1] == image[:, :, 2]).all()
    assert set(np.unique(image).tolist()) == {153, 255}  # round(255 * 0.6) on the dark texels
    with pytest.raises(HomeLayoutError, match="object 'cup': texture"):
        validate_home(HomeLayout(PLACES, tuple(dataclasses.replace(o, texture=Texture(pattern, 16, 1.5))
                                                if o.name == "cup" else o for o in OBJECTS), USER_XY))


def test_a_textured_object_looks_different_to_the_camera() -> None:
    """The renderer multiplies the texture with the colour: the same scene, the cup textured or plain."""
    import pybullet
    from pybullet_utils import bullet_client

    from robocap_sim.world import World

    def cup_pixels(home: HomeLayout) -> npt.NDArray[np.uint8]:
        client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        try:
            world = World(client, np.random.default_rng(0), home=home)
            cup = world.object_ids["cup"]
            client.resetBasePositionAndOrientation(cup, (1.0, 1.0, 0.5), (0.0, 0.0, 0.0, 1.0))  # open floor
            view = client.computeViewMatrix((1.25, 1.0, 0.55), (1.0, 1.0, 0.5), (0.0, 0.0, 1.0))
            projection = client.computeProjectionMatrixFOV(60.0, 4 / 3, 0.01, 5.0)
            rgb = client.getCameraImage(160, 120, view, projection, renderer=client.ER_TINY_RENDERER)[2]
            return np.asarray(rgb, dtype=np.uint8).reshape(120, 160, 4)[:, :, :3]
        finally:
            client.disconnect()

    textured = tuple(dataclasses.replace(o, texture=Texture("stripes", 8, 0.5)) if o.name == "cup" else o
                     for o in OBJECTS)
    plain, striped = cup_pixels(DEFAULT_HOME), cup_pixels(HomeLayout(PLACES, textured, USER_XY))
    centre = (slice(45, 75), slice(70, 95))  # inside the cup
    flat, stripes = (float(im[centre].astype(np.float64).mean(axis=2).std()) for im in (plain, striped))
    assert 3 * flat < stripes, (flat, stripes)  # one shaded colour vs dark and light rings


# --------------------------------------------------------------------------------------------- episodes
def _moved(before: dict[str, npt.NDArray[np.float64]], after: dict[str, npt.NDArray[np.float64]],
           tolerance: float) -> list[str]:
    return [n for n in before if float(np.linalg.norm(after[n] - before[n])) > tolerance]


@pytest.mark.parametrize(("kind", "layout_seed"), [(ActionKind.BRING, 301), (ActionKind.PUT, 302),
                                                   (ActionKind.PICK_UP, 303), (ActionKind.DROP, 304),
                                                   (ActionKind.GO_TO_SEE, 305)])
def test_each_action_completes_in_a_drawn_home(kind: ActionKind, layout_seed: int) -> None:
    with HomeSimulator(SimConfig(layout_seed=layout_seed), 40 + layout_seed) as sim:
        assert sim.home == home_layout(layout_seed) and sim.world.home is sim.home
        spec = sim.spec_for(kind)
        before = sim.object_positions()
        held, seen = [], 0.0
        for _ in sim.perform(spec):
            held.append(sim.holding)
            if kind is ActionKind.GO_TO_SEE:
                seen = max(seen, sim.camera_visibility()[spec.place])
        after = sim.object_positions()
        name = spec.object_name
        assert sim.last_ground_truth is not None and sim.last_ground_truth.kind is kind
        if kind is ActionKind.BRING:
            assert sim.world.on_user_tray(str(name)) and _moved(before, after, 0.01) == [name]
        elif kind is ActionKind.PUT:
            assert sim.world.surface_place_of(str(name)) == spec.place and _moved(before, after, 0.01) == [name]
        elif kind is ActionKind.PICK_UP:
            assert sim.holding == name and _moved(before, after, 0.01) == [name]
        elif kind is ActionKind.DROP:
            assert name in held and sim.holding is None and sim.world.surface_place_of(str(name)) is None
        else:
            assert seen > 0.2 and _moved(before, after, 0.005) == []
