"""Held-out layouts: train on some layouts, score others, all episodes and unseen combinations apart."""

import json
from pathlib import Path

import pytest

from robocap_captioner import evaluate
from robocap_captioner.heldout_layouts import combination
from robocap_captioner.slot_classifier import parse_variant
from robocap_data.dataset import load_dataset
from robocap_testing.episodes import write_synthetic_dataset


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, Path]:
    root = tmp_path_factory.mktemp("heldout")
    return (write_synthetic_dataset(root / "train", per_kind=4, seed=3, layout_seeds=(1, 2, 3)),
            write_synthetic_dataset(root / "test", per_kind=2, seed=4, layout_seeds=(1001, 1002)),
            write_synthetic_dataset(root / "shared", per_kind=1, seed=5, layout_seeds=(3, 1003)))


def test_heldout_scores_all_and_unseen_combinations(data: tuple[Path, Path, Path], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    train, test, _ = data
    assert evaluate.main(["--heldout-train", str(train), "--heldout-test", str(test), "--out", str(tmp_path),
                          "--heldout-variants", "reference,slots", "--quiet"]) == 0
    result = json.loads((tmp_path / "heldout_layouts.json").read_text())
    seen = {combination(ep) for ep in load_dataset(train).episodes}
    unseen = [ep.episode_id for ep in load_dataset(test).episodes if combination(ep) not in seen]
    assert result["train"]["layout_seeds"] == [1, 2, 3] and result["test"]["layout_seeds"] == [1001, 1002]
    assert result["train"]["generator_seed"] == 3 and result["unseen_combination_episodes"] == len(unseen)
    for variant in ("reference", "slots"):
        row = result["variants"][variant]
        assert row["all"]["n"] == 10 and row["unseen_combinations"]["n"] == len(unseen)
        assert [e["episode"] for e in row["episodes"] if e["unseen_combination"]] == unseen
        assert row["all"]["fully_right"] == sum(e["grade"] == "a" for e in row["episodes"])
        assert 0.0 <= row["all"]["fully_correct"] <= 100.0
    md = (tmp_path / "heldout_layouts.md").read_text()
    assert "layout seeds 1-3" in md and "layout seeds 1001-1002" in md and "generator seed 4" in md
    assert "| slots | unseen combinations" in md
    assert "report:" in capsys.readouterr().out


@pytest.mark.parametrize(("argv", "needle"), [
    (["--heldout-test", "{shared}"], "error: --heldout-test: shares layout(s) 3"),
    (["--heldout-test", "{train}"], "error: --heldout-test: shares layout(s) 1, 2, 3"),
    ([], "error: --heldout-test: required"),
    (["--heldout-test", "{test}", "--heldout-variants", "slotz"], "error: --heldout-variants: unknown"),
])
def test_bad_heldout_splits_are_one_line_errors(data: tuple[Path, Path, Path], tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str], argv: list[str],
                                               needle: str) -> None:
    train, test, shared = data
    args = [a.format(train=train, test=test, shared=shared) for a in argv]
    with pytest.raises(SystemExit) as info:
        evaluate.main(["--heldout-train", str(train), *args, "--out", str(tmp_path), "--quiet"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith(needle) and err.count("\n") == 1


def test_variant_tokens() -> None:
    assert parse_variant("slots") == ("slots", {})
    assert parse_variant("slots:held") == ("slots", {"object_signature": "held"})
    assert parse_variant("slots:held+odometry") == ("slots", {"object_signature": "held", "odometry": True})
    assert parse_variant("slots:held+odometry+whiten+view") == \
        ("slots", {"object_signature": "held", "odometry": True, "object_whiten": True, "place_view": True})
    assert parse_variant("implicit") == ("implicit", {})
    for bad in ("slotz", "reference:held", "slots:middle", "slots:held+closing", "slots:held+view",
                "slots:odometry+odometry"):
        with pytest.raises(ValueError):
            parse_variant(bad)
