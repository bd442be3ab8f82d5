"""A second, independent phrasing set of reference captions, for BLEU that does not reward template matching.

The training captions come from robocap_sim.captions (imperatives and short past-tense sentences, the canonical
phrases most often). These references are written in another style: narrative sentences with other verbs, clauses
and word order, headline-style captions, and the objects and places named mostly by the vocabulary's `also`
paraphrases that the grammar never writes. No model is trained on them; `heldout_references(truth)` gives the
same five sentences for the same (action, object, place) every time.
"""

from typing import Final

from robocap_data.domain import ActionKind
from robocap_data.language.tokens import normalize_caption
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY

_STYLE: Final[dict[ActionKind, tuple[str, ...]]] = {
    ActionKind.BRING: (
        "The robot went over to the {p} and came back carrying the {o}.",
        "After driving to the {p}, the robot grasped the {o} and carried it back to the person.",
        "The {o} that was lying on the {p} was handed over to me by the robot.",
        "Robot retrieves {o} from {p} and returns to the user.",
        "It grasped the {o} sitting on the {p} and delivered it to me.",
    ),
    ActionKind.PUT: (
        "The robot set the {o} down on top of the {p}.",
        "With the {o} in its gripper, the robot drove to the {p} and set it down there.",
        "The {o} ended up on the {p}, placed there by the robot.",
        "Robot places {o} onto {p}.",
        "It laid the {o} it was holding onto the {p}.",
    ),
    ActionKind.PICK_UP: (
        "The robot reached out and grasped the {o} on the {p}.",
        "Standing at the {p}, the robot lifted up the {o}.",
        "The {o} resting on the {p} was picked up by the robot.",
        "Robot grabs {o} at {p}.",
        "It took hold of the {o} that was on the {p}.",
    ),
    ActionKind.DROP: (
        "The robot let the {o} slip out of its gripper and fall on the {p}.",
        "Holding the {o} over the {p}, the robot opened its hand and it fell.",
        "The {o} was dropped by the robot at the {p}.",
        "Robot drops {o} at {p}.",
        "It let go of the {o} so that it fell onto the {p}.",
    ),
    ActionKind.GO_TO_SEE: (
        "The robot drove over to the {p} to have a look.",
        "Heading to the {p}, the robot looked around it.",
        "The {p} was inspected by the robot.",
        "Robot checks on {p}.",
        "It went and examined the {p} closely.",
    ),
}


def _phrase(options: tuple[str, ...], i: int) -> str:
    return options[i % len(options)]


def heldout_references(truth: tuple[str, str | None, str]) -> list[str]:
    """Five references of (kind, object_name | None, place) in the held-out style (see the module docstring)."""
    kind, obj, place = ActionKind(truth[0]), truth[1], truth[2]
    words = DEFAULT_VOCABULARY.place_words(place)
    places = words.also + words.phrases[:1]
    objects: tuple[str, ...] = ("object",)
    if obj is not None:
        objects = DEFAULT_VOCABULARY.object_also.get(obj, ()) + DEFAULT_VOCABULARY.object_phrases(obj)[:1]
    return [t.format(o=_phrase(objects, i), p=_phrase(places, i)) for i, t in enumerate(_STYLE[kind])]


def heldout_reference_tokens(truth: tuple[str, str | None, str]) -> list[list[str]]:
    """`heldout_references` as word tokens."""
    return [normalize_caption(r) for r in heldout_references(truth)]
