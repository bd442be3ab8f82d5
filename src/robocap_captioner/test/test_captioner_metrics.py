"""Metrics: BLEU cases computed by hand, diversity. (Slot scores and the a-e grades: robocap_data tests.)"""

import math

import pytest

from robocap_captioner.metrics import (
    bleu_scores,
    corpus_bleu,
    distinct_captions_ratio,
    distinct_n,
    paper_bleu,
    sentence_bleu_single,
)


def s(text: str) -> list[str]:
    return text.split()


# ------------------------------------------------------------------------------------------------ BLEU


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_identical_caption_scores_100_in_both_bleus(n: int) -> None:
    hyp = s("pick up the cup on the table")
    assert paper_bleu([hyp], [[hyp, s("bring the cup")]], n) == pytest.approx(100.0)
    assert corpus_bleu([hyp], [[hyp, s("bring the cup")]], n) == pytest.approx(100.0)


def test_paper_bleu_takes_the_best_single_reference() -> None:
    # hyp "pick up the cup" vs ref1 "pick up the red cup":
    #   p1 = 4/4; bigrams pick-up, up-the, the-cup -> 2 of 3 in ref1, p2 = 2/3; c = 4 < r = 5, BP = exp(1 - 5/4)
    #   BLEU-2 = exp(-0.25) * sqrt(1 * 2/3) = 0.63589
    # vs ref2 "bring the cup": p1 = 2/4 (the, cup), p2 = 1/3 (the-cup), c = 4 > r = 3, BP = 1
    #   BLEU-2 = sqrt(1/2 * 1/3) = 0.40825  -> the best single reference is ref1
    hyp = s("pick up the cup")
    refs = [s("pick up the red cup"), s("bring the cup")]
    assert sentence_bleu_single(hyp, refs[0], 2) == pytest.approx(100 * math.exp(-0.25) * math.sqrt(2 / 3))
    assert sentence_bleu_single(hyp, refs[1], 2) == pytest.approx(100 * math.sqrt(1 / 6))
    assert paper_bleu([hyp], [refs], 2) == pytest.approx(63.58881766)


def test_corpus_bleu_clips_against_all_references_at_once() -> None:
    # Same pair, multi-reference: every hypothesis n-gram is found in some reference: p1 = 4/4, p2 = 3/3
    # (the-cup from ref2); closest reference length: |4-5| = |4-3| = 1, the tie goes to the shorter (3),
    # c = 4 > 3, BP = 1 -> 100.
    assert corpus_bleu([s("pick up the cup")], [[s("pick up the red cup"), s("bring the cup")]], 2) == (
        pytest.approx(100.0)
    )


def test_two_caption_corpus_sums_counts_while_paper_bleu_averages() -> None:
    hyps = [s("pick up the cup"), s("drop the apple")]
    refs = [[s("pick up the red cup")], [s("drop the green apple")]]
    # corpus: p1 = (4 + 3) / (4 + 3) = 1; p2 = (2 + 1) / (3 + 2) = 3/5 (drop-the matches, the-apple not);
    # c = 7, r = 5 + 4 = 9, BP = exp(1 - 9/7) -> BLEU-2 = exp(-2/7) * sqrt(3/5) = 0.582092
    assert corpus_bleu(hyps, refs, 2) == pytest.approx(100 * math.exp(-2 / 7) * math.sqrt(0.6))
    # paper: caption 1 = 63.5888 (above); caption 2: p1 = 1, p2 = 1/2, BP = exp(1 - 4/3) -> 50.6658; mean 57.1276
    second = 100 * math.exp(-1 / 3) * math.sqrt(0.5)
    assert paper_bleu(hyps, refs, 2) == pytest.approx((100 * math.exp(-0.25) * math.sqrt(2 / 3) + second) / 2)
    both = bleu_scores(hyps, refs, orders=(2,))
    assert set(both) == {"paper_bleu2", "corpus_bleu2"}


def test_paper_bleu_smoothing_method1_and_zero_cases() -> None:
    # "cup table" vs "cup on table": p1 = 2/2; no bigram match -> method1 gives (0 + 0.1) / 1;
    # BP = exp(1 - 3/2) -> BLEU-2 = exp(-0.5) * sqrt(0.1) = 0.191802
    assert paper_bleu([s("cup table")], [[s("cup on table")]], 2) == pytest.approx(
        100 * math.exp(-0.5) * math.sqrt(0.1)
    )
    assert paper_bleu([s("zzz yyy")], [[s("cup on table")]], 2) == 0.0  # no unigram match
    assert paper_bleu([[]], [[s("cup on table")]], 2) == 0.0  # empty caption
    assert corpus_bleu([s("zzz yyy")], [[s("cup on table")]], 2) == pytest.approx(0.0, abs=1e-6)


def test_corpus_bleu_accepts_different_numbers_of_references() -> None:
    hyps = [s("drop the apple"), s("bring the cup")]
    refs = [[s("drop the apple")], [s("bring me the cup"), s("bring the cup")]]
    assert corpus_bleu(hyps, refs, 3) == pytest.approx(100.0)


def test_bleu_arguments_are_checked() -> None:
    with pytest.raises(ValueError, match="references"):
        paper_bleu([s("a b")], [], 2)
    with pytest.raises(ValueError, match=r"references\[0\]\[0\]"):
        corpus_bleu([s("a b")], [[[]]], 2)
    with pytest.raises(ValueError, match=r"hypotheses\[0\]"):
        paper_bleu(["a b"], [[s("a b")]], 2)  # type: ignore[list-item]
    with pytest.raises(ValueError, match="n:"):
        paper_bleu([s("a b")], [[s("a b")]], 0)


# ------------------------------------------------------------------------------------------------ diversity


def test_diversity_measures() -> None:
    caps = [s("bring the cup"), s("bring the cup"), s("drop the apple"), s("bring the sauce")]
    assert distinct_captions_ratio(caps) == 75.0
    # unigrams: 12 in all, distinct {bring, the, cup, drop, apple, sauce} = 6 -> 50
    assert distinct_n(caps, 1) == 50.0
    # bigrams: 8 in all, distinct {bring the, the cup, drop the, the apple, the sauce} = 5 -> 62.5
    assert distinct_n(caps, 2) == 62.5
    assert distinct_n([s("a")], 2) == 0.0
    assert distinct_captions_ratio(["a b", "a  b"]) == 50.0
