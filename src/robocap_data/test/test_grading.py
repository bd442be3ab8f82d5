"""Grading what a caption says: semantic slot scores and the paper's a-e scale."""

import pytest

from robocap_data.domain import ActionKind
from robocap_data.language.grading import grade_caption, grade_distribution, is_degenerate, semantic_scores
from robocap_data.language.parser import ParsedCaption


def s(text: str) -> list[str]:
    return text.split()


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


def test_semantic_scores_accept_a_parser_that_fails_or_returns_nothing() -> None:
    def parse(text: str) -> ParsedCaption | None:
        if text == "boom":
            raise ValueError("cannot parse")
        if text == "nothing":
            return None
        return ParsedCaption(ActionKind.BRING, "cup", "table")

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
