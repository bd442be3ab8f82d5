"""The shipped default bundle: it loads, is small, still captions its golden input the same way, and
(slow) retraining it with its recorded recipe reproduces its validation metrics."""

import os
from pathlib import Path

import numpy as np
import pytest
from robocap_captioner.bundle import check_bundle, load_bundle, main
from robocap_captioner.experiment import golden_caption
from robocap_segmenter.default_bundle import default_bundle_path
from robocap_sim.dataset import episodes_sha256

from robocap_captioner import train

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


@pytest.mark.slow
@pytest.mark.timeout(1800)  # ~5 min here; a CPU several times slower must not turn it into a failure
def test_retraining_the_shipped_recipe_reproduces_its_metrics(tmp_path: Path) -> None:
    """Regenerates the bundle's dataset (250 episodes, seed 2000) unless ROBOCAP_DATASET points at it, retrains
    with the recorded config and compares the validation metrics. Skips only when the simulator now makes other
    episodes (their file hashes differ), not for metadata such as library versions."""
    b = load_bundle(SHIPPED)
    prov = b.provenance
    cfg = prov["experiment_config"]
    dataset = os.environ.get("ROBOCAP_DATASET")
    data_args = ["--dataset", dataset] if dataset else ["--generate", str(prov["dataset_episodes"]),
                                                        "--dataset-seed", str(prov["dataset_seed"])]
    if dataset and episodes_sha256(train.load_dataset_dir(dataset).manifest) != prov["dataset_episodes_sha256"]:
        pytest.skip("ROBOCAP_DATASET is not the dataset the bundle was trained on (simulator changed?)")
    out = tmp_path / "retrained"
    args = [*data_args, "--out", str(out), "--variant", prov["experiment_config"]["variants"][0], "--quiet",
            "--seed", str(prov["train_seed"]), "--split-seed", str(prov["split"]["split_seed"]),
            "--val-group", str(prov["split"]["val_group"]), "--k", str(cfg["k"]),
            "--bpe-merges", str(cfg["bpe_merges"]),
            "--cae-epochs", str(cfg["cae_epochs"]), "--cae-images", str(cfg["cae_max_train_images"]),
            "--hidden-size", str(cfg["hidden_size"]), "--max-epochs", str(cfg["max_epochs"]),
            "--patience", str(cfg["patience"]), "--beam-size", str(cfg["beam_size"])]
    assert train.main(args) == 0
    again = load_bundle(out)
    if again.provenance["dataset_episodes_sha256"] != prov["dataset_episodes_sha256"]:
        pytest.skip("the simulator now generates different data than when the bundle was trained; retrain it")
    for key in ("val_paper_bleu4", "val_corpus_bleu4", "val_fully_correct", "val_action_accuracy"):
        assert again.metrics[key] == pytest.approx(b.metrics[key], abs=2.0), key
    assert again.provenance["train_history"]["best_epoch"] == pytest.approx(prov["train_history"]["best_epoch"],
                                                                            abs=2)
