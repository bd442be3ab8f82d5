"""Model bundle: everything needed to caption raw robot observations, in one directory.

    BUNDLE/
      manifest.json              format "robocap-model-bundle", format_version 1, variant, model_config
                                 (Seq2SeqConfig), word_vocabulary, frame_encoder_config, provenance
                                 (dataset_seed, fold, train_seed, ...), metrics, library_versions and
                                 files: {name: {sha256, size}} for every other file
      seq2seq.safetensors        CaptionModel state_dict
      frame_encoder.safetensors  FrameEncoder.state_tensors() (CAE, standardization, K-means, BPE)

No pickle anywhere: tensors are safetensors (never `torch.load`), the rest JSON. `save_bundle` writes into a
temporary sibling directory, manifest last, then swaps it in with one rename: an interrupted save leaves no
loadable bundle at PATH, and an existing bundle at PATH is replaced atomically (Linux renameat2
RENAME_EXCHANGE; on systems without it, the old bundle is first renamed aside, so PATH is briefly absent but
never half-written). `load_bundle` checks format, version, fields and types, file presence, sizes, sha256,
tensor names and shapes against the config, and raises `BundleError` naming the file and the field.

CLI: `python -m robocap_captioner.bundle check PATH` prints one summary line, or one `error: ...` line on
stderr and exits 2.
"""

import argparse
import ctypes
import errno
import hashlib
import importlib.metadata
import json
import math
import os
import platform
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final, Protocol

import numpy as np
import numpy.typing as npt
import safetensors
import safetensors.torch
import torch
from robocap_segmenter.bundle_files import (
    BUNDLE_FORMAT,
    BUNDLE_FORMAT_VERSION,
    FRAME_ENCODER_FILE,
    MANIFEST_FILE,
    BundleError,
    parse_safetensors,
    read_checked_file,
    read_manifest,
)
from torch import Tensor

from robocap_captioner.seq2seq import CaptionModel, Decoded, Seq2SeqConfig, beam_search, greedy_decode
from robocap_captioner.vocabulary import WordVocabulary

SEQ2SEQ_FILE: Final[str] = "seq2seq.safetensors"
REQUIRED_PROVENANCE: Final[tuple[str, ...]] = ("dataset_seed", "fold", "train_seed")

_MANIFEST_FIELDS: Final[dict[str, type]] = {
    "format": str,
    "format_version": int,
    "variant": str,
    "model_config": dict,
    "word_vocabulary": dict,
    "frame_encoder_config": dict,
    "provenance": dict,
    "metrics": dict,
    "library_versions": dict,
    "files": dict,
}


class FrameEncoderLike(Protocol):
    """What a bundle needs from `robocap_segmenter.frame_encoder.FrameEncoder`."""

    def state_tensors(self) -> dict[str, Tensor]: ...

    def config_dict(self) -> dict[str, Any]: ...


FrameEncoderFactory = Callable[[dict[str, Tensor], dict[str, Any]], Any]
"""Rebuilds a frame encoder from (tensors, config_dict), like `FrameEncoder.from_state`."""


@dataclass(frozen=True, eq=False)
class ModelBundle:
    """A loaded bundle: the captioner in eval mode, its vocabulary and frame encoder, and the manifest."""

    path: Path
    model: CaptionModel
    vocab: WordVocabulary
    frame_encoder: Any
    provenance: dict[str, Any]
    metrics: dict[str, Any]
    manifest: dict[str, Any]

    @property
    def config(self) -> Seq2SeqConfig:
        return self.model.config

    def caption(self, inputs: npt.NDArray[Any], beam_size: int = 5, length_penalty: float = 1.0) -> Decoded:
        """Caption one encoded action (frames [T, input_dim] or token ids [T], by variant)."""
        if beam_size == 1:
            return greedy_decode(self.model, inputs, self.vocab)
        return beam_search(self.model, inputs, self.vocab, beam_size=beam_size, length_penalty=length_penalty)

    def warm_up(self, beam_size: int = 5, length_penalty: float = 1.0, length: int = 16) -> float:
        """Caption one all-zero input of `length` steps and return its wall time (ms): torch's lazy first-call set-up
        then happens at start-up instead of delaying the first real caption."""
        config = self.config
        dummy = (np.zeros(length, dtype=np.int64) if config.uses_tokens
                 else np.zeros((length, config.input_dim), dtype=np.float32))
        started = time.perf_counter()
        self.caption(dummy, beam_size=beam_size, length_penalty=length_penalty)
        return 1000 * (time.perf_counter() - started)


# ----------------------------------------------------------------------------------------------------------
# Helpers


def _jsonable(value: Any, field: str) -> Any:
    """Plain-JSON copy of value: numpy scalars become Python numbers, tuples lists, NaN/inf floats null."""
    if value is None or isinstance(value, bool | str):
        return value
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):
        out: dict[str, Any] = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ValueError(f"{field}: key {k!r} is not a string")
            out[k] = _jsonable(v, f"{field}.{k}")
        return out
    if isinstance(value, list | tuple):
        return [_jsonable(v, f"{field}[{i}]") for i, v in enumerate(value)]
    raise ValueError(f"{field}: {type(value).__name__} is not JSON-serialisable")


def _library_versions() -> dict[str, str]:
    def dist(name: str) -> str:
        try:
            return importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            return "unknown"

    return {
        "python": platform.python_version(),
        "torch": torch.__version__,
        "numpy": np.__version__,
        "sklearn": dist("scikit-learn"),
        "safetensors": dist("safetensors"),
    }


def _cpu_tensors(tensors: Mapping[str, Tensor], what: str) -> dict[str, Tensor]:
    out: dict[str, Tensor] = {}
    for name, t in tensors.items():
        if not isinstance(name, str) or not isinstance(t, Tensor):
            raise ValueError(f"{what}: entry {name!r} is not a named tensor")
        out[name] = t.detach().to("cpu").contiguous().clone()
    return out


def _write_file(path: Path, data: bytes) -> None:
    with open(path, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


_AT_FDCWD: Final[int] = -100
_RENAME_EXCHANGE: Final[int] = 2


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two directory entries (Linux renameat2); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    fn.restype = ctypes.c_int
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EXDEV):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _swap_into_place(tmp: Path, dest: Path) -> None:
    """Move the finished directory `tmp` to `dest`, replacing an existing bundle there."""
    if not dest.exists() and not dest.is_symlink():
        os.replace(tmp, dest)
        return
    if _exchange(tmp, dest):
        shutil.rmtree(tmp)  # now holds the old bundle
        return
    aside = Path(tempfile.mkdtemp(prefix=f".{dest.name}.old-", dir=dest.parent))
    aside.rmdir()
    os.replace(dest, aside)
    os.replace(tmp, dest)
    shutil.rmtree(aside, ignore_errors=True)


# ----------------------------------------------------------------------------------------------------------
# Save


def save_bundle(
    path: str | os.PathLike[str],
    model: CaptionModel,
    vocab: WordVocabulary,
    frame_encoder: FrameEncoderLike,
    provenance: Mapping[str, Any],
    metrics: Mapping[str, Any],
) -> None:
    """Write a bundle directory at `path` atomically (see the module docstring).

    `provenance` must hold integer dataset_seed, fold and train_seed (more keys allowed, e.g. the training
    history); `metrics` any JSON-able values (non-finite floats are stored as null). An existing `path` must
    be a bundle or an empty directory; anything else is refused with BundleError.
    """
    dest = Path(path)
    config = model.config
    if len(vocab) != config.word_vocab_size:
        raise ValueError(f"vocab: {len(vocab)} words but model_config.word_vocab_size is {config.word_vocab_size}")
    for key in REQUIRED_PROVENANCE:
        value = provenance.get(key)
        if not isinstance(value, int | np.integer) or isinstance(value, bool):
            raise ValueError(f"provenance.{key}: required integer, got {value!r}")
    provenance_json = _jsonable(provenance, "provenance")
    metrics_json = _jsonable(metrics, "metrics")
    fe_config = _jsonable(frame_encoder.config_dict(), "frame_encoder.config_dict()")
    seq2seq_bytes = safetensors.torch.save(
        _cpu_tensors(model.state_dict(), "model.state_dict()"),
        # One metadata key only: safetensors writes several keys in random (hash map) order, which would
        # make two saves of the same model differ byte for byte.
        metadata={"format": "robocap-seq2seq"},
    )
    fe_bytes = safetensors.torch.save(
        _cpu_tensors(frame_encoder.state_tensors(), "frame_encoder.state_tensors()"),
        metadata={"format": "robocap-frame-encoder"},
    )
    if dest.exists() or dest.is_symlink():
        if not dest.is_dir():
            raise BundleError(dest, "exists and is not a bundle directory; remove it or choose another path")
        if not (dest / MANIFEST_FILE).is_file() and any(dest.iterdir()):
            raise BundleError(dest, f"non-empty directory without {MANIFEST_FILE}; refusing to replace it")
    dest.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{dest.name}.tmp-", dir=dest.parent))
    try:
        files: dict[str, dict[str, Any]] = {}
        for name, data in ((SEQ2SEQ_FILE, seq2seq_bytes), (FRAME_ENCODER_FILE, fe_bytes)):
            _write_file(tmp / name, data)
            files[name] = {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
        manifest = {
            "format": BUNDLE_FORMAT,
            "format_version": BUNDLE_FORMAT_VERSION,
            "variant": config.variant,
            "model_config": config.to_dict(),
            "word_vocabulary": vocab.to_dict(),
            "frame_encoder_config": fe_config,
            "provenance": provenance_json,
            "metrics": metrics_json,
            "library_versions": _library_versions(),
            "files": files,
        }
        text = json.dumps(manifest, indent=2, sort_keys=True, allow_nan=False) + "\n"
        _write_file(tmp / MANIFEST_FILE, text.encode("utf-8"))  # last: a directory without it never loads
        os.chmod(tmp, 0o755)
        _fsync_dir(tmp)
        _swap_into_place(tmp, dest)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _fsync_dir(dest.parent)


# ----------------------------------------------------------------------------------------------------------
# Load


def _default_frame_encoder_factory() -> FrameEncoderFactory:
    from robocap_segmenter.frame_encoder import FrameEncoder  # type: ignore[import-not-found,unused-ignore]

    return FrameEncoder.from_state  # type: ignore[no-any-return,unused-ignore]


def _read_manifest(root: Path) -> dict[str, Any]:
    manifest = read_manifest(root, _MANIFEST_FIELDS)
    for key in REQUIRED_PROVENANCE:
        value = manifest["provenance"].get(key)
        if not isinstance(value, int) or isinstance(value, bool):
            raise BundleError(root / MANIFEST_FILE, f"required integer, got {value!r}", f"provenance.{key}")
    return manifest


def load_bundle(
    path: str | os.PathLike[str], *, frame_encoder_factory: FrameEncoderFactory | None = None
) -> ModelBundle:
    """Load and fully validate a bundle; every problem raises BundleError naming the file and field.

    `frame_encoder_factory(tensors, config_dict)` rebuilds the frame encoder; it defaults to
    `robocap_segmenter.frame_encoder.FrameEncoder.from_state`.
    """
    root = Path(path)
    mpath = root / MANIFEST_FILE
    manifest = _read_manifest(root)
    try:
        config = Seq2SeqConfig.from_dict(manifest["model_config"])
    except (ValueError, TypeError) as e:
        raise BundleError(mpath, str(e), "model_config") from None
    if manifest["variant"] != config.variant:
        raise BundleError(
            mpath, f"{manifest['variant']!r} but model_config.variant is {config.variant!r}", "variant"
        )
    try:
        vocab = WordVocabulary.from_dict(manifest["word_vocabulary"])
    except ValueError as e:
        raise BundleError(mpath, str(e), "word_vocabulary") from None
    if len(vocab) != config.word_vocab_size:
        raise BundleError(
            mpath, f"{len(vocab)} words but model_config.word_vocab_size is {config.word_vocab_size}",
            "word_vocabulary",
        )
    for name in manifest["files"]:
        if not isinstance(name, str) or name != Path(name).name or name in ("", ".", "..", MANIFEST_FILE):
            raise BundleError(mpath, f"{name!r} is not a plain file name of the bundle", "files")
    for name in manifest["files"]:
        if name not in (SEQ2SEQ_FILE, FRAME_ENCODER_FILE):
            read_checked_file(root, manifest, name)  # extra files must still be intact

    # Captioner weights.
    spath = root / SEQ2SEQ_FILE
    tensors = parse_safetensors(spath, read_checked_file(root, manifest, SEQ2SEQ_FILE))
    model = CaptionModel(config)
    expected = model.state_dict()
    for name in sorted(expected):
        if name not in tensors:
            raise BundleError(spath, "missing (model_config implies it)", f"tensor {name}")
    for name in sorted(tensors):
        t = tensors[name]
        if name not in expected:
            raise BundleError(spath, "unexpected for this model_config", f"tensor {name}")
        want = expected[name]
        if tuple(t.shape) != tuple(want.shape) or t.dtype != want.dtype:
            raise BundleError(
                spath,
                f"{t.dtype} {list(t.shape)} but model_config implies {want.dtype} {list(want.shape)}",
                f"tensor {name}",
            )
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise BundleError(spath, "contains NaN or infinite values", f"tensor {name}")
    model.load_state_dict(tensors, strict=True)
    model.eval()

    # Frame encoder.
    fpath = root / FRAME_ENCODER_FILE
    fe_tensors = parse_safetensors(fpath, read_checked_file(root, manifest, FRAME_ENCODER_FILE))
    if frame_encoder_factory is None:
        try:
            frame_encoder_factory = _default_frame_encoder_factory()
        except ImportError as e:
            raise BundleError(fpath, f"robocap_segmenter.frame_encoder cannot be imported ({e})") from None
    try:
        frame_encoder = frame_encoder_factory(fe_tensors, manifest["frame_encoder_config"])
    except (ValueError, KeyError, TypeError, RuntimeError) as e:
        raise BundleError(fpath, f"cannot rebuild the frame encoder ({e})", "frame_encoder_config") from None
    # The frame encoder must produce what the captioner reads (FrameEncoder.vocab_size / frame_dim).
    fe_vocab = getattr(frame_encoder, "vocab_size", getattr(frame_encoder, "token_vocab_size", None))
    if config.uses_tokens and isinstance(fe_vocab, int) and fe_vocab != config.token_vocab_size:
        raise BundleError(
            mpath,
            f"{config.token_vocab_size} but the frame encoder produces {fe_vocab} token ids",
            "model_config.token_vocab_size",
        )
    fe_dim = getattr(frame_encoder, "frame_dim", None)
    if not config.uses_tokens and isinstance(fe_dim, int) and fe_dim != config.input_dim:
        raise BundleError(
            mpath, f"{config.input_dim} but the frame encoder produces {fe_dim}-d frames", "model_config.input_dim"
        )
    return ModelBundle(
        path=root,
        model=model,
        vocab=vocab,
        frame_encoder=frame_encoder,
        provenance=dict(manifest["provenance"]),
        metrics=dict(manifest["metrics"]),
        manifest=manifest,
    )


def check_bundle(path: str | os.PathLike[str], *, frame_encoder_factory: FrameEncoderFactory | None = None) -> str:
    """Load `path` and return a one-line summary (raises BundleError)."""
    b = load_bundle(path, frame_encoder_factory=frame_encoder_factory)
    cfg = b.config
    inputs = f"tokens({cfg.token_vocab_size})" if cfg.uses_tokens else f"frames({cfg.input_dim})"
    parts = [
        f"ok: {b.path}",
        f"variant={cfg.variant}",
        f"input={inputs}",
        f"words={len(b.vocab)}",
        f"params={b.model.num_parameters()}",
    ]
    parts += [f"{k}={b.provenance[k]}" for k in REQUIRED_PROVENANCE]
    parts += [f"{k}={v:.2f}" for k, v in sorted(b.metrics.items()) if isinstance(v, float)][:6]
    return " ".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    """`check PATH`: print a summary and return 0, or print one error line and return 2."""
    parser = argparse.ArgumentParser(prog="python -m robocap_captioner.bundle", description="Model bundle tools.")
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="validate a model bundle and print a one-line summary")
    check.add_argument("path", help="bundle directory")
    args = parser.parse_args(argv)
    try:
        print(check_bundle(args.path))
    except BundleError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
