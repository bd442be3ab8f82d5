"""Reading a robocap model bundle's manifest and its hash-checked files, and the frame encoder inside it.

The full bundle (captioner weights, vocabulary) is `robocap_captioner.bundle`; the segmenter node only needs the
frame encoder, and both read files through these functions so that every check and message is the same.
"""

import hashlib
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Final

import safetensors
import safetensors.torch
from torch import Tensor

from robocap_segmenter.errors import SegmenterStateError
from robocap_segmenter.frame_encoder import FrameEncoder

BUNDLE_FORMAT: Final[str] = "robocap-model-bundle"
BUNDLE_FORMAT_VERSION: Final[int] = 1
MANIFEST_FILE: Final[str] = "manifest.json"
FRAME_ENCODER_FILE: Final[str] = "frame_encoder.safetensors"


class BundleError(Exception):
    """A bundle that cannot be saved or loaded; the message starts with the file (and field) at fault."""

    def __init__(self, file: Path | str, message: str, field: str | None = None) -> None:
        self.file = str(file)
        self.field = field
        self.reason = message
        where = f"{self.file}: {field}: " if field else f"{self.file}: "
        super().__init__(where + message)


def read_manifest(root: Path, fields: Mapping[str, type]) -> dict[str, Any]:
    """The bundle's manifest.json, with format, version and the types of `fields` checked."""
    mpath = root / MANIFEST_FILE
    if not root.is_dir():
        raise BundleError(root, "not a directory (expected a model bundle directory)")
    if not mpath.is_file():
        raise BundleError(mpath, "missing; the directory is not a complete model bundle")
    try:
        manifest = json.loads(mpath.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise BundleError(mpath, f"not valid JSON ({e})") from None
    if not isinstance(manifest, dict):
        raise BundleError(mpath, f"expected a JSON object, got {type(manifest).__name__}")
    if manifest.get("format") != BUNDLE_FORMAT:
        raise BundleError(mpath, f"expected {BUNDLE_FORMAT!r}, got {manifest.get('format')!r}", "format")
    version = manifest.get("format_version")
    if version != BUNDLE_FORMAT_VERSION or isinstance(version, bool):
        raise BundleError(
            mpath,
            f"unsupported version {version!r}; this robocap reads version {BUNDLE_FORMAT_VERSION} "
            "(re-export the bundle with a matching robocap)",
            "format_version",
        )
    for name, kind in fields.items():
        if name not in manifest:
            raise BundleError(mpath, "missing", name)
        if not isinstance(manifest[name], kind) or isinstance(manifest[name], bool):
            raise BundleError(mpath, f"expected {kind.__name__}, got {type(manifest[name]).__name__}", name)
    return manifest


def read_checked_file(root: Path, manifest: dict[str, Any], name: str) -> bytes:
    """The bytes of bundle file `name`, after checking its size and sha256 against the manifest."""
    mpath = root / MANIFEST_FILE
    entry = manifest["files"].get(name)
    if not isinstance(entry, dict):
        raise BundleError(mpath, "missing entry", f"files.{name}")
    digest, size = entry.get("sha256"), entry.get("size")
    if not isinstance(digest, str) or len(digest) != 64:
        raise BundleError(mpath, f"expected a 64-hex-digit sha256, got {digest!r}", f"files.{name}.sha256")
    if not isinstance(size, int) or isinstance(size, bool) or size < 0:
        raise BundleError(mpath, f"expected a byte count, got {size!r}", f"files.{name}.size")
    fpath = root / name
    if not fpath.is_file():
        raise BundleError(fpath, "missing; the bundle is incomplete (re-export it)")
    data = fpath.read_bytes()
    if len(data) != size:
        raise BundleError(
            fpath, f"{len(data)} bytes but the manifest says {size} (truncated or replaced?)", f"files.{name}.size"
        )
    actual = hashlib.sha256(data).hexdigest()
    if actual != digest.lower():
        raise BundleError(
            fpath, f"sha256 mismatch: manifest {digest}, file {actual} (corrupted?)", f"files.{name}.sha256"
        )
    return data


def parse_safetensors(fpath: Path, data: bytes) -> dict[str, Tensor]:
    """Tensors of a safetensors file already read into memory (never pickle)."""
    try:
        return safetensors.torch.load(data)
    except (safetensors.SafetensorError, ValueError, RuntimeError, OSError) as e:
        raise BundleError(fpath, f"not a valid safetensors file ({e})") from None


def load_frame_encoder(path: str | Path) -> tuple[FrameEncoder, dict[str, Any]]:
    """The frame encoder of a bundle (CAE, standardizer, K-means centres, BPE) and the bundle's manifest."""
    root = Path(path)
    manifest = read_manifest(root, {"variant": str, "frame_encoder_config": dict, "files": dict})
    fpath = root / FRAME_ENCODER_FILE
    tensors = parse_safetensors(fpath, read_checked_file(root, manifest, FRAME_ENCODER_FILE))
    try:
        encoder = FrameEncoder.from_state(tensors, manifest["frame_encoder_config"])
    except (SegmenterStateError, ValueError, KeyError, TypeError, RuntimeError) as e:
        raise BundleError(fpath, f"cannot rebuild the frame encoder ({e})", "frame_encoder_config") from None
    return encoder, manifest
