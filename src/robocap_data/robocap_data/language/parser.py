"""Reading a caption back into (action, object, place) with a vocabulary: the semantic scorer of captions.

Robust to word order and partial captions, strict about what makes a caption wrong whatever the truth (negation,
two actions/objects/places, repetition; see `parse_caption`); the grammar of robocap_sim.captions writes captions
that this parser inverts exactly (tested there).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from typing import Final

from robocap_data.domain import ActionKind
from robocap_data.language.tokens import normalize_caption
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY, Vocabulary, VocabularyError

# Tokens after which a bare "can" is a modal verb rather than the object (unless a determiner precedes it).
_MODAL_FOLLOWERS: Final[frozenset[str]] = frozenset(
    {"you", "i", "we", "it", "he", "she", "they", "the", "not", "please", "robot", "now", "also", "then"}
)
_CAN_DETERMINERS: Final[frozenset[str]] = frozenset(
    {"the", "a", "an", "that", "this", "my", "your", "its", "yellow", "one", "of", "empty"}
)


@dataclass(frozen=True)
class _Entry:
    category: str
    """'verb', 'object', 'place' or 'negation'."""
    value: str
    """ActionKind value, object name, place name (the phrase itself for a negation)."""


@functools.lru_cache(maxsize=8)
def _lexicon(vocabulary: Vocabulary) -> tuple[dict[tuple[str, ...], _Entry], int, frozenset[str]]:
    """(phrase tokens -> entry, longest phrase, first words of verb phrases) of a vocabulary."""
    lex: dict[tuple[str, ...], _Entry] = {}

    def add(phrase: str, entry: _Entry) -> None:
        key = tuple(normalize_caption(phrase))
        if key in lex and lex[key] != entry:
            raise VocabularyError(f"ambiguous phrase {phrase!r}: {lex[key].category} {lex[key].value!r} and "
                                  f"{entry.category} {entry.value!r}")
        lex[key] = entry

    for kind, forms in vocabulary.actions.items():
        for form in forms:
            add(form, _Entry("verb", kind.value))
    for name, phrases in vocabulary.objects.items():
        for ph in phrases + vocabulary.object_also.get(name, ()):
            add(ph, _Entry("object", name))
    for name, words in vocabulary.places.items():
        for ph in words.phrases + words.vague + words.also:
            add(ph, _Entry("place", name))
    for ph in vocabulary.negations:
        add(ph, _Entry("negation", ph))
    heads = frozenset(k[0] for k, e in lex.items() if e.category == "verb")
    return lex, max(len(k) for k in lex), heads


class CaptionProblem(StrEnum):
    """Why a caption that names an action still cannot be right (the strict rules of `parse_caption`)."""

    NEGATION = "negation"
    """It says the action did not happen ("the robot did not drop the cup")."""
    TWO_ACTIONS = "two_actions"
    """Two different actions ("bring the cup and drop the can"); a pick-up before bring/put/drop is one."""
    TWO_OBJECTS = "two_objects"
    """Two different objects ("pick up the cup and the teapot")."""
    TWO_PLACES = "two_places"
    """Two different places in the action's place role (for put: two destinations)."""
    REPETITION = "repetition"
    """Degenerate repetition (`is_degenerate`: "bring bring the cup")."""


@dataclass(frozen=True)
class ParsedCaption:
    """The slots read from a caption; None where the caption does not say."""

    kind: ActionKind | None
    object_name: str | None
    """Object name (e.g. 'sauce_bottle')."""
    place: str | None
    """Place name (e.g. 'kitchen_counter'); vague phrases map to their place."""
    problems: tuple[CaptionProblem, ...] = ()
    """What makes the caption wrong whatever the truth (empty for a well-formed caption)."""


def is_degenerate(tokens: Sequence[str]) -> bool:
    """True for repetition no fluent caption has: a word twice in a row ("the the") or a pair of words
    repeated immediately ("the cup the cup")."""
    for i in range(len(tokens) - 1):
        if tokens[i] == tokens[i + 1]:
            return True
    return any(tokens[i : i + 2] == tokens[i + 2 : i + 4] for i in range(len(tokens) - 3))


# A one-word verb form right after one of these is a noun ("the set of blocks", "a drop", "take a look").
_NOUN_DETERMINERS: Final[frozenset[str]] = frozenset(
    {"the", "a", "an", "this", "that", "its", "his", "her", "my", "your", "their", "our", "robot's"}
)
# Words between a preposition and the place phrase it introduces.
_PLACE_DETERMINERS: Final[frozenset[str]] = frozenset(
    {"the", "a", "an", "this", "that", "its", "his", "her", "my", "your", "their", "our"}
)
_SOURCE_PREPOSITIONS: Final[frozenset[str]] = frozenset({"from", "off"})


@dataclass(frozen=True)
class _Match:
    start: int
    end: int
    entry: _Entry


def _scan(tokens: Sequence[str], vocabulary: Vocabulary) -> list[_Match]:
    """Lexicon matches, left to right, longest phrase first at each position, matches never overlap."""
    lexicon, longest, verb_heads = _lexicon(vocabulary)
    found: list[_Match] = []
    i = 0
    while i < len(tokens):
        for n in range(min(longest, len(tokens) - i), 0, -1):
            entry = lexicon.get(tuple(tokens[i:i + n]))
            if entry is None:
                continue
            before = tokens[i - 1] if i > 0 else ""
            if tokens[i:i + n] == ["can"]:
                after = tokens[i + 1] if i + 1 < len(tokens) else ""
                if before not in _CAN_DETERMINERS and (after in _MODAL_FOLLOWERS or after in verb_heads):
                    break  # "can you ...", "the robot can pick ..." : a modal, not the object
            if entry.category == "verb" and n == 1 and before in _NOUN_DETERMINERS:
                continue  # "the set of blocks": a noun; a shorter match cannot exist for one word
            found.append(_Match(i, i + n, entry))
            i += n - 1
            break
        i += 1
    return found


def _is_source(tokens: Sequence[str], start: int) -> bool:
    """Whether the place phrase at `start` is introduced by 'from' or 'off (of)'."""
    j = start - 1
    while j >= 0 and tokens[j] in _PLACE_DETERMINERS:
        j -= 1
    if j >= 1 and tokens[j] == "of" and tokens[j - 1] == "off":
        return True
    return j >= 0 and tokens[j] in _SOURCE_PREPOSITIONS


# "pick up" is a part of bringing, putting and dropping: it yields to those verbs in the same caption.
_YIELDING: Final[dict[ActionKind, frozenset[ActionKind]]] = {
    ActionKind.PICK_UP: frozenset({ActionKind.BRING, ActionKind.PUT, ActionKind.DROP}),
}


def parse_caption(text: str, vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> ParsedCaption:
    """Read the action, object and place of a caption with the vocabulary, and what makes it wrong.

    Robust to word order and partial captions: phrases are found anywhere (longest match first, e.g.
    "sauce bottle" before "sauce", "take a look" before "take"); a slot with no phrase is None. A bare "can"
    followed by a pronoun or a verb is the modal; a one-word verb after a determiner is a noun ("the set").

    Strict rules (`ParsedCaption.problems`; the graders count such a caption as wrong):
    a negation word of the vocabulary; two different actions, where a pick-up verb yields to bring/put/drop
    ("took the cup and handed it to me" is bring); two different objects; two different places in the place
    role (for put the destination: places after the put verb that no 'from'/'off' introduces, e.g. "pick the
    mug up from the counter and put it on the table" is put on the table); degenerate repetition.
    The slots are still filled (first action, first object, the put destination or the first place).
    """
    tokens = normalize_caption(text)
    matches = _scan(tokens, vocabulary)
    problems: list[CaptionProblem] = []
    if any(m.entry.category == "negation" for m in matches):
        problems.append(CaptionProblem.NEGATION)
    verbs = [(m.start, ActionKind(m.entry.value)) for m in matches if m.entry.category == "verb"]
    kinds = list(dict.fromkeys(k for _, k in verbs))
    for weak, stronger in _YIELDING.items():
        if weak in kinds and any(k in stronger for k in kinds):
            kinds.remove(weak)
    if len(kinds) > 1:
        problems.append(CaptionProblem.TWO_ACTIONS)
    kind = kinds[0] if kinds else None
    objects = list(dict.fromkeys(m.entry.value for m in matches if m.entry.category == "object"))
    if len(objects) > 1:
        problems.append(CaptionProblem.TWO_OBJECTS)
    places = [m for m in matches if m.entry.category == "place"]
    if kind is ActionKind.PUT and places:
        put_at = max(i for i, k in verbs if k is ActionKind.PUT)
        targets = [m for m in places if not _is_source(tokens, m.start)]
        after = [m for m in targets if m.start > put_at]
        places = after or targets
    names = list(dict.fromkeys(m.entry.value for m in places))
    if len(names) > 1:
        problems.append(CaptionProblem.TWO_PLACES)
    place = None
    if names:
        place = places[-1].entry.value if kind is ActionKind.PUT else names[0]
    if is_degenerate(tokens):
        problems.append(CaptionProblem.REPETITION)
    return ParsedCaption(kind=kind, object_name=objects[0] if objects else None, place=place,
                         problems=tuple(problems))
