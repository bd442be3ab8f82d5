"""The captioner's side of a model bundle: the captioner and word vocabulary, beside the frame encoder.

The bundle container (format, files, hashes, atomic writing, default location) is robocap_data.bundle; the frame
encoder is an artifact it embeds (robocap_segmenter.frame_encoder: `FrameEncoder.artifact` / `from_bundle`). This
module adds one of two captioners:

    seq2seq (vanilla, explicit, implicit, hybrid; `save_bundle`):
      manifest.json   variant, model_config (Seq2SeqConfig), word_vocabulary, provenance (dataset_seed, fold,
                      train_seed, ...), metrics, library_versions
      seq2seq.safetensors   CaptionModel state_dict
    slot classifier (`slots`, robocap_captioner.slot_classifier; `save_slot_bundle`):
      manifest.json   the same fields, model_config = SlotConfig, and slot_model (classes, labels, closing step)
      slot_model.safetensors   the tree ensembles as arrays and the training grasp signatures

`load_bundle` reads both (bundles written before `slots` are seq2seq ones and load as before). It checks every field
and tensor (names, shapes against the config, finiteness, tree links) before the model is built at its real size,
and raises `BundleError` naming the file and field. `ModelBundle.caption` captions one closed action with either.

CLI: `ros2 run robocap_captioner check_bundle check PATH` prints one summary line, or one `error: ...` line on
stderr and exits 2.
"""

import argparse
import dataclasses
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt
import safetensors.numpy
import safetensors.torch
import torch
from torch import Tensor

from robocap_captioner.seq2seq import (
    CaptionModel,
    Decoded,
    Seq2SeqConfig,
    beam_search,
    check_input_sequence,
    greedy_decode,
)
from robocap_captioner.slot_classifier import FRAME_VARIANTS, SlotConfig, SlotModel, slot_model_from, template_caption
from robocap_captioner.vocabulary import WordVocabulary
from robocap_data.bundle import BundleError, BundleReader, open_bundle, write_bundle
from robocap_data.stream.end_pose import SECTION as END_POSE_SECTION
from robocap_msgs_py.config import from_dict, to_dict
from robocap_msgs_py.frame_layout import FrameLayout
from robocap_msgs_py.jsonable import to_jsonable
from robocap_msgs_py.provenance import library_versions
from robocap_segmenter.frame_encoder import FRAME_ENCODER_FILE, FrameEncoder, read_tensors

SEQ2SEQ_FILE: Final[str] = "seq2seq.safetensors"
SLOT_MODEL_FILE: Final[str] = "slot_model.safetensors"
SLOT_MODEL_SECTION: Final[str] = "slot_model"
REQUIRED_PROVENANCE: Final[tuple[str, ...]] = ("dataset_seed", "fold", "train_seed")
MAX_PARAMETERS: Final[int] = 50_000_000
"""Largest captioner loaded (the paper-sized one has about 0.5 M parameters)."""

_MANIFEST_FIELDS: Final[dict[str, type]] = {
    "variant": str,
    "model_config": dict,
    "word_vocabulary": dict,
    "provenance": dict,
    "metrics": dict,
    "library_versions": dict,
}

FrameEncoderLoader = Callable[[BundleReader], Any]
"""Rebuilds the frame encoder of an opened bundle, like `FrameEncoder.from_bundle` (tests pass a fake one)."""


@dataclass(frozen=True, eq=False)
class ModelBundle:
    """A loaded bundle: the captioner (a seq2seq model in eval mode, or a `slots` SlotModel), its vocabulary and
    frame encoder, and the manifest."""

    path: Path
    model: CaptionModel | SlotModel
    vocab: WordVocabulary
    frame_encoder: FrameEncoder
    provenance: dict[str, Any]
    metrics: dict[str, Any]
    manifest: dict[str, Any]
    layout: FrameLayout
    """The frame layout the bundle was trained on (joint names, twist fields, image size, period)."""
    encoder_sha256: str
    """sha256 of the frame encoder file: identifies on the wire which encoder tokenised an action."""

    @property
    def config(self) -> Seq2SeqConfig:
        """The seq2seq model's config; TypeError for a slot-classifier bundle (see `variant`, `uses_tokens`)."""
        if isinstance(self.model, SlotModel):
            raise TypeError(f"a {self.model.variant!r} bundle holds a slot classifier, not a seq2seq model")
        return self.model.config

    @property
    def variant(self) -> str:
        return self.model.variant if isinstance(self.model, SlotModel) else self.model.config.variant

    @property
    def uses_tokens(self) -> bool:
        """Whether the captioner reads BPE token ids [T] (else standardised frames [T, input_dim])."""
        return False if isinstance(self.model, SlotModel) else self.model.config.uses_tokens

    @property
    def input_dim(self) -> int:
        return self.model.input_dim if isinstance(self.model, SlotModel) else self.model.config.input_dim

    def check_inputs(self, inputs: npt.NDArray[Any], where: str = "inputs") -> None:
        """ValueError (naming `where`) unless `inputs` is what `caption` reads: token ids [T] in range, or finite
        float frames [T, input_dim], T >= 1."""
        if isinstance(self.model, SlotModel):
            if not isinstance(inputs, np.ndarray) or inputs.ndim != 2 or inputs.shape[1] != self.input_dim \
                    or inputs.shape[0] < 1 or not np.issubdtype(inputs.dtype, np.floating):
                raise ValueError(f"{where}: expected float frames of shape [T >= 1, {self.input_dim}], got "
                                 f"{getattr(inputs, 'dtype', type(inputs).__name__)} {getattr(inputs, 'shape', '')}")
            if not np.isfinite(inputs).all():
                raise ValueError(f"{where}: contains NaN or infinite values")
            return
        check_input_sequence(self.model.config, inputs, where)

    def caption(self, inputs: npt.NDArray[Any], beam_size: int = 5, length_penalty: float = 1.0) -> Decoded:
        """Caption one encoded action (frames [T, input_dim] or token ids [T], by variant). A slot classifier
        ignores the decoding settings: its caption is the template of its predicted slots, its score the mean
        log-probability of the tree ensembles' choices."""
        if isinstance(self.model, SlotModel):
            slots, score = self.model.predict_scored(*self.model.frame_features(inputs))
            words = template_caption(*slots).split()
            return Decoded(ids=self.vocab.encode(words), words=words, score=score, attention=None, finished=True)
        if beam_size == 1:
            return greedy_decode(self.model, inputs, self.vocab)
        return beam_search(self.model, inputs, self.vocab, beam_size=beam_size, length_penalty=length_penalty)

    def warm_up(self, beam_size: int = 5, length_penalty: float = 1.0, length: int = 16) -> float:
        """Caption one all-zero input of `length` steps and return its wall time (ms): torch's lazy first-call set-up
        then happens at start-up instead of delaying the first real caption."""
        dummy = (np.zeros(length, dtype=np.int64) if self.uses_tokens
                 else np.zeros((length, self.input_dim), dtype=np.float32))
        started = time.perf_counter()
        self.caption(dummy, beam_size=beam_size, length_penalty=length_penalty)
        return 1000 * (time.perf_counter() - started)


def _cpu_tensors(tensors: Mapping[str, Tensor], what: str) -> dict[str, Tensor]:
    out: dict[str, Tensor] = {}
    for name, t in tensors.items():
        if not isinstance(name, str) or not isinstance(t, Tensor):
            raise ValueError(f"{what}: entry {name!r} is not a named tensor")
        out[name] = t.detach().to("cpu").contiguous().clone()
    return out


def save_bundle(
    path: str | os.PathLike[str],
    model: CaptionModel,
    vocab: WordVocabulary,
    frame_encoder: Any,
    provenance: Mapping[str, Any],
    metrics: Mapping[str, Any],
    layout: FrameLayout | None = None,
    end_pose_model: Any = None,
) -> None:
    """Write a bundle directory at `path` atomically (robocap_data.bundle.write_bundle).

    `frame_encoder` is a FrameEncoder (or anything with its `artifact()`); `provenance` must hold integer
    dataset_seed, fold and train_seed (more keys allowed, e.g. the training history); `metrics` any JSON-able values
    (non-finite floats are stored as null). `layout` defaults to the frame encoder's width over the HSR joints.
    `end_pose_model` (an EndPoseModel, optional) is what the segmenter closes actions with before the hold time.
    """
    config = model.config
    if len(vocab) != config.word_vocab_size:
        raise ValueError(f"vocab: {len(vocab)} words but model_config.word_vocab_size is {config.word_vocab_size}")
    for key in REQUIRED_PROVENANCE:
        value = provenance.get(key)
        if not isinstance(value, int | np.integer) or isinstance(value, bool):
            raise ValueError(f"provenance.{key}: required integer, got {value!r}")
    encoder_files, encoder_sections = frame_encoder.artifact()
    seq2seq_bytes = safetensors.torch.save(
        _cpu_tensors(model.state_dict(), "model.state_dict()"),
        # One metadata key only: safetensors writes several keys in hash-map order, and two saves would differ.
        metadata={"format": "robocap-seq2seq"},
    )
    sections = {
        **encoder_sections,
        "variant": config.variant,
        "model_config": to_dict(config),
        "word_vocabulary": vocab.to_dict(),
        "provenance": to_jsonable(provenance, where="provenance"),
        "metrics": to_jsonable(metrics, where="metrics"),
        "library_versions": library_versions(("torch", "numpy", "scikit-learn", "safetensors")),
    }
    if end_pose_model is not None:
        sections[END_POSE_SECTION] = end_pose_model.to_dict()
    write_bundle(path, sections, {SEQ2SEQ_FILE: seq2seq_bytes, **encoder_files},
                 layout if layout is not None else _default_layout(frame_encoder))


def template_vocabulary(model: SlotModel) -> WordVocabulary:
    """The words of every caption the slot model can write (its classes through the template)."""
    objects: list[str | None] = [*sorted(set(model.object_labels)), None]
    if model.object_trees is not None:
        objects = [*(c for c in model.object_trees.classes if c != "none"), None]
    captions = [template_caption(k, o, p).split() for k in model.action.classes for o in objects
                for p in model.place.classes]
    return WordVocabulary.build(captions)


def save_slot_bundle(
    path: str | os.PathLike[str],
    model: SlotModel,
    frame_encoder: Any,
    provenance: Mapping[str, Any],
    metrics: Mapping[str, Any],
    layout: FrameLayout | None = None,
    end_pose_model: Any = None,
) -> None:
    """Write a slot-classifier bundle (`slots`: it reads the frame encoder's standardised frames) at `path`
    atomically; arguments as `save_bundle`."""
    if not model.reads_frames:
        raise ValueError(f"model: variant {model.variant!r} reads camera images, which closed actions do not carry; "
                         f"only {list(FRAME_VARIANTS)} can be bundled")
    if model.input_dim != frame_encoder.frame_dim:
        raise ValueError(f"model: reads {model.input_dim}-d frames but the frame encoder makes "
                         f"{frame_encoder.frame_dim}-d ones")
    for key in REQUIRED_PROVENANCE:
        value = provenance.get(key)
        if not isinstance(value, int | np.integer) or isinstance(value, bool):
            raise ValueError(f"provenance.{key}: required integer, got {value!r}")
    arrays, meta = model.artifact()
    encoder_files, encoder_sections = frame_encoder.artifact()
    slot_bytes = safetensors.numpy.save(arrays, metadata={"format": "robocap-slot-model"})
    sections = {
        **encoder_sections,
        "variant": model.variant,
        "model_config": to_dict(model.config),
        SLOT_MODEL_SECTION: {k: v for k, v in meta.items() if k != "config"},
        "word_vocabulary": template_vocabulary(model).to_dict(),
        "provenance": to_jsonable(provenance, where="provenance"),
        "metrics": to_jsonable(metrics, where="metrics"),
        "library_versions": library_versions(("numpy", "scikit-learn", "safetensors")),
    }
    if end_pose_model is not None:
        sections[END_POSE_SECTION] = end_pose_model.to_dict()
    write_bundle(path, sections, {SLOT_MODEL_FILE: slot_bytes, **encoder_files},
                 layout if layout is not None else _default_layout(frame_encoder))


def bundle_layout(data_layout: FrameLayout, frame_encoder: Any) -> FrameLayout:
    """The layout a bundle records: the training data's (joints, twist fields and source, image size, period) with
    the frame encoder's embedding size."""
    embedding = getattr(getattr(getattr(frame_encoder, "cae", None), "config", None), "embedding_dim", None)
    return data_layout if embedding is None else dataclasses.replace(data_layout, embedding_dim=int(embedding))


def _default_layout(frame_encoder: Any) -> FrameLayout:
    return bundle_layout(FrameLayout(), frame_encoder)


def _check_provenance(bundle: BundleReader) -> None:
    for key in REQUIRED_PROVENANCE:
        value = bundle.manifest["provenance"].get(key)
        if not isinstance(value, int) or isinstance(value, bool):
            raise BundleError(bundle.manifest_path, f"required integer, got {value!r:.40}", f"provenance.{key}")


def _check_tensors(bundle: BundleReader, config: Seq2SeqConfig, tensors: dict[str, Tensor]) -> None:
    """The file's tensors against the names and shapes the config implies, checked on a model built on torch's
    meta device (no memory), so that a manifest claiming a huge model never allocates it."""
    spath = bundle.root / SEQ2SEQ_FILE
    with torch.device("meta"):
        expected = CaptionModel(config).state_dict()
    parameters = sum(t.numel() for t in expected.values())
    if parameters > MAX_PARAMETERS:
        raise BundleError(bundle.manifest_path, f"a model of {parameters} parameters (at most {MAX_PARAMETERS})",
                          "model_config")
    for name in sorted(expected):
        if name not in tensors:
            raise BundleError(spath, "missing (model_config implies it)", f"tensor {name}")
    for name in sorted(tensors):
        t = tensors[name]
        if name not in expected:
            raise BundleError(spath, "unexpected for this model_config", f"tensor {name}")
        want = expected[name]
        if tuple(t.shape) != tuple(want.shape) or t.dtype != want.dtype:
            raise BundleError(spath, f"{t.dtype} {list(t.shape)} but model_config implies {want.dtype} "
                                     f"{list(want.shape)}", f"tensor {name}")
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            raise BundleError(spath, "contains NaN or infinite values", f"tensor {name}")


def load_bundle(path: str | os.PathLike[str], *, frame_encoder_loader: FrameEncoderLoader | None = None) -> ModelBundle:
    """Load and fully validate a bundle; every problem raises BundleError naming the file and field. The frame
    encoder is rebuilt by `frame_encoder_loader` (default: FrameEncoder.from_bundle)."""
    bundle = open_bundle(path, _MANIFEST_FIELDS)
    mpath = bundle.manifest_path
    _check_provenance(bundle)
    if bundle.manifest["variant"] in FRAME_VARIANTS:
        return _load_slot_bundle(bundle, frame_encoder_loader)
    try:
        config = from_dict(Seq2SeqConfig, bundle.manifest["model_config"])
    except (ValueError, TypeError) as e:
        raise BundleError(mpath, str(e), "model_config") from None
    if bundle.manifest["variant"] != config.variant:
        raise BundleError(mpath, f"{bundle.manifest['variant']!r:.40} but model_config.variant is {config.variant!r}",
                          "variant")
    try:
        vocab = WordVocabulary.from_dict(bundle.manifest["word_vocabulary"])
    except ValueError as e:
        raise BundleError(mpath, str(e), "word_vocabulary") from None
    if len(vocab) != config.word_vocab_size:
        raise BundleError(mpath, f"{len(vocab)} words but model_config.word_vocab_size is {config.word_vocab_size}",
                          "word_vocabulary")
    for name in bundle.manifest["files"]:
        if name not in (SEQ2SEQ_FILE, FRAME_ENCODER_FILE):
            bundle.read(name)  # extra files must still be intact

    tensors = read_tensors(bundle, SEQ2SEQ_FILE)
    _check_tensors(bundle, config, tensors)
    model = CaptionModel(config)
    model.load_state_dict(tensors, strict=True)
    model.eval()

    frame_encoder = (frame_encoder_loader or FrameEncoder.from_bundle)(bundle)
    # The frame encoder must produce what the captioner reads.
    if config.uses_tokens and frame_encoder.vocab_size != config.token_vocab_size:
        raise BundleError(mpath, f"{config.token_vocab_size} but the frame encoder produces {frame_encoder.vocab_size} "
                                 "token ids", "model_config.token_vocab_size")
    if not config.uses_tokens and frame_encoder.frame_dim != config.input_dim:
        raise BundleError(mpath, f"{config.input_dim} but the frame encoder produces {frame_encoder.frame_dim}-d "
                                 "frames", "model_config.input_dim")
    return ModelBundle(path=bundle.root, model=model, vocab=vocab, frame_encoder=frame_encoder,
                       provenance=dict(bundle.manifest["provenance"]), metrics=dict(bundle.manifest["metrics"]),
                       manifest=bundle.manifest, layout=bundle.layout, encoder_sha256=bundle.sha256(FRAME_ENCODER_FILE))


def _load_slot_bundle(bundle: BundleReader, frame_encoder_loader: FrameEncoderLoader | None) -> ModelBundle:
    mpath = bundle.manifest_path
    try:
        config = from_dict(SlotConfig, bundle.manifest["model_config"])
    except (ValueError, TypeError) as e:
        raise BundleError(mpath, str(e), "model_config") from None
    meta = bundle.section(SLOT_MODEL_SECTION)
    if meta.get("variant") != bundle.manifest["variant"]:
        raise BundleError(mpath, f"{meta.get('variant')!r:.40} but the bundle's variant is "
                                 f"{bundle.manifest['variant']!r}", f"{SLOT_MODEL_SECTION}.variant")
    for name in bundle.manifest["files"]:
        if name not in (SLOT_MODEL_FILE, FRAME_ENCODER_FILE):
            bundle.read(name)  # extra files must still be intact
    spath = bundle.root / SLOT_MODEL_FILE
    try:
        arrays = safetensors.numpy.load(bundle.read(SLOT_MODEL_FILE))
    except BundleError:
        raise
    except Exception as e:  # safetensors raises its own error types on a corrupt file
        raise BundleError(spath, f"not a readable safetensors file ({type(e).__name__}: {e})") from None
    try:
        model = slot_model_from(arrays, {**meta, "config": to_dict(config)})
    except (KeyError, TypeError, ValueError) as e:
        raise BundleError(spath, f"not a slot model ({type(e).__name__}: {e})", SLOT_MODEL_SECTION) from None
    try:
        vocab = WordVocabulary.from_dict(bundle.manifest["word_vocabulary"])
    except ValueError as e:
        raise BundleError(mpath, str(e), "word_vocabulary") from None
    missing = set(template_vocabulary(model).words) - set(vocab.words)
    if missing:
        raise BundleError(mpath, f"lacks words the model writes: {sorted(missing)[:5]}", "word_vocabulary")
    frame_encoder = (frame_encoder_loader or FrameEncoder.from_bundle)(bundle)
    if frame_encoder.frame_dim != model.input_dim:
        raise BundleError(mpath, f"the slot model reads {model.input_dim}-d frames but the frame encoder produces "
                                 f"{frame_encoder.frame_dim}-d ones", SLOT_MODEL_SECTION)
    return ModelBundle(path=bundle.root, model=model, vocab=vocab, frame_encoder=frame_encoder,
                       provenance=dict(bundle.manifest["provenance"]), metrics=dict(bundle.manifest["metrics"]),
                       manifest=bundle.manifest, layout=bundle.layout, encoder_sha256=bundle.sha256(FRAME_ENCODER_FILE))


def check_bundle(path: str | os.PathLike[str], *, frame_encoder_loader: FrameEncoderLoader | None = None) -> str:
    """Load `path` and return a one-line summary (raises BundleError)."""
    b = load_bundle(path, frame_encoder_loader=frame_encoder_loader)
    inputs = f"tokens({b.config.token_vocab_size})" if b.uses_tokens else f"frames({b.input_dim})"
    parts = [
        f"ok: {b.path}",
        f"variant={b.variant}",
        f"input={inputs}",
        f"words={len(b.vocab)}",
        f"params={b.model.num_parameters()}",
        f"joints={b.layout.num_joints}",
    ]
    parts += [f"{k}={b.provenance[k]}" for k in REQUIRED_PROVENANCE]
    parts += [f"{k}={v:.2f}" for k, v in sorted(b.metrics.items()) if isinstance(v, float)][:6]
    return " ".join(parts)


def main(argv: Sequence[str] | None = None) -> int:
    """`check PATH`: print a summary and return 0, or print one error line and return 2."""
    parser = argparse.ArgumentParser(prog="check_bundle", description="Model bundle tools.")
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check", help="validate a model bundle and print a one-line summary")
    check.add_argument("path", help="bundle directory")
    add = sub.add_parser("add-end-pose", help="fit the end-pose model on a dataset (the bundle's training set) and "
                                              "write the bundle with it, its other files unchanged")
    add.add_argument("path", help="bundle directory")
    add.add_argument("--dataset", required=True, help="dataset the model is fitted on (whole episodes)")
    add.add_argument("--out", help="where to write the bundle (default: replace PATH)")
    args = parser.parse_args(argv)
    try:
        if args.command == "add-end-pose":
            from robocap_data.bundle import copy_with_section
            from robocap_data.dataset import DatasetError, load_dataset
            from robocap_data.stream.boundaries import fit_end_pose

            try:
                dataset = load_dataset(args.dataset)
                model = fit_end_pose(ep.recording for ep in dataset.episodes)
            except (DatasetError, ValueError) as e:
                print(f"error: --dataset: {e}", file=sys.stderr)
                return 2
            copy_with_section(args.path, args.out or args.path, END_POSE_SECTION, model.to_dict())
            print(f"{args.out or args.path}: end-pose model fitted on {len(dataset.episodes)} episodes "
                  f"({model.trained_on})")
        print(check_bundle(getattr(args, "out", None) or args.path))
    except BundleError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
