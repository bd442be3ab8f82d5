"""Crowd-like English captions for one robot action: the simulated crowd workers of the training data.

The paper (section 2.2) had crowd workers write 20 captions per video: simple sentences with a single predicate
and a few arguments ("Drop the toy dog from the table", "Pick up the teapot on the table"), with no instruction
on which verb to use ("get" for "bring"). This module stands in for those workers with a small weighted grammar:

* verb synonyms per action (bring/get/fetch/bring me, pick up/grab/take, drop/let fall, put/place/set,
  go to see/look at/check/go and look at/take a look at),
* imperatives ("Bring me the cup from the table.") and past-tense descriptions told by an observer
  ("The robot picked up the cup.", "It ...") or by the robot itself ("I brought you the cup."),
* optional slots ("please", "to me", "down"),
* the object and the place named with the vocabulary's phrases (robocap_data/language/home_vocabulary.yaml; the
  first, canonical phrase most often),
* crowd noise at documented rates: a vague place ("the kitchen" for the counter), a missing place,
  an object synonym ("mug" for the cup).

robocap_data.language.parser.parse_caption inverts the grammar with the same vocabulary (plus a few extra
inflections and verbs so that it also reads captions a model generates); it is the semantic scorer of captions.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Final

import numpy as np

from robocap_data.domain import ActionKind, GroundTruth
from robocap_data.language.parser import ParsedCaption
from robocap_data.language.tokens import normalize_caption
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY, VocabularyError
from robocap_msgs_py.config import ConfigError, fmt, setting, validate


class CaptionError(ValueError):
    """The grammar cannot produce what was asked (e.g. fewer distinct captions exist than requested)."""


# --------------------------------------------------------------------------------------------------- config


@dataclass(frozen=True)
class CaptionConfig:
    """How the simulated crowd writes captions. Rates are per-caption probabilities."""

    captions_per_episode: int = setting(20, "Distinct grammar captions per episode (paper: 20 per video)",
                                        range=(1, 200))
    vague_place_rate: float = setting(0.10, "Place named by a vague phrase ('the kitchen' for the kitchen counter)",
                                      range=(0.0, 1.0))
    missing_place_rate: float = setting(0.10, "Place left out ('Pick up the cup.'); never for go_to_see, whose only "
                                              "slot is the place", range=(0.0, 1.0))
    object_synonym_rate: float = setting(0.10, "Object named by a non-canonical catalog phrase ('mug' for the cup)",
                                         range=(0.0, 1.0))
    place_synonym_rate: float = setting(0.20, "Among precisely named places: a non-canonical catalog phrase "
                                              "('counter' for 'kitchen counter')", range=(0.0, 1.0))
    descriptive_rate: float = setting(0.35, "Past-tense description ('The robot picked up ...') instead of an "
                                            "imperative ('Pick up ...')", range=(0.0, 1.0))
    first_person_rate: float = setting(0.25, "Among descriptions: told by the robot itself ('I brought you ...')",
                                       range=(0.0, 1.0))
    polite_rate: float = setting(0.15, "Among imperatives: with 'please' (before or after)", range=(0.0, 1.0))

    def __post_init__(self) -> None:
        validate(self)
        if self.vague_place_rate + self.missing_place_rate > 1.0:
            raise ConfigError("missing_place_rate", f"vague_place_rate + missing_place_rate must be <= 1, got "
                                                    f"{fmt(self.vague_place_rate)} + {fmt(self.missing_place_rate)}")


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
    try:
        return DEFAULT_VOCABULARY.object_phrases(object_name)
    except VocabularyError as exc:
        raise CaptionError(f"object_name: {exc}") from None


def _place_entry(place: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    try:
        words = DEFAULT_VOCABULARY.place_words(place)
    except VocabularyError as exc:
        raise CaptionError(f"place: {exc}") from None
    return words.phrases, words.vague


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


# ------------------------------------------------------------------------------------ what the parser reads


def expected_parse(gt: GroundTruth, noise: frozenset[str]) -> ParsedCaption:
    """What :func:`parse_caption` must read from a grammar caption of ``gt`` carrying ``noise``."""
    return ParsedCaption(
        kind=ActionKind(gt.kind),
        object_name=None if gt.kind is ActionKind.GO_TO_SEE else gt.object_name,
        place=None if NOISE_MISSING_PLACE in noise else gt.place,
    )
