"""Reading a caption back into (action, object, place) with a vocabulary: the semantic scorer of captions.

Robust to word order and partial captions (see `parse_caption`); the grammar of robocap_sim.captions writes
captions that this parser inverts exactly (tested there).
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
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
    """'verb', 'object' or 'place'."""
    value: str
    """ActionKind value, object name or place name."""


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
        for ph in phrases:
            add(ph, _Entry("object", name))
    for name, words in vocabulary.places.items():
        for ph in words.phrases + words.vague:
            add(ph, _Entry("place", name))
    heads = frozenset(k[0] for k, e in lex.items() if e.category == "verb")
    return lex, max(len(k) for k in lex), heads


@dataclass(frozen=True)
class ParsedCaption:
    """The slots read from a caption; None where the caption does not say."""

    kind: ActionKind | None
    object_name: str | None
    """Object name (e.g. 'sauce_bottle')."""
    place: str | None
    """Place name (e.g. 'kitchen_counter'); vague phrases map to their place."""


def _scan(tokens: Sequence[str], vocabulary: Vocabulary) -> list[tuple[int, _Entry]]:
    """Lexicon matches, left to right, longest phrase first at each position, matches never overlap."""
    lexicon, longest, verb_heads = _lexicon(vocabulary)
    found: list[tuple[int, _Entry]] = []
    i = 0
    while i < len(tokens):
        for n in range(min(longest, len(tokens) - i), 0, -1):
            entry = lexicon.get(tuple(tokens[i:i + n]))
            if entry is None:
                continue
            if tokens[i:i + n] == ["can"]:
                before = tokens[i - 1] if i > 0 else ""
                after = tokens[i + 1] if i + 1 < len(tokens) else ""
                if before not in _CAN_DETERMINERS and (after in _MODAL_FOLLOWERS or after in verb_heads):
                    break  # "can you ...", "the robot can pick ..." : a modal, not the object
            found.append((i, entry))
            i += n - 1
            break
        i += 1
    return found


# "pick up" is a part of bringing, putting and dropping: it yields to those verbs in the same caption.
_YIELDING: Final[dict[ActionKind, frozenset[ActionKind]]] = {
    ActionKind.PICK_UP: frozenset({ActionKind.BRING, ActionKind.PUT, ActionKind.DROP}),
}


def parse_caption(text: str, vocabulary: Vocabulary = DEFAULT_VOCABULARY) -> ParsedCaption:
    """Read the action, object and place of a caption with the grammar's lexicon.

    Robust to word order and partial captions: phrases are found anywhere (longest match first, e.g.
    "sauce bottle" before "sauce", "take a look" before "take"); a slot with no phrase is None.
    Several verbs: the first one wins, except that a pick-up verb yields to bring/put/drop
    ("pick up the cup and bring it" is bring). Several objects: the first. Several places: the last for
    put (the destination), the first otherwise. A bare "can" followed by a pronoun or a verb is the modal.
    """
    matches = _scan(normalize_caption(text), vocabulary)
    verbs = [ActionKind(e.value) for _, e in matches if e.category == "verb"]
    kind: ActionKind | None = None
    if verbs:
        kind = verbs[0]
        stronger = _YIELDING.get(kind, frozenset())
        for v in verbs[1:]:
            if v in stronger:
                kind = v
                break
    objects = [e.value for _, e in matches if e.category == "object"]
    places = [e.value for _, e in matches if e.category == "place"]
    place = None
    if places:
        place = places[-1] if kind is ActionKind.PUT else places[0]
    return ParsedCaption(kind=kind, object_name=objects[0] if objects else None, place=place)
