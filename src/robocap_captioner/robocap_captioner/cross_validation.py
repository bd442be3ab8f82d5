"""The paper's protocol: episodes split 40/5/5 train/validation/test, 10 folds, every episode tested once."""

from collections import defaultdict
from collections.abc import Hashable, Sequence
from dataclasses import dataclass

import numpy as np

from robocap_msgs_py.config import setting, validate


@dataclass(frozen=True)
class FoldConfig:
    """How the episodes are dealt into cross-validation folds (paper: 10 folds of 40/5/5)."""

    n_folds: int = setting(10, "Cross-validation folds (paper: 10)", range=(3, 1000))
    fold_seed: int = setting(0, "Seed of the stratified fold assignment", range=(0, 2**32 - 1))

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class Fold:
    """Episode indices of one cross-validation fold."""

    index: int
    train: tuple[int, ...]
    validation: tuple[int, ...]
    test: tuple[int, ...]


def stratified_folds(labels: Sequence[Hashable], n_folds: int = 10, seed: int = 0) -> list[Fold]:
    """Deal the episodes of each label round-robin (seeded shuffle) into `n_folds` groups; fold f tests group f,
    validates on group f+1 and trains on the rest. With the paper's 50 episodes (10 per action) every group holds
    one episode of each action, giving 40/5/5."""
    if n_folds < 3:
        raise ValueError(f"n_folds must be >= 3 (train, validation and test groups), got {n_folds}")
    if len(labels) < n_folds:
        raise ValueError(f"{len(labels)} episodes cannot fill {n_folds} folds")
    rng = np.random.default_rng(seed)
    by_label: dict[Hashable, list[int]] = defaultdict(list)
    for i, label in enumerate(labels):
        by_label[label].append(i)
    groups: list[list[int]] = [[] for _ in range(n_folds)]
    slot = 0
    for label in sorted(by_label, key=str):
        members = by_label[label]
        for i in rng.permutation(len(members)):
            groups[slot % n_folds].append(members[int(i)])
            slot += 1
    folds = []
    for f in range(n_folds):
        val_group = (f + 1) % n_folds
        train = sorted(i for g, members in enumerate(groups) if g not in (f, val_group) for i in members)
        folds.append(Fold(f, tuple(train), tuple(sorted(groups[val_group])), tuple(sorted(groups[f]))))
    return folds
