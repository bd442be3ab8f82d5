"""Offline pipeline: experiment core, train / evaluate CLIs and the report, on a tiny synthetic dataset.

The dataset is written with robocap_data.dataset.write_dataset from synthetic observations (no physics
simulation, so these tests are fast and do not move when the simulator is re-tuned): each action kind has
its own joint pattern, each place its own base turn, and the arm camera shows the object's colour.
"""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from robocap_captioner import evaluate, train
from robocap_captioner.experiment import (
    ExperimentConfig,
    FoldResult,
    golden_caption,
    make_folds,
    pool_results,
    read_experiment_config,
    run_fold,
    train_validation_split,
)
from robocap_captioner.model_bundle import check_bundle, load_bundle
from robocap_captioner.report import rerender
from robocap_captioner.seq2seq import VARIANTS, CaptionModel
from robocap_captioner.slot_classifier import BEST_SLOTS, DEFAULT_SLOT_ROWS
from robocap_captioner.training import CaptionExample, TrainConfig, _epoch_batches
from robocap_data.dataset import load_dataset
from robocap_msgs_py.config import replace_path, to_dict
from robocap_segmenter.cae import CAEConfig
from robocap_testing.captioner import TINY_OPTIONS
from robocap_testing.episodes import write_synthetic_dataset

TINY_CONFIG = replace_path(ExperimentConfig(), {
    "folds.n_folds": 3, "encoder.kmeans.k": 8, "encoder.bpe.num_merges": 10, "encoder.cae.epochs": 1,
    "encoder.cae.max_train_images": 64, "captioner.hidden_size": 16, "captioner.word_embedding_dim": 16,
    "captioner.token_embedding_dim": 16, "captioner.max_caption_length": 20, "train.max_epochs": 2,
    "train.patience": 1, "decode.beam_size": 2})


@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_dataset(tmp_path_factory.mktemp("data") / "tiny", per_kind=2, seed=3)


@pytest.fixture(scope="module")
def tiny_fresh(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_synthetic_dataset(tmp_path_factory.mktemp("data") / "fresh", per_kind=1, seed=4)


# ----------------------------------------------------------------------------------------------------------
# Core


def test_run_fold_trains_scores_and_round_trips_through_json(tiny: Path) -> None:
    ds = load_dataset(tiny)
    folds = make_folds(ds, TINY_CONFIG)
    assert sorted(i for f in folds for i in f.test) == list(range(10))
    result = run_fold(ds, folds[0], TINY_CONFIG)
    assert set(result.variants) == set(VARIANTS)
    assert result.k == 8 and result.token_vocab_size == 8 + result.num_merges
    for v, vr in result.variants.items():
        assert len(vr.captions) == len(folds[0].test) == len(vr.grades)
        assert all(g in "abcde" for g in vr.grades)
        assert 0.0 <= vr.metrics["paper_bleu2"] <= 100.0 and 0.0 <= vr.metrics["corpus_bleu4"] <= 100.0
        assert vr.history["epochs_run"] <= 2
        assert (vr.attention[0] is not None) == (v in ("implicit", "hybrid"))
    seg = result.segmentation[0]
    assert sum(seg["token_lengths"]) == len(seg["cluster_ids"]) and len(seg["tokens"]) == len(seg["token_lengths"])
    back = FoldResult.from_dict(json.loads(json.dumps(result.to_dict())))
    assert back.to_dict() == result.to_dict()
    pooled = pool_results(ds, [result], "hybrid")
    assert pooled.episodes == folds[0].test


def test_run_fold_is_deterministic_for_a_seed(tiny: Path) -> None:
    ds = load_dataset(tiny)
    config = replace(TINY_CONFIG, variants=("explicit",))
    fold = make_folds(ds, config)[1]
    a, b = run_fold(ds, fold, config), run_fold(ds, fold, config)
    assert a.variants["explicit"].captions == b.variants["explicit"].captions
    assert a.variants["explicit"].history == b.variants["explicit"].history


def test_experiment_config_validation_names_the_field() -> None:
    with pytest.raises(ValueError, match=r"^variants\[0\]: must be one of"):
        ExperimentConfig(variants=("bogus",))
    with pytest.raises(ValueError, match=r"^folds\.n_folds: must be an integer in \[3, 1000\], got 2$"):
        replace_path(ExperimentConfig(), {"folds.n_folds": 2})
    with pytest.raises(ValueError, match=r"^captioner\.dropout: must be a number in \[0, 1\), got 1\.5$"):
        replace_path(ExperimentConfig(), {"captioner.dropout": 1.5})
    d = ExperimentConfig()
    assert (d.captioner.hidden_size, d.train.batch_size, d.captioner.dropout, d.train.learning_rate,
            d.train.weight_decay, d.encoder.kmeans.k, d.encoder.bpe.num_merges) == (160, 64, 0.5, 1e-3, 1e-6, 150, 200)
    # The experiment's own values, set where it composes the component configs:
    assert (d.encoder.cae.epochs, d.encoder.cae.max_train_images, d.train.group_references) == (8, 1500, True)
    assert (CAEConfig().epochs, CAEConfig().max_train_images, TrainConfig().group_references) == (20, 10_000, False)
    assert read_experiment_config(to_dict(d)) == d


OLD_FLAT_DEFAULTS = {  # ExperimentConfig().to_dict() before the composed layout, as results.json stored it
    "variants": ["vanilla", "explicit", "implicit", "hybrid"], "n_folds": 10, "fold_seed": 0, "seed": 0, "k": 150,
    "elbow_k_range": list(range(10, 301, 10)), "kmeans_n_init": 4, "bpe_merges": 200, "bpe_min_frequency": 2,
    "cae_epochs": 8, "cae_max_train_images": 1500, "cae_histogram_weight": 16.0, "hidden_size": 160,
    "embedding_dim": 160, "dropout": 0.5, "batch_size": 64, "learning_rate": 0.001, "weight_decay": 1e-06,
    "max_epochs": 60, "patience": 10, "grad_clip_norm": 5.0, "group_references": True, "max_caption_length": 30,
    "beam_size": 5, "length_penalty": 1.0,
}


def test_old_flat_configs_of_reports_and_bundles_still_load() -> None:
    assert read_experiment_config(OLD_FLAT_DEFAULTS) == ExperimentConfig()
    old = {**OLD_FLAT_DEFAULTS, "n_folds": 5, "fold_seed": 3, "k": None, "embedding_dim": 96, "beam_size": 2,
           "length_penalty": 0.5, "cae_histogram_weight": 0.0}
    config = read_experiment_config(old)
    assert (config.folds.n_folds, config.folds.fold_seed, config.encoder.kmeans.k) == (5, 3, None)
    assert (config.captioner.word_embedding_dim, config.captioner.token_embedding_dim) == (96, 96)
    assert (config.decode.beam_size, config.decode.length_penalty, config.encoder.cae.histogram_weight) == (2, 0.5, 0.0)
    with pytest.raises(ValueError, match=r"^cae_epoch: unknown field of ExperimentConfig"):
        read_experiment_config({**OLD_FLAT_DEFAULTS, "cae_epoch": 3})


def test_grouped_batches_hold_whole_actions() -> None:
    inputs = [np.zeros((3, 22), np.float32) for _ in range(7)]
    examples = [CaptionExample(x, [4]) for x in inputs for _ in range(20)]
    batches = _epoch_batches(examples, TrainConfig(group_references=True), np.random.default_rng(0))
    assert sorted(i for b in batches for i in b) == list(range(140))
    assert [len(b) for b in batches] == [60, 60, 20]
    for b in batches:
        assert len({id(examples[i].inputs) for i in b}) == len(b) // 20


def test_train_validation_split_is_stratified(tiny: Path) -> None:
    ds = load_dataset(tiny)
    train_ids, val_ids = train_validation_split(ds, n_groups=5, seed=0)
    assert sorted(train_ids + val_ids) == list(range(10)) and len(val_ids) == 2
    assert len({ds.episodes[i].ground_truth.kind for i in val_ids}) == 2


# ----------------------------------------------------------------------------------------------------------
# CLIs and report


def test_train_cli_writes_a_loadable_bundle_with_golden_caption(tiny: Path, tiny_fresh: Path, tmp_path: Path,
                                                                capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "bundle"
    assert train.main(["--dataset", str(tiny), "--out", str(out), "--variant", "hybrid", "--quiet", *TINY_OPTIONS]) == 0
    assert "wrote" in capsys.readouterr().out
    assert check_bundle(out).startswith("ok:")
    b = load_bundle(out)
    assert b.config.variant == "hybrid"
    prov = b.provenance
    assert prov["dataset_seed"] == 3 and prov["train_seed"] == 0 and len(prov["split"]["validation"]) == 1
    assert len(prov["dataset_manifest_sha256"]) == 64 and "val_paper_bleu4" in b.metrics
    assert isinstance(b.model, CaptionModel)
    golden = golden_caption(b.model, b.vocab, b.frame_encoder, beam_size=prov["golden"]["beam_size"])
    assert golden == prov["golden"]


def test_evaluate_cli_writes_the_whole_report(tiny: Path, tiny_fresh: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    bundle = tmp_path / "bundle"
    assert train.main(["--dataset", str(tiny), "--out", str(bundle), "--variant", "explicit", "--quiet",
                       *TINY_OPTIONS]) == 0
    out = tmp_path / "eval"
    code = evaluate.main(["--dataset", str(tiny), "--out", str(out), "--folds", "3", "--workers", "2", "--quiet",
                          "--bundle", str(bundle), "--fresh-dataset", str(tiny_fresh), *TINY_OPTIONS])
    assert code == 0
    text = capsys.readouterr().out
    assert "total wall time" in text and "fresh seed 4" in text
    for name in ("report.md", "results.json", "elbow.png", "timeline.png", "attention_implicit.png",
                 "attention_hybrid.png", "training_curves.png", "folds/fold_00.json", "folds/fold_02.json"):
        assert (out / name).is_file(), name
    for png in out.glob("*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    results = json.loads((out / "results.json").read_text())
    assert set(results["variants"]) == set(VARIANTS)
    assert sorted(results["variants"]["vanilla"]["episodes"]) == list(range(10))
    assert results["fresh"]["variant"] == "explicit" and len(results["fresh"]["captions"]) == 5
    assert results["elbow"]["fold"] == 0 and results["k_used"] == 8
    md = (out / "report.md").read_text()
    for heading in ("Table 1", "Table 2", "Semantic accuracy", "Diversity", "Table 3", "Fresh-seed test set"):
        assert heading in md
    assert "| hybrid |" in md and "23.4" in md  # the paper's hybrid BLEU-2 beside ours
    assert set(results["slot_rows"]) == set(DEFAULT_SLOT_ROWS)  # the non-neural rows, on the same folds
    assert sorted(results["slot_rows"]["reference"]["episodes"]) == list(range(10))
    assert "Read against the reference row" in md and "| reference |" in md
    assert "| slots |" in md and "| slots_image |" in md and f"| {BEST_SLOTS} |" in md
    assert rerender(out).read_text() == md  # the rows come back from folds/*.json
    assert "held-out BLEU-4" in md and 0.0 <= results["variants"]["hybrid"]["metrics"]["heldout_paper_bleu4"] <= 100
    assert not list(out.glob(".*tmp*"))  # atomic writes leave no temporaries


def _error_line(capsys: pytest.CaptureFixture[str]) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("cli", [train.main, evaluate.main])
def test_missing_dataset_is_one_clear_line(cli: object, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        cli(["--dataset", str(tmp_path / "nope"), "--out", str(tmp_path / "o"), "--no-fresh"]  # type: ignore[operator]
            if cli is evaluate.main else ["--dataset", str(tmp_path / "nope"), "--out", str(tmp_path / "o")])
    assert e.value.code == 2
    line = _error_line(capsys)
    assert line.startswith("error: --dataset: ") and "not a directory" in line and "generate" in line


@pytest.mark.parametrize("cli", [train.main, evaluate.main])
def test_unknown_variant_is_one_clear_line(cli: object, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        cli(["--dataset", str(tmp_path), "--out", str(tmp_path / "o"), "--variant", "fancy"])  # type: ignore[operator]
    assert e.value.code == 2
    line = _error_line(capsys)
    expected = "error: --variant: unknown variant 'fancy'" if cli is train.main else "error: --variant: invalid choice"
    assert line.startswith(expected) and "'fancy'" in line and "--help" in line, line


@pytest.mark.parametrize(("value", "message"), [
    ("implicit", "is not one of ['reference', 'slots_image', 'slots']"), ("slots,slots", "named twice"),
    (",", "no variant"), ("slots:nope", "only slots takes options")])
def test_a_bad_slot_row_is_one_clear_line(value: str, message: str, tiny: Path, tmp_path: Path,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--dataset", str(tiny), "--out", str(tmp_path / "o"), "--no-fresh", "--slot-variants", value])
    assert e.value.code == 2
    line = _error_line(capsys)
    assert line.startswith("error: --slot-variants: ") and message in line, line
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--dataset", str(tiny), "--out", str(tmp_path / "o"), "--no-fresh", "--no-slot-rows",
                       "--slot-variants", "reference"])
    assert e.value.code == 2 and _error_line(capsys).startswith("error: --no-slot-rows: contradicts --slot-variants")


def test_bad_numbers_are_reported_under_their_option(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as e:
        train.main(["--dataset", str(tmp_path), "--out", str(tmp_path / "o"), "--max-epochs", "0"])
    assert e.value.code == 2
    assert _error_line(capsys) == "error: --max-epochs: must be an integer in [1, 100000], got 0"
    with pytest.raises(SystemExit) as e:
        evaluate.main(["--dataset", str(tmp_path), "--bundle", str(tmp_path / "none")])
    assert e.value.code == 2
    assert _error_line(capsys).startswith("error: --bundle: ")


@pytest.mark.parametrize("case", ["non_bundle_dir", "file", "unwritable", "all_unwritable", "eval_file",
                                  "eval_unwritable"])
def test_a_bad_out_is_refused_before_any_work(case: str, tiny: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    """`--out` is checked first: one line, exit 2, and no progress bar (nothing was trained or cross-validated)."""
    (tmp_path / "notes").mkdir()
    (tmp_path / "notes" / "mine.txt").write_text("keep me")
    (tmp_path / "file").write_text("keep me")
    unwritable = "/proc/robocap/out"  # nothing can create a folder in /proc, not even root
    out = {"non_bundle_dir": str(tmp_path / "notes"), "file": str(tmp_path / "file"), "unwritable": unwritable,
           "all_unwritable": unwritable, "eval_file": str(tmp_path / "file"), "eval_unwritable": unwritable}[case]
    if case.startswith("eval"):
        argv = ["--dataset", str(tiny), "--out", out, "--folds", "3", "--no-fresh", *TINY_OPTIONS]
        cli = evaluate.main
    else:
        argv = ["--dataset", str(tiny), "--out", out, *TINY_OPTIONS, *(["--variant", "all"] if "all" in case else [])]
        cli = train.main
    with pytest.raises(SystemExit) as e:
        cli(argv)
    assert e.value.code == 2
    line = _error_line(capsys)
    assert line.startswith("error: --out: ") and "choose another path" in line, line
    assert (tmp_path / "notes" / "mine.txt").read_text() == "keep me" and (tmp_path / "file").read_text() == "keep me"


def test_evaluate_fresh_only_sets_isolated_and_stream_side_by_side(tiny: Path, tiny_fresh: Path, tmp_path: Path,
                                                                    monkeypatch: pytest.MonkeyPatch,
                                                                    capsys: pytest.CaptureFixture[str]) -> None:
    bundle = tmp_path / "bundle"
    assert train.main(["--dataset", str(tiny), "--out", str(bundle), "--variant", "implicit", "--quiet",
                       *TINY_OPTIONS]) == 0
    asked: list[tuple[str, int, int]] = []

    def simulated(out: Path, episodes: int, seed: int, progress: bool, option: str = "", mode: str = "") -> object:
        # (the stream generator itself is tested in robocap_sim; here: what evaluate asks for and reports)
        asked.append((mode, episodes, seed))
        return load_dataset(tiny_fresh)

    monkeypatch.setattr(evaluate, "generate_dataset", simulated)
    out = tmp_path / "fresh"
    code = evaluate.main(["--fresh-only", "--fresh-mode", "both", "--fresh", "5", "--fresh-seed", "7100", "--out",
                          str(out), "--bundle", str(bundle), "--fresh-dataset", str(tiny_fresh), "--quiet"])
    assert code == 0
    assert asked == [("stream", 5, 7100)]  # the isolated set is the one given
    text = capsys.readouterr().out
    assert "isolated (implicit bundle)" in text and "stream (implicit bundle)" in text
    results = json.loads((out / "fresh.json").read_text())
    assert set(results) == {"isolated", "stream"}
    assert results["stream"]["mode"] == "stream" and len(results["stream"]["captions"]) == 5
    md = (out / "fresh.md").read_text()
    assert "| figure | isolated (5 episodes) | stream (5 episodes) |" in md
    assert not (out / "report.md").exists()  # no cross-validation
