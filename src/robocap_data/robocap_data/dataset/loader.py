"""Loading a robocap dataset: every file is read, hash-checked and validated field by field (DatasetError)."""

from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robocap_data.dataset.format import (
    _SHA256_RE,
    CAPTION_SOURCES,
    EPISODE_FORMAT_NAME,
    FORMAT_NAME,
    FORMAT_VERSION,
    MANIFEST_FILE,
    REGENERATE,
    Dataset,
    DatasetEpisode,
    DatasetError,
    DatasetManifest,
    ManifestEpisode,
    check_times,
    episode_id,
    require,
    type_names,
    validate_arrays,
    validate_captions,
    validate_ground_truth,
)
from robocap_data.domain import ActionKind, EpisodeRecording
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from robocap_msgs_py.files import sha256_bytes, sha256_file
from robocap_msgs_py.frame_layout import DEFAULT_LAYOUT, IMAGE_CHANNELS, FrameLayout


def _decode_npz(data: bytes, file: str) -> dict[str, npt.NDArray[Any]]:
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except Exception as e:  # zipfile.BadZipFile, zlib.error, EOFError, ValueError (pickled objects), ...
        raise DatasetError(file, "npz", f"not a readable .npz archive (truncated or corrupt?): "
                           f"{type(e).__name__}: {e}", REGENERATE) from e


def _read_json(path: Path, what: str) -> tuple[Any, bytes]:
    try:
        data = path.read_bytes()
    except FileNotFoundError as e:
        raise DatasetError(path, what, "file is missing", REGENERATE) from e
    except OSError as e:
        raise DatasetError(path, what, f"cannot be read: {e.strerror}", "check the file's permissions") from e
    try:
        return json.loads(data.decode("utf-8")), data
    # JSONDecodeError, Python's limit on the digits of an int (ValueError), "[[[[..." beyond the recursion limit
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise DatasetError(path, what, f"not valid JSON: {str(e)[:200]}", REGENERATE) from None


def _safe_relative(root: Path, rel: str, file: str, field: str) -> Path:
    p = Path(rel)
    if p.is_absolute() or ".." in p.parts or not rel:
        raise DatasetError(file, field, f"must be a path inside the dataset, got {rel!r}", REGENERATE)
    return root / p


def load_manifest(path: str | os.PathLike[str]) -> DatasetManifest:
    """Read and validate ``DIR/manifest.json`` (not the episode files)."""
    root = Path(path)
    mpath = root / MANIFEST_FILE
    if not root.is_dir():
        raise DatasetError(root, "directory", "does not exist or is not a directory",
                           "pass the directory generate_dataset wrote")
    if not mpath.is_file():
        raise DatasetError(mpath, MANIFEST_FILE, "missing: not a robocap dataset (or an interrupted write)",
                           REGENERATE)
    data, _ = _read_json(mpath, MANIFEST_FILE)
    f = str(mpath)
    if not isinstance(data, dict):
        raise DatasetError(f, "manifest", "must be a JSON object", REGENERATE)
    fmt = require(data, "format", str, f)
    if fmt != FORMAT_NAME:
        raise DatasetError(f, "format", f"is {fmt!r}, expected {FORMAT_NAME!r}", "this is not a robocap dataset")
    version = require(data, "format_version", int, f)
    if version != FORMAT_VERSION:
        raise DatasetError(f, "format_version", f"is {version}, this robocap reads version {FORMAT_VERSION}",
                           "regenerate the dataset with this robocap or use a matching robocap version")
    seed = require(data, "seed", (int, type(None)), f)
    caption_config = require(data, "caption_config", dict, f)
    sim_config = require(data, "sim_config", dict, f)
    versions = require(data, "library_versions", dict, f)
    generator = data.get("generator", {})
    if not isinstance(generator, dict):
        raise DatasetError(f, "generator", "must be an object", REGENERATE)
    layout = _layout(data, f)
    raw = require(data, "episodes", list, f)
    if not raw:
        raise DatasetError(f, "episodes", "is empty", REGENERATE)
    entries: list[ManifestEpisode] = []
    for i, e in enumerate(raw):
        p = f"episodes[{i}]."
        if not isinstance(e, dict):
            raise DatasetError(f, f"episodes[{i}]", "must be an object", REGENERATE)
        index = require(e, "index", int, f, p)
        if index != i:
            raise DatasetError(f, p + "index", f"is {index}, expected {i} (episodes in order)", REGENERATE)
        eid = require(e, "episode_id", str, f, p)
        if eid != episode_id(i):
            raise DatasetError(f, p + "episode_id", f"is {eid!r}, expected {episode_id(i)!r}", REGENERATE)
        kind_s = require(e, "kind", str, f, p)
        try:
            kind = ActionKind(kind_s)
        except ValueError as err:
            raise DatasetError(f, p + "kind", f"unknown action {kind_s!r}", REGENERATE) from err
        frames = require(e, "frames", int, f, p)
        if frames < 1:
            raise DatasetError(f, p + "frames", f"must be >= 1, got {frames}", REGENERATE)
        files: dict[str, Any] = {}
        for key in ("npz", "json", "video"):
            optional = key == "video"
            types: tuple[type, ...] = (str, type(None)) if optional else (str,)
            rel = e.get(key) if optional else require(e, key, str, f, p)
            sha = e.get(key + "_sha256") if optional else require(e, key + "_sha256", str, f, p)
            if not isinstance(rel, types):
                raise DatasetError(f, p + key, f"must be {type_names(types)}", REGENERATE)
            if rel is not None:
                _safe_relative(root, str(rel), f, p + key)
                if not isinstance(sha, str) or not _SHA256_RE.match(sha):
                    raise DatasetError(f, p + key + "_sha256", f"must be 64 lowercase hex digits, got {sha!r}",
                                       REGENERATE)
            files[key] = rel
            files[key + "_sha256"] = sha if rel is not None else None
        entries.append(ManifestEpisode(index=i, episode_id=eid, kind=kind, frames=frames, **files))
    return DatasetManifest(seed=seed, episodes=tuple(entries), caption_config=caption_config,
                           sim_config=sim_config, library_versions={str(k): str(v) for k, v in versions.items()},
                           generator=generator, layout=layout)


def _layout(data: dict[str, Any], file: str) -> FrameLayout:
    """The frame layout a manifest records (joint_names, twist_fields, image_shape, observation_period_s,
    twist_source; each defaults to the HSR layout when absent)."""
    shape = data.get("image_shape", list(DEFAULT_LAYOUT.image_shape))
    if not (isinstance(shape, list) and len(shape) == 3 and shape[2] == IMAGE_CHANNELS
            and all(isinstance(v, int) and not isinstance(v, bool) for v in shape)):
        raise DatasetError(file, "image_shape", f"must be [height, width, 3], got {shape!r}", REGENERATE)
    try:
        return FrameLayout(joint_names=tuple(data.get("joint_names", DEFAULT_LAYOUT.joint_names)),
                           twist_fields=tuple(data.get("twist_fields", DEFAULT_LAYOUT.twist_fields)),
                           image_height=shape[0], image_width=shape[1],
                           period_s=float(data.get("observation_period_s", DEFAULT_LAYOUT.period_s)),
                           twist_source=data.get("twist_source", DEFAULT_LAYOUT.twist_source))
    except (TypeError, ValueError) as exc:
        raise DatasetError(file, "frame layout", str(exc), REGENERATE) from None


def _load_entry(root: Path, entry: ManifestEpisode, layout: FrameLayout,
                vocabulary: Vocabulary) -> DatasetEpisode:
    npz_path = root / entry.npz
    nf = str(npz_path)
    try:
        npz_bytes = npz_path.read_bytes()
    except FileNotFoundError as e:
        raise DatasetError(nf, "npz", "file is missing", REGENERATE) from e
    arrays = _decode_npz(npz_bytes, nf)
    frames = validate_arrays(arrays, nf, layout)
    if sha256_bytes(npz_bytes) != entry.npz_sha256:
        raise DatasetError(nf, "sha256", f"is {sha256_bytes(npz_bytes)}, manifest says {entry.npz_sha256} "
                           "(file modified or replaced)", REGENERATE)
    if frames != entry.frames:
        raise DatasetError(nf, "T", f"{frames} frames, manifest says {entry.frames}", REGENERATE)

    json_path = root / entry.json
    jf = str(json_path)
    record, json_bytes = _read_json(json_path, "json")
    if sha256_bytes(json_bytes) != entry.json_sha256:
        raise DatasetError(jf, "sha256", f"is {sha256_bytes(json_bytes)}, manifest says {entry.json_sha256} "
                           "(file modified or replaced)", REGENERATE)
    if not isinstance(record, dict):
        raise DatasetError(jf, "episode", "must be a JSON object", REGENERATE)
    fmt = require(record, "format", str, jf)
    if fmt != EPISODE_FORMAT_NAME:
        raise DatasetError(jf, "format", f"is {fmt!r}, expected {EPISODE_FORMAT_NAME!r}", REGENERATE)
    version = require(record, "format_version", int, jf)
    if version != FORMAT_VERSION:
        raise DatasetError(jf, "format_version", f"is {version}, expected {FORMAT_VERSION}", REGENERATE)
    if require(record, "episode_id", str, jf) != entry.episode_id:
        raise DatasetError(jf, "episode_id", f"is {record['episode_id']!r}, manifest says {entry.episode_id!r}",
                           REGENERATE)
    if require(record, "index", int, jf) != entry.index:
        raise DatasetError(jf, "index", f"is {record['index']}, manifest says {entry.index}", REGENERATE)
    seed = require(record, "seed", int, jf)
    caption_seed = require(record, "caption_seed", (int, type(None)), jf)
    layout_seed = record.get("layout_seed")
    if layout_seed is not None and (isinstance(layout_seed, bool) or not isinstance(layout_seed, int)
                                    or layout_seed < 0):
        raise DatasetError(jf, "layout_seed", f"is {layout_seed!r}, expected an int >= 0 (or no key)", REGENERATE)
    if require(record, "frames", int, jf) != frames:
        raise DatasetError(jf, "frames", f"is {record['frames']}, the npz has {frames}", REGENERATE)
    gt = validate_ground_truth(record.get("ground_truth"), jf, vocabulary)
    if gt.kind is not entry.kind:
        raise DatasetError(jf, "ground_truth.kind", f"is {gt.kind.value!r}, manifest says {entry.kind.value!r}",
                           REGENERATE)
    check_times(gt, arrays["times"], jf)
    captions = validate_captions(record.get("captions"), jf)
    source = require(record, "caption_source", str, jf)
    if source not in CAPTION_SOURCES:
        raise DatasetError(jf, "caption_source", f"is {source!r}, expected one of {list(CAPTION_SOURCES)}",
                           REGENERATE)
    video: Path | None = None
    if entry.video is not None:
        video = (root / entry.video).absolute()
        if not video.is_file():
            raise DatasetError(video, "video", "file is missing", REGENERATE)
        if sha256_file(video) != entry.video_sha256:
            raise DatasetError(video, "sha256", f"differs from the manifest's {entry.video_sha256}", REGENERATE)
    recording = EpisodeRecording(joints=arrays["joint"], twist=arrays["twist"], image=arrays["image"],
                                 times=arrays["times"], ground_truth=gt, seed=seed)
    return DatasetEpisode(index=entry.index, recording=recording, captions=captions, caption_source=source,
                          caption_seed=caption_seed, video=video, layout_seed=layout_seed)


def load_dataset(path: str | os.PathLike[str], vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> Dataset:
    """Load and validate a whole dataset (manifest, every episode's arrays, JSON and hashes); object and place
    names must be in `vocabulary`."""
    root = Path(path)
    manifest = load_manifest(root)
    episodes = tuple(_load_entry(root, e, manifest.layout, vocabulary) for e in manifest.episodes)
    return Dataset(path=root.absolute(), manifest=manifest, episodes=episodes)


def load_episode(path: str | os.PathLike[str], episode: int | str,
                 vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> DatasetEpisode:
    """Load and validate one episode, by index (0) or id ('ep_0000'), of the dataset at ``path``."""
    root = Path(path)
    manifest = load_manifest(root)
    for entry in manifest.episodes:
        if episode in (entry.index, entry.episode_id):
            return _load_entry(root, entry, manifest.layout, vocabulary)
    raise DatasetError(root / MANIFEST_FILE, "episodes", f"no episode {episode!r} "
                       f"(the dataset has {len(manifest.episodes)}: 0..{len(manifest.episodes) - 1})",
                       "ask for an existing episode")


