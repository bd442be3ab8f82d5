"""Metrics: BLEU cases computed by hand, semantic slot scores, the a-e grades, diversity."""

import math
from dataclasses import dataclass

import pytest
from robocap_captioner.metrics import (
    bleu_scores,
    corpus_bleu,
    distinct_captions_ratio,
    distinct_n,
    grade_caption,
    grade_distribution,
    is_degenerate,
    paper_bleu,
    semantic_scores,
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


# -------------------------------------------------------------------------------------- semantic + grades

DROP_DOG = ("drop", "toy_dog", "table")
LOOK_TABLE = ("go_to_see", None, "table")


@pytest.mark.parametrize(
    ("caption", "truth", "grade"),
    [
        ("Drop the toy dog from the table.", DROP_DOG, "a"),
        ("drop the toy dog from the kitchen counter", DROP_DOG, "b"),  # place wrong
        ("drop the toy dog", DROP_DOG, "b"),  # place missing
        ("drop the apple", DROP_DOG, "c"),  # object wrong (paper table 4: "Drop the apple." -> mostly c)
        ("drop it from the table", DROP_DOG, "c"),  # object missing
        ("bring the cup on the table", DROP_DOG, "d"),  # fluent, wrong action (paper: d:9)
        ("te te te te te te", DROP_DOG, "e"),  # the paper's vanilla output
        ("drop the the toy dog", DROP_DOG, "e"),
        ("the cup the cup from the table", DROP_DOG, "e"),
        ("table cup", DROP_DOG, "e"),  # no action verb
        ("", DROP_DOG, "e"),
        ("look at the table", LOOK_TABLE, "a"),
        ("look at the bedroom shelf", LOOK_TABLE, "c"),  # go_to_see: the place is the target (paper: mostly c)
        ("pick up the cup from the table", LOOK_TABLE, "d"),
    ],
)
def test_grade_caption_follows_the_paper_scale(caption: str, truth: tuple[str, str | None, str], grade: str) -> None:
    assert grade_caption(caption, truth) == grade


def test_grade_distribution_in_percent_with_a_to_c() -> None:
    dist = grade_distribution(["a", "b", "c", "c", "d", "e", "e", "e"])
    assert dist == {"a": 12.5, "b": 12.5, "c": 25.0, "d": 12.5, "e": 37.5, "a-c": 50.0}
    with pytest.raises(ValueError, match=r"grades\[1\]"):
        grade_distribution(["a", "f"])


def test_semantic_scores_with_the_caption_grammar() -> None:
    generated = [
        "drop the toy dog from the table",  # all right
        "drop the apple from the table",  # object wrong
        "look at the bedroom shelf",  # go_to_see, place wrong
        "look at the table",  # go_to_see, right (object ignored)
    ]
    truth = [DROP_DOG, DROP_DOG, LOOK_TABLE, LOOK_TABLE]
    scores = semantic_scores(generated, truth)
    assert scores["action_accuracy"] == 100.0
    assert scores["object_accuracy"] == 50.0  # over the two captions whose truth has an object
    assert scores["place_accuracy"] == 75.0
    assert scores["fully_correct"] == 50.0
    assert scores["parsed_rate"] == 100.0
    assert scores["n"] == 4 and scores["n_with_object"] == 2


@dataclass(frozen=True)
class _Parsed:
    kind: str | None
    object_name: str | None
    place: str | None


def test_semantic_scores_accept_a_parser_that_fails_or_returns_nothing() -> None:
    def parse(text: str) -> _Parsed | None:
        if text == "boom":
            raise ValueError("cannot parse")
        if text == "nothing":
            return None
        return _Parsed("bring", "cup", "table")

    scores = semantic_scores(["boom", "nothing", "x"], [("bring", "cup", "table")] * 3, parse=parse)
    assert scores["parsed_rate"] == pytest.approx(100 / 3)
    assert scores["fully_correct"] == pytest.approx(100 / 3)
    assert grade_caption("boom", ("bring", "cup", "table"), parse=parse) == "e"
    with pytest.raises(ValueError, match="truth"):
        semantic_scores(["x"], [], parse=parse)


def test_degenerate_repetition() -> None:
    assert is_degenerate(s("the the cup"))
    assert is_degenerate(s("bring the bring the cup"))
    assert not is_degenerate(s("put the cup on the table"))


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
