"""The learning curve: stratified draws from the pool, points written after each draw, runs merged into one curve."""

import json
from pathlib import Path

import pytest

from robocap_captioner import learning_curve
from robocap_data.dataset import load_dataset
from robocap_testing.episodes import write_synthetic_dataset


@pytest.fixture(scope="module")
def data(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    root = tmp_path_factory.mktemp("lc")
    return (write_synthetic_dataset(root / "pool", per_kind=4, seed=3),
            write_synthetic_dataset(root / "test", per_kind=1, seed=4))


def test_training_sets_are_stratified_seeded_draws(data: tuple[Path, Path]) -> None:
    pool = load_dataset(data[0])
    ids = learning_curve.draw_training_set(pool, 10, 0)
    assert ids == learning_curve.draw_training_set(pool, 10, 0) != learning_curve.draw_training_set(pool, 10, 1)
    kinds = [pool.episodes[i].ground_truth.kind.value for i in ids]
    assert len(set(ids)) == 10 and all(kinds.count(k) == 2 for k in set(kinds))
    assert learning_curve.draw_training_set(pool, 20, 0) == list(range(20))
    for bad in (12, 5, 25):
        with pytest.raises(ValueError, match=f"size {bad}"):
            learning_curve.draw_training_set(pool, bad, 0)


def test_runs_write_points_and_merge_into_one_curve(data: tuple[Path, Path], tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    pool, test = (str(p) for p in data)
    common = ["--pool", pool, "--test", test, "--sizes", "10,20"]
    assert learning_curve.main([*common, "--variants", "reference", "--out", str(tmp_path / "a")]) == 0
    assert learning_curve.main([*common, "--variants", "slots_image", "--repeats", "2",
                                "--out", str(tmp_path / "b")]) == 0
    a = json.loads((tmp_path / "a" / "learning_curve.json").read_text())
    assert [(p["variant"], p["size"], p["repeat"]) for p in a["points"]] == [("reference", 10, 0), ("reference", 20, 0)]
    assert all(p["n_test"] == 5 and 0 <= p["fully_correct"] <= 100 for p in a["points"])
    assert learning_curve.main(["--merge", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "m")]) == 0
    merged = json.loads((tmp_path / "m" / "learning_curve.json").read_text())
    assert len(merged["points"]) == 6 and len(merged["commands"]) == 2
    assert (tmp_path / "m" / "learning_curve.png").read_bytes()[:4] == b"\x89PNG"
    table = capsys.readouterr().out
    assert "| reference |" in table and "| slots_image |" in table and "(2)" in table  # slots_image: 2 repeats
    with pytest.raises(SystemExit) as exit_info:
        learning_curve.main(["--pool", pool, "--test", pool, "--out", str(tmp_path / "x")])
    assert exit_info.value.code == 2
    with pytest.raises(SystemExit):
        learning_curve.main(["--pool", pool, "--test", test, "--sizes", "12", "--out", str(tmp_path / "x")])


def test_variants_take_slot_options_by_name_and_bad_ones_are_refused() -> None:
    names = learning_curve._names("reference,slots:held+odometry+whiten+view,slots")
    assert names == ("reference", "slots:held+odometry+whiten+view", "slots")
    assert learning_curve._ordered(set(names)) == ["reference", "slots", "slots:held+odometry+whiten+view"]
    for bad in ("slots:nonsense", "implicit:held", "nope"):
        with pytest.raises(Exception, match="unknown variant"):
            learning_curve._names(bad)
