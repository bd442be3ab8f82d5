"""The caption language: the one tokenizer, the vocabulary file, and the parser on captions no grammar wrote."""

from pathlib import Path

import pytest

from robocap_data.domain import ActionKind
from robocap_data.language.parser import CaptionProblem, ParsedCaption, parse_caption
from robocap_data.language.tokens import normalize_caption
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY, VocabularyError, load_vocabulary


@pytest.mark.parametrize(("text", "expected"), [
    ("Drop the toy dog from the table", ParsedCaption(ActionKind.DROP, "toy_dog", "table")),
    ("Pick up the teapot on the floor", ParsedCaption(ActionKind.PICK_UP, "teapot", "living_room_floor")),
    ("the table, the cup is on it: bring", ParsedCaption(ActionKind.BRING, "cup", "table")),
    ("bring the", ParsedCaption(ActionKind.BRING, None, None)),
    ("the sauce", ParsedCaption(None, "sauce_bottle", None)),
    ("", ParsedCaption(None, None, None)),
    ("Can you bring me the can from the kitchen?", ParsedCaption(ActionKind.BRING, "can", "kitchen_counter")),
    ("The robot can pick up the tin can", ParsedCaption(ActionKind.PICK_UP, "can", None)),
    ("Take a look at the shelf in the bedroom", ParsedCaption(ActionKind.GO_TO_SEE, None, "bedroom_shelf")),
    ("take the bottle of sauce", ParsedCaption(ActionKind.PICK_UP, "sauce_bottle", None)),
    ("pick up the cup and bring it to me", ParsedCaption(ActionKind.BRING, "cup", None)),
    ("Pick the mug up from the counter and put it on the dining table",
     ParsedCaption(ActionKind.PUT, "cup", "table")),
    ("LOOK AT THE TEA-POT!!", ParsedCaption(ActionKind.GO_TO_SEE, "teapot", None)),
    ("the the drop drop apple apple", ParsedCaption(ActionKind.DROP, "apple", None, (CaptionProblem.REPETITION,))),
])
def test_parse_robust_to_unseen_orders_and_partial_captions(text: str, expected: ParsedCaption) -> None:
    assert parse_caption(text) == expected


def test_normalize_caption() -> None:
    assert normalize_caption("Bring me the tea-pot, please!") == ["bring", "me", "the", "tea", "pot", "please"]
    assert normalize_caption("  It's the robot’s cup.  ") == ["it's", "the", "robot's", "cup"]
    assert normalize_caption("...") == []


def test_a_user_vocabulary_extends_the_default_one(tmp_path: Path) -> None:
    path = tmp_path / "robot.yaml"
    path.write_text("actions:\n  bring: [hand over, handed over]\nobjects:\n  cup: [cup, beaker]\n"
                    "  screwdriver: [screwdriver, driver]\nplaces:\n  workbench: {phrases: [workbench, bench]}\n")
    vocab = load_vocabulary(path)
    assert parse_caption("It handed over the driver from the bench", vocab) == ParsedCaption(
        ActionKind.BRING, "screwdriver", "workbench")
    assert parse_caption("pick up the beaker", vocab).object_name == "cup"
    assert parse_caption("pick up the mug", vocab).object_name is None  # replaced, no longer a cup
    assert "mug" in DEFAULT_VOCABULARY.object_phrases("cup")  # the default is unchanged


def test_paraphrases_are_read_never_written_and_negations_extend(tmp_path: Path) -> None:
    """`also` phrases are parsed but are not the grammar's phrases (a new one changes no dataset)."""
    assert "plush dog" in DEFAULT_VOCABULARY.object_also["toy_dog"]
    assert "plush dog" not in DEFAULT_VOCABULARY.object_phrases("toy_dog")
    assert "bookshelf" in DEFAULT_VOCABULARY.place_words("bedroom_shelf").also
    path = tmp_path / "robot.yaml"
    path.write_text("objects:\n  cup: {phrases: [cup], also: [chalice]}\nplaces:\n  table: {phrases: [table], "
                    "also: [altar]}\nnegations: [nae]\n")
    vocab = load_vocabulary(path)
    assert parse_caption("grab the chalice from the altar", vocab) == ParsedCaption(ActionKind.PICK_UP, "cup",
                                                                                     "table")
    assert parse_caption("nae grab the cup", vocab).problems == (CaptionProblem.NEGATION,)
    assert parse_caption("the robot did not grab the cup", vocab).problems == (CaptionProblem.NEGATION,)
    assert parse_caption("grab the chalice").object_name is None  # only in the user's vocabulary


@pytest.mark.parametrize(("text", "needle"), [
    ("nouns: [a]\n", "unknown sections ['nouns']"),
    ("actions:\n  fly: [fly]\n", "actions.fly: not an action"),
    ("objects:\n  cup: []\n", "objects.cup: needs at least one phrase"),
    ("objects:\n  cup: [take]\n", "ambiguous phrase 'take'"),
    ("places: [1, 2]\n", "places: expected a mapping"),
    ("objects:\n  cup: {phrases: [cup], synonyms: [mug]}\n", "objects.cup: unknown keys ['synonyms']"),
    ("negations: not\n", "negations: expected a list of phrases"),
    ("negations: [cup]\n", "ambiguous phrase 'cup'"),
    ("objects: {cup: [cup\n", "not a YAML vocabulary"),
])
def test_bad_vocabulary_files_name_the_entry(tmp_path: Path, text: str, needle: str) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(VocabularyError, match=None) as exc:
        parse_caption("bring the cup", load_vocabulary(path))
    assert needle in str(exc.value) and (str(path) in str(exc.value) or "ambiguous" in needle)
