"""The 10-fold protocol of the paper."""

import pytest

from robocap_captioner.cross_validation import stratified_folds


def test_paper_folds_are_40_5_5_stratified_and_test_every_episode_once() -> None:
    labels = [k for k in ("bring", "put", "pick_up", "drop", "go_to_see") for _ in range(10)]
    folds = stratified_folds(labels, n_folds=10, seed=0)
    assert len(folds) == 10
    tested = sorted(i for f in folds for i in f.test)
    assert tested == list(range(50))
    for fold in folds:
        assert (len(fold.train), len(fold.validation), len(fold.test)) == (40, 5, 5)
        assert not set(fold.train) & set(fold.test) and not set(fold.train) & set(fold.validation)
        assert not set(fold.validation) & set(fold.test)
        assert sorted(labels[i] for i in fold.test) == sorted(set(labels))
    assert stratified_folds(labels, seed=0) == folds
    assert stratified_folds(labels, seed=1) != folds


def test_too_few_episodes_is_an_error() -> None:
    with pytest.raises(ValueError, match="cannot fill"):
        stratified_folds(["a", "b"], n_folds=10)
