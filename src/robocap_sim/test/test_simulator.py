"""Tests of the pybullet home simulator: determinism, the five actions, observations, config validation."""

import hashlib
import math
import subprocess
import sys
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import pybullet
import pytest
from pybullet_utils import bullet_client

from robocap_data.domain import ActionKind, EpisodeRecording, GroundTruth
from robocap_msgs_py.frame_layout import IMAGE_HEIGHT, IMAGE_WIDTH, JOINT_NAMES
from robocap_sim.catalog import OBJECT_BY_NAME, OBJECTS, PLACE_BY_NAME, USER_XY
from robocap_sim.config import SimConfig
from robocap_sim.episode import ActionSpec, Observation
from robocap_sim.motion import arm_vector, solve_arm
from robocap_sim.robot import Robot
from robocap_sim.simulator import HomeSimulator, record_episode
from robocap_sim.world import upright_half_height

SEED = 0
HAND = JOINT_NAMES.index("hand_motor_joint")


@dataclass
class Run:
    """One action performed in a fresh world, with the world state sampled at every observation."""

    spec: ActionSpec
    observations: list[Observation]
    gt: GroundTruth
    before: dict[str, npt.NDArray[np.float64]]
    after: dict[str, npt.NDArray[np.float64]]
    object_z: list[float] = field(default_factory=list)
    base_xy: list[npt.NDArray[np.float64]] = field(default_factory=list)
    holding: list[str | None] = field(default_factory=list)
    place_visible: list[float] = field(default_factory=list)
    end_surface: str | None = None
    end_on_tray: bool = False
    end_holding: str | None = None


def _perform(kind: ActionKind, seed: int = SEED) -> Run:
    with HomeSimulator(SimConfig(), seed) as sim:
        spec = sim.spec_for(kind)
        before = sim.object_positions()
        obs_list: list[Observation] = []
        run = Run(spec, obs_list, GroundTruth(kind, None, spec.place, 0.0, 0.0), before, before)
        for obs in sim.perform(spec):
            obs_list.append(obs)
            if spec.object_name is not None:
                run.object_z.append(float(sim.object_positions()[spec.object_name][2]))
            run.base_xy.append(sim.robot.base_pose()[:2].copy())
            run.holding.append(sim.holding)
            if kind is ActionKind.GO_TO_SEE:
                run.place_visible.append(sim.camera_visibility()[spec.place])
        assert sim.last_ground_truth is not None
        run.gt = sim.last_ground_truth
        run.after = sim.object_positions()
        if spec.object_name is not None:
            run.end_surface = sim.world.surface_place_of(spec.object_name)
            run.end_on_tray = sim.world.on_user_tray(spec.object_name)
        run.end_holding = sim.holding
    return run


@pytest.fixture(scope="module")
def runs() -> dict[ActionKind, Run]:
    return {kind: _perform(kind) for kind in ActionKind}


def _moved(run: Run, tolerance: float = 0.01) -> list[str]:
    return [o.name for o in OBJECTS if np.linalg.norm(run.after[o.name] - run.before[o.name]) > tolerance]


def _digest(ep: EpisodeRecording) -> str:
    h = hashlib.sha256()
    for array in (ep.joints, ep.twist, ep.image, ep.times):
        h.update(np.ascontiguousarray(array).tobytes())
    return h.hexdigest()


# --------------------------------------------------------------------------------------------- observations
@pytest.mark.parametrize("kind", list(ActionKind))
def test_observations_are_well_formed(runs: dict[ActionKind, Run], kind: ActionKind) -> None:
    run = runs[kind]
    obs = run.observations
    assert 30 <= len(obs) <= 180, f"{kind.value}: {len(obs)} observations"
    for o in obs:
        assert o.image.shape == (IMAGE_HEIGHT, IMAGE_WIDTH, 3) and o.image.dtype == np.uint8
        assert o.joints.shape == (len(JOINT_NAMES),) and np.all(np.isfinite(o.joints))
        assert o.twist.shape == (3,) and np.all(np.isfinite(o.twist))
    times = np.array([o.t for o in obs])
    np.testing.assert_allclose(np.diff(times), 0.3, atol=1e-9)
    assert run.gt.start_time == obs[0].t and run.gt.end_time == obs[-1].t
    assert run.gt.kind is kind and run.gt.place == run.spec.place and run.gt.object_name == run.spec.object_name
    # the camera sees something varied, not a blank frame
    assert float(np.mean([o.image.std() for o in obs])) > 10.0


def test_images_show_the_object_while_it_is_handled(runs: dict[ActionKind, Run]) -> None:
    """While the hand holds the object, its colour fills a good part of the arm-camera image."""
    run = runs[ActionKind.PICK_UP]
    assert run.spec.object_name is not None
    color = np.array(OBJECT_BY_NAME[run.spec.object_name].color_rgba[:3]) * 255
    held = [o for o, h in zip(run.observations, run.holding, strict=True) if h is not None]
    assert held
    # shading scales the colour: compare chromaticity
    img = held[-1].image.astype(np.float64)
    chroma = img / np.maximum(img.sum(axis=2, keepdims=True), 1.0)
    target = color / color.sum()
    fraction = float(np.mean(np.linalg.norm(chroma - target, axis=2) < 0.03))
    assert fraction > 0.1, fraction


# --------------------------------------------------------------------------------------------- actions
def test_bring_travels_out_and_back_and_hands_over(runs: dict[ActionKind, Run]) -> None:
    run = runs[ActionKind.BRING]
    name = run.spec.object_name
    assert name is not None
    start = run.base_xy[0]
    far = max(float(np.linalg.norm(p - start)) for p in run.base_xy)
    assert far > 0.7 and float(np.linalg.norm(run.base_xy[-1] - start)) < 0.6
    hand = np.array([o.joints[HAND] for o in run.observations])
    closed_at = int(np.argmin(hand))
    assert hand[closed_at] < hand[0] - 0.2 and hand[closed_at:].max() > hand[closed_at] + 0.2  # close, then open
    assert any(h == name for h in run.holding) and run.end_holding is None
    assert _moved(run) == [name]
    assert run.end_on_tray
    assert math.dist(run.after[name][:2], USER_XY) < 0.9


def test_put_places_the_held_object_on_the_target_surface(runs: dict[ActionKind, Run]) -> None:
    run = runs[ActionKind.PUT]
    name = run.spec.object_name
    assert name is not None
    assert run.holding[0] == name and run.end_holding is None
    assert _moved(run) == [name]
    assert run.end_surface == run.spec.place
    place = PLACE_BY_NAME[run.spec.place]
    assert run.after[name][2] == pytest.approx(place.height + upright_half_height(OBJECT_BY_NAME[name]), abs=0.03)
    hand = np.array([o.joints[HAND] for o in run.observations])
    assert hand[-1] > hand[0] + 0.2  # the fingers opened to let go


def test_pick_up_lifts_and_keeps_holding(runs: dict[ActionKind, Run]) -> None:
    run = runs[ActionKind.PICK_UP]
    name = run.spec.object_name
    assert name is not None
    assert run.holding[0] is None and run.end_holding == name
    assert max(run.object_z) > run.before[name][2] + 0.1
    assert _moved(run) == [name]


def test_drop_lets_the_object_fall(runs: dict[ActionKind, Run]) -> None:
    run = runs[ActionKind.DROP]
    name = run.spec.object_name
    assert name is not None
    assert any(h == name for h in run.holding) and run.end_holding is None
    assert _moved(run) == [name]
    fall_per_period = -float(np.min(np.diff(run.object_z)))
    assert fall_per_period > 0.3, fall_per_period  # free fall, not a placing motion
    assert PLACE_BY_NAME[run.spec.place].height > 0.0
    assert run.after[name][2] < run.before[name][2] - 0.2
    assert run.end_surface is None


def test_go_to_see_looks_at_the_place_without_touching_anything(runs: dict[ActionKind, Run]) -> None:
    run = runs[ActionKind.GO_TO_SEE]
    assert run.spec.object_name is None
    assert _moved(run, tolerance=0.005) == []
    assert max(run.place_visible) > 0.2
    assert all(h is None for h in run.holding)
    start = run.base_xy[0]
    assert max(float(np.linalg.norm(p - start)) for p in run.base_xy) > 0.5


def test_twist_is_in_the_base_frame(runs: dict[ActionKind, Run]) -> None:
    """While driving, the base mostly moves forward: vx dominates vy in the base frame."""
    twist = np.array([o.twist for o in runs[ActionKind.BRING].observations])
    fast = np.hypot(twist[:, 0], twist[:, 1]) > 0.15
    assert fast.sum() >= 10
    assert np.mean(np.abs(twist[fast, 0])) > 2 * np.mean(np.abs(twist[fast, 1]))


# --------------------------------------------------------------------------------------------- robot model
@pytest.mark.parametrize(("grasp_z", "pitch"), [(0.05, math.pi / 2), (0.8, math.pi / 2), (1.0, math.pi / 2),
                                                (0.7, 0.6), (1.2, 1.0)])
def test_planner_arm_model_matches_the_urdf(grasp_z: float, pitch: float) -> None:
    """solve_arm (the planner's kinematics) puts the URDF's grasp point where it says, for any base pose."""
    client = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    try:
        robot = Robot(client, image_width=32, image_height=24, camera_fov_deg=60.0)
        sol = solve_arm(grasp_z, pitch)
        base = np.array([0.4, -0.3, 0.7])
        robot.reset(np.concatenate([base, arm_vector(sol.lift, sol.arm_flex, sol.wrist_flex, 0.3, 0.5)]))
        expected = base[:2] + sol.reach * np.array([math.cos(base[2]), math.sin(base[2])])
        got = robot.grasp_point()
        np.testing.assert_allclose(got[:2], expected, atol=1e-3)
        assert got[2] == pytest.approx(sol.grasp_z, abs=1e-3)
        if abs(pitch - math.pi / 2) < 1e-9 and sol.grasp_z == pytest.approx(grasp_z, abs=1e-6):
            _, rot = robot.link_frame(robot.hand_link)
            np.testing.assert_allclose(rot[:, 2], [0.0, 0.0, -1.0], atol=1e-6)  # hand points straight down
        np.testing.assert_allclose(robot.joint_positions()[JOINT_NAMES.index("torso_lift_joint")], sol.lift / 2,
                                   atol=1e-9)
    finally:
        client.disconnect()


# --------------------------------------------------------------------------------------------- determinism
def test_same_seed_same_bytes_different_seed_differs() -> None:
    a = record_episode(3, ActionKind.GO_TO_SEE)
    b = record_episode(3, ActionKind.GO_TO_SEE)
    c = record_episode(4, ActionKind.GO_TO_SEE)
    assert _digest(a) == _digest(b)
    assert a.ground_truth == b.ground_truth
    assert _digest(a) != _digest(c)
    assert a.joints.dtype == np.float32 and a.twist.dtype == np.float32 and a.image.dtype == np.uint8
    assert a.image.shape[1:] == (IMAGE_HEIGHT, IMAGE_WIDTH, 3) and a.seed == 3
    code = ("import hashlib, numpy as np\n"
            "from robocap_sim.simulator import record_episode\n"
            "from robocap_data.domain import ActionKind\n"
            "ep = record_episode(3, ActionKind.GO_TO_SEE)\n"
            "h = hashlib.sha256()\n"
            "for x in (ep.joints, ep.twist, ep.image, ep.times): h.update(np.ascontiguousarray(x).tobytes())\n"
            "print(h.hexdigest())\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True)
    assert out.stdout.strip().splitlines()[-1] == _digest(a)


def test_simulators_in_one_process_are_independent() -> None:
    def first_frames(sim: HomeSimulator, n: int) -> list[Observation]:
        return [obs for _, obs in zip(range(n), sim.perform(sim.spec_for(ActionKind.GO_TO_SEE)), strict=False)]

    with HomeSimulator(SimConfig(), 7) as alone:
        reference = first_frames(alone, 12)
    with HomeSimulator(SimConfig(), 7) as a, HomeSimulator(SimConfig(), 8) as b:
        ga, gb = a.perform(a.spec_for(ActionKind.GO_TO_SEE)), b.perform(b.spec_for(ActionKind.PICK_UP))
        interleaved = []
        for _ in range(12):
            interleaved.append(next(ga))
            next(gb)
    for x, y in zip(reference, interleaved, strict=True):
        assert x.t == y.t
        np.testing.assert_array_equal(x.joints, y.joints)
        np.testing.assert_array_equal(x.image, y.image)


# --------------------------------------------------------------------------------------------- endless use
def test_endless_use_keeps_the_world_feasible() -> None:
    with HomeSimulator(SimConfig(action_mix=(1.0, 0.0, 1.0, 0.0, 0.0)), 5) as sim:
        # bring, then the idle gap returns the handed-over object to a place
        spec = sim.spec_for(ActionKind.BRING)
        assert spec.object_name is not None
        list(sim.perform(spec))
        assert sim.world.on_user_tray(spec.object_name)
        last_t = sim.sim_time
        idle = list(sim.idle(1.5))
        assert len(idle) == 5 and idle[0].t == pytest.approx(last_t + 0.3)
        assert sim.world.band_place_of(spec.object_name) is not None
        # while holding, only put or drop are feasible
        spec = sim.spec_for(ActionKind.PICK_UP)
        list(sim.perform(spec))
        assert sim.holding == spec.object_name
        with pytest.raises(ValueError, match="not feasible"):
            sim.spec_for(ActionKind.GO_TO_SEE)
        for _ in range(3):
            nxt = sim.sample_action()
            if sim.holding is not None:
                assert nxt.kind in (ActionKind.PUT, ActionKind.DROP) and nxt.object_name == sim.holding
            else:
                assert nxt.kind in (ActionKind.BRING, ActionKind.PICK_UP)
            list(sim.perform(nxt))
            assert sim.last_ground_truth is not None and sim.last_ground_truth.kind is nxt.kind
            list(sim.idle(0.6))
        off_place = [o.name for o in OBJECTS if o.name != sim.holding and sim.world.band_place_of(o.name) is None]
        assert off_place == [] or sim.holding is not None


def test_bad_specs_are_rejected() -> None:
    with HomeSimulator(SimConfig(), 1) as sim:
        with pytest.raises(ValueError, match="place"):
            sim.perform(ActionSpec(ActionKind.GO_TO_SEE, None, "garage"))
        with pytest.raises(ValueError, match="object_name"):
            sim.perform(ActionSpec(ActionKind.BRING, "unicorn", "table"))
        with pytest.raises(ValueError, match=r"not on any place|is on"):
            sim.perform(ActionSpec(ActionKind.PICK_UP, "cup", _other_place(sim, "cup")))
        with pytest.raises(ValueError, match="duration_s"):
            sim.idle(-1.0)
    with pytest.raises(RuntimeError, match="closed"):
        sim.sample_action()


def _other_place(sim: HomeSimulator, name: str) -> str:
    here = sim.world.band_place_of(name)
    return next(p for p in PLACE_BY_NAME if p != here)


# --------------------------------------------------------------------------------------------- config
@pytest.mark.parametrize(("kwargs", "field_name"), [
    ({"period_s": 0.0}, "period_s"),
    ({"physics_hz": 10}, "physics_hz"),
    ({"period_s": 0.3, "physics_hz": 245}, "period_s*physics_hz"),
    ({"control_substeps": 0}, "control_substeps"),
    ({"image_width": 4}, "image_width"),
    ({"action_mix": (1.0, 1.0)}, "action_mix"),
    ({"action_mix": (1.0, -1.0, 1.0, 1.0, 1.0)}, "action_mix[1]"),
    ({"action_mix": (0.0, 0.0, 0.0, 0.0, 0.0)}, "action_mix"),
    ({"speed_range": (1.3, 0.7)}, "speed_range[1]"),
    ({"speed_range": (0.1, 1.0)}, "speed_range[0]"),
    ({"idle_between_actions_s": -1.0}, "idle_between_actions_s"),
    ({"approach_angle_max": 1.0}, "approach_angle_max"),
    ({"base_speed": float("nan")}, "base_speed"),
])
def test_config_validation(kwargs: dict[str, object], field_name: str) -> None:
    with pytest.raises(ValueError, match=field_name.replace("[", r"\[").replace("]", r"\]").replace("*", r"\*")):
        SimConfig(**kwargs)  # type: ignore[arg-type]


def test_config_defaults() -> None:
    c = SimConfig()
    assert (c.period_s, c.physics_hz, c.image_width, c.image_height) == (0.3, 240, 160, 120)
    assert c.steps_per_period == 72 and c.speed_range == (0.7, 1.3)
    assert c.mix_weight(ActionKind.DROP) == 1.0
