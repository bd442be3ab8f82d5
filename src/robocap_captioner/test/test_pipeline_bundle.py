"""The shipped default bundle: it loads, is small and still captions its golden input the same way; and
`verify_bundle` (the retrain-and-compare check behind `make verify-bundle`) on a tiny recipe.

Retraining the shipped recipe itself takes minutes, so it is not a test: `make verify-bundle` runs it."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from robocap_captioner import train, verify_bundle
from robocap_captioner.experiment import golden_caption
from robocap_captioner.model_bundle import check_bundle, load_bundle, main
from robocap_data.bundle import default_bundle_path
from robocap_testing.captioner import TINY_OPTIONS
from robocap_testing.episodes import write_synthetic_dataset

SHIPPED = default_bundle_path()
"""The installed share/robocap_captioner/models/default, or the source tree's models/default."""


def test_default_bundle_path_finds_a_bundle() -> None:
    path = default_bundle_path()
    assert (path / "manifest.json").is_file(), path
    assert path.name == "default"


def test_shipped_bundle_loads_and_is_small(capsys: pytest.CaptureFixture[str]) -> None:
    assert check_bundle(SHIPPED).startswith(f"ok: {SHIPPED} variant={train.DEFAULT_VARIANT} ")
    assert main(["check", str(SHIPPED)]) == 0
    assert "ok:" in capsys.readouterr().out
    size = sum(f.stat().st_size for f in SHIPPED.iterdir() if f.is_file())
    assert size < 20e6
    b = load_bundle(SHIPPED)
    prov = b.provenance
    # The recipe of models/README.md: 250 simulated episodes (seed 2000), 225/25 split, train seed 0.
    assert prov["dataset_seed"] == 2000 and prov["train_seed"] == 0 and prov["dataset_episodes"] == 250
    assert len(prov["split"]["train"]) == 225 and len(prov["split"]["validation"]) == 25
    assert {"val_fully_correct", "val_paper_bleu4", "fresh_fully_correct", "fresh_paper_bleu4"} <= set(b.metrics)


def test_shipped_bundle_reproduces_its_golden_caption() -> None:
    b = load_bundle(SHIPPED)
    stored = b.provenance["golden"]
    again = golden_caption(b.model, b.vocab, b.frame_encoder, beam_size=stored["beam_size"], seed=stored["seed"])
    assert again["caption"] == stored["caption"]
    # Cluster ids may flip at exact K-means ties on another CPU; allow a few.
    same = np.mean(np.asarray(again["cluster_ids"]) == np.asarray(stored["cluster_ids"]))
    assert same >= 0.95
    assert again["feature_sum"] == pytest.approx(stored["feature_sum"], rel=1e-4)


def _digest(path: Path) -> dict[str, str]:
    return {f.name: hashlib.sha256(f.read_bytes()).hexdigest() for f in sorted(path.glob("*.safetensors"))}


def test_the_same_seed_trains_bit_identical_weights_on_a_tiny_recipe(tmp_path: Path) -> None:
    dataset = write_synthetic_dataset(tmp_path / "data", per_kind=2, seed=3)
    bundles = {}
    for name, seed in (("a", "0"), ("b", "0"), ("c", "1")):
        bundles[name] = tmp_path / name
        assert train.main(["--dataset", str(dataset), "--out", str(bundles[name]), "--variant", "hybrid", "--quiet",
                           *TINY_OPTIONS, "--seed", seed]) == 0
    assert _digest(bundles["a"]) == _digest(bundles["b"])
    assert _digest(bundles["a"])["seq2seq.safetensors"] != _digest(bundles["c"])["seq2seq.safetensors"]


def test_verify_bundle_reproduces_a_tiny_bundle_and_flags_a_changed_metric(tmp_path: Path,
                                                                            capsys: pytest.CaptureFixture[str]) -> None:
    dataset = write_synthetic_dataset(tmp_path / "data", per_kind=2, seed=3)
    bundle = tmp_path / "bundle"
    assert train.main(["--dataset", str(dataset), "--out", str(bundle), "--variant", "explicit", "--quiet",
                       *TINY_OPTIONS]) == 0
    report = tmp_path / "verify.json"
    args = ["--bundle", str(bundle), "--dataset", str(dataset), "--quiet", "--json", str(report)]
    assert verify_bundle.main(args) == 0
    out = capsys.readouterr().out
    assert "val_fully_correct" in out and "the recorded metrics are reproduced" in out
    assert '"same_weights": true' in report.read_text()

    # A bundle whose recorded metric no longer matches what its recipe gives is a mismatch (exit 1).
    manifest = bundle / "manifest.json"
    data = json.loads(manifest.read_text())
    data["metrics"]["val_fully_correct"] = 100.0 - data["metrics"]["val_fully_correct"] + 1.0
    manifest.write_text(json.dumps(data))
    assert verify_bundle.main(args) == 1
    assert "MISMATCH" in capsys.readouterr().out
    assert '"ok": false' in report.read_text()


def test_verify_bundle_refuses_a_dataset_with_other_episodes(tmp_path: Path,
                                                             capsys: pytest.CaptureFixture[str]) -> None:
    other = write_synthetic_dataset(tmp_path / "other", per_kind=2, seed=4)
    with pytest.raises(SystemExit) as e:
        verify_bundle.main(["--dataset", str(other), "--quiet"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --dataset: ") and "other episodes" in err[0]
