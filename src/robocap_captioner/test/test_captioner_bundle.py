"""Model bundles: round trip, atomic save, and every damaged bundle named by file and field."""

import hashlib
import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from robocap_captioner import model_bundle
from robocap_captioner.model_bundle import (
    FRAME_ENCODER_FILE,
    SEQ2SEQ_FILE,
    BundleError,
    load_bundle,
    main,
    save_bundle,
)
from robocap_captioner.seq2seq import CaptionModel, beam_search, greedy_decode
from robocap_data import bundle as bundle_module
from robocap_data.bundle import MANIFEST_FILE
from robocap_msgs_py import files as files_module
from robocap_testing.captioner import FakeFrameEncoder, fake_frame_encoder, tiny_config, tiny_inputs, tiny_vocab

PROVENANCE = {"dataset_seed": 7, "fold": 3, "train_seed": 11, "history": {"best_epoch": 5}}
METRICS = {"paper_bleu4": 11.7, "object_accuracy": float("nan"), "grades": {"a": 10.0}}


def _save(path: Path, variant: str = "hybrid", seed: int = 0) -> CaptionModel:
    vocab = tiny_vocab()
    torch.manual_seed(seed)
    model = CaptionModel(tiny_config(variant, vocab)).eval()
    save_bundle(path, model, vocab, fake_frame_encoder(), PROVENANCE, METRICS)
    return model


def _load(path: Path) -> Any:
    return load_bundle(path, frame_encoder_loader=FakeFrameEncoder.from_bundle)


def _edit_manifest(path: Path, **changes: Any) -> None:
    m = json.loads((path / MANIFEST_FILE).read_text())
    m.update(changes)
    (path / MANIFEST_FILE).write_text(json.dumps(m))


def _siblings(path: Path) -> list[str]:
    return sorted(p.name for p in path.parent.iterdir())


@pytest.mark.parametrize("variant", ["vanilla", "hybrid"])
def test_round_trip_decodes_identically(tmp_path: Path, variant: str) -> None:
    path = tmp_path / "model"
    model = _save(path, variant)
    assert sorted(p.name for p in path.iterdir()) == [FRAME_ENCODER_FILE, MANIFEST_FILE, SEQ2SEQ_FILE]
    loaded = _load(path)
    assert loaded.config == model.config and not loaded.model.training
    assert loaded.vocab == tiny_vocab()
    assert loaded.provenance == PROVENANCE
    assert loaded.metrics["object_accuracy"] is None  # NaN is stored as null
    assert torch.equal(loaded.frame_encoder.mean, fake_frame_encoder().mean)
    for name, t in model.state_dict().items():
        assert torch.equal(loaded.model.state_dict()[name], t)
    for x in tiny_inputs(model.config.uses_tokens, n=3):
        a, b = greedy_decode(model, x, loaded.vocab), greedy_decode(loaded.model, x, loaded.vocab)
        assert a.ids == b.ids and a.score == b.score
        assert beam_search(model, x, loaded.vocab).ids == loaded.caption(x, beam_size=5).ids
    manifest = json.loads((path / MANIFEST_FILE).read_text())
    assert manifest["format"] == "robocap-model-bundle" and manifest["format_version"] == 1
    assert set(manifest["library_versions"]) >= {"torch", "numpy", "scikit-learn", "python"}
    assert manifest["frame_layout"]["joint_names"][0] == "torso_lift_joint"
    assert manifest["files"][SEQ2SEQ_FILE]["sha256"] == hashlib.sha256((path / SEQ2SEQ_FILE).read_bytes()).hexdigest()


@pytest.mark.parametrize("variant", ["implicit", "hybrid"])
def test_warm_up_changes_no_caption(tmp_path: Path, variant: str) -> None:
    """The node's start-up warm-up caption (frames or tokens, by variant) leaves the model as it was."""
    path = tmp_path / "model"
    _save(path, variant)
    loaded = _load(path)
    inputs = tiny_inputs(loaded.config.uses_tokens, n=3)
    before = [loaded.caption(x).ids for x in inputs]
    assert 0.0 < loaded.warm_up() < 60_000.0
    assert [loaded.caption(x).ids for x in inputs] == before


def test_saving_twice_gives_identical_bytes(tmp_path: Path) -> None:
    _save(tmp_path / "a")
    _save(tmp_path / "b")
    for name in (MANIFEST_FILE, SEQ2SEQ_FILE, FRAME_ENCODER_FILE):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes()


def test_replacing_a_bundle_is_atomic_and_leaves_no_temporaries(tmp_path: Path) -> None:
    path = tmp_path / "model"
    _save(path, seed=0)
    new = _save(path, seed=1)
    assert _siblings(path) == ["model"]
    assert torch.equal(_load(path).model.output.weight, new.output.weight)


def test_replacing_without_renameat2_falls_back_to_rename_aside(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "model"
    _save(path, seed=0)
    monkeypatch.setattr(files_module, "_exchange", lambda a, b: False)
    new = _save(path, seed=1)
    assert _siblings(path) == ["model"]
    assert torch.equal(_load(path).model.output.weight, new.output.weight)


def test_interrupted_save_never_leaves_a_loadable_or_half_written_bundle(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "model"
    old = _save(path, seed=0)
    real_write = bundle_module._write

    def crash_on_manifest(p: Path, data: bytes) -> None:
        if p.name == MANIFEST_FILE:
            raise KeyboardInterrupt  # interrupted after the weights were written
        real_write(p, data)

    monkeypatch.setattr(bundle_module, "_write", crash_on_manifest)
    with pytest.raises(KeyboardInterrupt):
        _save(path, seed=1)
    with pytest.raises(KeyboardInterrupt):
        _save(tmp_path / "fresh", seed=1)
    assert _siblings(path) == ["model"]  # no "fresh", no temporaries
    assert torch.equal(_load(path).model.output.weight, old.output.weight)  # old bundle intact


def test_save_refuses_to_replace_something_that_is_not_a_bundle(tmp_path: Path) -> None:
    (tmp_path / "data").mkdir()
    (tmp_path / "data" / "keep.txt").write_text("x")
    with pytest.raises(BundleError, match="refusing"):
        _save(tmp_path / "data")
    with pytest.raises(ValueError, match=r"provenance\.fold"):
        vocab = tiny_vocab()
        model = CaptionModel(tiny_config("vanilla", vocab))
        save_bundle(tmp_path / "m", model, vocab, fake_frame_encoder(), {"dataset_seed": 1, "train_seed": 2}, {})


def _expect(path: Path, file: str, field: str | None, match: str) -> BundleError:
    with pytest.raises(BundleError, match=match) as info:
        _load(path)
    err = info.value
    assert err.file == str(path / file), str(err)
    assert err.field == field, str(err)
    assert str(err).startswith(str(path / file))
    return err


def test_flipped_byte_is_a_hash_mismatch(tmp_path: Path) -> None:
    path = tmp_path / "model"
    _save(path)
    data = bytearray((path / SEQ2SEQ_FILE).read_bytes())
    data[len(data) // 2] ^= 0x01
    (path / SEQ2SEQ_FILE).write_bytes(bytes(data))
    _expect(path, SEQ2SEQ_FILE, f"files.{SEQ2SEQ_FILE}.sha256", "sha256 mismatch")


def test_truncated_safetensors(tmp_path: Path) -> None:
    path = tmp_path / "model"
    _save(path)
    data = (path / FRAME_ENCODER_FILE).read_bytes()[:-10]
    (path / FRAME_ENCODER_FILE).write_bytes(data)
    _expect(path, FRAME_ENCODER_FILE, f"files.{FRAME_ENCODER_FILE}.size", "truncated")
    # even with a manifest that agrees with the truncated bytes, the file does not parse
    m = json.loads((path / MANIFEST_FILE).read_text())
    m["files"][FRAME_ENCODER_FILE] = {"sha256": hashlib.sha256(data).hexdigest(), "size": len(data)}
    (path / MANIFEST_FILE).write_text(json.dumps(m))
    _expect(path, FRAME_ENCODER_FILE, None, "not a valid safetensors file")


def test_missing_files(tmp_path: Path) -> None:
    path = tmp_path / "model"
    _save(path)
    (path / SEQ2SEQ_FILE).unlink()
    _expect(path, SEQ2SEQ_FILE, None, "missing")
    (path / MANIFEST_FILE).unlink()
    _expect(path, MANIFEST_FILE, None, "missing")


def test_manifest_hash_mismatch(tmp_path: Path) -> None:
    path = tmp_path / "model"
    _save(path)
    m = json.loads((path / MANIFEST_FILE).read_text())
    m["files"][FRAME_ENCODER_FILE]["sha256"] = "0" * 64
    (path / MANIFEST_FILE).write_text(json.dumps(m))
    _expect(path, FRAME_ENCODER_FILE, f"files.{FRAME_ENCODER_FILE}.sha256", "sha256 mismatch")


@pytest.mark.parametrize(
    ("changes", "field", "match"),
    [
        ({"format_version": 2}, "format_version", "unsupported version 2"),
        ({"format": "something-else"}, "format", "robocap-model-bundle"),
        ({"metrics": [1, 2]}, "metrics", "expected dict"),
        ({"provenance": {"dataset_seed": 1, "fold": "3", "train_seed": 2}}, "provenance.fold", "integer"),
        ({"variant": "vanilla"}, "variant", "model_config.variant"),
        ({"word_vocabulary": {"format": "robocap-word-vocabulary", "words": ["a"]}}, "word_vocabulary", "start"),
    ],
)
def test_bad_manifest_fields_are_named(tmp_path: Path, changes: dict[str, Any], field: str, match: str) -> None:
    path = tmp_path / "model"
    _save(path)
    _edit_manifest(path, **changes)
    _expect(path, MANIFEST_FILE, field, match)


def test_missing_manifest_field_and_bad_json(tmp_path: Path) -> None:
    path = tmp_path / "model"
    _save(path)
    m = json.loads((path / MANIFEST_FILE).read_text())
    del m["library_versions"]
    (path / MANIFEST_FILE).write_text(json.dumps(m))
    _expect(path, MANIFEST_FILE, "library_versions", "missing")
    (path / MANIFEST_FILE).write_text("{not json")
    _expect(path, MANIFEST_FILE, None, "not a valid manifest: not JSON")


def test_tensor_shapes_are_checked_against_the_config(tmp_path: Path) -> None:
    path = tmp_path / "model"
    _save(path)
    m = json.loads((path / MANIFEST_FILE).read_text())
    m["model_config"]["hidden_size"] = 33
    (path / MANIFEST_FILE).write_text(json.dumps(m))
    # tensors are checked in name order: the first is W_c, [hidden, 2 * hidden]
    _expect(path, SEQ2SEQ_FILE, "tensor attention_combine.weight", r"\[32, 64\] but model_config implies .*\[33, 66\]")


def test_bad_frame_encoder_state_and_token_vocab_mismatch(tmp_path: Path) -> None:
    path = tmp_path / "model"
    _save(path)
    _edit_manifest(path, frame_encoder_config={"k": 20})  # "merges" missing -> KeyError in from_state
    _expect(path, FRAME_ENCODER_FILE, "frame_encoder_config", "cannot rebuild")
    _edit_manifest(path, frame_encoder_config={"k": 25, "merges": 10, "frame_dim": 22})
    _expect(path, MANIFEST_FILE, "model_config.token_vocab_size", "35 token ids")


def test_loading_never_uses_torch_load(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "model"
    _save(path)

    def forbidden(*args: object, **kwargs: object) -> None:
        raise AssertionError("torch.load must not be used")

    monkeypatch.setattr(torch, "load", forbidden)
    _load(path)
    source = Path(model_bundle.__file__).read_text() + Path(bundle_module.__file__).read_text()
    assert re.search(r"(?<!safetensors\.)torch\.load\(", source) is None
    assert "import pickle" not in source


def test_cli_check_prints_one_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "model"
    _save(path)
    monkeypatch.setattr(model_bundle, "FrameEncoder", FakeFrameEncoder)
    assert main(["check", str(path)]) == 0
    out, err = capsys.readouterr()
    assert out.count("\n") == 1 and out.startswith(f"ok: {path} variant=hybrid") and err == ""
    assert "fold=3" in out and "paper_bleu4=11.70" in out
    data = bytearray((path / SEQ2SEQ_FILE).read_bytes())
    data[100] ^= 0xFF
    (path / SEQ2SEQ_FILE).write_bytes(bytes(data))
    assert main(["check", str(path)]) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1
    assert err.startswith(f"error: {path / SEQ2SEQ_FILE}: files.{SEQ2SEQ_FILE}.sha256: sha256 mismatch")


def test_cli_as_a_module_exits_2_without_traceback(tmp_path: Path) -> None:
    path = tmp_path / "model"
    _save(path)
    _edit_manifest(path, format_version=9)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(sys.path)}
    proc = subprocess.run(
        [sys.executable, "-m", "robocap_captioner.model_bundle", "check", str(path)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(f"error: {path / MANIFEST_FILE}: format_version: unsupported version 9")


def test_frame_inputs_round_trip_through_numpy_unchanged(tmp_path: Path) -> None:
    """Bundles store float32 weights; decoding a float64 input gives the same caption as float32."""
    path = tmp_path / "model"
    _save(path, "implicit")
    loaded = _load(path)
    x = tiny_inputs(False, n=1)[0]
    assert loaded.caption(x.astype(np.float64), beam_size=1).ids == loaded.caption(x, beam_size=1).ids


def test_end_to_end_with_the_real_frame_encoder(tmp_path: Path) -> None:
    """Episodes -> FrameEncoder tokens -> explicit captioner -> bundle -> load (default factory) -> same caption."""
    fe_module = pytest.importorskip("robocap_segmenter.frame_encoder")
    from robocap_segmenter.bpe import BPEConfig
    from robocap_segmenter.cae import CAEConfig
    from robocap_segmenter.quantizer import KMeansConfig
    from robocap_segmenter.synthetic import coloured_shapes

    rng = np.random.default_rng(0)
    images, _ = coloured_shapes(3 * 10, seed=0)
    episodes = []
    for i in range(3):
        phase = np.linspace(0.0, 1.0, 10)[:, None]
        joints = np.sin(phase * (i + 1) * np.arange(1, 10)).astype(np.float32)
        twist = np.round(rng.normal(0, 0.2, (10, 3)), 1).astype(np.float32)
        episodes.append((joints, twist, images[i * 10 : (i + 1) * 10]))
    cae = CAEConfig(channels=(4, 8), input_downsample=4, target_downsample=8, epochs=1, batch_size=8)
    encoder, _ = fe_module.fit_frame_encoder(
        episodes, cae, KMeansConfig(k=5, n_init=1), BPEConfig(num_merges=4, min_frequency=2), seed=1, progress=False
    )
    vocab = tiny_vocab()
    torch.manual_seed(0)
    config = tiny_config("explicit", vocab, token_vocab_size=encoder.vocab_size)
    model = CaptionModel(config).eval()
    save_bundle(tmp_path / "model", model, vocab, encoder, PROVENANCE, METRICS)
    loaded = load_bundle(tmp_path / "model")  # robocap_segmenter's FrameEncoder.from_state
    for joints, twist, imgs in episodes:
        tokens = np.asarray(encoder.encode_episode(joints, twist, imgs), dtype=np.int64)
        again = np.asarray(loaded.frame_encoder.encode_episode(joints, twist, imgs), dtype=np.int64)
        np.testing.assert_array_equal(tokens, again)
        assert loaded.caption(again).ids == beam_search(model, tokens, vocab).ids
    _edit_manifest(tmp_path / "model", frame_encoder_config={**encoder.config_dict(), "k": 7})
    with pytest.raises(BundleError, match="frame_encoder_config: cannot rebuild"):
        load_bundle(tmp_path / "model")
