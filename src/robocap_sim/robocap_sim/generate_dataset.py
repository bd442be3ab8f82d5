"""Generate the training dataset: simulate episodes in parallel, caption them, write them atomically.

    ros2 run robocap_sim generate_dataset --episodes 50 --captions-per-episode 20 --seed 0 --out DIR \
        [--workers N] [--video] [--overwrite] [--captions-csv FILE] [--layout-seeds 1-40]

Defaults follow the paper (section 2.2): 50 episodes, 10 per action (in a seeded shuffled order), 20 captions
each. The same --seed gives a bitwise identical dataset whatever --workers is. --layout-seeds records each episode
(stream mode: each run) in a home drawn from those layout seeds (robocap_sim.catalog.home_layout); without it every
episode is in the default home, as before.
"""

from __future__ import annotations

import argparse
import dataclasses
import multiprocessing
import os
import signal
import sys
import time
from collections.abc import Generator, Mapping, Sequence
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, NoReturn

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from robocap_data.dataset import (
    CaptionCsvError,
    DatasetError,
    DatasetWriter,
    episode_id,
    import_captions,
    write_video,
)
from robocap_data.domain import ACTION_KINDS, ActionKind, EpisodeRecording
from robocap_msgs_py.cli import OneLineParser, fail, parse_seed_set
from robocap_msgs_py.config import (
    ConfigError,
    OptionTable,
    add_options,
    locate,
    replace_path,
    setting,
    to_dict,
    validate,
)
from robocap_msgs_py.files import sha256_file
from robocap_msgs_py.frame_layout import DEFAULT_LAYOUT, IMAGE_HEIGHT, IMAGE_WIDTH, OBSERVATION_PERIOD_S
from robocap_msgs_py.jsonable import to_jsonable
from robocap_sim.captions import CaptionConfig, CaptionError, generate_captions

GENERATOR_NAME: Final[str] = "robocap_sim.generate_dataset"
MODES: Final[tuple[str, ...]] = ("isolated", "stream")
_MODE_FIELDS: Final[tuple[str, ...]] = ("workers", "mode", "stream_group")
"""Not part of the manifest's generator config (an isolated dataset's episodes digest stays what it was); the mode
and the stream settings are recorded beside it, as generator.mode and generator.stream."""
_UNRECORDED_FIELDS: Final[tuple[str, ...]] = ("layout_seeds",)
"""Not part of the manifest's generator config either (a default-home dataset's episodes digest stays what it was);
given layout seeds are recorded beside it, as generator.layout_seeds."""
LAYOUT_STREAM: Final[int] = 2
"""spawn_key of the SeedSequence that shuffles the layout seeds (0 and 1 are plan_episodes' streams)."""
MAX_EPISODES: Final[int] = 100_000
"""More is no dataset anyone can store (about 5 MB per episode)."""


@dataclass(frozen=True)
class GeneratorConfig:
    """What to generate. Paper defaults: 50 episodes, 10 per action."""

    episodes: int = setting(50, "Number of episodes, a multiple of 5 (equal per action; paper: 50)",
                            range=(1, MAX_EPISODES))
    seed: int = setting(0, "Master seed; every episode's simulator and caption seeds derive from it (numpy "
                           "SeedSequence)", range=(0, 2**63 - 1))
    workers: int = setting(0, "Simulation processes (0 = one per CPU core); does not change the output",
                           range=(0, 1024))
    video: bool = setting(False, "Also write a third-person mp4 per episode (what the paper showed the crowd "
                                 "workers)")
    video_width: int = setting(320, "Width of the third-person video", unit="px", range=(16, 4096))
    video_height: int = setting(240, "Height of the third-person video", unit="px", range=(16, 4096))
    mode: str = setting("isolated", "isolated: each episode one action from a fresh start (the paper); stream: "
                                    "continuous runs of --stream-group actions, each following the last as live, "
                                    "each episode the segment the segmenter closes (boundary hints, as the live "
                                    "node), kinds as the live simulator draws them", choices=MODES)
    stream_group: int = setting(10, "Stream mode: actions per continuous run (each run starts from a fresh world)",
                                range=(1, 10_000))
    layout_seeds: str = setting("", "Home layouts to record in, as seeds of robocap_sim.catalog.home_layout: ranges "
                                    "and values like 1-40 or 3,5,9; each episode (stream: each run) gets one, "
                                    "drawn from --seed; empty: the default home")

    def __post_init__(self) -> None:
        validate(self)
        try:
            parse_seed_set(self.layout_seeds) if self.layout_seeds else ()
        except ValueError as e:
            raise ConfigError("layout_seeds", str(e)) from None
        if self.mode == "stream":
            return
        if self.episodes % len(ACTION_KINDS):
            raise ConfigError(
                "episodes", f"must be a positive multiple of {len(ACTION_KINDS)} (the same number of episodes for "
                            f"each action; the paper uses 50), got {self.episodes}")

    @property
    def layout_seed_set(self) -> tuple[int, ...]:
        """The layout seeds named by layout_seeds (empty: the default home)."""
        return parse_seed_set(self.layout_seeds) if self.layout_seeds else ()

    def resolved_workers(self) -> int:
        """Number of processes to use: ``workers``, or the CPU count when it is 0, at most ``episodes``."""
        n = self.workers or (os.cpu_count() or 1)
        return max(1, min(n, self.episodes))


@dataclass(frozen=True)
class PlannedEpisode:
    """What one episode will be: its action and the seeds of its simulation and captions."""

    index: int
    kind: ActionKind
    sim_seed: int
    caption_seed: int
    layout_seed: int | None = None
    """Home layout of the episode (None: the default home)."""


def plan_layouts(seed: int, layout_seeds: Sequence[int], count: int) -> list[int | None]:
    """The layout of each of ``count`` episodes (or runs): the seed set in an order shuffled by ``seed``, reshuffled
    each time it is used up (so layouts are used as evenly as possible); all None without layout seeds."""
    if not layout_seeds:
        return [None] * count
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(LAYOUT_STREAM,)))
    out: list[int | None] = []
    while len(out) < count:
        out.extend(int(layout_seeds[int(i)]) for i in rng.permutation(len(layout_seeds)))
    return out[:count]


def plan_episodes(seed: int, episodes: int, layout_seeds: Sequence[int] = ()) -> list[PlannedEpisode]:
    """Kinds (equal counts, seeded shuffled order), per-episode seeds derived from ``seed`` and, with layout seeds,
    each episode's layout (plan_layouts; the kinds and seeds are the same with or without)."""
    if episodes % len(ACTION_KINDS):
        raise ValueError(f"episodes: must be a multiple of {len(ACTION_KINDS)}, got {episodes}")
    order_ss, episodes_ss = np.random.SeedSequence(seed).spawn(2)
    kinds = [k for k in ACTION_KINDS for _ in range(episodes // len(ACTION_KINDS))]
    order = np.random.default_rng(order_ss).permutation(episodes)
    layouts = plan_layouts(seed, layout_seeds, episodes)
    plan = []
    for i, child in enumerate(episodes_ss.spawn(episodes)):
        sim_ss, cap_ss = child.spawn(2)
        plan.append(PlannedEpisode(
            index=i,
            kind=kinds[int(order[i])],
            sim_seed=int(sim_ss.generate_state(1, np.uint32)[0]),
            caption_seed=int(cap_ss.generate_state(1, np.uint32)[0]),
            layout_seed=layouts[i],
        ))
    return plan


@dataclass(frozen=True)
class GenerationReport:
    """What :func:`generate` did."""

    path: Path
    episodes: int
    frames: int
    simulated_seconds: float
    """Sum over episodes of frames x observation period."""
    wall_seconds: float
    workers: int
    bytes_on_disk: int


# ------------------------------------------------------------------------------------------ worker side

@dataclass(frozen=True)
class _Task:
    index: int
    kind: str
    seed: int
    sim_config: Any
    video_path: str | None
    """Where the worker writes the episode's mp4 (inside the writer's temporary directory), or None."""
    video_size: tuple[int, int]


_Result = tuple[int, EpisodeRecording, bool]


def record_with_video(seed: int, kind: ActionKind, config: Any, video_path: Path, size: tuple[int, int] = (320, 240),
                      fps: float | None = None) -> EpisodeRecording:
    """Like ``record_episode`` (same arrays), also writing a third-person mp4 with one frame per observation."""
    from robocap_sim.simulator import HomeSimulator, stack_observations

    frames: list[npt.NDArray[np.uint8]] = []
    observations = []
    with HomeSimulator(config, seed) as sim:
        spec = sim.spec_for(kind)
        for obs in sim.perform(spec):  # rendering the overview camera does not touch the physics
            observations.append(obs)
            frames.append(sim.render_third_person(*size))
        gt = sim.last_ground_truth
    assert gt is not None
    write_video(video_path, frames, fps if fps is not None else 1.0 / float(config.period_s))
    return stack_observations(observations, gt, seed)


def _record(task: _Task) -> _Result:
    """Worker: simulate one episode (each call builds its own HomeSimulator with its own pybullet client)."""
    from robocap_sim.simulator import record_episode

    kind = ActionKind(task.kind)
    if task.video_path is None:
        return task.index, record_episode(task.seed, kind, task.sim_config), False
    rec = record_with_video(task.seed, kind, task.sim_config, Path(task.video_path), task.video_size)
    return task.index, rec, True


def _results(tasks: list[_Task], workers: int) -> Generator[_Result, None, None]:
    if workers <= 1:
        for t in tasks:
            yield _record(t)
        return
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(processes=workers) as pool:
        yield from pool.imap(_record, tasks, chunksize=1)


# ------------------------------------------------------------------------------------------ core


def _sim_config_or_default(sim_config: Any) -> Any:
    if sim_config is not None:
        return sim_config
    from robocap_sim.config import SimConfig

    return SimConfig()


def _in_layout(sim_config: Any, layout_seed: int | None) -> Any:
    """The simulator config for one episode's layout (the config itself for None; a plain mapping, as tests pass,
    gets the key)."""
    if layout_seed is None:
        return sim_config
    if isinstance(sim_config, Mapping):
        return {**sim_config, "layout_seed": layout_seed}
    return dataclasses.replace(sim_config, layout_seed=layout_seed)


def _recorded_layout(sim_config: Any, layout_seed: int | None) -> int | None:
    """The layout seed an episode records: the planned one, else the config's own (None for the default home)."""
    if layout_seed is not None:
        return layout_seed
    own = (sim_config.get("layout_seed", -1) if isinstance(sim_config, Mapping)
           else getattr(sim_config, "layout_seed", -1))
    return int(own) if isinstance(own, int) and own >= 0 else None


def generate(out: str | os.PathLike[str], config: GeneratorConfig | None = None, *,
             caption_config: CaptionConfig | None = None, sim_config: Any = None, overwrite: bool = False,
             captions_csv: str | os.PathLike[str] | None = None, progress: bool = True) -> GenerationReport:
    """Simulate, caption and write a dataset to ``out`` atomically. Raises DatasetError, CaptionCsvError,
    CaptionError or ValueError for bad input before anything is simulated where it can be known then."""
    config = config or GeneratorConfig()
    caption_config = caption_config or CaptionConfig()
    sim_config = _sim_config_or_default(sim_config)
    if getattr(sim_config, "image_width", IMAGE_WIDTH) != IMAGE_WIDTH or \
            getattr(sim_config, "image_height", IMAGE_HEIGHT) != IMAGE_HEIGHT:
        raise ValueError(f"sim_config: the dataset format needs {IMAGE_WIDTH}x{IMAGE_HEIGHT} images")
    generator_info: dict[str, Any] = {
        "name": GENERATOR_NAME,
        "config": {k: v for k, v in to_dict(config).items() if k not in _MODE_FIELDS + _UNRECORDED_FIELDS},
        "mode": config.mode,
    }
    layout_seeds = config.layout_seed_set
    if layout_seeds:
        generator_info["layout_seeds"] = list(layout_seeds)
    if config.mode == "stream":
        if captions_csv is not None or config.video:
            raise ValueError("mode: stream datasets take neither --captions-csv nor --video (episodes are known only "
                             "once the segmenter has closed them)")
        return _generate_stream(out, config, caption_config, sim_config, overwrite, progress, generator_info)
    plan = plan_episodes(config.seed, config.episodes, layout_seeds)
    ids = [episode_id(p.index) for p in plan]
    human = import_captions(captions_csv, ids) if captions_csv is not None else {}
    workers = config.resolved_workers()
    if captions_csv is not None:
        generator_info["captions_csv_sha256"] = sha256_file(captions_csv)
    period = float(getattr(sim_config, "period_s", OBSERVATION_PERIOD_S))
    start = time.perf_counter()
    layout = dataclasses.replace(DEFAULT_LAYOUT, period_s=period)
    with DatasetWriter(out, overwrite=overwrite, layout=layout) as writer:
        tasks = [_Task(p.index, p.kind.value, p.sim_seed, _in_layout(sim_config, p.layout_seed),
                       str(writer.scratch_video_path(p.index)) if config.video else None,
                       (config.video_width, config.video_height)) for p in plan]
        _write_episodes(writer, tasks, plan, human, caption_config, workers, progress)
        path = writer.commit(seed=config.seed, caption_config=caption_config, sim_config=sim_config,
                             generator=to_jsonable(generator_info))
    wall = time.perf_counter() - start
    frames = sum(e.frames for e in writer.entries)
    size = sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return GenerationReport(path=path, episodes=len(plan), frames=frames,
                            simulated_seconds=frames * period, wall_seconds=wall,
                            workers=workers, bytes_on_disk=size)


def _write_episodes(writer: DatasetWriter, tasks: list[_Task], plan: list[PlannedEpisode],
                    human: dict[str, tuple[str, ...]], caption_config: CaptionConfig, workers: int,
                    progress: bool) -> None:
    with closing(_results(tasks, workers)) as results, \
            tqdm(total=len(plan), desc="episodes", unit="ep", disable=not progress, file=sys.stderr) as bar:
        for index, recording, has_video in results:
            planned = plan[index]
            eid = episode_id(index)
            if eid in human:
                captions: Sequence[str] = human[eid]
                source, caption_seed = "human", None
            else:
                rng = np.random.default_rng(planned.caption_seed)
                captions = generate_captions(recording.ground_truth, caption_config, rng)
                source, caption_seed = "grammar", planned.caption_seed
            if recording.ground_truth.kind is not planned.kind:
                raise RuntimeError(f"{eid}: simulator recorded {recording.ground_truth.kind} for {planned.kind}")
            writer.add(recording, captions, caption_source=source, caption_seed=caption_seed,
                       video_file=tasks[index].video_path if has_video else None,
                       layout_seed=_recorded_layout(tasks[index].sim_config, planned.layout_seed))
            bar.update(1)


# ------------------------------------------------------------------------------------------ stream mode


@dataclass(frozen=True)
class PlannedGroup:
    """One continuous run of the stream mode: its world and action seed, and its episodes' caption seeds."""

    index: int
    sim_seed: int
    caption_seeds: tuple[int, ...]
    layout_seed: int | None = None
    """Home layout of the run (None: the default home)."""


def plan_groups(seed: int, groups: int, group_size: int, layout_seeds: Sequence[int] = ()) -> list[PlannedGroup]:
    """Per-group seeds derived from ``seed`` (numpy SeedSequence; independent of the number of workers), and each
    group's layout with layout seeds (plan_layouts)."""
    layouts = plan_layouts(seed, layout_seeds, groups)
    out = []
    for i, child in enumerate(np.random.SeedSequence(seed).spawn(groups)):
        sim_ss, cap_ss = child.spawn(2)
        # A run closes at most as many segments as it has actions, plus a few split pieces.
        caption_seeds = tuple(int(x) for x in cap_ss.generate_state(2 * group_size + 8, np.uint32))
        out.append(PlannedGroup(i, int(sim_ss.generate_state(1, np.uint32)[0]), caption_seeds, layouts[i]))
    return out


@dataclass(frozen=True)
class StreamSegment:
    """One episode of the stream mode: the frames the segmenter closed, and the action they overlap most."""

    recording: EpisodeRecording
    action_index: int
    """Index of the action in its run."""
    closed_by: str


@dataclass(frozen=True)
class StreamRun:
    """What one continuous run gave: its episodes, and how segmentation went against its ground truth."""

    segments: tuple[StreamSegment, ...]
    actions: int
    split: int
    """Actions closed as more than one segment."""
    merged: int
    """Segments overlapping more than one action."""
    lost: int
    """Actions no segment overlaps."""
    spurious: int
    """Segments overlapping no action (not written)."""


_NO_IMAGE = np.zeros((0, 0, 3), dtype=np.uint8)


def record_stream(seed: int, actions: int, config: Any = None, boundary: Any = None) -> StreamRun:
    """One continuous run, as the simulator node performs it (idle, then a drawn action, ...; a still tail), cut into
    episodes by the live segmenter's own code: robocap_data.stream.boundaries with the executive's boundary hint after
    each action's last frame. Each segment is paired with the action it overlaps most (as the live graph pairs
    captions); its ground truth times are clipped to the segment."""
    import dataclasses as dc

    from robocap_data.domain import GroundTruth
    from robocap_data.stream.boundaries import ActionSegment, ActionSegmenter, BoundaryConfig
    from robocap_data.stream.frames import Frame
    from robocap_sim.simulator import HomeSimulator

    config = _sim_config_or_default(config)
    segmenter = ActionSegmenter(boundary if boundary is not None else BoundaryConfig())
    observations: list[Any] = []
    truths: list[GroundTruth] = []
    segments: list[ActionSegment] = []

    def push(obs: Any) -> None:
        observations.append(obs)
        frame = Frame(round(obs.t * 1e9), obs.joints, obs.twist, _NO_IMAGE)
        segments.extend(segmenter.push(frame))

    with HomeSimulator(config, seed) as sim:
        for index in range(actions):
            for obs in sim.idle(config.idle_between_actions_s):
                push(obs)
            for obs in sim.perform(sim.sample_action()):
                push(obs)
            gt = sim.last_ground_truth
            assert gt is not None
            truths.append(gt)
            segments.extend(segmenter.boundary(round(gt.end_time * 1e9), str(index)))
        for obs in sim.idle(config.idle_between_actions_s):
            push(obs)
    segments.extend(segmenter.flush())
    by_stamp = {round(o.t * 1e9): i for i, o in enumerate(observations)}
    spans = [(round(t.start_time * 1e9), round(t.end_time * 1e9)) for t in truths]
    covered: list[int] = [0] * len(truths)
    out: list[StreamSegment] = []
    merged = spurious = 0
    for segment in segments:
        overlaps = [min(segment.end_stamp_ns, e) - max(segment.start_stamp_ns, s) for s, e in spans]
        touching = [i for i, o in enumerate(overlaps) if o >= 0]
        if not touching:
            spurious += 1
            continue
        merged += len(touching) > 1
        for i in touching:
            covered[i] += 1
        index = max(touching, key=lambda i: overlaps[i])
        rows = [by_stamp[f.stamp_ns] for f in segment.frames]
        picked = [observations[r] for r in rows]
        times = np.array([o.t for o in picked], dtype=np.float64)
        gt = truths[index]
        clipped = dc.replace(gt, start_time=max(gt.start_time, float(times[0])),
                             end_time=min(gt.end_time, float(times[-1])))
        recording = EpisodeRecording(
            joints=np.stack([o.joints for o in picked]).astype(np.float32),
            twist=np.stack([o.twist for o in picked]).astype(np.float32),
            image=np.stack([o.image for o in picked]), times=times, ground_truth=clipped, seed=seed)
        out.append(StreamSegment(recording, index, segment.closed_by))
    return StreamRun(tuple(out), actions, split=sum(c > 1 for c in covered), merged=merged,
                     lost=sum(c == 0 for c in covered), spurious=spurious)


@dataclass(frozen=True)
class _StreamTask:
    group: PlannedGroup
    actions: int
    sim_config: Any


def _record_group(task: _StreamTask) -> tuple[int, StreamRun]:
    return task.group.index, record_stream(task.group.sim_seed, task.actions, task.sim_config)


def _group_results(tasks: list[_StreamTask], workers: int) -> Generator[tuple[int, StreamRun], None, None]:
    if workers <= 1:
        for t in tasks:
            yield _record_group(t)
        return
    ctx = multiprocessing.get_context("spawn")
    with ctx.Pool(processes=workers) as pool:
        yield from pool.imap(_record_group, tasks, chunksize=1)


def _generate_stream(out: str | os.PathLike[str], config: GeneratorConfig, caption_config: CaptionConfig,
                     sim_config: Any, overwrite: bool, progress: bool, generator_info: dict[str, Any]
                     ) -> GenerationReport:
    """Stream mode: whole groups of chained actions, their closed segments written in order until ``episodes``."""
    group = min(config.stream_group, config.episodes)
    needed = -(-config.episodes // group)
    max_groups = 2 * needed + 2
    planned = plan_groups(config.seed, max_groups, group, config.layout_seed_set)
    workers = max(1, min(config.workers or (os.cpu_count() or 1), needed))
    period = float(getattr(sim_config, "period_s", OBSERVATION_PERIOD_S))
    start = time.perf_counter()
    layout = dataclasses.replace(DEFAULT_LAYOUT, period_s=period)
    stats = {"runs": 0, "actions": 0, "split": 0, "merged": 0, "lost": 0, "spurious": 0}
    with DatasetWriter(out, overwrite=overwrite, layout=layout) as writer, \
            tqdm(total=config.episodes, desc="episodes", unit="ep", disable=not progress, file=sys.stderr) as bar:
        # Runs in seed order until enough segments: first as many as could suffice, then more while short (lost
        # segments); the output depends on the seed only.
        batch = planned[:needed]
        while batch and len(writer.entries) < config.episodes:
            tasks = [_StreamTask(g, group, _in_layout(sim_config, g.layout_seed)) for g in batch]
            with closing(_group_results(tasks, workers)) as results:
                for index, run in results:
                    if len(writer.entries) >= config.episodes:
                        continue
                    stats["runs"] += 1
                    for key in ("actions", "split", "merged", "lost", "spurious"):
                        stats[key] += getattr(run, key)
                    for j, segment in enumerate(run.segments):
                        if len(writer.entries) >= config.episodes:
                            break
                        caption_seed = planned[index].caption_seeds[j % len(planned[index].caption_seeds)]
                        rng = np.random.default_rng(caption_seed)
                        captions = generate_captions(segment.recording.ground_truth, caption_config, rng)
                        writer.add(segment.recording, captions, caption_source="grammar", caption_seed=caption_seed,
                                   layout_seed=_recorded_layout(sim_config, planned[index].layout_seed))
                        bar.update(1)
            done = batch[-1].index + 1
            batch = planned[done:done + max(1, needed // 10)]
        if len(writer.entries) < config.episodes:
            raise RuntimeError(f"stream mode: {stats['runs']} runs of {group} actions closed only "
                               f"{len(writer.entries)} segments, fewer than {config.episodes} episodes")
        generator_info["stream"] = {"group_actions": group, "boundary": "executive hints (as the live node)",
                                    **stats}
        path = writer.commit(seed=config.seed, caption_config=caption_config, sim_config=sim_config,
                             generator=to_jsonable(generator_info))
    wall = time.perf_counter() - start
    frames = sum(e.frames for e in writer.entries)
    size = sum(f.stat().st_size for f in path.rglob("*") if f.is_file())
    return GenerationReport(path=path, episodes=len(writer.entries), frames=frames, simulated_seconds=frames * period,
                            wall_seconds=wall, workers=workers, bytes_on_disk=size)


# ------------------------------------------------------------------------------------------ CLI


def build_parser() -> tuple[argparse.ArgumentParser, OptionTable, OptionTable]:
    """The parser, and the option tables of GeneratorConfig and CaptionConfig."""
    p = OneLineParser(prog="generate_dataset", description=__doc__.split("\n\n")[0])
    p.add_argument("--out", required=True, help="dataset directory to create")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --out")
    p.add_argument("--captions-csv", metavar="FILE", default=None,
                   help="human captions (CSV 'episode,caption') replacing the grammar's for those episodes")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    generator = add_options(p, GeneratorConfig, title="what to simulate")
    captions = add_options(p, CaptionConfig, title="the simulated crowd's captions")
    return p, generator, captions


_FIXES: Final[dict[str, str]] = {"--episodes": "pass e.g. --episodes 50", "--captions-per-episode": "pass e.g. 20",
                                 "--layout-seeds": "pass seeds and ranges, e.g. --layout-seeds 1-40 or 3,5,9"}


def option_error(e: ValueError, *tables: OptionTable) -> NoReturn:
    """Report a config error ('field: problem') as 'error: --option: problem; fix' and exit 2."""
    path, problem = (e.path, e.problem) if isinstance(e, ConfigError) else (str(e).partition(": ")[0],
                                                                            str(e).partition(": ")[2])
    option = next((o for o in (locate(path, t.option_of) for t in tables) if o is not None), None)
    if option is None:
        fail(str(e))
    fix = _FIXES.get(option, "")
    fail(f"{option}: {problem}" + (f"; {fix}" if fix else ""))


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point; returns the exit status (0 ok, 2 usage or input error, 130 interrupted)."""
    parser, generator_options, caption_options = build_parser()
    args = parser.parse_args(argv)
    tables = (generator_options, caption_options)
    try:
        config = replace_path(GeneratorConfig(), generator_options.changes(args))
        caption_config = replace_path(CaptionConfig(), caption_options.changes(args))
    except ConfigError as e:
        option_error(e, *tables)
    previous = signal.signal(signal.SIGTERM, _interrupt)  # clean up on kill too, not only on Ctrl-C
    try:
        report = generate(args.out, config, caption_config=caption_config, overwrite=args.overwrite,
                          captions_csv=args.captions_csv, progress=not args.quiet)
    except DatasetError as e:
        if e.field == "out":
            fail(f"--out: {e.file} {e.problem}" + (f"; {e.fix}" if e.fix else ""))
        fail(str(e), 1)
    except CaptionCsvError as e:
        fail(f"--captions-csv: {e}")
    except CaptionError as e:
        option_error(e, *tables)
    except KeyboardInterrupt:
        fail("interrupted; nothing was written", 130)
    finally:
        signal.signal(signal.SIGTERM, previous)
    print(f"wrote {report.episodes} episodes ({report.frames} frames, {report.simulated_seconds:.1f} s simulated) "
          f"to {report.path} in {report.wall_seconds:.1f} s with {report.workers} worker(s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
