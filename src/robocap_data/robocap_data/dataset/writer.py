"""Writing a robocap dataset episode by episode into a temporary sibling, swapped in whole by `commit`."""

from __future__ import annotations

import io
import os
import shutil
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from robocap_data.dataset.format import (
    CAPTION_SOURCES,
    EPISODE_FORMAT_NAME,
    EPISODES_DIR,
    FORMAT_NAME,
    FORMAT_VERSION,
    MANIFEST_FILE,
    VIDEO_FPS,
    VIDEOS_DIR,
    DatasetError,
    ManifestEpisode,
    check_times,
    episode_id,
    json_bytes,
    library_versions,
    validate_arrays,
    validate_captions,
    validate_ground_truth,
)
from robocap_data.dataset.video import write_video
from robocap_data.domain import ActionKind, EpisodeRecording
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY, Vocabulary
from robocap_msgs_py.files import replace_directory, sha256_bytes, sha256_file, temporary_sibling_directory
from robocap_msgs_py.frame_layout import DEFAULT_LAYOUT, FrameLayout
from robocap_msgs_py.jsonable import to_jsonable


def encode_npz(recording: EpisodeRecording, layout: FrameLayout = DEFAULT_LAYOUT) -> bytes:
    """The npz bytes of one episode (np.savez_compressed; deterministic for equal arrays)."""
    arrays: dict[str, npt.NDArray[Any]] = {
        "joint": np.ascontiguousarray(recording.joints, dtype=np.float32),
        "twist": np.ascontiguousarray(recording.twist, dtype=np.float32),
        "image": np.ascontiguousarray(recording.image, dtype=np.uint8),
        "times": np.ascontiguousarray(recording.times, dtype=np.float64),
    }
    validate_arrays(arrays, f"episode seed {recording.seed}", layout)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)  # type: ignore[arg-type]
    return buf.getvalue()


def prepare_output_dir(out: str | os.PathLike[str], overwrite: bool) -> Path:
    """Check that ``out`` may receive a dataset; return it resolved. Raises DatasetError(field='out').

    Refused: an existing file; an existing non-empty directory unless ``overwrite`` (and even then only if it
    holds a dataset, i.e. a manifest.json, so that a typo cannot delete an unrelated directory); a path whose
    nearest existing ancestor is not a writable directory.
    """
    path = Path(out).expanduser().absolute()
    if path.exists() or path.is_symlink():
        if not path.is_dir():
            raise DatasetError(path, "out", "exists and is not a directory", "choose another --out")
        if any(path.iterdir()):
            if not overwrite:
                raise DatasetError(path, "out", "exists and is not empty",
                                   "pass --overwrite to replace it or choose another --out")
            if not (path / MANIFEST_FILE).is_file():
                raise DatasetError(path, "out", "is a non-empty directory without a manifest.json "
                                   "(not a robocap dataset), refusing to replace it even with --overwrite",
                                   "choose another --out or empty it yourself")
        parent = path.parent
    else:
        parent = path.parent
        while not parent.exists():
            parent = parent.parent
        if not parent.is_dir():
            raise DatasetError(path, "out", f"cannot be created: {parent} is not a directory",
                               "choose an --out inside a writable directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise DatasetError(path, "out", f"cannot be written: no write permission in {parent}",
                           "choose an --out inside a writable directory")
    return path


class DatasetWriter:
    """Writes a dataset episode by episode into a temporary sibling of ``out``; :meth:`commit` moves it in.

    Use as a context manager: leaving the block without :meth:`commit` (an exception, Ctrl-C) deletes the
    temporary directory, so nothing half-written stays behind.
    """

    def __init__(self, out: str | os.PathLike[str], *, overwrite: bool = False, layout: FrameLayout = DEFAULT_LAYOUT,
                 vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> None:
        self.out = prepare_output_dir(out, overwrite)
        self.layout = layout
        self.vocabulary = vocabulary
        self._created_parents: list[Path] = []
        parent = self.out.parent
        missing: list[Path] = []
        while not parent.exists():
            missing.append(parent)
            parent = parent.parent
        for p in reversed(missing):
            try:
                p.mkdir()
            except OSError as e:
                self._remove_created_parents()
                raise DatasetError(self.out, "out", f"cannot create {p}: {e.strerror}",
                                   "choose an --out inside a writable directory") from e
            self._created_parents.append(p)
        try:
            self._tmp = temporary_sibling_directory(self.out, "partial")
        except OSError as e:
            self._remove_created_parents()
            raise DatasetError(self.out, "out", f"cannot write next to it: {e.strerror}",
                               "choose an --out inside a writable directory") from e
        (self._tmp / EPISODES_DIR).mkdir()
        self._entries: list[ManifestEpisode] = []
        self._done = False

    @property
    def temporary_path(self) -> Path:
        """Where the dataset is being written until :meth:`commit`."""
        return self._tmp

    @property
    def entries(self) -> tuple[ManifestEpisode, ...]:
        """The episodes added so far."""
        return tuple(self._entries)

    def scratch_video_path(self, index: int) -> Path:
        """A path inside the temporary directory where a video for episode ``index`` may be written before
        :meth:`add` (``video_file=``) moves it into place; it is deleted with the rest on abort."""
        (self._tmp / VIDEOS_DIR).mkdir(exist_ok=True)
        return self._tmp / VIDEOS_DIR / f".{episode_id(index)}.part.mp4"

    def __enter__(self) -> DatasetWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        if not self._done:
            self.abort()

    def abort(self) -> None:
        """Delete everything written so far."""
        if not self._done:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._remove_created_parents()
            self._done = True

    def _remove_created_parents(self) -> None:
        for p in reversed(self._created_parents):
            try:
                p.rmdir()
            except OSError:
                break
        self._created_parents = []

    def add(self, recording: EpisodeRecording, captions: Sequence[str], *, caption_source: str = "grammar",
            caption_seed: int | None = None,
            video_frames: Sequence[npt.NDArray[np.uint8]] | npt.NDArray[np.uint8] | None = None,
            video_fps: float = VIDEO_FPS, video_file: str | os.PathLike[str] | None = None,
            layout_seed: int | None = None) -> ManifestEpisode:
        """Write the next episode (index = number of episodes added so far). ``layout_seed``: the home layout it
        was recorded in (None, the default home, writes no key, so such records stay as they were).

        The optional video is given either as RGB frames (encoded here) or as an mp4 already written by the
        caller (moved into the dataset; :meth:`scratch_video_path` gives a good place for it)."""
        if self._done:
            raise RuntimeError("DatasetWriter: add() after commit() or abort()")
        index = len(self._entries)
        eid = episode_id(index)
        gt = recording.ground_truth
        validate_ground_truth(gt.to_dict(), eid, self.vocabulary)
        caps = validate_captions(list(captions), eid)
        if caption_source not in CAPTION_SOURCES:
            raise ValueError(f"{eid}: caption_source: must be one of {CAPTION_SOURCES}, got {caption_source!r}")
        npz_bytes = encode_npz(recording, self.layout)
        check_times(gt, np.asarray(recording.times, dtype=np.float64), eid)
        frames = int(recording.times.shape[0])
        record = {
            "format": EPISODE_FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "episode_id": eid,
            "index": index,
            "seed": int(recording.seed),
            "caption_seed": caption_seed,
            "frames": frames,
            "ground_truth": gt.to_dict(),
            "captions": list(caps),
            "caption_source": caption_source,
        }
        if layout_seed is not None:
            if isinstance(layout_seed, bool) or not isinstance(layout_seed, int) or layout_seed < 0:
                raise ValueError(f"{eid}: layout_seed: must be an int >= 0 or None, got {layout_seed!r}")
            record["layout_seed"] = layout_seed
        record_bytes = json_bytes(record)
        npz_rel = f"{EPISODES_DIR}/{eid}.npz"
        json_rel = f"{EPISODES_DIR}/{eid}.json"
        (self._tmp / npz_rel).write_bytes(npz_bytes)
        (self._tmp / json_rel).write_bytes(record_bytes)
        video_rel = video_sha = None
        if video_frames is not None and video_file is not None:
            raise ValueError(f"{eid}: pass video_frames or video_file, not both")
        if video_frames is not None or video_file is not None:
            video_rel = f"{VIDEOS_DIR}/{eid}.mp4"
            (self._tmp / VIDEOS_DIR).mkdir(exist_ok=True)
            if video_frames is not None:
                write_video(self._tmp / video_rel, video_frames, video_fps)
            else:
                shutil.move(os.fspath(video_file), self._tmp / video_rel)  # type: ignore[arg-type]
            video_sha = sha256_file(self._tmp / video_rel)
        entry = ManifestEpisode(index=index, episode_id=eid, kind=ActionKind(gt.kind), frames=frames,
                                npz=npz_rel, npz_sha256=sha256_bytes(npz_bytes), json=json_rel,
                                json_sha256=sha256_bytes(record_bytes), video=video_rel, video_sha256=video_sha)
        self._entries.append(entry)
        return entry

    def commit(self, *, seed: int | None, caption_config: Any = None, sim_config: Any = None,
               generator: Mapping[str, Any] | None = None,
               versions: Mapping[str, str] | None = None) -> Path:
        """Write manifest.json and move the dataset to ``out`` (replacing an old one). Returns ``out``."""
        if self._done:
            raise RuntimeError("DatasetWriter: commit() after commit() or abort()")
        if not self._entries:
            self.abort()
            raise ValueError("DatasetWriter: no episodes were added")
        manifest = {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "seed": seed,
            "generator": to_jsonable(dict(generator or {})),
            "caption_config": to_jsonable(caption_config) if caption_config is not None else {},
            "sim_config": to_jsonable(sim_config) if sim_config is not None else {},
            "library_versions": dict(versions if versions is not None else library_versions()),
            "joint_names": list(self.layout.joint_names),
            "twist_fields": list(self.layout.twist_fields),
            "observation_period_s": float(self.layout.period_s),
            "image_shape": list(self.layout.image_shape),
            "twist_source": self.layout.twist_source,
            "episodes": [e.to_dict() for e in self._entries],
        }
        try:
            (self._tmp / MANIFEST_FILE).write_bytes(json_bytes(manifest))
            os.chmod(self._tmp, _umask_mode(0o777))
            replace_directory(self._tmp, self.out)
        except BaseException:
            self.abort()
            raise
        self._done = True
        return self.out


@dataclass(frozen=True)
class EpisodeToWrite:
    """Input of :func:`write_dataset`."""

    recording: EpisodeRecording
    captions: Sequence[str]
    caption_source: str = "grammar"
    caption_seed: int | None = None
    video_frames: Sequence[npt.NDArray[np.uint8]] | npt.NDArray[np.uint8] | None = None
    layout_seed: int | None = None


def write_dataset(out: str | os.PathLike[str], episodes: Iterable[EpisodeToWrite], *, seed: int | None,
                  caption_config: Any = None, sim_config: Any = None, overwrite: bool = False,
                  generator: Mapping[str, Any] | None = None, layout: FrameLayout = DEFAULT_LAYOUT) -> Path:
    """Write a whole dataset atomically (see :class:`DatasetWriter`). Returns the dataset path."""
    with DatasetWriter(out, overwrite=overwrite, layout=layout) as writer:
        for ep in episodes:
            writer.add(ep.recording, ep.captions, caption_source=ep.caption_source,
                       caption_seed=ep.caption_seed, video_frames=ep.video_frames,
                       layout_seed=ep.layout_seed)
        return writer.commit(seed=seed, caption_config=caption_config, sim_config=sim_config,
                             generator=generator)


def _umask_mode(mode: int) -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mode & ~mask
