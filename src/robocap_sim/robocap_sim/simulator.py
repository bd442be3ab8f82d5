"""Public API of the simulated home: one world, one robot, one pybullet DIRECT client per HomeSimulator.

Time only advances by physics steps; an Observation is taken every config.period_s of simulated time (after
the steps of that period), both during actions (perform) and between them (idle). Same seed and same call
sequence give bitwise identical observations, in one process or across processes.

Endless use (ROS node): call sample_action / perform / idle repeatedly. sample_action only proposes actions
that are feasible now: while the robot holds an object, only put or drop of that object. idle() first tidies
up, outside any action, as the user would: objects that rest on no place's reachable band and are not held
(handed over on the user's tray after bring, lying on the floor after drop) are put back on a random free
spot of a random place. A put while the hand is empty first puts the object into the gripper (setup,
before the action's first observation), exactly as a recorded put episode starts.
"""

import contextlib
import math
import operator
import os
import sys
from collections.abc import Iterator, Sequence
from types import TracebackType

import numpy as np
import numpy.typing as npt
import pybullet
from pybullet_utils import bullet_client

from robocap_data.domain import ActionKind, EpisodeRecording, GroundTruth
from robocap_sim.catalog import home_layout
from robocap_sim.config import SimConfig
from robocap_sim.episode import ActionSpec, Observation
from robocap_sim.executive import Executive, Trajectory
from robocap_sim.robot import COMMAND_SIZE, Robot
from robocap_sim.world import WALL_HALF_SPAN, World


@contextlib.contextmanager
def _stdout_silenced() -> Iterator[None]:
    """pybullet's C core prints 'argv[0]=' to file descriptor 1 on connect; keep CLI and node output clean."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 1)
            yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


class HomeSimulator:
    """A home with the HSR-like robot that performs actions and emits observations."""

    def __init__(self, config: SimConfig, seed: int) -> None:
        try:
            seed = operator.index(seed)
        except TypeError:
            raise ValueError(f"HomeSimulator seed={seed!r}: must be an int >= 0") from None
        if seed < 0:
            raise ValueError(f"HomeSimulator seed={seed!r}: must be an int >= 0")
        self.config = config
        self.seed = seed
        world_seq, action_seq = np.random.SeedSequence(seed).spawn(2)
        self._rng = np.random.default_rng(action_seq)
        with _stdout_silenced():
            self._p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
        p = self._p
        p.setPhysicsEngineParameter(fixedTimeStep=config.time_step, numSolverIterations=config.solver_iterations,
                                    deterministicOverlappingPairs=1)
        p.setGravity(0.0, 0.0, -9.81)
        self.home = home_layout(config.layout_seed)
        """The home of config.layout_seed (the default home for -1)."""
        self.world = World(p, np.random.default_rng(world_seq), walls=config.walls, home=self.home)
        self.robot = Robot(p, image_width=config.image_width, image_height=config.image_height,
                           camera_fov_deg=config.camera_fov_deg)
        self.executive = Executive(self.world, self.robot, config)
        self.robot.reset(self.executive.setpoint)
        for _ in range(round(config.settle_s * config.physics_hz)):
            p.stepSimulation()
        self._steps = 0
        self._closed = False
        self.last_ground_truth: GroundTruth | None = None
        """Ground truth of the last fully consumed perform()."""

    # ----------------------------------------------------------------------------------------- time
    @property
    def sim_time(self) -> float:
        """Simulated seconds since the clock started (after the world settled)."""
        return self._steps / self.config.physics_hz

    def _observe(self) -> Observation:
        return Observation(t=self.sim_time, joints=self.robot.joint_positions(), twist=self.robot.base_twist(),
                           image=self.robot.camera_image())

    def _run(self, trajectory: Trajectory) -> Iterator[Observation]:
        c = self.config
        n = max(1, round(trajectory.duration * c.physics_hz))
        h = 0.5 / c.physics_hz
        spp = c.steps_per_period
        for k in range(n):
            if k % c.control_substeps == 0:
                t = min((k + c.control_substeps) / c.physics_hz, trajectory.duration)
                q = trajectory.at(t)
                qd = (trajectory.at(min(t + h, trajectory.duration)) - trajectory.at(max(t - h, 0.0))) / (2 * h)
                self.robot.command(q, qd)
            self._p.stepSimulation()
            self._steps += 1
            if self._steps % spp == 0:
                yield self._observe()
        self.robot.command(trajectory.at(trajectory.duration), np.zeros(COMMAND_SIZE))

    def _hold_until_boundary(self) -> Iterator[Observation]:
        self.robot.command(self.executive.setpoint, np.zeros(COMMAND_SIZE))
        spp = self.config.steps_per_period
        while self._steps % spp != 0:
            self._p.stepSimulation()
            self._steps += 1
            if self._steps % spp == 0:
                yield self._observe()

    # ----------------------------------------------------------------------------------------- actions
    def perform(self, spec: ActionSpec) -> Iterator[Observation]:
        """Carry out one action; the iterator yields one Observation per period and, once exhausted, has set
        last_ground_truth. The spec is checked at call time (ValueError if it cannot start now). Abandoning
        the iterator early leaves the robot mid-motion and last_ground_truth None."""
        self._check_open()
        self._validate(spec)
        self.last_ground_truth = None
        return self._perform(spec)

    def _perform(self, spec: ActionSpec) -> Iterator[Observation]:
        if spec.kind is ActionKind.PUT and (self.executive.hold is None
                                            or self.executive.hold.name != spec.object_name):
            assert spec.object_name is not None
            self.executive.setup_hold(spec.object_name)
        first: float | None = None
        last = self.sim_time
        for trajectory in self.executive.script(spec, self._rng):
            for obs in self._run(trajectory):
                first = obs.t if first is None else first
                last = obs.t
                yield obs
        for obs in self._hold_until_boundary():
            first = obs.t if first is None else first
            last = obs.t
            yield obs
        if first is None:  # an empty action: still emit one observation
            for obs in self._run(_Hold(self.executive.setpoint, self.config.period_s)):
                first = obs.t if first is None else first
                last = obs.t
                yield obs
        assert first is not None
        self.last_ground_truth = GroundTruth(spec.kind, spec.object_name, spec.place, first, last)

    def idle(self, duration_s: float) -> Iterator[Observation]:
        """Hold still for duration_s (rounded to whole periods), after tidying up (see module docstring)."""
        self._check_open()
        if not (math.isfinite(duration_s) and duration_s >= 0.0):
            raise ValueError(f"idle duration_s={duration_s!r}: must be finite and >= 0")
        return self._idle(duration_s)

    def _idle(self, duration_s: float) -> Iterator[Observation]:
        self._tidy()
        periods = round(duration_s / self.config.period_s)
        if periods > 0:
            yield from self._run(_Hold(self.executive.setpoint, periods * self.config.period_s))
            yield from self._hold_until_boundary()

    def _tidy(self) -> None:
        self.robot.restore_collisions()
        held = self.executive.hold.name if self.executive.hold is not None else None
        for obj in self.home.objects:
            if obj.name != held and self.world.band_place_of(obj.name) is None:
                self.world.place_on_random_spot(obj, self._rng)

    # ----------------------------------------------------------------------------------------- sampling
    def _band_objects(self) -> list[str]:
        held = self.executive.hold.name if self.executive.hold is not None else None
        return [o.name for o in self.home.objects if o.name != held and self.world.band_place_of(o.name) is not None]

    def feasible_kinds(self) -> list[ActionKind]:
        """Action kinds that can start in the current state."""
        if self.executive.hold is not None:
            return [ActionKind.PUT, ActionKind.DROP]
        kinds = [ActionKind.GO_TO_SEE]
        if self._band_objects():
            kinds = [ActionKind.BRING, ActionKind.PUT, ActionKind.PICK_UP, ActionKind.DROP, ActionKind.GO_TO_SEE]
        return kinds

    def sample_action(self) -> ActionSpec:
        """A random feasible action, kinds weighted by config.action_mix (renormalised over feasible kinds;
        if all feasible kinds have weight 0: put when holding, else go_to_see)."""
        self._check_open()
        kinds = self.feasible_kinds()
        weights = np.array([self.config.mix_weight(k) for k in kinds], dtype=np.float64)
        if weights.sum() <= 0.0:
            kind = ActionKind.PUT if self.executive.hold is not None else ActionKind.GO_TO_SEE
        else:
            kind = kinds[int(self._rng.choice(len(kinds), p=weights / weights.sum()))]
        return self.spec_for(kind)

    def spec_for(self, kind: ActionKind) -> ActionSpec:
        """A random feasible spec of one kind; ValueError if that kind cannot start now."""
        self._check_open()
        if kind not in self.feasible_kinds():
            holding = self.executive.hold.name if self.executive.hold is not None else None
            raise ValueError(f"spec_for({kind.value}): not feasible now (robot holds {holding!r}; feasible: "
                             f"{[k.value for k in self.feasible_kinds()]})")
        rng = self._rng
        lo, hi = self.config.speed_range
        speed = float(rng.uniform(lo, hi))
        angle = float(rng.uniform(-self.config.approach_angle_max, self.config.approach_angle_max))
        hold = self.executive.hold
        here = self.executive.at_place
        if kind is ActionKind.GO_TO_SEE:
            choices = [p.name for p in self.home.places if p.name != here]
            return ActionSpec(kind, None, choices[int(rng.integers(len(choices)))], speed, angle)
        if hold is not None:
            name = hold.name
            if kind is ActionKind.DROP:
                return ActionSpec(kind, name, hold.from_place or (here or self.home.places[0].name), speed, angle)
            return ActionSpec(kind, name, self._put_target(name, avoid=hold.from_place or here), speed, angle)
        objects = self._band_objects()
        name = objects[int(rng.integers(len(objects)))]
        source = self.world.band_place_of(name)
        assert source is not None
        if kind is ActionKind.PUT:
            return ActionSpec(kind, name, self._put_target(name, avoid=source), speed, angle)
        return ActionSpec(kind, name, source, speed, angle)

    def _put_target(self, name: str, avoid: str | None) -> str:
        obj = self.home.object_by_name[name]
        probe = np.random.default_rng(self._rng.integers(2**32))
        with_room = [p.name for p in self.home.places
                     if self.world.sample_spot(p.name, obj, probe, exclude=name) is not None]
        preferred = [n for n in with_room if n != avoid] or with_room or [p.name for p in self.home.places]
        return preferred[int(self._rng.integers(len(preferred)))]

    def _validate(self, spec: ActionSpec) -> None:
        if spec.place not in self.home.place_by_name:
            raise ValueError(f"ActionSpec.place={spec.place!r}: not a catalog place "
                             f"({sorted(self.home.place_by_name)})")
        if not (0.2 <= spec.speed <= 3.0):
            raise ValueError(f"ActionSpec.speed={spec.speed!r}: must be in [0.2, 3.0]")
        if not (math.isfinite(spec.approach_angle) and abs(spec.approach_angle) <= 0.6):
            raise ValueError(f"ActionSpec.approach_angle={spec.approach_angle!r}: must be in [-0.6, 0.6]")
        if spec.kind is ActionKind.GO_TO_SEE:
            if spec.object_name is not None:
                raise ValueError(f"ActionSpec.object_name={spec.object_name!r}: must be None for go_to_see")
            if self.executive.hold is not None:
                raise ValueError(f"go_to_see: robot holds {self.executive.hold.name!r}; put or drop it first")
            return
        if spec.object_name not in self.home.object_by_name:
            raise ValueError(f"ActionSpec.object_name={spec.object_name!r}: not a catalog object")
        hold = self.executive.hold
        if hold is not None and (spec.object_name != hold.name or spec.kind not in (ActionKind.PUT, ActionKind.DROP)):
            raise ValueError(f"{spec.kind.value} {spec.object_name!r}: robot holds {hold.name!r}; "
                             "only put or drop of that object are feasible")
        if hold is None and spec.kind is not ActionKind.PUT:
            where = self.world.band_place_of(spec.object_name)
            if where != spec.place:
                raise ValueError(f"{spec.kind.value} {spec.object_name!r} from {spec.place!r}: the object is "
                                 f"{'on ' + repr(where) if where else 'not on any place'}")

    # ----------------------------------------------------------------------------------------- queries
    def object_positions(self) -> dict[str, npt.NDArray[np.float64]]:
        """World position of every catalog object (catalog order)."""
        return {o.name: self.world.object_position(o.name) for o in self.home.objects}

    def camera_visibility(self) -> dict[str, float]:
        """Fraction of the arm-camera image covered by each place and object now (for tests and checks)."""
        mask = self.robot.camera_segmentation()
        total = mask.size
        return {name: float(np.count_nonzero(mask == body)) / total
                for body, name in sorted(self.world.body_names.items())}

    def render_third_person(self, width: int = 320, height: int = 240) -> npt.NDArray[np.uint8]:
        """RGB overview image [height, width, 3] of the robot and what it works on (crowd-worker videos)."""
        self._check_open()
        if not (8 <= width <= 4096 and 8 <= height <= 4096):
            raise ValueError(f"render_third_person: width={width}, height={height} must be in [8, 4096]")
        return self.robot.render_third_person(width, height, avoid_xy=self.home.user_xy, room_half=WALL_HALF_SPAN - 0.3)

    @property
    def holding(self) -> str | None:
        """Name of the object in the gripper, or None."""
        return self.executive.hold.name if self.executive.hold is not None else None

    # ----------------------------------------------------------------------------------------- lifetime
    def _check_open(self) -> None:
        if self._closed:
            raise RuntimeError("HomeSimulator is closed")

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        if not self._closed:
            self._closed = True
            self._p.disconnect()

    def __enter__(self) -> "HomeSimulator":
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


class _Hold:
    """Constant set-points for a while (a Trajectory)."""

    def __init__(self, setpoint: npt.NDArray[np.float64], duration: float) -> None:
        self._q = setpoint.copy()
        self.duration = duration

    def at(self, t: float) -> npt.NDArray[np.float64]:
        return self._q


def record_episode(seed: int, kind: ActionKind, config: SimConfig | None = None) -> EpisodeRecording:
    """A fresh world from the seed and one action of that kind (object, place, speed, approach from the seed)."""
    cfg = config if config is not None else SimConfig()
    with HomeSimulator(cfg, seed) as sim:
        spec = sim.spec_for(kind)
        observations = list(sim.perform(spec))
        gt = sim.last_ground_truth
    assert gt is not None
    return stack_observations(observations, gt, seed)


def stack_observations(observations: Sequence[Observation], gt: GroundTruth, seed: int) -> EpisodeRecording:
    """The observations of one action as an episode recording (float32 joints and twist, uint8 images)."""
    return EpisodeRecording(
        joints=np.stack([o.joints for o in observations]).astype(np.float32),
        twist=np.stack([o.twist for o in observations]).astype(np.float32),
        image=np.stack([o.image for o in observations]),
        times=np.array([o.t for o in observations], dtype=np.float64),
        ground_truth=gt,
        seed=seed,
    )


__all__ = ["HomeSimulator", "record_episode", "stack_observations"]
