"""Fuzzing bundle loading: any mutation of any file of a bundle raises BundleError, never anything else.

Mutated weights get a matching sha256 in the manifest half of the time, so the safetensors parser and the tensor
checks are fuzzed too, not only the hash check. Short by default; long mode:
    ROBOCAP_FUZZ_EXAMPLES=10000 pytest src/robocap_captioner/test/test_fuzz_bundle.py
"""

import hashlib
import json
import os
import shutil
from pathlib import Path

import pytest
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robocap_captioner.model_bundle import (
    FRAME_ENCODER_FILE,
    SEQ2SEQ_FILE,
    BundleError,
    load_bundle,
    save_bundle,
)
from robocap_captioner.seq2seq import CaptionModel
from robocap_data.bundle import MANIFEST_FILE
from robocap_testing.captioner import FakeFrameEncoder, fake_frame_encoder, tiny_config, tiny_vocab

EXAMPLES = int(os.environ.get("ROBOCAP_FUZZ_EXAMPLES", "200"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))


@pytest.fixture(scope="module")
def pristine(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("fuzz") / "model"
    vocab = tiny_vocab()
    torch.manual_seed(0)
    model = CaptionModel(tiny_config("hybrid", vocab)).eval()
    save_bundle(path, model, vocab, fake_frame_encoder(), {"dataset_seed": 1, "fold": 0, "train_seed": 2}, {})
    return path


def _load(path: Path) -> None:
    load_bundle(path, frame_encoder_loader=FakeFrameEncoder.from_bundle)


byte_edits = st.lists(st.tuples(st.sampled_from(["flip", "truncate", "insert", "zero"]), st.floats(0, 1),
                                st.integers(0, 255)), min_size=1, max_size=4)


def _mutate(data: bytes, edits: list[tuple[str, float, int]]) -> bytes:
    out = bytearray(data)
    for kind, where, value in edits:
        i = int(where * max(len(out) - 1, 0))
        if kind == "flip" and out:
            out[i] ^= value or 1
        elif kind == "truncate":
            del out[i:]
        elif kind == "insert":
            out[i:i] = bytes([value]) * (value % 7 + 1)
        elif kind == "zero" and out:
            out[i:i + 8] = bytes(min(8, len(out) - i))
    return bytes(out)


@given(st.sampled_from([SEQ2SEQ_FILE, FRAME_ENCODER_FILE, MANIFEST_FILE]), byte_edits, st.booleans())
@FUZZ
def test_mutated_bytes_raise_bundle_error(pristine: Path, name: str, edits: list[tuple[str, float, int]],
                                          rehash: bool) -> None:
    path = pristine.parent / "mutant"
    shutil.rmtree(path, ignore_errors=True)
    shutil.copytree(pristine, path)
    data = (path / name).read_bytes()
    mutated = _mutate(data, edits)
    (path / name).write_bytes(mutated)
    if rehash and name != MANIFEST_FILE:
        manifest = json.loads((path / MANIFEST_FILE).read_text())
        manifest["files"][name]["sha256"] = hashlib.sha256(mutated).hexdigest()
        manifest["files"][name]["bytes"] = len(mutated)
        (path / MANIFEST_FILE).write_text(json.dumps(manifest))
    if mutated == data:
        _load(path)
        return
    try:
        _load(path)  # a mutation that still is a valid bundle (e.g. a changed weight with its hash) may load
    except BundleError as exc:
        assert str(exc).startswith(str(path)), exc


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(2**65), 2**65) | st.floats() | st.text(max_size=6),
    lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=5), c, max_size=3), max_leaves=12)


def _paths(value: object, prefix: tuple[str | int, ...] = ()) -> list[tuple[str | int, ...]]:
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for k, v in value.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value[:3]):
            out += _paths(v, (*prefix, i))
    return out


@given(st.data())
@FUZZ
def test_mutated_manifest_fields_raise_bundle_error(pristine: Path, data: st.DataObject) -> None:
    path = pristine.parent / "mutant_manifest"
    shutil.rmtree(path, ignore_errors=True)
    shutil.copytree(pristine, path)
    manifest = json.loads((path / MANIFEST_FILE).read_text())
    for _ in range(data.draw(st.integers(1, 3))):
        where = data.draw(st.sampled_from(_paths(manifest)))
        parent = manifest
        for key in where[:-1]:
            parent = parent[key]
        if data.draw(st.booleans()) and isinstance(parent, dict):
            del parent[where[-1]]
        else:
            parent[where[-1]] = data.draw(json_values)
        if not isinstance(manifest, dict) or not manifest:
            break
    (path / MANIFEST_FILE).write_text(json.dumps(manifest))
    try:
        _load(path)
    except BundleError as exc:
        assert str(exc).startswith(str(path)), exc
