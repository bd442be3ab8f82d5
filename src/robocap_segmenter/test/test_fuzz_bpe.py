"""Fuzzing BPE: learning, encoding, decoding and the live encoder on arbitrary sequences, valid or not.

Short by default; `ROBOCAP_FUZZ_EXAMPLES=10000 pytest src/*/test/test_fuzz_*.py` is the long mode.
"""

import os

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from robocap_segmenter.bpe import BPEConfig, BPEModel, IncrementalBPEEncoder, learn_bpe
from robocap_segmenter.errors import SegmenterInputError

EXAMPLES = int(os.environ.get("ROBOCAP_FUZZ_EXAMPLES", "200"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))

BASE = 6
sequences = st.lists(st.lists(st.integers(0, BASE - 1), max_size=30), min_size=1, max_size=8)


@given(sequences, st.integers(0, 20), st.integers(1, 3), st.lists(st.integers(0, BASE - 1), max_size=40))
@FUZZ
def test_encode_decode_and_live_encoding_agree(corpus: list[list[int]], merges: int, min_freq: int,
                                               seq: list[int]) -> None:
    model = learn_bpe(corpus, BASE, BPEConfig(num_merges=merges, min_frequency=min_freq))
    tokens = model.encode(seq)
    assert model.decode(tokens) == seq
    assert all(0 <= t < model.vocab_size for t in tokens)
    live = IncrementalBPEEncoder(model)
    out: list[int] = []
    for x in seq:
        out += live.push(x)
    assert out + live.flush() == tokens
    assert BPEModel.from_dict(model.to_dict()).encode(seq) == tokens


bad_ids = st.one_of(st.integers(max_value=-1), st.integers(min_value=BASE),
                   st.floats(allow_nan=False, allow_infinity=False).filter(lambda v: v != int(v) or not 0 <= v < BASE))


@given(st.lists(st.integers(0, BASE - 1), max_size=10), bad_ids, st.integers(0, 10))
@FUZZ
def test_out_of_range_ids_raise_a_typed_error(seq: list[int], bad: object, pos: int) -> None:
    model = learn_bpe([[0, 1, 0, 1, 2, 3]], BASE, BPEConfig(num_merges=3))
    broken = [*seq[:pos], bad, *seq[pos:]]
    with pytest.raises(SegmenterInputError):
        model.encode(broken)  # type: ignore[arg-type]
    with pytest.raises(SegmenterInputError):
        IncrementalBPEEncoder(model).push(bad)  # type: ignore[arg-type]
    with pytest.raises(SegmenterInputError):
        model.decode([model.vocab_size + pos])


json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-5, 50) | st.floats() | st.text(max_size=4),
    lambda c: st.lists(c, max_size=4) | st.dictionaries(st.text(max_size=5), c, max_size=4), max_leaves=15)


@given(st.dictionaries(st.sampled_from(["base_vocab_size", "merges", "config", "x"]), json_values, max_size=4))
@FUZZ
def test_malformed_model_dicts_raise_value_errors(data: dict[str, object]) -> None:
    try:
        model = BPEModel.from_dict(data)
    except (ValueError, KeyError, TypeError):
        return  # typed errors the bundle loader turns into BundleError
    assert model.vocab_size >= model.base_vocab_size


@pytest.mark.parametrize("bad", [float("inf"), float("-inf"), float("nan")])
def test_non_finite_ids_raise_a_typed_error(bad: float) -> None:
    model = learn_bpe([[0, 1, 0, 1]], BASE, BPEConfig(num_merges=1))
    with pytest.raises(SegmenterInputError):
        model.encode([bad])  # type: ignore[list-item]
