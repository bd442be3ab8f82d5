"""The on-disk robocap dataset (format "robocap-dataset", version 1): names, errors and the parsed records.

Layout (spec: src/robocap_data/DATASET.md)::

    DIR/manifest.json            format, version, seeds, configs, library versions, episode list with sha256
    DIR/episodes/ep_0000.npz     joint[T,9] f4, twist[T,3] f4, image[T,120,160,3] u1, times[T] f8
    DIR/episodes/ep_0000.json    ground truth, seeds, captions, caption source
    DIR/videos/ep_0000.mp4       optional third-person video (what the crowd workers saw)

Writing: robocap_data.dataset.writer; loading and validating: .loader; human captions from a CSV: .captions_csv;
videos: .video. Every error is a :class:`DatasetError` whose message names the file and the field that is wrong.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from robocap_data.domain import ActionKind, EpisodeRecording, GroundTruth, has_object
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from robocap_msgs_py.files import sha256_bytes
from robocap_msgs_py.frame_layout import DEFAULT_LAYOUT, OBSERVATION_PERIOD_S, FrameLayout
from robocap_msgs_py.jsonable import json_text
from robocap_msgs_py.provenance import library_versions as _versions

FORMAT_NAME: Final[str] = "robocap-dataset"
FORMAT_VERSION: Final[int] = 1
EPISODE_FORMAT_NAME: Final[str] = "robocap-episode"
MANIFEST_FILE: Final[str] = "manifest.json"
EPISODES_DIR: Final[str] = "episodes"
VIDEOS_DIR: Final[str] = "videos"
CAPTION_SOURCES: Final[tuple[str, ...]] = ("grammar", "human")
VIDEO_FPS: Final[float] = 1.0 / OBSERVATION_PERIOD_S
"""Videos play at real time: one frame per observation period unless the writer is told otherwise."""



def array_specs(layout: FrameLayout = DEFAULT_LAYOUT) -> dict[str, tuple[np.dtype[Any], tuple[int, ...]]]:
    """npz member name -> (dtype, shape after the leading time axis T), for a dataset of this frame layout."""
    return {
        "joint": (np.dtype(np.float32), (layout.num_joints,)),
        "twist": (np.dtype(np.float32), (layout.num_twist,)),
        "image": (np.dtype(np.uint8), layout.image_shape),
        "times": (np.dtype(np.float64), ()),
    }

_EPISODE_ID_RE: Final = re.compile(r"^ep_[0-9]{4,}$")
_SHA256_RE: Final = re.compile(r"^[0-9a-f]{64}$")


class DatasetError(ValueError):
    """A dataset file is missing, corrupt or inconsistent. ``str()`` is ``'FILE: FIELD: problem; fix'``."""

    def __init__(self, file: str | os.PathLike[str], field: str, problem: str, fix: str = "") -> None:
        self.file = str(file)
        self.field = field
        self.problem = problem
        self.fix = fix
        super().__init__(f"{self.file}: {field}: {problem}" + (f"; {fix}" if fix else ""))


def episode_id(index: int) -> str:
    """The id and file stem of episode ``index``: ``ep_0000``."""
    return f"ep_{index:04d}"


# --------------------------------------------------------------------------------------------- data classes


@dataclass(frozen=True)
class DatasetEpisode:
    """One episode as stored: observations, ground truth and its captions."""

    index: int
    recording: EpisodeRecording
    captions: tuple[str, ...]
    caption_source: str
    """'grammar' (the simulated crowd of robocap_sim.captions) or 'human' (imported from a CSV)."""
    caption_seed: int | None = None
    """Seed of the caption generator's numpy Generator for this episode (None for human captions)."""
    video: Path | None = None
    """Absolute path of the third-person video, if the dataset has one."""
    layout_seed: int | None = None
    """Seed of the home layout the episode was recorded in (robocap_sim.catalog.home_layout); None: the default
    home (and every episode of older datasets)."""

    @property
    def episode_id(self) -> str:
        return episode_id(self.index)

    @property
    def ground_truth(self) -> GroundTruth:
        return self.recording.ground_truth

    @property
    def frames(self) -> int:
        return int(self.recording.times.shape[0])


@dataclass(frozen=True)
class ManifestEpisode:
    """One entry of the manifest's episode list."""

    index: int
    episode_id: str
    kind: ActionKind
    frames: int
    npz: str
    npz_sha256: str
    json: str
    json_sha256: str
    video: str | None = None
    video_sha256: str | None = None

    def to_dict(self) -> dict[str, object]:
        d = dataclasses.asdict(self)
        d["kind"] = self.kind.value
        return d


@dataclass(frozen=True)
class DatasetManifest:
    """The parsed manifest.json."""

    seed: int | None
    """Master seed of the generator (None if written by other means)."""
    episodes: tuple[ManifestEpisode, ...]
    caption_config: dict[str, Any]
    sim_config: dict[str, Any]
    library_versions: dict[str, str]
    generator: dict[str, Any]
    layout: FrameLayout = DEFAULT_LAYOUT
    """The frame layout of the episodes (joint names, twist fields, image size, period)."""


def episodes_sha256(manifest: DatasetManifest) -> str:
    """sha256 identifying a dataset's data: its episodes (ids, kinds, file hashes), the caption grammar config and
    the generator's seed/config. Unlike the manifest's own bytes, it ignores the library versions recorded, the
    optional videos and simulator settings that episodes do not use, so the same episodes give the same digest
    wherever they were made."""
    generator_config = {k: v for k, v in dict(manifest.generator.get("config", {})).items()
                        if not k.startswith("video")}
    data = {
        "episodes": [[e.episode_id, e.kind.value, e.frames, e.npz_sha256, e.json_sha256] for e in manifest.episodes],
        "caption_config": manifest.caption_config,
        "seed": manifest.seed,
        "generator_config": generator_config,
    }
    return sha256_bytes(json_bytes(data))


@dataclass(frozen=True)
class Dataset:
    """A loaded, fully validated dataset."""

    path: Path
    manifest: DatasetManifest
    episodes: tuple[DatasetEpisode, ...]

    def __len__(self) -> int:
        return len(self.episodes)

    def __iter__(self) -> Iterator[DatasetEpisode]:
        return iter(self.episodes)

    def __getitem__(self, index: int) -> DatasetEpisode:
        return self.episodes[index]


# -------------------------------------------------------------------------------------------------- helpers


def json_bytes(data: Any) -> bytes:
    """A dataset JSON file's bytes: key-sorted, indented, UTF-8, non-finite numbers refused (they must round-trip)."""
    return json_text(data, indent=2, nan="error", ensure_ascii=False).encode()


def library_versions() -> dict[str, str]:
    """Versions of the libraries that determine the dataset's bytes (recorded in the manifest)."""
    return _versions(("numpy", "pybullet", "opencv-python-headless", "opencv-python", "robocap_sim"))


REGENERATE: Final[str] = "regenerate the dataset with generate_dataset"


# ------------------------------------------------------------------------------------------------ validation


def validate_arrays(arrays: Mapping[str, npt.NDArray[Any]], file: str, layout: FrameLayout = DEFAULT_LAYOUT) -> int:
    """Check one episode's arrays against the format and the frame layout; returns the number of frames T."""
    names = set(arrays)
    specs = array_specs(layout)
    expected = set(specs)
    if names != expected:
        missing = sorted(expected - names)
        extra = sorted(names - expected)
        what = ", ".join([f"missing {m}" for m in missing] + [f"unexpected {x}" for x in extra])
        raise DatasetError(file, "arrays", f"{what} (expected exactly {sorted(expected)})", REGENERATE)
    lengths: dict[str, int] = {}
    for name, (dtype, tail) in specs.items():
        arr = arrays[name]
        if arr.dtype != dtype:
            raise DatasetError(file, name, f"dtype {arr.dtype}, expected {dtype}", REGENERATE)
        if arr.ndim != 1 + len(tail) or tuple(arr.shape[1:]) != tail:
            want = "[T" + "".join(f", {d}" for d in tail) + "]"
            raise DatasetError(file, name, f"shape {list(arr.shape)}, expected {want}", REGENERATE)
        if arr.shape[0] < 1:
            raise DatasetError(file, name, "has no frames (T = 0)", REGENERATE)
        lengths[name] = int(arr.shape[0])
        if dtype.kind == "f" and not np.isfinite(arr).all():
            raise DatasetError(file, name, "contains NaN or infinite values", REGENERATE)
    if len(set(lengths.values())) != 1:
        raise DatasetError(file, "T", f"arrays differ in length: {lengths}", REGENERATE)
    times = arrays["times"]
    if times.shape[0] > 1 and not (np.diff(times) > 0).all():
        raise DatasetError(file, "times", "not strictly increasing", REGENERATE)
    return lengths["times"]


def check_times(gt: GroundTruth, times: npt.NDArray[np.float64], file: str) -> None:
    tol = 1e-6
    if gt.start_time < times[0] - tol or gt.end_time > times[-1] + tol:
        raise DatasetError(file, "ground_truth.start_time", f"[{gt.start_time}, {gt.end_time}] is outside the "
                           f"observed times [{times[0]}, {times[-1]}]", REGENERATE)


def require(data: Mapping[str, Any], key: str, types: type | tuple[type, ...], file: str,
             prefix: str = "") -> Any:
    name = prefix + key
    if key not in data:
        raise DatasetError(file, name, "missing", REGENERATE)
    value = data[key]
    if isinstance(value, bool) and bool not in (types if isinstance(types, tuple) else (types,)):
        raise DatasetError(file, name, f"must be {type_names(types)}, got {value!r}", REGENERATE)
    if not isinstance(value, types):
        raise DatasetError(file, name, f"must be {type_names(types)}, got {type(value).__name__} {value!r}"[:200],
                           REGENERATE)
    return value


def type_names(types: type | tuple[type, ...]) -> str:
    ts = types if isinstance(types, tuple) else (types,)
    names = {int: "an integer", float: "a number", str: "a string", list: "a list", dict: "an object",
             type(None): "null", bool: "a boolean"}
    return " or ".join(names.get(t, t.__name__) for t in ts)


def validate_ground_truth(gt: Any, file: str, vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> GroundTruth:
    """A ground-truth record checked field by field (object and place names against `vocabulary`)."""
    p = "ground_truth."
    if not isinstance(gt, dict):
        raise DatasetError(file, "ground_truth", "must be an object", REGENERATE)
    kind_s = require(gt, "kind", str, file, p)
    try:
        kind = ActionKind(kind_s)
    except ValueError as e:
        raise DatasetError(file, p + "kind", f"unknown action {kind_s!r}, expected one of "
                           f"{[k.value for k in ActionKind]}", REGENERATE) from e
    obj = require(gt, "object_name", (str, type(None)), file, p)
    if not has_object(kind) and obj is not None:
        raise DatasetError(file, p + "object_name", f"must be null for go_to_see, got {obj!r}", REGENERATE)
    if has_object(kind) and obj not in vocabulary.objects:
        raise DatasetError(file, p + "object_name", f"unknown object {obj!r} for {kind.value}, expected one of "
                           f"{sorted(vocabulary.objects)} (or name it in a --vocabulary file)", REGENERATE)
    place = require(gt, "place", str, file, p)
    if place not in vocabulary.places:
        raise DatasetError(file, p + "place", f"unknown place {place!r}, expected one of {sorted(vocabulary.places)} "
                           "(or name it in a --vocabulary file)",
                           REGENERATE)
    times = []
    for key in ("start_time", "end_time"):
        t = require(gt, key, (int, float), file, p)
        if not math.isfinite(t):
            raise DatasetError(file, p + key, f"must be finite, got {t!r}", REGENERATE)
        times.append(float(t))
    if times[0] > times[1]:
        raise DatasetError(file, p + "end_time", f"{times[1]} is before start_time {times[0]}", REGENERATE)
    return GroundTruth.from_dict(gt)


def validate_captions(captions: Any, file: str) -> tuple[str, ...]:
    if not isinstance(captions, list) or not captions:
        raise DatasetError(file, "captions", "must be a non-empty list of strings", REGENERATE)
    for i, c in enumerate(captions):
        if not isinstance(c, str) or not c.strip():
            raise DatasetError(file, f"captions[{i}]", f"must be a non-empty string, got {c!r}", REGENERATE)
    return tuple(c.strip() for c in captions)
