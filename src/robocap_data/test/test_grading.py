"""Grading what a caption says: semantic slot scores and the paper's a-e scale."""

import pytest

from robocap_data.domain import ActionKind
from robocap_data.language.grading import grade_caption, grade_distribution, is_degenerate, semantic_scores
from robocap_data.language.parser import CaptionProblem, ParsedCaption, parse_caption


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


BRING_CUP = ("bring", "cup", "table")
PICK_CUP = ("pick_up", "cup", "table")
PUT_CUP_SHELF = ("put", "cup", "bedroom_shelf")
LOOK_COUNTER = ("go_to_see", None, "kitchen_counter")
NEG, TWO_A, TWO_O, TWO_P, REP = (CaptionProblem.NEGATION, CaptionProblem.TWO_ACTIONS, CaptionProblem.TWO_OBJECTS,
                                 CaptionProblem.TWO_PLACES, CaptionProblem.REPETITION)

# (caption, truth, grade, the problems the strict parser names). Grades: a right; b place wrong/missing/two;
# c object (go_to_see: place) wrong/missing/two; d action wrong, negated or two actions; e broken/unparsable.
TRICKY: list[tuple[str, tuple[str, str | None, str], str, tuple[CaptionProblem, ...]]] = [
    # the four of issue 15, once all graded a
    ("the robot did not drop the cup from the table", ("drop", "cup", "table"), "d", (NEG,)),
    ("bring the cup from the table and drop the can", BRING_CUP, "d", (TWO_A, TWO_O)),
    ("pick up the cup and the teapot from the table", PICK_CUP, "c", (TWO_O,)),
    ("look at the kitchen counter and bring me the cup", LOOK_COUNTER, "d", (TWO_A,)),
    # repetition and unparsable captions
    ("bring bring the cup from the table", BRING_CUP, "e", (REP,)),
    ("bring the cup the cup from the table", BRING_CUP, "e", (REP,)),
    ("the cup from the table", BRING_CUP, "e", ()),
    ("cup cup", BRING_CUP, "e", (REP,)),
    ("robot moving around the house", BRING_CUP, "e", ()),
    ("the robot moved to the table and picked up the cup", PICK_CUP, "a", ()),
    # more negations and double readings
    ("The robot never brought me the cup from the table.", BRING_CUP, "d", (NEG,)),
    ("It failed to pick up the cup on the table", PICK_CUP, "d", (NEG,)),
    ("Don't bring the cup from the table", BRING_CUP, "d", (NEG,)),
    ("bring the cup instead of the mug", BRING_CUP, "d", (NEG,)),
    ("bring the cup from the table and the counter", BRING_CUP, "b", (TWO_P,)),
    ("bring the cup from the table to the kitchen counter", BRING_CUP, "b", (TWO_P,)),
    ("look at the table and the kitchen counter", LOOK_COUNTER, "c", (TWO_P,)),
    ("put the cup on the shelf and on the table", PUT_CUP_SHELF, "b", (TWO_P,)),
    ("put the cup next to the teapot on the shelf", PUT_CUP_SHELF, "c", (TWO_O,)),
    ("pick up the cup, then drop it on the floor and bring it", BRING_CUP, "d", (TWO_A,)),
    ("the robot grabbed the cup and checked the table", PICK_CUP, "d", (TWO_A,)),
    # correct human-style paraphrases (vocabulary `also` words, yielding pick-up verbs, noun uses of verbs)
    ("The robot took the cup from the table and handed it to me.", BRING_CUP, "a", ()),
    ("It picked up the mug on the table and passed it to me", BRING_CUP, "a", ()),
    ("the robot went over to the table, grabbed the coffee mug and gave it to me", BRING_CUP, "a", ()),
    ("Pick up the plush dog from the rug", ("pick_up", "toy_dog", "living_room_floor"), "a", ()),
    ("grab the pot from the kitchen worktop", ("pick_up", "teapot", "kitchen_counter"), "a", ()),
    ("the robot dropped the bottle off the table", ("drop", "sauce_bottle", "table"), "a", ()),
    ("Lift the orange cube off the shelf", ("pick_up", "blocks", "bedroom_shelf"), "a", ()),
    ("bring me the little figurine from the bookshelf", ("bring", "ornament", "bedroom_shelf"), "a", ()),
    ("pick up the set of blocks from the shelf", ("pick_up", "blocks", "bedroom_shelf"), "a", ()),
    ("take the cup on the table and put it on the shelf", PUT_CUP_SHELF, "a", ()),
    ("placed the mug from the counter onto the shelf in the bedroom", PUT_CUP_SHELF, "a", ()),
    ("the robot dropped the cup from its hand onto the table", ("drop", "cup", "table"), "a", ()),
    ("The robot went to the kitchen to have a look at the counter.", LOOK_COUNTER, "a", ()),
    ("Can you fetch the soda can from the dinner table?", ("bring", "can", "table"), "a", ()),
    ("the robot picked up the cup and it fell on the table", ("drop", "cup", "table"), "a", ()),
    # right action, wrong or vague slots
    ("the robot took the cup from the table", BRING_CUP, "d", ()),  # took alone is a pick-up
    ("The robot took the figurine from the shelf and handed it to me", BRING_CUP, "c", ()),
    ("bring me the cup", BRING_CUP, "b", ()),
    ("look at the counter top", LOOK_COUNTER, "a", ()),
]


@pytest.mark.parametrize(("caption", "truth", "grade", "problems"), TRICKY, ids=[t[0][:40] for t in TRICKY])
def test_tricky_captions_are_graded_strictly(caption: str, truth: tuple[str, str | None, str], grade: str,
                                             problems: tuple[CaptionProblem, ...]) -> None:
    assert parse_caption(caption).problems == problems
    assert grade_caption(caption, truth) == grade
    scores = semantic_scores([caption], [truth])
    assert (scores["fully_correct"] == 100.0) is (grade == "a")
    assert scores["rejected_rate"] == (100.0 if problems else 0.0)


def test_semantic_scores_count_each_broken_rule_in_its_slot() -> None:
    truths = [PICK_CUP, PICK_CUP, BRING_CUP, BRING_CUP]
    captions = ["pick up the cup and the teapot from the table",  # object wrong only
                "pick up the cup from the table and the shelf",  # place wrong only
                "the robot did not bring the cup from the table",  # action wrong only
                "bring bring the cup from the table"]  # all wrong, not parsed
    scores = semantic_scores(captions, truths)
    assert scores["action_accuracy"] == 50.0
    assert scores["object_accuracy"] == 50.0
    assert scores["place_accuracy"] == 50.0
    assert scores["fully_correct"] == 0.0
    assert scores["parsed_rate"] == 75.0
    assert scores["rejected_rate"] == 100.0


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
