"""Crowd-like English captions for one robot action, and the parser that reads them back.

The paper (section 2.2) had crowd workers write 20 captions per video: simple sentences with a single predicate
and a few arguments ("Drop the toy dog from the table", "Pick up the teapot on the table"), with no instruction
on which verb to use ("get" for "bring"). This module stands in for those workers with a small weighted grammar:

* verb synonyms per action (bring/get/fetch/bring me, pick up/grab/take, drop/let fall, put/place/set,
  go to see/look at/check/go and look at/take a look at),
* imperatives ("Bring me the cup from the table.") and past-tense descriptions told by an observer
  ("The robot picked up the cup.", "It ...") or by the robot itself ("I brought you the cup."),
* optional slots ("please", "to me", "down"),
* the object and the place named with the catalog phrases (the first, canonical phrase most often),
* crowd noise at documented rates: a vague place ("the kitchen" for the counter), a missing place,
  an object synonym ("mug" for the cup).

:func:`parse_caption` inverts the grammar with the same lexicon (plus a few extra inflections and verbs so that
it also reads captions a model generates); it is the semantic scorer of generated captions.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Iterator, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Final

import numpy as np

from robocap_sim.catalog import OBJECTS, PLACES
from robocap_sim.episode import ActionKind, GroundTruth


class CaptionError(ValueError):
    """The grammar cannot produce what was asked (e.g. fewer distinct captions exist than requested)."""


# --------------------------------------------------------------------------------------------------- config


@dataclass(frozen=True)
class CaptionConfig:
    """How the simulated crowd writes captions. Rates are per-caption probabilities."""

    captions_per_episode: int = 20
    """Distinct captions per episode (paper: 20 per video). 1..200."""
    vague_place_rate: float = 0.10
    """Place named by a vague phrase ("the kitchen" for the kitchen counter)."""
    missing_place_rate: float = 0.10
    """Place left out ("Pick up the cup."). Never applied to go_to_see, whose only slot is the place."""
    object_synonym_rate: float = 0.10
    """Object named by a non-canonical catalog phrase ("mug" for the cup)."""
    place_synonym_rate: float = 0.20
    """Among precisely named places: a non-canonical catalog phrase ("counter" for "kitchen counter")."""
    descriptive_rate: float = 0.35
    """Past-tense description ("The robot picked up ...") instead of an imperative ("Pick up ...")."""
    first_person_rate: float = 0.25
    """Among descriptions: told by the robot itself ("I brought you ...")."""
    polite_rate: float = 0.15
    """Among imperatives: with "please" (before or after)."""

    def __post_init__(self) -> None:
        if isinstance(self.captions_per_episode, bool) or not isinstance(self.captions_per_episode, int):
            raise ValueError(f"captions_per_episode: must be an int, got {self.captions_per_episode!r}")
        if not 1 <= self.captions_per_episode <= 200:
            raise ValueError(f"captions_per_episode: must be in 1..200, got {self.captions_per_episode}")
        for f in fields(self):
            if f.name == "captions_per_episode":
                continue
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise ValueError(f"{f.name}: must be a finite number in [0, 1], got {value!r}")
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{f.name}: must be in [0, 1], got {value}")
        if self.vague_place_rate + self.missing_place_rate > 1.0:
            raise ValueError(
                "vague_place_rate + missing_place_rate: must be <= 1, got "
                f"{self.vague_place_rate} + {self.missing_place_rate}"
            )

    def to_dict(self) -> dict[str, object]:
        """JSON-ready dict (the dataset manifest stores it)."""
        return asdict(self)

    @staticmethod
    def from_dict(data: dict[str, object]) -> CaptionConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ValueError naming them."""
        known = {f.name for f in fields(CaptionConfig)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown caption config field(s): {', '.join(unknown)}")
        return CaptionConfig(**data)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------------- grammar

NOISE_VAGUE_PLACE: Final[str] = "vague_place"
NOISE_MISSING_PLACE: Final[str] = "missing_place"
NOISE_OBJECT_SYNONYM: Final[str] = "object_synonym"
NOISE_KINDS: Final[tuple[str, ...]] = (NOISE_VAGUE_PLACE, NOISE_MISSING_PLACE, NOISE_OBJECT_SYNONYM)


@dataclass(frozen=True)
class _Frame:
    """One way to say an action: imperative and past-tense templates, with a relative weight.

    Templates use ``{o}`` (object noun phrase), ``{p}`` (place phrase, see ``_PLACE_ROLE``), ``{s}`` (subject),
    ``{me}`` ("me", or "you" when the robot speaks) and ``{x}`` (an optional tail from ``tails``).
    """

    weight: float
    imperative: str
    past: str
    tails: tuple[tuple[str, float], ...] = (("", 1.0),)
    place_optional: bool = True
    """Whether the missing-place noise may leave the place out ("Put the cup." is not English)."""


_TO_ME: Final = (("", 0.6), (" to {me}", 0.25), (" for {me}", 0.15))
_FOR_ME: Final = (("", 0.85), (" for {me}", 0.15))

_FRAMES: Final[dict[ActionKind, tuple[_Frame, ...]]] = {
    ActionKind.BRING: (
        _Frame(0.30, "bring {o}{p}{x}", "{s} brought {o}{p}{x}", _TO_ME),
        _Frame(0.20, "bring me {o}{p}", "{s} brought {me} {o}{p}"),
        _Frame(0.15, "get {o}{p}{x}", "{s} got {o}{p}{x}", _FOR_ME),
        _Frame(0.10, "get me {o}{p}", "{s} got {me} {o}{p}"),
        _Frame(0.15, "fetch {o}{p}{x}", "{s} fetched {o}{p}{x}", _FOR_ME),
        _Frame(0.10, "go and get {o}{p}{x}", "{s} went and got {o}{p}{x}", _FOR_ME),
    ),
    ActionKind.PUT: (
        _Frame(0.35, "put {o}{p}", "{s} put {o}{p}", place_optional=False),
        _Frame(0.15, "put {o} down{p}", "{s} put {o} down{p}"),
        _Frame(0.25, "place {o}{p}", "{s} placed {o}{p}", place_optional=False),
        _Frame(0.15, "set {o}{p}", "{s} set {o}{p}", place_optional=False),
        _Frame(0.10, "set {o} down{p}", "{s} set {o} down{p}"),
    ),
    ActionKind.PICK_UP: (
        _Frame(0.40, "pick up {o}{p}", "{s} picked up {o}{p}"),
        _Frame(0.15, "pick {o} up{p}", "{s} picked {o} up{p}"),
        _Frame(0.25, "grab {o}{p}", "{s} grabbed {o}{p}"),
        _Frame(0.20, "take {o}{p}", "{s} took {o}{p}"),
    ),
    ActionKind.DROP: (
        _Frame(0.65, "drop {o}{p}", "{s} dropped {o}{p}"),
        _Frame(0.35, "let {o} fall{p}", "{s} let {o} fall{p}"),
    ),
    ActionKind.GO_TO_SEE: (
        _Frame(0.30, "go to see {p}{x}", "{s} went to see {p}{x}", _FOR_ME),
        _Frame(0.20, "look at {p}{x}", "{s} looked at {p}{x}", _FOR_ME),
        _Frame(0.15, "check {p}{x}", "{s} checked {p}{x}", _FOR_ME),
        _Frame(0.15, "go and look at {p}{x}", "{s} went and looked at {p}{x}", _FOR_ME),
        _Frame(0.10, "take a look at {p}", "{s} took a look at {p}"),
        _Frame(0.10, "go check {p}", "{s} went to check {p}"),
    ),
}

# Prepositions introducing the place, per action, with weights; vague places (rooms) take "in"/"from".
_SOURCE: Final = (("from", 0.6), ("on", 0.4))
_PLACE_PREPOSITIONS: Final[dict[ActionKind, tuple[tuple[str, float], ...]]] = {
    ActionKind.BRING: _SOURCE,
    ActionKind.PICK_UP: _SOURCE,
    ActionKind.DROP: (("from", 0.7), ("off", 0.3)),
    ActionKind.PUT: (("on", 0.7), ("onto", 0.3)),
    ActionKind.GO_TO_SEE: (("", 1.0),),
}
_VAGUE_PREPOSITION: Final[dict[str, str]] = {"from": "from", "off": "from", "on": "in", "onto": "in", "": ""}

_SUBJECT_OBSERVER: Final = (("the robot", 0.75), ("it", 0.25))
_SUBJECT_ROBOT: Final[str] = "I"


def _object_phrases(object_name: str) -> tuple[str, ...]:
    for obj in OBJECTS:
        if obj.name == object_name:
            return obj.phrases
    raise CaptionError(f"object_name: unknown object {object_name!r}; expected one of the catalog OBJECTS")


def _place_entry(place: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    for p in PLACES:
        if p.name == place:
            return p.phrases, p.vague_phrases
    raise CaptionError(f"place: unknown place {place!r}; expected one of the catalog PLACES")


def _split(options: Sequence[str], canonical_weight: float) -> list[tuple[str, float, bool]]:
    """(phrase, weight, is_synonym): the first phrase gets ``canonical_weight``, the others share the rest."""
    if len(options) == 1:
        return [(options[0], 1.0, False)]
    rest = (1.0 - canonical_weight) / (len(options) - 1)
    return [(options[0], canonical_weight, False)] + [(o, rest, True) for o in options[1:]]


@dataclass(frozen=True)
class _Realisation:
    text: str
    """Caption without capital/period, words separated by single spaces."""
    weight: float
    """Probability of this derivation given its noise flags."""
    noise: frozenset[str]


def _realisations(gt: GroundTruth, config: CaptionConfig) -> Iterator[_Realisation]:
    """Every derivation of the grammar for ``gt``, each with its probability conditioned on its noise flags."""
    kind = ActionKind(gt.kind)
    if kind is ActionKind.GO_TO_SEE:
        objects: list[tuple[str, float, bool]] = [("", 1.0, False)]
    else:
        if gt.object_name is None:
            raise CaptionError(f"object_name: {kind.value} needs an object, got None")
        # Weights are conditional on the noise flag: canonical (no flag) or one of the synonyms (flag).
        phrases = _object_phrases(gt.object_name)
        objects = [(phrases[0], 1.0, False)] + [(o, 1.0 / (len(phrases) - 1), True) for o in phrases[1:]]
    precise, vague = _place_entry(gt.place)
    # place options: (phrase or None, weight within its flag class, flag or None)
    places: list[tuple[str | None, float, str | None]] = [
        (ph, w, None) for ph, w, _ in _split(precise, 1.0 - config.place_synonym_rate)
    ]
    places += [(v, 1.0 / len(vague), NOISE_VAGUE_PLACE) for v in vague]
    if kind is not ActionKind.GO_TO_SEE:
        places.append((None, 1.0, NOISE_MISSING_PLACE))
    moods: list[tuple[str, str, float]] = []  # (mood, subject, weight)
    moods += [("imperative", "", 1.0 - config.descriptive_rate)]
    moods += [("past", s, config.descriptive_rate * (1.0 - config.first_person_rate) * w)
              for s, w in _SUBJECT_OBSERVER]
    moods += [("past", _SUBJECT_ROBOT, config.descriptive_rate * config.first_person_rate)]
    politeness = (("", 1.0 - config.polite_rate), ("please {}", config.polite_rate / 2),
                  ("{}, please", config.polite_rate / 2))

    for frame in _FRAMES[kind]:
        for (mood, subject, w_mood), (tail, w_tail) in itertools.product(moods, frame.tails):
            if w_mood <= 0.0:
                continue
            template = frame.imperative if mood == "imperative" else frame.past
            me = "you" if subject == _SUBJECT_ROBOT else "me"
            for (obj, w_obj, obj_syn), (place, w_place, place_flag) in itertools.product(objects, places):
                if place is None and not frame.place_optional:
                    continue
                if place is None:
                    place_variants: list[tuple[str, float]] = [("", 1.0)]
                else:
                    place_variants = []
                    for prep, w_prep in _PLACE_PREPOSITIONS[kind]:
                        if place_flag == NOISE_VAGUE_PLACE:
                            prep = _VAGUE_PREPOSITION[prep]
                        words = f"{prep} the {place}".strip()
                        place_variants.append(((" " + words) if "{o}" in template else words, w_prep))
                for place_text, w_prep in place_variants:
                    body = template.format(o=f"the {obj}", p=place_text, s=subject, me=me,
                                           x=tail.format(me=me))
                    noise = frozenset(
                        f for f in (place_flag, NOISE_OBJECT_SYNONYM if obj_syn else None) if f is not None
                    )
                    weight = frame.weight * w_mood * w_tail * w_obj * w_place * w_prep
                    pol_options = politeness if mood == "imperative" else (("", 1.0),)
                    for pol, w_pol in pol_options:
                        if w_pol <= 0.0:
                            continue
                        text = pol.format(body) if pol else body
                        yield _Realisation(" ".join(text.split()), weight * w_pol, noise)


def _key(text: str) -> str:
    return " ".join(normalize_caption(text))


def _surface(text: str) -> str:
    """Sentence case and a final period, like a typed caption."""
    return text[0].upper() + text[1:] + "."


def enumerate_captions(gt: GroundTruth) -> list[str]:
    """Every distinct caption the grammar can produce for ``gt`` (under some config), sorted."""
    every = CaptionConfig(descriptive_rate=0.5, first_person_rate=0.5, polite_rate=0.5)
    return sorted({_surface(r.text) for r in _realisations(gt, every)})


def _noise_class(config: CaptionConfig, kind: ActionKind, rng: np.random.Generator) -> frozenset[str]:
    """Draw the noise flags of one caption at the configured rates."""
    flags: set[str] = set()
    u = rng.random()
    if u < config.vague_place_rate:
        flags.add(NOISE_VAGUE_PLACE)
    elif kind is not ActionKind.GO_TO_SEE and u < config.vague_place_rate + config.missing_place_rate:
        flags.add(NOISE_MISSING_PLACE)
    if kind is not ActionKind.GO_TO_SEE and rng.random() < config.object_synonym_rate:
        flags.add(NOISE_OBJECT_SYNONYM)
    return frozenset(flags)


@dataclass(frozen=True)
class SampledCaption:
    """One generated caption with the crowd noise it carries (a subset of ``NOISE_KINDS``)."""

    text: str
    noise: frozenset[str]


def sample_captions(gt: GroundTruth, config: CaptionConfig, rng: np.random.Generator) -> list[SampledCaption]:
    """Like :func:`generate_captions`, also telling which noise each caption carries.

    Each caption first draws its noise flags at the configured rates, then one derivation with those flags
    not used yet (compared after :func:`normalize_caption`), so the noise rates hold even though captions
    are distinct. Raises :class:`CaptionError` if ``config.captions_per_episode`` distinct captions cannot
    be produced.
    """
    kind = ActionKind(gt.kind)
    classes: dict[frozenset[str], dict[str, float]] = {}
    for r in _realisations(gt, config):
        if r.weight > 0.0:
            bucket = classes.setdefault(r.noise, {})
            bucket[r.text] = bucket.get(r.text, 0.0) + r.weight
    # Distinct means distinct after normalisation (the comma of "..., please" does not count).
    assert all(len({_key(t) for t in b}) == len(b) for b in classes.values())
    # Deterministic order regardless of dict/set iteration details.
    ordered = {flags: sorted(b.items()) for flags, b in classes.items()}
    used: set[str] = set()
    out: list[SampledCaption] = []
    n = config.captions_per_episode
    max_draws = 50 * n + 200
    draws = 0
    while len(out) < n:
        draws += 1
        if draws > max_draws or len(used) == sum(len(b) for b in ordered.values()):
            total = sum(len(b) for b in ordered.values())
            raise CaptionError(
                f"captions_per_episode: cannot produce {n} distinct captions for {kind.value} "
                f"{gt.object_name or ''} at {gt.place} with this config ({total} distinct derivations, "
                f"{len(out)} drawn); lower captions_per_episode or raise the variety rates"
            )
        flags = _noise_class(config, kind, rng)
        options = [(t, w) for t, w in ordered.get(flags, []) if t not in used]
        if not options:
            continue
        weights = np.array([w for _, w in options], dtype=np.float64)
        choice = int(rng.choice(len(options), p=weights / weights.sum()))
        text = options[choice][0]
        used.add(text)
        out.append(SampledCaption(_surface(text), flags))
    return out


def generate_captions(gt: GroundTruth, config: CaptionConfig, rng: np.random.Generator) -> list[str]:
    """``config.captions_per_episode`` distinct crowd-like English captions of the action in ``gt``.

    Deterministic given the state of ``rng``. Raises :class:`CaptionError` (a ValueError) when that many
    distinct captions cannot be produced, or when ``gt`` names an object or place missing from the catalog.
    """
    return [c.text for c in sample_captions(gt, config, rng)]


# --------------------------------------------------------------------------------------------------- parser

_TOKEN_RE: Final = re.compile(r"[a-z0-9]+(?:'[a-z]+)*")


def normalize_caption(text: str) -> list[str]:
    """Lowercase word tokens with punctuation stripped ("Bring me the tea-pot!" -> bring me the tea pot)."""
    return _TOKEN_RE.findall(text.lower().replace("\u2019", "'").replace("`", "'"))


def _inflect(*forms: str) -> tuple[str, ...]:
    return forms


_VERB_FORMS: Final[dict[ActionKind, tuple[str, ...]]] = {
    ActionKind.BRING: _inflect(
        "bring", "brings", "brought", "bringing", "get", "gets", "got", "getting", "gotten",
        "fetch", "fetches", "fetched", "fetching", "carry", "carries", "carried", "carrying",
        "deliver", "delivers", "delivered", "delivering", "hand me", "handed me", "pass me", "passed me",
    ),
    ActionKind.PUT: _inflect(
        "put", "puts", "putting", "place", "places", "placed", "placing", "set", "sets", "setting",
        "lay", "lays", "laid", "laying",
    ),
    ActionKind.PICK_UP: _inflect(
        "pick", "picks", "picked", "picking", "grab", "grabs", "grabbed", "grabbing",
        "take", "takes", "took", "taken", "taking", "lift", "lifts", "lifted", "lifting",
        "grasp", "grasps", "grasped", "grasping",
    ),
    ActionKind.DROP: _inflect(
        "drop", "drops", "dropped", "dropping", "fall", "falls", "fell", "falling", "fallen",
        "let go", "lets go", "letting go",
    ),
    ActionKind.GO_TO_SEE: _inflect(
        "see", "sees", "saw", "seen", "seeing", "look", "looks", "looked", "looking",
        "check", "checks", "checked", "checking", "inspect", "inspects", "inspected", "inspecting",
        "take a look", "takes a look", "took a look", "taking a look", "taken a look",
        "have a look", "has a look", "had a look", "having a look", "visit", "visits", "visited",
    ),
}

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


def _build_lexicon() -> dict[tuple[str, ...], _Entry]:
    lex: dict[tuple[str, ...], _Entry] = {}

    def add(phrase: str, entry: _Entry) -> None:
        key = tuple(normalize_caption(phrase))
        if key in lex and lex[key] != entry:
            raise AssertionError(f"ambiguous lexicon phrase {phrase!r}: {lex[key]} vs {entry}")
        lex[key] = entry

    for kind, forms in _VERB_FORMS.items():
        for form in forms:
            add(form, _Entry("verb", kind.value))
    for obj in OBJECTS:
        for ph in obj.phrases:
            add(ph, _Entry("object", obj.name))
    for place in PLACES:
        for ph in place.phrases + place.vague_phrases:
            add(ph, _Entry("place", place.name))
    return lex


_LEXICON: Final[dict[tuple[str, ...], _Entry]] = _build_lexicon()
_MAX_PHRASE: Final[int] = max(len(k) for k in _LEXICON)
_VERB_HEADS: Final[frozenset[str]] = frozenset(k[0] for k, e in _LEXICON.items() if e.category == "verb")


@dataclass(frozen=True)
class ParsedCaption:
    """The slots read from a caption; None where the caption does not say."""

    kind: ActionKind | None
    object_name: str | None
    """Catalog object name (e.g. 'sauce_bottle')."""
    place: str | None
    """Catalog place name (e.g. 'kitchen_counter'); vague phrases map to their place."""


def _scan(tokens: Sequence[str]) -> list[tuple[int, _Entry]]:
    """Lexicon matches, left to right, longest phrase first at each position, matches never overlap."""
    found: list[tuple[int, _Entry]] = []
    i = 0
    while i < len(tokens):
        for n in range(min(_MAX_PHRASE, len(tokens) - i), 0, -1):
            entry = _LEXICON.get(tuple(tokens[i:i + n]))
            if entry is None:
                continue
            if tokens[i:i + n] == ["can"]:
                before = tokens[i - 1] if i > 0 else ""
                after = tokens[i + 1] if i + 1 < len(tokens) else ""
                if before not in _CAN_DETERMINERS and (after in _MODAL_FOLLOWERS or after in _VERB_HEADS):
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


def parse_caption(text: str) -> ParsedCaption:
    """Read the action, object and place of a caption with the grammar's lexicon.

    Robust to word order and partial captions: phrases are found anywhere (longest match first, e.g.
    "sauce bottle" before "sauce", "take a look" before "take"); a slot with no phrase is None.
    Several verbs: the first one wins, except that a pick-up verb yields to bring/put/drop
    ("pick up the cup and bring it" is bring). Several objects: the first. Several places: the last for
    put (the destination), the first otherwise. A bare "can" followed by a pronoun or a verb is the modal.
    """
    matches = _scan(normalize_caption(text))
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


def expected_parse(gt: GroundTruth, noise: frozenset[str]) -> ParsedCaption:
    """What :func:`parse_caption` must read from a grammar caption of ``gt`` carrying ``noise``."""
    return ParsedCaption(
        kind=ActionKind(gt.kind),
        object_name=None if gt.kind is ActionKind.GO_TO_SEE else gt.object_name,
        place=None if NOISE_MISSING_PLACE in noise else gt.place,
    )
