"""The shipped default bundle: it loads, is small and still captions its golden input the same way; and
`verify_bundle` (the retrain-and-compare check behind `make verify-bundle`) on a tiny recipe.

Retraining the shipped recipe itself takes minutes, so it is not a test: `make verify-bundle` runs it."""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from robocap_captioner import train, verify_bundle
from robocap_captioner.experiment import golden_caption, read_experiment_config
from robocap_captioner.model_bundle import check_bundle, load_bundle, main
from robocap_captioner.seq2seq import CaptionModel, Seq2SeqConfig
from robocap_captioner.training import TrainConfig
from robocap_data.bundle import default_bundle_path
from robocap_msgs_py.config import from_dict, to_dict
from robocap_segmenter.bpe import BPEConfig
from robocap_segmenter.cae import CAEConfig
from robocap_segmenter.quantizer import KMeansConfig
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
    # The recipe of models/README.md: 250 segments of continuous simulated runs (stream mode, seed 2000), 225/25
    # split, train seed 0; with the end-pose model fitted on its training segments.
    assert prov["dataset_seed"] == 2000 and prov["train_seed"] == 0 and prov["dataset_episodes"] == 250
    assert prov["dataset_mode"] == "stream" and "end_pose_model" in b.manifest
    assert len(prov["split"]["train"]) == 225 and len(prov["split"]["validation"]) == 25
    assert {"val_fully_correct", "val_paper_bleu4", "fresh_fully_correct", "fresh_paper_bleu4"} <= set(b.metrics)


def test_shipped_bundle_reproduces_its_golden_caption() -> None:
    b = load_bundle(SHIPPED)
    stored = b.provenance["golden"]
    assert isinstance(b.model, CaptionModel)
    again = golden_caption(b.model, b.vocab, b.frame_encoder, beam_size=stored["beam_size"], seed=stored["seed"])
    assert again["caption"] == stored["caption"]
    # Cluster ids may flip at exact K-means ties on another CPU; allow a few.
    same = np.mean(np.asarray(again["cluster_ids"]) == np.asarray(stored["cluster_ids"]))
    assert same >= 0.95
    assert again["feature_sum"] == pytest.approx(stored["feature_sum"], rel=1e-4)


def test_the_shipped_recipe_maps_to_the_component_configs_it_was_trained_with() -> None:
    """The bundle's provenance stores its experiment config; read back, it gives exactly the CAE, training and
    seq2seq configs recorded beside it, and verify_bundle's replay of it builds it. The flat layout of the bundle
    before (2026-12-20, flat_experiment_config.json) reads through the migration to the same config."""
    manifest = json.loads((SHIPPED / "manifest.json").read_text())
    prov = manifest["provenance"]
    config = read_experiment_config(prov["experiment_config"])
    flat = json.loads((Path(__file__).parent / "flat_experiment_config.json").read_text())
    assert "cae_epochs" in flat and read_experiment_config(flat) == config
    seed = prov["train_seed"]
    assert config.cae_config(seed) == from_dict(CAEConfig, manifest["frame_encoder_config"]["cae"])
    assert config.kmeans_config(seed) == from_dict(KMeansConfig, prov["segmenter_fit"]["kmeans_config"])
    assert config.bpe_config() == from_dict(BPEConfig, prov["segmenter_fit"]["bpe_config"])
    assert config.train_config(seed) == from_dict(TrainConfig, prov["train_config"])
    assert from_dict(Seq2SeqConfig, manifest["model_config"]).architecture == config.captioner
    assert (config.encoder.cae.epochs, config.encoder.cae.max_train_images, config.train.group_references) == \
        (8, 1500, True)
    assert config.decode.beam_size == prov["golden"]["beam_size"] == 5
    # The new layout of the same config reads back the same.
    assert read_experiment_config(to_dict(config)) == config

    recipe = verify_bundle.recipe_arguments(prov)
    assert recipe[:6] == ["--variant", "implicit", "--split-seed", "0", "--val-group", "0"]
    assert recipe[-4:] == ["--fresh", "25", "--fresh-seed", "1000"]
    for old_name in ("--k=150", "--bpe-merges=200", "--cae-epochs=8", "--cae-images=1500", "--hidden-size=160",
                     "--max-epochs=60", "--patience=10", "--beam-size=5", "--seed=0"):
        assert old_name in recipe
    parser, table = train.build_parser()
    args = parser.parse_args(["--dataset", "d", "--out", "o", *recipe])
    assert train.experiment_config(table, args) == config


def test_train_keeps_its_documented_options_and_says_which_one_is_wrong(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    parser, table = train.build_parser()
    args = parser.parse_args(["--out", "o", "--k", "elbow", "--cae-epochs", "3", "--cae-images", "9",
                              "--hidden-size", "32", "--bpe-merges", "7", "--max-epochs", "4", "--patience", "2",
                              "--beam-size", "3", "--seed", "5", "--learning-rate", "0.01", "--no-group-references"])
    config = train.experiment_config(table, args)
    assert config.encoder.kmeans.k is None and config.encoder.cae.epochs == 3
    assert config.encoder.cae.max_train_images == 9 and config.encoder.bpe.num_merges == 7
    assert (config.captioner.hidden_size, config.captioner.word_embedding_dim,
            config.captioner.token_embedding_dim) == (32, 32, 32)
    assert (config.train.max_epochs, config.train.patience, config.train.learning_rate) == (4, 2, 0.01)
    assert config.train.group_references is False and config.decode.beam_size == 3 and config.seed == 5
    assert config.variants == (train.DEFAULT_VARIANT,)
    for argv, line in ((["--cae-epochs", "0"], "error: --cae-epochs: must be an integer in [1, 10000], got 0"),
                       (["--beam-size", "50"], "error: --beam-size: must be an integer in [1, 20], got 50"),
                       (["--k", "1"], "error: --k: must be an integer in [2, 100000], or None ('elbow'), got 1"),
                       (["--k", "elbow"], "error: --k: a deployment model needs a fixed k; pass the evaluation's "
                                          "elbow choice or 150")):
        with pytest.raises(SystemExit) as e:
            train.main(["--dataset", str(tmp_path), "--out", str(tmp_path / "o"), *argv])
        assert e.value.code == 2
        assert capsys.readouterr().err.strip().splitlines() == [line]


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
    # The synthetic actions never pause inside: no end-pose model can be fitted, the bundle closes by stillness only.
    manifest = json.loads((bundles["a"] / "manifest.json").read_text())
    assert "end_pose_model" not in manifest
    # the manifest records the input schema of the training data (joints, twist source, image size, period)
    data_layout = json.loads((dataset / "manifest.json").read_text())
    assert manifest["frame_layout"]["joint_names"] == data_layout["joint_names"]
    assert manifest["frame_layout"]["twist_source"] == data_layout["twist_source"] == "twist"
    assert manifest["frame_layout"]["period_s"] == data_layout["observation_period_s"]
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


def test_generate_mode_choices_are_the_simulators_modes() -> None:
    from robocap_captioner.cli_common import GENERATE_MODES

    generate_dataset = pytest.importorskip("robocap_sim.generate_dataset")
    assert GENERATE_MODES == generate_dataset.MODES
