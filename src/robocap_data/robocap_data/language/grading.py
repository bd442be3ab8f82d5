"""What a caption says, scored against what the robot did: slot accuracies and the paper's a-e human scale."""

from collections.abc import Callable, Sequence
from enum import Enum
from typing import Any, Final

from robocap_data.domain import has_object
from robocap_data.language.parser import CaptionProblem, ParsedCaption, is_degenerate, parse_caption
from robocap_data.language.tokens import normalize_caption

__all__ = ["GRADES", "CaptionParser", "grade_caption", "grade_distribution", "is_degenerate", "semantic_scores"]

GRADES: Final[tuple[str, ...]] = ("a", "b", "c", "d", "e")

CaptionParser = Callable[[str], ParsedCaption | None]
Slots = tuple[str | None, str | None, str | None]


def _slot(value: object) -> str | None:
    if value is None:
        return None
    if isinstance(value, Enum):
        return str(value.value)
    return str(value)


# A slot the strict rules rule out: equal to no action, object or place name.
_WRONG_KIND: Final[str] = "<negated or two actions>"
_WRONG_OBJECT: Final[str] = "<two objects>"
_WRONG_PLACE: Final[str] = "<two places>"


def _parse(parse: CaptionParser, text: str) -> tuple[Slots, bool]:
    """((kind, object_name, place), strict rules broken) read from a caption; all None when no action is
    recognised or the caption repeats itself.

    `parse` returning None, a result whose kind is None, or raising ValueError all mean "not parsed".
    A negation or two actions make the kind wrong, two objects the object, two places the place
    (`ParsedCaption.problems`).
    """
    try:
        parsed = parse(text)
    except ValueError:
        return (None, None, None), False
    if parsed is None:
        return (None, None, None), False
    problems = set(getattr(parsed, "problems", ()))
    if parsed.kind is None or CaptionProblem.REPETITION in problems:
        return (None, None, None), bool(problems)
    kind, obj, place = _slot(parsed.kind), _slot(parsed.object_name), _slot(parsed.place)
    if problems & {CaptionProblem.NEGATION, CaptionProblem.TWO_ACTIONS}:
        kind = _WRONG_KIND
    if CaptionProblem.TWO_OBJECTS in problems:
        obj = _WRONG_OBJECT
    if CaptionProblem.TWO_PLACES in problems:
        place = _WRONG_PLACE
    return (kind, obj, place), bool(problems)


def _truth_slots(truth: object, where: str) -> tuple[str, str | None, str]:
    if hasattr(truth, "kind") and hasattr(truth, "place"):
        kind, obj, place = truth.kind, getattr(truth, "object_name", None), truth.place
    elif isinstance(truth, tuple | list) and len(truth) == 3:
        kind, obj, place = truth
    else:
        raise ValueError(f"{where}: expected (kind, object_name | None, place), got {truth!r}")
    k, o, p = _slot(kind), _slot(obj), _slot(place)
    if k is None or p is None:
        raise ValueError(f"{where}: kind and place must be set, got {truth!r}")
    return k, (o if has_object(k) else None), p


def semantic_scores(
    generated: Sequence[str], truth: Sequence[Any], parse: CaptionParser | None = None
) -> dict[str, float]:
    """Slot accuracies (0-100) of generated captions against ground truth (kind, object_name | None, place).

    Keys: action_accuracy, object_accuracy (over captions whose truth has an object, i.e. not go_to_see),
    place_accuracy, fully_correct (action, place and, where the truth has one, object all right),
    parsed_rate (an action was recognised in a caption that does not repeat itself), rejected_rate (captions
    breaking a strict rule of the parser: negation, two actions/objects/places, repetition; each such caption
    is wrong in the slot it breaks), and the counts n and n_with_object.
    `parse` defaults to `parse_caption` with the default vocabulary.
    """
    if len(generated) != len(truth):
        raise ValueError(f"truth: {len(truth)} entries for {len(generated)} captions")
    if not generated:
        raise ValueError("generated: empty")
    parser = parse if parse is not None else parse_caption
    action = obj_right = place_right = full = parsed = with_object = rejected = 0
    for i, (text, t) in enumerate(zip(generated, truth, strict=True)):
        kind, obj, place = _truth_slots(t, f"truth[{i}]")
        (g_kind, g_obj, g_place), broken = _parse(parser, text)
        parsed += g_kind is not None
        rejected += broken
        a_ok = g_kind == kind
        p_ok = g_place == place
        o_ok = True
        if obj is not None:
            with_object += 1
            o_ok = g_obj == obj
            obj_right += o_ok
        action += a_ok
        place_right += p_ok
        full += a_ok and p_ok and o_ok
    n = len(generated)
    return {
        "action_accuracy": 100.0 * action / n,
        "object_accuracy": 100.0 * obj_right / with_object if with_object else float("nan"),
        "place_accuracy": 100.0 * place_right / n,
        "fully_correct": 100.0 * full / n,
        "parsed_rate": 100.0 * parsed / n,
        "rejected_rate": 100.0 * rejected / n,
        "n": float(n),
        "n_with_object": float(with_object),
    }


# The paper's a-e scale


def grade_caption(generated: str, truth: Any, parse: CaptionParser | None = None) -> str:
    """Automatic stand-in for the paper's human a-e grade (section 4.3) of one caption.

    - e: broken - empty, degenerate repetition (`is_degenerate`), or no recognisable action (parse fails);
    - d: fluent (parses as a caption with an action verb) but the action is wrong, negated, or two actions;
    - c: action right, but the target is wrong, missing or two: the object (actions with an object) or, for
      go_to_see whose target is the place looked at, the place;
    - b: action and object right, place wrong, missing or two;
    - a: action, object (where the truth has one) and place all right.

    `truth` is (kind, object_name | None, place) or an object with those attributes (GroundTruth).
    """
    kind, obj, place = _truth_slots(truth, "truth")
    tokens = normalize_caption(generated)
    if not tokens or is_degenerate(tokens):
        return "e"
    (g_kind, g_obj, g_place), _ = _parse(parse if parse is not None else parse_caption, generated)
    if g_kind is None:
        return "e"
    if g_kind != kind:
        return "d"
    if obj is None:
        return "a" if g_place == place else "c"
    if g_obj != obj:
        return "c"
    if g_place != place:
        return "b"
    return "a"


def grade_distribution(grades: Sequence[str]) -> dict[str, float]:
    """Percentage (0-100) of each grade a-e, plus 'a-c' (meaningful captions), as in the paper's table 3."""
    if not grades:
        raise ValueError("grades: empty")
    for i, g in enumerate(grades):
        if g not in GRADES:
            raise ValueError(f"grades[{i}]: {g!r} is not one of {list(GRADES)}")
    n = len(grades)
    out = {g: 100.0 * sum(1 for x in grades if x == g) / n for g in GRADES}
    out["a-c"] = out["a"] + out["b"] + out["c"]
    return out
