"""The model bundle container: one directory holding everything that turns robot observations into captions.

    BUNDLE/
      manifest.json     format "robocap-model-bundle", format_version, frame_layout, files: {name: {sha256, size}},
                        and one section per part (the frame encoder's, the captioner's), provenance, metrics
      <part files>      e.g. frame_encoder.safetensors (robocap_segmenter), seq2seq.safetensors (robocap_captioner)

This module owns the format: its name and versions, reading (`open_bundle`), writing (`write_bundle`) and where the
shipped default bundle is (`default_bundle_path`). It knows files and bytes, not models: the frame encoder and the
captioner each read their own section and files through a `BundleReader`. No pickle anywhere (tensors are
safetensors, the rest JSON).

Reading is defensive: the manifest is size-limited and parsed like a hostile message (nesting, numbers), every file
named in it must be a plain file inside the bundle (no symlinks, no paths), its size is checked before it is read and
its sha256 after. Every problem raises `BundleError`, whose message starts with the file and field at fault.
Writing goes through a temporary sibling directory, manifest last, swapped in with one atomic rename
(robocap_msgs_py.files.replace_directory), so an interrupted save never leaves a bundle that loads half.
"""

from __future__ import annotations

import os
import shutil
import stat
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from robocap_msgs_py.conversions import MessageRejected
from robocap_msgs_py.files import (
    replace_directory,
    sha256_bytes,
    temporary_sibling_directory,
    writable_directory_problem,
)
from robocap_msgs_py.frame_layout import DEFAULT_LAYOUT, FrameLayout
from robocap_msgs_py.jsonable import json_text
from robocap_msgs_py.wire import parse_json_object

BUNDLE_FORMAT: Final[str] = "robocap-model-bundle"
BUNDLE_FORMAT_VERSION: Final[int] = 1
MANIFEST_FILE: Final[str] = "manifest.json"
MAX_MANIFEST_BYTES: Final[int] = 16 * 1024 * 1024
MAX_FILE_BYTES: Final[int] = 512 * 1024 * 1024
"""Largest part file read (the shipped bundle's files are 2.4 MB together)."""
RESOURCE_TYPE: Final[str] = "robocap_bundles"
"""ament resource type under which a package registers a bundle it installs (the resource's content is the bundle's
path relative to that package's share directory); the captioner registers the shipped one as `default`."""
ENV_DEFAULT: Final[str] = "ROBOCAP_DEFAULT_BUNDLE"
"""Environment variable that overrides where the default bundle is."""


class BundleError(Exception):
    """A bundle that cannot be saved or loaded; the message starts with the file (and field) at fault."""

    def __init__(self, file: Path | str, message: str, field: str | None = None) -> None:
        self.file = str(file)
        self.field = field
        self.reason = message
        where = f"{self.file}: {field}: " if field else f"{self.file}: "
        super().__init__(where + message)


def _is_plain_name(name: object) -> bool:
    return isinstance(name, str) and name == Path(name).name and name not in ("", ".", "..", MANIFEST_FILE)


@dataclass(frozen=True, eq=False)
class BundleReader:
    """An opened bundle: its checked manifest, and its files read on demand (size and sha256 checked)."""

    root: Path
    manifest: dict[str, Any]

    @property
    def manifest_path(self) -> Path:
        return self.root / MANIFEST_FILE

    @property
    def layout(self) -> FrameLayout:
        """The frame layout the bundle was trained on (version-1 bundles without one: the HSR default)."""
        data = self.manifest.get("frame_layout")
        if data is None:
            return DEFAULT_LAYOUT
        try:
            return FrameLayout.from_dict(data)
        except (TypeError, ValueError) as exc:
            raise BundleError(self.manifest_path, str(exc), "frame_layout") from None

    def section(self, name: str, kind: type = dict) -> Any:
        """A top-level manifest field, type-checked (BundleError naming it otherwise)."""
        if name not in self.manifest:
            raise BundleError(self.manifest_path, "missing", name)
        value = self.manifest[name]
        if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
            raise BundleError(self.manifest_path, f"expected {kind.__name__}, got {type(value).__name__}", name)
        return value

    def sha256(self, name: str) -> str:
        """The recorded sha256 of file `name` (e.g. what identifies the frame encoder on the wire)."""
        return str(self._entry(name)["sha256"])

    def _entry(self, name: str) -> dict[str, Any]:
        entry = self.manifest["files"].get(name)
        if not isinstance(entry, dict):
            raise BundleError(self.manifest_path, "missing entry", f"files.{name}")
        digest, size = entry.get("sha256"), entry.get("size")
        if not isinstance(digest, str) or len(digest) != 64:
            raise BundleError(self.manifest_path, f"expected a 64-hex-digit sha256, got {digest!r:.80}",
                              f"files.{name}.sha256")
        if not isinstance(size, int) or isinstance(size, bool) or not 0 <= size <= MAX_FILE_BYTES:
            raise BundleError(self.manifest_path, f"expected a byte count up to {MAX_FILE_BYTES}, got {size!r:.40}",
                              f"files.{name}.size")
        return entry

    def read(self, name: str) -> bytes:
        """The bytes of file `name`, after checking that it is a plain file of this bundle of the recorded size,
        and after reading, its sha256."""
        entry = self._entry(name)
        fpath = self.root / name
        try:
            info = os.lstat(fpath)
        except FileNotFoundError:
            raise BundleError(fpath, "missing; the bundle is incomplete (re-export it)") from None
        except OSError as exc:
            raise BundleError(fpath, f"cannot be read ({exc.strerror})") from None
        if stat.S_ISLNK(info.st_mode):
            raise BundleError(fpath, "is a symbolic link; a bundle holds its own files (copy the file in)")
        if not stat.S_ISREG(info.st_mode):
            raise BundleError(fpath, "is not a regular file")
        if info.st_size != entry["size"]:
            raise BundleError(fpath, f"{info.st_size} bytes but the manifest says {entry['size']} (truncated or "
                                     "replaced?)", f"files.{name}.size")
        with open(fpath, "rb") as f:
            data = f.read(entry["size"] + 1)
        if len(data) != entry["size"]:
            raise BundleError(fpath, f"{len(data)} bytes but the manifest says {entry['size']} (changed while "
                                     "reading?)", f"files.{name}.size")
        actual = sha256_bytes(data)
        if actual != entry["sha256"].lower():
            raise BundleError(fpath, f"sha256 mismatch: manifest {entry['sha256']}, file {actual} (corrupted?)",
                              f"files.{name}.sha256")
        return data

    def check_all_files(self) -> None:
        """Read and check every file the manifest lists."""
        for name in self.manifest["files"]:
            self.read(name)


def open_bundle(path: str | os.PathLike[str], fields: Mapping[str, type] = {}) -> BundleReader:
    """Open the bundle at `path`: manifest read and checked (format, version, `files`, and the types of `fields`)."""
    root = Path(path)
    mpath = root / MANIFEST_FILE
    if not root.is_dir():
        raise BundleError(root, "not a directory (expected a model bundle directory)")
    try:
        info = os.lstat(mpath)
    except FileNotFoundError:
        raise BundleError(mpath, "missing; the directory is not a complete model bundle") from None
    if not stat.S_ISREG(info.st_mode):
        raise BundleError(mpath, "is not a regular file (a symbolic link?); a bundle holds its own manifest")
    if info.st_size > MAX_MANIFEST_BYTES:
        raise BundleError(mpath, f"{info.st_size} bytes; a manifest is at most {MAX_MANIFEST_BYTES}")
    try:
        text = mpath.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise BundleError(mpath, f"not UTF-8 text ({exc.reason})") from None
    try:
        manifest = parse_json_object(text, MAX_MANIFEST_BYTES)
    except MessageRejected as exc:
        raise BundleError(mpath, f"not a valid manifest: {exc.detail}") from None
    if manifest.get("format") != BUNDLE_FORMAT:
        raise BundleError(mpath, f"expected {BUNDLE_FORMAT!r}, got {manifest.get('format')!r:.80}", "format")
    version = manifest.get("format_version")
    if version != BUNDLE_FORMAT_VERSION or isinstance(version, bool):
        raise BundleError(mpath, f"unsupported version {version!r:.40}; this robocap reads version "
                                 f"{BUNDLE_FORMAT_VERSION} (re-export the bundle with a matching robocap)",
                          "format_version")
    reader = BundleReader(root, manifest)
    files = reader.section("files")
    for name in files:
        if not _is_plain_name(name):
            raise BundleError(mpath, f"{name!r:.80} is not a plain file name of the bundle", "files")
    for name, kind in fields.items():
        reader.section(name, kind)
    reader.layout  # noqa: B018  (checked now: a bad layout is a bad bundle)
    return reader


def write_bundle(path: str | os.PathLike[str], sections: Mapping[str, Any], files: Mapping[str, bytes],
                 layout: FrameLayout = DEFAULT_LAYOUT) -> None:
    """Write a bundle at `path` atomically: `files` (name -> bytes) and a manifest holding `sections` (JSON-able;
    non-finite floats become null), the frame layout, and each file's sha256 and size. An existing `path` must be a
    bundle or an empty directory; anything else is refused with BundleError."""
    dest = Path(path)
    for name in files:
        if not _is_plain_name(name):
            raise ValueError(f"files: {name!r} is not a plain file name")
    reserved = {"format", "format_version", "files", "frame_layout"} & set(sections)
    if reserved:
        raise ValueError(f"sections: {sorted(reserved)} are written by write_bundle itself")
    manifest = {**sections, "format": BUNDLE_FORMAT, "format_version": BUNDLE_FORMAT_VERSION,
                "frame_layout": layout.to_dict(),
                "files": {name: {"sha256": sha256_bytes(data), "size": len(data)} for name, data in files.items()}}
    text = json_text(manifest, indent=2, nan="null")
    if dest.exists() or dest.is_symlink():
        if not dest.is_dir() or dest.is_symlink():
            raise BundleError(dest, "exists and is not a bundle directory; remove it or choose another path")
        if not (dest / MANIFEST_FILE).is_file() and any(dest.iterdir()):
            raise BundleError(dest, f"non-empty directory without {MANIFEST_FILE}; refusing to replace it")
    try:
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = temporary_sibling_directory(dest, "tmp")
    except OSError as exc:
        raise BundleError(dest, f"cannot be written ({exc.strerror}); choose a path in a writable directory") from None
    try:
        for name, data in files.items():
            _write(tmp / name, data)
        _write(tmp / MANIFEST_FILE, text.encode("utf-8"))  # last: a directory without it never loads
        os.chmod(tmp, 0o755)
        replace_directory(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def copy_with_section(source: str | os.PathLike[str], dest: str | os.PathLike[str], name: str, value: Any) -> None:
    """Write a copy of the bundle at `source` at `dest` (atomically; may be `source` itself) with manifest section
    `name` set to `value`: every file is checked and copied as it is, so what loaded before loads the same."""
    reader = open_bundle(source)
    files = {file: reader.read(file) for file in reader.manifest["files"]}
    sections = {k: v for k, v in reader.manifest.items() if k not in ("format", "format_version", "files",
                                                                       "frame_layout")}
    sections[name] = value
    write_bundle(dest, sections, files, reader.layout)


def _write(path: Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def check_writable(path: str | os.PathLike[str]) -> Path:
    """Check, before any work is done, that a bundle can later be written at `path` (an existing bundle, an empty or
    missing directory in a writable parent); BundleError saying what is wrong otherwise."""
    dest = Path(path).expanduser().absolute()
    problem = writable_directory_problem(dest)
    if problem is None and dest.is_dir() and not (dest / MANIFEST_FILE).is_file() and any(dest.iterdir()):
        problem = f"non-empty directory without {MANIFEST_FILE} (not a bundle); choose another path"
    # a bundle is written beside its destination and swapped in, so the parent must be writable too
    if problem is None and dest.exists():
        problem = writable_directory_problem(dest.parent)
    if problem is not None:
        raise BundleError(dest, f"{problem}; choose another path" if "choose" not in problem else problem)
    return dest


def default_bundle_path() -> Path:
    """Where the shipped default bundle is: $ROBOCAP_DEFAULT_BUNDLE, else the `default` bundle registered in the
    ament index (installed by robocap_captioner), else the source checkout's copy (working without colcon)."""
    override = os.environ.get(ENV_DEFAULT)
    if override:
        return Path(override)
    try:
        from ament_index_python.packages import get_resource

        content, prefix = get_resource(RESOURCE_TYPE, "default")
        return Path(prefix) / "share" / content.strip()
    except (LookupError, ValueError, OSError, ImportError):
        return Path(__file__).resolve().parents[2] / "robocap_captioner" / "models" / "default"
