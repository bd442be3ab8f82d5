"""BPE learning, applying, JSON round trip and the live incremental encoder."""

from collections import Counter
from itertools import pairwise

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robocap_segmenter.bpe import BPEConfig, BPEModel, IncrementalBPEEncoder, _merge_pass, learn_bpe
from robocap_segmenter.errors import SegmenterInputError, SegmenterStateError

A, B, C = 0, 1, 2


def test_learns_hand_computed_merges() -> None:
    # A A A B A A A B: counts (A,A)=4 -> AA=2; then [AA A B AA A B]: (AA,A)=2 and (A,B)=2 tie, pair asc -> (A,B)=3;
    # then [AA AB AA AB]: (AA,AB)=2 -> 4; then [4 4]: (4,4)=1 < min_frequency 2 -> stop.
    model = learn_bpe([[A, A, A, B, A, A, A, B]], base_vocab_size=2)
    assert model.merges == ((A, A), (A, B), (2, 3))
    assert model.vocab_size == 5
    assert model.encode([A, A, A, B, A, A, A, B]) == [4, 4]
    assert model.encode([A, A, A, A, B]) == [2, 2, B]  # AA AA B: (A,B) never adjacent after the AA pass
    assert model.encode([B, A, B]) == [B, 3]
    assert model.decode([4, 4]) == [A, A, A, B, A, A, A, B]
    assert model.encode([]) == []


def test_overlapping_pairs_and_left_to_right_replacement() -> None:
    assert _merge_pass([A, A, A], A, A, 9) == [9, A]
    assert _merge_pass([A, A, A, A], A, A, 9) == [9, 9]
    model = BPEModel(base_vocab_size=1, merges=((0, 0), (1, 0)))
    assert model.encode([0, 0, 0]) == [2]  # (0 0) 0 -> [1, 0] -> [2]
    assert model.encode([0, 0, 0, 0]) == [1, 1]


def test_merges_never_cross_sequence_boundaries() -> None:
    # Each sequence alone has (A,B) once; joined they would have (B,A) three times.
    model = learn_bpe([[A, B], [A, B], [A, B], [C]], base_vocab_size=3)
    assert model.merges == ((A, B),)
    assert all(m != (B, A) for m in model.merges)


def test_num_merges_and_min_frequency_stop_learning() -> None:
    seqs = [[A, B, C, A, B, C, A, B, C]]
    assert len(learn_bpe(seqs, 3, BPEConfig(num_merges=1)).merges) == 1
    assert learn_bpe(seqs, 3, BPEConfig(num_merges=200, min_frequency=4)).merges == ()
    assert learn_bpe(seqs, 3, BPEConfig(min_frequency=3)).merges == ((A, B), (3, C))


def test_identical_sequences_count_with_multiplicity() -> None:
    model = learn_bpe([[A, B]] * 2 + [[B, C]], 3)
    assert model.merges == ((A, B),)


def test_json_round_trip_and_validation() -> None:
    model = learn_bpe([[A, A, A, B, A, A, A, B]], 2)
    data = model.to_dict()
    assert BPEModel.from_dict(data) == model
    with pytest.raises(SegmenterStateError, match="format"):
        BPEModel.from_dict({**data, "format": "other"})
    with pytest.raises(SegmenterStateError, match=r"merges\[0\]"):
        BPEModel(base_vocab_size=2, merges=((0, 2),))
    with pytest.raises(SegmenterStateError, match="repeats"):
        BPEModel(base_vocab_size=2, merges=((0, 1), (0, 1)))
    with pytest.raises(SegmenterInputError, match=r"seq\[1\] = 5"):
        model.encode([0, 5])
    with pytest.raises(SegmenterInputError, match=r"sequences\[1\]\[0\]"):
        learn_bpe([[0], [-1]], 2)
    with pytest.raises(ValueError, match="num_merges"):
        BPEConfig(num_merges=-1)
    with pytest.raises(ValueError, match="min_frequency"):
        BPEConfig(min_frequency=0)


def _reference_learn(seqs: list[list[int]], base: int, config: BPEConfig) -> tuple[tuple[int, int], ...]:
    """Plain Sennrich loop: recount every pair from scratch after each merge."""
    words = [list(s) for s in seqs]
    merges: list[tuple[int, int]] = []
    while len(merges) < config.num_merges:
        counts: Counter[tuple[int, int]] = Counter()
        for w in words:
            counts.update(pairwise(w))
        if not counts:
            break
        pair = min(counts, key=lambda p: (-counts[p], p))
        if counts[pair] < config.min_frequency:
            break
        words = [_merge_pass(w, pair[0], pair[1], base + len(merges)) for w in words]
        merges.append(pair)
    return tuple(merges)


sequences_st = st.lists(st.lists(st.integers(0, 3), max_size=30), min_size=1, max_size=8)


@settings(max_examples=150, deadline=None)
@given(seqs=sequences_st, num_merges=st.integers(0, 25), min_freq=st.integers(1, 3))
def test_incremental_learning_matches_reference(seqs: list[list[int]], num_merges: int, min_freq: int) -> None:
    config = BPEConfig(num_merges=num_merges, min_frequency=min_freq)
    model = learn_bpe(seqs, 4, config)
    assert model.merges == _reference_learn(seqs, 4, config)
    for s in seqs:
        assert model.decode(model.encode(s)) == s


def _check_incremental(model: BPEModel, seq: list[int]) -> None:
    enc = IncrementalBPEEncoder(model)
    out: list[int] = []
    expected = model.encode(seq)
    for x in seq:
        out.extend(enc.push(x))
        assert out == expected[: len(out)]  # emitted tokens are final
    out.extend(enc.flush())
    assert out == expected
    assert enc.pending == ()


@settings(max_examples=200, deadline=None)
@given(train=sequences_st, seq=st.lists(st.integers(0, 3), max_size=60), num_merges=st.integers(0, 30))
def test_incremental_equals_offline_learned_models(train: list[list[int]], seq: list[int], num_merges: int) -> None:
    model = learn_bpe(train, 4, BPEConfig(num_merges=num_merges, min_frequency=1))
    _check_incremental(model, seq)
    for s in train:
        _check_incremental(model, s)


@st.composite
def random_models(draw: st.DrawFn) -> BPEModel:
    """Arbitrary valid merge tables (not only learnable ones): the harder case for the live encoder."""
    base = draw(st.integers(1, 3))
    merges: list[tuple[int, int]] = []
    for _ in range(draw(st.integers(0, 12))):
        top = base + len(merges)
        pair = (draw(st.integers(0, top - 1)), draw(st.integers(0, top - 1)))
        if pair not in merges:
            merges.append(pair)
    return BPEModel(base_vocab_size=base, merges=tuple(merges))


@settings(max_examples=300, deadline=None)
@given(model=random_models(), data=st.data())
def test_incremental_equals_offline_arbitrary_models(model: BPEModel, data: st.DataObject) -> None:
    seq = data.draw(st.lists(st.integers(0, model.base_vocab_size - 1), max_size=50))
    _check_incremental(model, seq)


def test_incremental_emits_early_and_resets_between_actions() -> None:
    model = learn_bpe([[A, A, A, B, A, A, A, B]], 2)
    enc = IncrementalBPEEncoder(model)
    emitted = [enc.push(x) for x in [A, A, A, B]]
    assert emitted == [[], [], [], [4]]  # AAAB is final once B arrives: nothing merges with a token 4
    assert enc.flush() == []
    assert [enc.push(x) for x in [A, A]] == [[], []]
    assert enc.flush() == [2]
    with pytest.raises(SegmenterInputError, match="cluster_id"):
        enc.push(7)


def test_incremental_equals_offline_on_robot_like_runs() -> None:
    # Cluster-id sequences look like noisy repeats of a few paths with long runs (the robot holds still).
    rng = np.random.default_rng(0)
    templates = [rng.integers(0, 40, size=15) for _ in range(3)]
    seqs = []
    for i in range(60):
        path = templates[i % 3].copy()
        path[rng.random(15) < 0.1] = rng.integers(0, 40)
        seqs.append(path.repeat(rng.integers(1, 8, size=15)).tolist())
    model = learn_bpe(seqs[:50], 40, BPEConfig(num_merges=200))
    assert len(model.merges) > 20
    pending_sizes = []
    for s in seqs:
        enc = IncrementalBPEEncoder(model)
        out: list[int] = []
        for x in s:
            out += enc.push(x)
            pending_sizes.append(len(enc.pending))
        assert out + enc.flush() == model.encode(s)
    assert sum(pending_sizes) / len(pending_sizes) < 10  # tokens come out early, not only at flush
