"""Training data from rosbag2 bags: bags + a captions CSV -> the standard robocap dataset (DATASET.md).

    ros2 run robocap_data bag_to_dataset --bag BAG [BAG ...] --captions CSV --out DIR
        [--topic-map FROM:=TO ...] [--joint-map FROM:=TO ...] [--twist-source twist|odometry]
        [--image-transport raw|compressed] [--overwrite]
    ros2 run robocap_data bag_to_dataset --bag BAG [BAG ...] --list     # what is in the bags, actions found

The bags' messages become frames exactly as the live segmenter forms them (`robocap_data.stream.intake`: a frame
every 0.3 s of message time from JointState at any rate with any joints, Twist or Odometry, Image of any size and
encoding or CompressedImage; in recorded order, the log time placing unstamped Twists); each CSV row's time span (or
an action found by `robocap_data.stream.boundaries.ActionSegmenter`) becomes one episode joint[T,9], twist[T,3],
image[T,120,160,3]; several rows for the same span are its reference captions. The CSV format is documented in
BAGS.md. Every bad row is reported with its row number (and the topic where a message was at fault); nothing is
dropped silently, and nothing is written unless every row is good.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import hashlib
import io
import math
import os
import re
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Final

import numpy as np

from robocap_data.bags.io import (
    ACTION_BOUNDARY,
    BASE_VELOCITY,
    EVENT_TOPICS,
    GROUND_TRUTH,
    HAND_CAMERA_COMPRESSED,
    HAND_CAMERA_IMAGE,
    JOINT_STATES,
    ODOMETRY,
    BagError,
    open_bag,
    parse_topic_map,
    read_messages,
)
from robocap_data.dataset import DatasetError, DatasetWriter
from robocap_data.domain import ActionKind, EpisodeRecording, GroundTruth, has_object
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY
from robocap_data.stream.boundaries import ActionSegment, ActionSegmenter, BoundaryConfig
from robocap_data.stream.frames import Frame
from robocap_data.stream.intake import SensorIntake
from robocap_data.stream.resample import IMAGE_TRANSPORTS, ResampleConfig, parse_joint_map
from robocap_msgs_py.cli import OneLineParser, fail
from robocap_msgs_py.config import OptionTable, add_options
from robocap_msgs_py.conversions import MessageRejected, stamp_to_ns
from robocap_msgs_py.diagnostics import cap
from robocap_msgs_py.files import sha256_file
from robocap_msgs_py.frame_layout import DEFAULT_LAYOUT, JOINT_NAMES, OBSERVATION_PERIOD_S, TWIST_SOURCES
from robocap_msgs_py.wire import ActionRecord

CSV_COLUMNS: Final[tuple[str, ...]] = ("bag", "start", "end", "caption")
SLOT_COLUMNS: Final[tuple[str, ...]] = ("kind", "object_name", "place")
"""Optional columns: what the robot did in the span (else taken from the bag's ground truth topic)."""
GENERATOR_NAME: Final[str] = "robocap_data.bag_to_dataset"
_AUTO_RE: Final = re.compile(r"^auto(?::([0-9]+))?$")
_FIX_FORMAT: Final[str] = "see src/robocap_data/BAGS.md"


class BagDatasetError(ValueError):
    """Bad rows or bags; `problems` holds one line per problem ('row N: topic: what; fix')."""

    def __init__(self, problems: Sequence[str]) -> None:
        self.problems = tuple(problems)
        super().__init__("; ".join(self.problems))


# ----------------------------------------------------------------------------------------------- the CSV


@dataclass(frozen=True)
class CaptionRow:
    """One row of the captions CSV."""

    row: int
    """Row number in the file (1 = the header)."""
    bag: str
    span: tuple[float, float] | int | None
    """(start, end) seconds since the bag's first joint state stamp, an auto action index, or None = the bag's
    only auto action."""
    caption: str
    slots: tuple[str, str | None, str] | None = None
    """(kind, object_name, place) if the row gives them."""


def _parse_span(start: str, end: str) -> tuple[float, float] | int | None:
    auto_start, auto_end = _AUTO_RE.match(start), _AUTO_RE.match(end)
    if auto_start or auto_end:
        if not (auto_start and auto_end) or auto_start.group(1) != auto_end.group(1):
            raise ValueError(f"start {start!r} and end {end!r}: write 'auto' (or 'auto:N') in both")
        return None if auto_start.group(1) is None else int(auto_start.group(1))
    try:
        t0, t1 = float(start), float(end)
    except ValueError:
        raise ValueError(f"start {start!r} / end {end!r}: expected seconds since the bag start or 'auto'") from None
    if not (math.isfinite(t0) and math.isfinite(t1)) or t0 < 0:
        raise ValueError(f"start {start!r} / end {end!r}: must be finite seconds >= 0")
    if t1 <= t0:
        raise ValueError(f"end {t1} is not after start {t0}")
    return (t0, t1)


def _check_slots(kind: str, obj: str, place: str) -> tuple[str, str | None, str]:
    if kind not in {k.value for k in ActionKind}:
        raise ValueError(f"kind {kind!r} is not one of {[k.value for k in ActionKind]}")
    object_name = obj or None
    if kind == ActionKind.GO_TO_SEE.value and object_name is not None:
        raise ValueError(f"object_name must be empty for go_to_see, got {obj!r}")
    if has_object(kind) and object_name not in DEFAULT_VOCABULARY.objects:
        raise ValueError(f"object_name {obj!r} is not one of {sorted(DEFAULT_VOCABULARY.objects)}")
    if place not in DEFAULT_VOCABULARY.places:
        raise ValueError(f"place {place!r} is not one of {sorted(DEFAULT_VOCABULARY.places)}")
    return (kind, object_name, place)


def read_captions_csv(path: str | os.PathLike[str]) -> list[CaptionRow]:
    """The rows of a captions CSV (header ``bag,start,end,caption[,kind,object_name,place]``).
    Raises BagDatasetError listing every bad row."""
    rows, problems = _read_rows(Path(path))
    if problems:
        raise BagDatasetError(problems)
    return rows


def _read_rows(p: Path) -> tuple[list[CaptionRow], list[str]]:
    """The good rows and one line per bad row; BagDatasetError if the file or its header is unusable."""
    try:
        text = p.read_bytes().decode("utf-8-sig")
    except OSError as exc:
        raise BagDatasetError([f"{p}: cannot be read: {exc.strerror}; pass an existing CSV file"]) from None
    except UnicodeDecodeError as exc:
        raise BagDatasetError([f"{p}: not UTF-8 text ({exc.reason}); save the CSV as UTF-8"]) from None
    rows: list[CaptionRow] = []
    problems: list[str] = []
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    columns: list[str] = []
    row_no = 0
    try:
        for row_no, raw in enumerate(reader, start=1):
            if row_no == 1:
                columns = [c.strip().lower() for c in raw]
                missing = [c for c in CSV_COLUMNS if c not in columns]
                unknown = [c for c in columns if c not in CSV_COLUMNS + SLOT_COLUMNS]
                some_slots = [c for c in SLOT_COLUMNS if c in columns]
                if missing or unknown or len(set(columns)) != len(columns) or \
                        some_slots not in ([], list(SLOT_COLUMNS)):
                    raise BagDatasetError([f"{p}: row 1: header is {raw}, expected {list(CSV_COLUMNS)} "
                                           f"optionally followed by {list(SLOT_COLUMNS)}; {_FIX_FORMAT}"])
                continue
            if not raw or all(not c.strip() for c in raw):
                continue
            if len(raw) != len(columns):
                problems.append(f"row {row_no}: {len(raw)} fields, expected {len(columns)} ({', '.join(columns)}); "
                                "quote captions that contain commas")
                continue
            cell = {c: v.strip() for c, v in zip(columns, raw, strict=True)}
            caption = " ".join(cell["caption"].split())
            try:
                if not cell["bag"]:
                    raise ValueError("bag is empty")
                if not caption:
                    raise ValueError("caption is empty")
                span = _parse_span(cell["start"], cell["end"])
                slots = None
                if "kind" in cell and any(cell[c] for c in SLOT_COLUMNS):
                    slots = _check_slots(cell["kind"], cell["object_name"], cell["place"])
            except ValueError as exc:
                problems.append(f"row {row_no}: {exc}; {_FIX_FORMAT}")
                continue
            rows.append(CaptionRow(row_no, cell["bag"], span, caption, slots))
    except csv.Error as exc:
        problems.append(f"row {row_no + 1}: malformed CSV: {exc}; {_FIX_FORMAT}")
    if row_no == 0:
        raise BagDatasetError([f"{p}: is empty; write the header 'bag,start,end,caption' and one row per caption"])
    if not rows and not problems:
        raise BagDatasetError([f"{p}: has no caption rows; add one row per caption"])
    return rows, problems


# ------------------------------------------------------------------------------------------------ the bags


@dataclass(frozen=True)
class FrameProblem:
    """A message that did not become part of a frame."""

    stamp_ns: int
    """Its header stamp (for a Twist: the stamp of the joint state before it; for a tick without a frame: the
    tick)."""
    topic: str
    """The topic as named in the bag."""
    problem: str


@dataclass
class BagFrames:
    """The frames of one bag, formed as the live segmenter forms them, and what else it holds."""

    path: Path
    frames: list[Frame] = field(default_factory=list)
    t0_ns: int = 0
    """Stamp of the bag's first joint state: time 0 of the CSV's start/end."""
    actions: list[ActionSegment] = field(default_factory=list)
    """Actions the ActionSegmenter found (with the bag's boundary hints, as the live segmenter would)."""
    truths: list[ActionRecord] = field(default_factory=list)
    partial_actions: dict[str, int] = field(default_factory=dict)
    """Actions the segmenter saw only in part and did not list, by reason (e.g. the bag starts mid-action)."""
    problems: list[FrameProblem] = field(default_factory=list)
    missing_topics: list[str] = field(default_factory=list)
    missing_joints: tuple[str, ...] = ()
    """Model joints that the bag's joint states never name (after the joint map)."""
    twist_source: str = "twist"
    """Where the frames' base velocity came from: the Twist topic (twist) or Odometry's twist (odometry)."""
    image_transport: str = "raw"
    bag_topics: dict[str, str] = field(default_factory=dict)
    """robocap topic -> name in the bag."""
    message_count: int = 0

    def seconds(self, stamp_ns: int) -> float:
        return (stamp_ns - self.t0_ns) / 1e9


_DROP_TEXT: Final[dict[str, str]] = {
    "joints_missing": "no joint position within max_joint_age_s of the tick",
    "image_missing": "no image within max_image_age_s before the tick",
    "image_rejected": "the image for the tick could not be decoded",
    "twist_missing": "no base velocity within max_twist_age_s of the tick",
}


def load_bag_frames(path: str | os.PathLike[str], topic_map: Mapping[str, str] | None = None,
                    joint_map: Mapping[str, str] | None = None,
                    boundary: BoundaryConfig | None = None, *, twist_source: str | None = None,
                    image_transport: str | None = None, resample: ResampleConfig | None = None) -> BagFrames:
    """Read a bag into frames and auto-detected actions, through the live segmenter's intake and resampler
    (robocap_data.stream.intake): a frame every period of message time, whatever rates the bag's topics have.
    `twist_source` (twist/odometry) and `image_transport` (raw/compressed) pick the topics; None = the bag's
    (Twist and raw images where the bag has them). `resample`: the resampler's other settings (joint sampling, how
    old a source may be at a tick; default: the segmenter node's defaults). Raises BagError if the bag cannot be
    read at all; missing topics and bad messages are recorded in the result (the rows that need them report
    them)."""
    tmap, jmap = dict(topic_map or {}), dict(joint_map or {})
    info = open_bag(path, tmap)
    out = BagFrames(Path(path), message_count=info.message_count,
                    bag_topics={t: i.name for t, i in info.topics.items()})
    if twist_source is None:
        twist_source = "odometry" if ODOMETRY in info.topics and BASE_VELOCITY not in info.topics else "twist"
    if image_transport is None:
        image_transport = "compressed" if HAND_CAMERA_COMPRESSED in info.topics and \
            HAND_CAMERA_IMAGE not in info.topics else "raw"
    motion = BASE_VELOCITY if twist_source == "twist" else ODOMETRY
    camera = HAND_CAMERA_IMAGE if image_transport == "raw" else HAND_CAMERA_COMPRESSED
    used = (JOINT_STATES, motion, camera)
    out.twist_source, out.image_transport = twist_source, image_transport
    out.missing_topics = [t for t in used if t not in info.topics]
    if out.missing_topics:
        return out
    try:
        info.require(used)
    except BagError as exc:
        raise BagError(exc.path, exc.problem, "map a topic of the right type onto it with --topic-map") from None
    name = out.bag_topics.get
    layout = dataclasses.replace(DEFAULT_LAYOUT, twist_source=twist_source)
    intake = SensorIntake(layout, dataclasses.replace(resample or ResampleConfig(),
                                                      joint_map=tuple(f"{a}:={b}" for a, b in jmap.items()),
                                                      twist_source=twist_source, image_transport=image_transport))
    drop_topic = {"joints_missing": JOINT_STATES, "image_missing": camera, "image_rejected": camera,
                  "twist_missing": motion}

    def dropped(tick_ns: int, reason: str) -> None:
        problem = f"no frame at this tick ({_DROP_TEXT.get(reason, reason)})"
        if reason == "image_rejected" and intake.resampler.image_errors:
            problem += f": {cap(str(intake.resampler.image_errors[-1]))}"
            intake.resampler.image_errors.clear()
        out.problems.append(FrameProblem(tick_ns, name(drop_topic[reason], drop_topic[reason]), problem))

    intake.resampler.on_dropped = dropped
    segmenter = ActionSegmenter(boundary or BoundaryConfig())
    last_joint_ns = 0
    first_joint: int | None = None

    def take(frames: list[Frame]) -> None:
        for frame in frames:
            out.frames.append(frame)
            out.actions.extend(segmenter.push(frame))

    def reject(stamp_ns: int, topic: str, problem: str) -> None:
        out.problems.append(FrameProblem(stamp_ns, name(topic, topic), problem))

    for message in read_messages(path, (*used, *EVENT_TOPICS), tmap):
        msg = message.msg
        stamp = last_joint_ns
        resets = intake.resampler.clock_resets
        try:
            if message.topic == JOINT_STATES:
                stamp = stamp_to_ns(msg.header.stamp)
                last_joint_ns = stamp
                first_joint = stamp if first_joint is None else first_joint
                take(intake.joint_state(msg, source_ns=message.log_ns))  # log time = when it was received
            elif message.topic == BASE_VELOCITY:
                take(intake.twist(msg, source_ns=message.log_ns))
            elif message.topic == ODOMETRY:
                stamp = stamp_to_ns(msg.header.stamp)
                take(intake.odometry(msg))
            elif message.topic == HAND_CAMERA_IMAGE:
                stamp = stamp_to_ns(msg.header.stamp)
                take(intake.image(msg))
            elif message.topic == HAND_CAMERA_COMPRESSED:
                stamp = stamp_to_ns(msg.header.stamp)
                take(intake.compressed_image(msg))
            elif message.topic == ACTION_BOUNDARY:
                out.actions.extend(segmenter.boundary(stamp_to_ns(msg.stamp), msg.frame_id))
            elif message.topic == GROUND_TRUTH:
                try:
                    out.truths.append(ActionRecord.from_msg(msg))
                except MessageRejected as exc:  # ground truth is optional; a bad one is reported, not used
                    reject(stamp, message.topic, f"ground truth not used ({cap(str(exc))})")
        except MessageRejected as exc:
            fix = "; pass --joint-map YOURS:=MODEL_JOINT" if exc.reason == "joint_missing" else ""
            reject(stamp, message.topic, f"message rejected ({cap(str(exc))}){fix}")
        if intake.resampler.clock_resets != resets:  # as live: the open action cannot be completed
            segmenter.abandon("clock_reset")
    take(intake.flush())
    out.actions.extend(segmenter.flush())
    out.partial_actions = dict(segmenter.lost)
    out.missing_joints = intake.resampler.missing_joints()
    out.t0_ns = first_joint if first_joint is not None else 0
    return out


# ----------------------------------------------------------------------------------------------- episodes


@dataclass(frozen=True)
class BagEpisode:
    """One span of one bag with its reference captions."""

    bag: str
    rows: tuple[int, ...]
    recording: EpisodeRecording
    captions: tuple[str, ...]


def _resolve_bag(name: str, bags: Mapping[str, BagFrames]) -> str | None:
    if name in bags:
        return name
    hits = [k for k in bags if Path(k).name == Path(name).name or Path(k).resolve() == Path(name).resolve()]
    return hits[0] if len(hits) == 1 else None


def _span_ns(row: CaptionRow, bag: BagFrames) -> tuple[int, int]:
    """The row's span as stamps; ValueError if it names no action."""
    if isinstance(row.span, tuple):
        return (bag.t0_ns + round(row.span[0] * 1e9), bag.t0_ns + round(row.span[1] * 1e9))
    found = ", ".join(f"auto:{i} = {bag.seconds(a.start_stamp_ns):.2f}-{bag.seconds(a.end_stamp_ns):.2f} s"
                      for i, a in enumerate(bag.actions)) or "none"
    if not bag.frames and bag.problems:  # nothing to segment: say why, not just "0 actions"
        first = bag.problems[0]
        raise ValueError(f"the bag gave no frames to find actions in; {len(bag.problems)} unusable messages, the "
                         f"first: {first.topic}: {first.problem}")
    if row.span is None:
        if len(bag.actions) != 1:
            raise ValueError(f"'auto' needs a bag with exactly one action, the segmenter found {len(bag.actions)} "
                             f"({found}); write auto:N or start/end seconds")
        action = bag.actions[0]
    else:
        if row.span >= len(bag.actions):
            raise ValueError(f"auto:{row.span}: the segmenter found {len(bag.actions)} actions ({found})")
        action = bag.actions[row.span]
    return (action.start_stamp_ns, action.end_stamp_ns)


def truth_of(bag: BagFrames, start_ns: int, end_ns: int) -> ActionRecord | None:
    """The bag's ground truth record that overlaps the span most, if any overlaps it."""
    best, best_overlap = None, 0
    for truth in bag.truths:
        overlap = truth.overlap_ns(start_ns, end_ns)
        if overlap > best_overlap:
            best, best_overlap = truth, overlap
    return best


def _truth_slots(bag: BagFrames, start_ns: int, end_ns: int) -> tuple[str, str | None, str] | None:
    best = truth_of(bag, start_ns, end_ns)
    return None if best is None else best.slots


def build_episodes(rows: Sequence[CaptionRow], bags: Mapping[str, BagFrames],
                   min_frames: int = BoundaryConfig().min_action_frames) -> list[BagEpisode]:
    """Group rows into episodes (same bag, same span) in file order and cut their frames out of the bags.
    Raises BagDatasetError listing every bad row."""
    problems: list[str] = []
    groups: dict[tuple[str, int, int], list[CaptionRow]] = {}
    for row in rows:
        key = _resolve_bag(row.bag, bags)
        if key is None:
            problems.append(f"row {row.row}: bag {row.bag!r} is not among --bag ({', '.join(bags)}); "
                            "pass it with --bag or fix the bag column")
            continue
        bag = bags[key]
        if bag.missing_topics:
            have = ", ".join(sorted(bag.bag_topics.values())) or "none"
            for topic in bag.missing_topics:
                problems.append(f"row {row.row}: {topic}: missing in bag {key} (it has: {have}); record it or "
                                "map your topic onto it with --topic-map YOURS:=" + topic)
            continue
        if bag.missing_joints:
            problems.append(f"row {row.row}: {bag.bag_topics.get(JOINT_STATES, JOINT_STATES)}: the joint states of "
                            f"bag {key} never name the model joint(s) {list(bag.missing_joints)}; if the robot calls "
                            f"it otherwise, pass --joint-map ITS_NAME:={bag.missing_joints[0]}")
            continue
        try:
            start_ns, end_ns = _span_ns(row, bag)
        except ValueError as exc:
            problems.append(f"row {row.row}: {exc}")
            continue
        groups.setdefault((key, start_ns, end_ns), []).append(row)
    episodes: list[BagEpisode] = []
    for (key, start_ns, end_ns), group in groups.items():
        bag = bags[key]
        where = "rows " + ", ".join(str(r.row) for r in group) if len(group) > 1 else f"row {group[0].row}"
        span = f"{bag.seconds(start_ns):.2f}-{bag.seconds(end_ns):.2f} s"
        bad = [p for p in bag.problems if start_ns <= p.stamp_ns <= end_ns]
        reported: set[tuple[str, str]] = set()
        for p in bad:
            if (p.topic, p.problem) not in reported:
                reported.add((p.topic, p.problem))
                count = sum(1 for q in bad if q.topic == p.topic and q.problem == p.problem)
                problems.append(f"{where}: {p.topic}: {count} message(s) in {span} of bag {key} not usable: "
                                f"{p.problem}")
        if bad:
            continue
        frames = [f for f in bag.frames if start_ns <= f.stamp_ns <= end_ns]
        if len(frames) < min_frames:
            total = f"{bag.seconds(bag.frames[0].stamp_ns):.2f}-{bag.seconds(bag.frames[-1].stamp_ns):.2f} s" \
                if bag.frames else "no frames"
            problems.append(f"{where}: span {span} holds {len(frames)} frame(s) of bag {key} (frames cover "
                            f"{total}); an action needs at least {min_frames}: fix start/end")
            continue
        given = {r.slots for r in group if r.slots is not None}
        if len(given) > 1:
            problems.append(f"{where}: rows for the same span give different kind/object_name/place {sorted(given)}")
            continue
        slots = next(iter(given)) if given else _truth_slots(bag, start_ns, end_ns)
        if slots is None:
            problems.append(f"{where}: no kind/object_name/place for span {span}: bag {key} has no ground truth "
                            f"({GROUND_TRUTH}) there; fill the kind,object_name,place columns")
            continue
        try:
            slots = _check_slots(slots[0], slots[1] or "", slots[2])
        except ValueError as exc:
            problems.append(f"{where}: ground truth of bag {key}: {exc}")
            continue
        times = np.array([bag.seconds(f.stamp_ns) for f in frames], dtype=np.float64)
        truth = GroundTruth(kind=ActionKind(slots[0]), object_name=slots[1], place=slots[2],
                            start_time=float(times[0]), end_time=float(times[-1]))
        recording = EpisodeRecording(
            joints=np.stack([f.joints for f in frames]).astype(np.float32),
            twist=np.stack([f.twist for f in frames]).astype(np.float32),
            image=np.stack([f.image for f in frames]).astype(np.uint8),
            times=times, ground_truth=truth, seed=0)
        episodes.append(BagEpisode(key, tuple(r.row for r in group), recording, tuple(r.caption for r in group)))
    if problems:
        raise BagDatasetError(problems)
    return episodes


def _row_number(problem: str) -> int:
    m = re.match(r"rows? ([0-9]+)", problem)
    return int(m.group(1)) if m else 0


@dataclass(frozen=True)
class BagDatasetReport:
    path: Path
    episodes: int
    captions: int
    frames: int
    observation_period_s: float
    unused_bags: tuple[str, ...]


def _period(bags: Sequence[BagFrames]) -> float:
    steps = [np.diff([f.stamp_ns for f in b.frames]) for b in bags if len(b.frames) > 1]
    if not steps:
        return OBSERVATION_PERIOD_S
    return float(np.median(np.concatenate(steps))) / 1e9


def _bag_sha256(path: Path) -> str:
    """sha256 over the bytes of every file of a bag directory, in name order (or of one bag file)."""
    h = hashlib.sha256()
    for f in sorted(path.rglob("*")) if path.is_dir() else [path]:
        if f.is_file():
            h.update(f.read_bytes())
    return h.hexdigest()


def bags_to_dataset(bags: Sequence[str], captions_csv: str | os.PathLike[str], out: str | os.PathLike[str], *,
                    topic_map: Sequence[str] = (), joint_map: Sequence[str] = (), twist_source: str | None = None,
                    image_transport: str | None = None, resample: ResampleConfig | None = None,
                    overwrite: bool = False) -> BagDatasetReport:
    """Write the standard robocap dataset made of the CSV's rows over `bags`, atomically (`twist_source`,
    `image_transport`, `resample`: as load_bag_frames; the dataset records the resampler settings used). Raises
    BagDatasetError (rows), BagError (a bag), DatasetError (the output) or ValueError (a map, or bags whose base
    velocities come from different sources)."""
    tmap = parse_topic_map(topic_map, "--topic-map")
    jmap = parse_joint_map(joint_map, "--joint-map", JOINT_NAMES)
    rows, row_problems = _read_rows(Path(captions_csv))
    resample = resample or ResampleConfig()
    loaded = {b: load_bag_frames(b, tmap, jmap, twist_source=twist_source, image_transport=image_transport,
                                 resample=resample) for b in bags}
    try:
        episodes = build_episodes(rows, loaded)
    except BagDatasetError as exc:
        raise BagDatasetError(sorted(row_problems + list(exc.problems), key=_row_number)) from None
    if row_problems:
        raise BagDatasetError(row_problems)
    used = {e.bag for e in episodes}
    sources = {loaded[b].twist_source: b for b in sorted(used)}
    twist_source = next(iter(sources), "twist")
    if len(sources) > 1:
        raise ValueError(f"--twist-source: the bags' base velocities come from {sorted(sources)} (e.g. "
                         f"{', '.join(f'{b}: {s}' for s, b in sources.items())}); a dataset has one source: pass "
                         "--twist-source twist or odometry, or train on bags of one kind")
    period = _period([loaded[b] for b in used])
    generator = {
        "name": GENERATOR_NAME,
        "bags": [{"path": str(Path(b).absolute()), "sha256": _bag_sha256(Path(b))} for b in bags],
        "captions_csv": str(Path(captions_csv).absolute()),
        "captions_csv_sha256": sha256_file(captions_csv),
        "topic_map": list(topic_map), "joint_map": list(joint_map),
        "twist_source": twist_source,
        "image_transport": sorted({loaded[b].image_transport for b in used}),
        "resample": {f: getattr(resample, f) for f in BAG_RESAMPLE_FIELDS},
        "episodes": [{"bag": e.bag, "rows": list(e.rows)} for e in episodes],
    }
    layout = dataclasses.replace(DEFAULT_LAYOUT, period_s=period, twist_source=twist_source)
    with DatasetWriter(out, overwrite=overwrite, layout=layout) as writer:
        for e in episodes:
            writer.add(e.recording, e.captions, caption_source="human")
        path = writer.commit(seed=None, generator=generator)
    return BagDatasetReport(path, len(episodes), sum(len(e.captions) for e in episodes),
                            sum(int(e.recording.times.shape[0]) for e in episodes), period,
                            tuple(b for b in bags if b not in used))


def describe_bag(bag: BagFrames) -> list[str]:
    """Lines for `--list`: topics, frames, actions found, ground truth."""
    lines = [f"{bag.path}: {bag.message_count} messages"]
    for topic, name in sorted(bag.bag_topics.items()):
        lines.append(f"  topic {name}" + (f" (as {topic})" if name != topic else ""))
    for topic in bag.missing_topics:
        lines.append(f"  MISSING {topic}")
    if bag.frames:
        lines.append(f"  {len(bag.frames)} frames, {bag.seconds(bag.frames[0].stamp_ns):.2f}-"
                     f"{bag.seconds(bag.frames[-1].stamp_ns):.2f} s (time 0 = first joint state stamp), base velocity "
                     f"from {bag.twist_source}, {bag.image_transport} images")
    if bag.missing_joints:
        lines.append(f"  the joint states never name the model joint(s) {list(bag.missing_joints)} (--joint-map)")
    for i, a in enumerate(bag.actions):
        lines.append(f"  auto:{i}  {bag.seconds(a.start_stamp_ns):8.2f} {bag.seconds(a.end_stamp_ns):8.2f} s  "
                     f"{len(a.frames)} frames, closed by {a.closed_by}")
    if bag.partial_actions:
        lines.append(f"  not listed, seen only in part: {bag.partial_actions} (the segmenter is in sync once the "
                     "robot was still for hold_time_s, or at a boundary hint; before that it may be mid-action)")
    for t in bag.truths:
        lines.append(f"  truth  {bag.seconds(t.start_stamp_ns):8.2f} {bag.seconds(t.end_stamp_ns):8.2f}"
                     f" s  {t.kind} {t.object_name} {t.place}")
    if bag.problems:
        lines.append(f"  {len(bag.problems)} unusable message(s), first: {bag.problems[0].topic}: "
                     f"{bag.problems[0].problem}")
    return lines


# ---------------------------------------------------------------------------------------------------- CLI


BAG_RESAMPLE_FIELDS: Final[tuple[str, ...]] = ("joint_sampling", "max_joint_age_s", "max_image_age_s",
                                               "max_twist_age_s")
"""The resampler settings a bag reader takes as options, named as the segmenter node's parameters (the joint map,
twist source and image transport have options of their own)."""


def add_resample_options(parser: argparse.ArgumentParser) -> OptionTable:
    """`--joint-sampling`, `--max-joint-age-s`, `--max-image-age-s`, `--max-twist-age-s` (ResampleConfig)."""
    return add_options(parser, ResampleConfig, only=BAG_RESAMPLE_FIELDS,
                       title="resampling, as the segmenter node's parameters of the same names (give the node the "
                             "same values)")


def resample_config(args: argparse.Namespace) -> ResampleConfig:
    """The ResampleConfig of the options add_resample_options added; a bad value exits 2 with one line naming its
    option."""
    return add_resample_options(argparse.ArgumentParser()).build(ResampleConfig, args)


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="bag_to_dataset", description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("--bag", nargs="+", action="extend", required=True, metavar="BAG", help="rosbag2 directories")
    p.add_argument("--captions", metavar="CSV", help="captions CSV: bag,start,end,caption (see BAGS.md)")
    p.add_argument("--out", metavar="DIR", help="dataset directory to create")
    p.add_argument("--topic-map", nargs="+", action="extend", default=[], metavar="FROM:=TO",
                   help="rename a bag topic onto a robocap topic")
    p.add_argument("--joint-map", nargs="+", action="extend", default=[], metavar="FROM:=TO",
                   help="rename a bag joint onto a model joint")
    p.add_argument("--twist-source", choices=TWIST_SOURCES, default=None,
                   help="base velocity from the Twist topic or Odometry's twist (default: Twist where a bag has it)")
    p.add_argument("--image-transport", choices=IMAGE_TRANSPORTS, default=None,
                   help="raw Image or CompressedImage topic (default: the raw one where a bag has one)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing dataset at --out")
    p.add_argument("--list", action="store_true", help="only print what the bags hold and the actions found")
    add_resample_options(p)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: 0 ok, 2 bad arguments, rows or bags."""
    args = build_parser().parse_args(argv)
    resample = resample_config(args)
    try:
        if args.list:
            tmap = parse_topic_map(args.topic_map, "--topic-map")
            jmap = parse_joint_map(args.joint_map, "--joint-map", JOINT_NAMES)
            for b in args.bag:
                print("\n".join(describe_bag(load_bag_frames(b, tmap, jmap, twist_source=args.twist_source,
                                                              image_transport=args.image_transport,
                                                              resample=resample))))
            return 0
        if not args.captions:
            fail("--captions: required (or pass --list); run with --help for usage")
        if not args.out:
            fail("--out: required; run with --help for usage")
        report = bags_to_dataset(args.bag, args.captions, args.out, topic_map=args.topic_map,
                                 joint_map=args.joint_map, twist_source=args.twist_source,
                                 image_transport=args.image_transport, resample=resample,
                                 overwrite=args.overwrite)
    except BagDatasetError as exc:
        for problem in exc.problems:
            print(f"error: --captions: {problem}", file=sys.stderr)
        return 2
    except BagError as exc:
        fail(f"--bag: {exc}")
    except DatasetError as exc:
        if exc.field == "out":
            fail(f"--out: {exc.file} {exc.problem}" + (f"; {exc.fix}" if exc.fix else ""))
        fail(str(exc))
    except ValueError as exc:  # --topic-map / --joint-map entries
        fail(str(exc))
    except KeyboardInterrupt:
        fail("interrupted; nothing was written", 130)
    if abs(report.observation_period_s - OBSERVATION_PERIOD_S) > 0.1 * OBSERVATION_PERIOD_S:
        print(f"warning: frames are {report.observation_period_s:.3f} s apart; the model expects "
              f"{OBSERVATION_PERIOD_S} s (publish joint states and images together every {OBSERVATION_PERIOD_S} s)",
              file=sys.stderr)
    for b in report.unused_bags:
        print(f"warning: --bag {b}: no row of the CSV uses it", file=sys.stderr)
    print(f"wrote {report.episodes} episodes ({report.captions} captions, {report.frames} frames) to {report.path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
