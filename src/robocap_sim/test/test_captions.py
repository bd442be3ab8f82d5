"""The caption grammar: distinct captions, slots, noise rates; the parser (robocap_data) inverts it."""

from collections import Counter

import numpy as np
import pytest

from robocap_data.domain import ActionKind, GroundTruth
from robocap_data.language.grading import grade_caption
from robocap_data.language.parser import ParsedCaption, parse_caption
from robocap_data.language.tokens import normalize_caption
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY
from robocap_msgs_py.config import from_dict, to_dict
from robocap_sim.captions import (
    NOISE_MISSING_PLACE,
    NOISE_OBJECT_SYNONYM,
    NOISE_VAGUE_PLACE,
    CaptionConfig,
    CaptionError,
    enumerate_captions,
    expected_parse,
    generate_captions,
    sample_captions,
)
from robocap_sim.catalog import OBJECTS, PLACES


def _gt(kind: ActionKind, obj: str | None = "cup", place: str = "table") -> GroundTruth:
    return GroundTruth(kind, None if kind is ActionKind.GO_TO_SEE else obj, place, 0.0, 10.0)


def _all_gts() -> list[GroundTruth]:
    out = []
    for kind in ActionKind:
        objects = [None] if kind is ActionKind.GO_TO_SEE else [o.name for o in OBJECTS]
        out += [GroundTruth(kind, o, p.name, 0.0, 1.0) for o in objects for p in PLACES]
    return out


def test_config_validation_names_field() -> None:
    with pytest.raises(ValueError, match="vague_place_rate"):
        CaptionConfig(vague_place_rate=1.5)
    with pytest.raises(ValueError, match="captions_per_episode"):
        CaptionConfig(captions_per_episode=0)
    with pytest.raises(ValueError, match="missing_place_rate"):
        CaptionConfig(vague_place_rate=0.6, missing_place_rate=0.6)
    assert from_dict(CaptionConfig, to_dict(CaptionConfig())) == CaptionConfig()


@pytest.mark.parametrize("kind", list(ActionKind))
def test_n_distinct_captions_with_right_slots(kind: ActionKind) -> None:
    gt = _gt(kind, "sauce_bottle", "kitchen_counter")
    caps = sample_captions(gt, CaptionConfig(), np.random.default_rng(3))
    texts = [c.text for c in caps]
    assert len(texts) == 20
    assert len({" ".join(normalize_caption(t)) for t in texts}) == 20
    for c in caps:
        assert c.text[0].isupper() and c.text.endswith(".")
        assert parse_caption(c.text) == expected_parse(gt, c.noise), c.text
    obj_phrases = DEFAULT_VOCABULARY.object_phrases("sauce_bottle")
    if kind is not ActionKind.GO_TO_SEE:
        assert all(any(p in t.lower() for p in obj_phrases) for t in texts)


def test_same_rng_same_captions_and_seeds_differ() -> None:
    gt = _gt(ActionKind.BRING)
    a = generate_captions(gt, CaptionConfig(), np.random.default_rng(7))
    b = generate_captions(gt, CaptionConfig(), np.random.default_rng(7))
    c = generate_captions(gt, CaptionConfig(), np.random.default_rng(8))
    assert a == b and a != c


def test_too_many_captions_raise() -> None:
    # No variety at all: one frame per mood... only a handful of derivations remain.
    cfg = CaptionConfig(captions_per_episode=200, vague_place_rate=0.0, missing_place_rate=0.0,
                        object_synonym_rate=0.0, place_synonym_rate=0.0, descriptive_rate=0.0, polite_rate=0.0)
    with pytest.raises(CaptionError, match="captions_per_episode: cannot produce 200 distinct"):
        generate_captions(_gt(ActionKind.DROP), cfg, np.random.default_rng(0))


def test_unknown_catalog_names_raise() -> None:
    with pytest.raises(CaptionError, match="object_name"):
        generate_captions(GroundTruth(ActionKind.BRING, "unicorn", "table", 0, 1), CaptionConfig(),
                          np.random.default_rng(0))
    with pytest.raises(CaptionError, match="place"):
        generate_captions(GroundTruth(ActionKind.GO_TO_SEE, None, "garage", 0, 1), CaptionConfig(),
                          np.random.default_rng(0))


def test_parse_inverts_every_caption_of_the_grammar() -> None:
    """Exhaustive: every derivation for every action x object x place parses back to its slots, breaks no strict
    rule and is graded right (b where the missing-place noise left the place out)."""
    total = 0
    for gt in _all_gts():
        for text in enumerate_captions(gt):
            parsed = parse_caption(text)
            total += 1
            assert parsed.problems == (), text  # no grammar caption breaks a strict rule of the scorer
            assert grade_caption(text, gt) == ("a" if parsed.place is not None else "b"), text
            assert parsed.kind is gt.kind, text
            assert parsed.object_name == gt.object_name, text
            assert parsed.place in (gt.place, None), text
            if parsed.place is None:  # only the missing-place noise leaves it out
                assert gt.kind is not ActionKind.GO_TO_SEE, text
                assert not any(p in text.lower() for p in DEFAULT_VOCABULARY.place_words(gt.place).phrases), text
    assert total > 50_000


def test_parse_inverts_samples_over_many_seeds() -> None:
    gts = _all_gts()
    for seed in range(60):
        gt = gts[seed * 7 % len(gts)]
        for c in sample_captions(gt, CaptionConfig(), np.random.default_rng(seed)):
            assert parse_caption(c.text) == expected_parse(gt, c.noise), c.text


def test_noise_rates_roughly_as_documented() -> None:
    cfg = CaptionConfig()
    rng = np.random.default_rng(11)
    counts: Counter[str] = Counter()
    n_obj = n_all = 0
    starts: Counter[str] = Counter()
    canonical_obj = 0
    gts = _all_gts()
    for i in range(150):
        gt = gts[i * 13 % len(gts)]
        for c in sample_captions(gt, cfg, rng):
            n_all += 1
            counts.update(c.noise)
            first = c.text.split()[0]
            starts[first if first in ("The", "It", "I") else "imperative"] += 1
            if gt.object_name is not None:
                n_obj += 1
                canonical_obj += DEFAULT_VOCABULARY.object_phrases(gt.object_name)[0] in c.text.lower() \
                    and NOISE_OBJECT_SYNONYM not in c.noise
    assert abs(counts[NOISE_VAGUE_PLACE] / n_all - cfg.vague_place_rate) < 0.03
    # missing place and object synonyms do not apply to go_to_see (no object, place is its only slot)
    assert abs(counts[NOISE_MISSING_PLACE] / n_obj - cfg.missing_place_rate) < 0.03
    assert abs(counts[NOISE_OBJECT_SYNONYM] / n_obj - cfg.object_synonym_rate) < 0.03
    assert canonical_obj / n_obj > 0.8  # the first catalog phrase most often
    descriptive = (starts["The"] + starts["It"] + starts["I"]) / n_all
    assert 0.2 < descriptive < 0.55
    assert starts["imperative"] > starts["The"] > starts["I"] > 0


def test_zero_noise_config_has_no_noise() -> None:
    cfg = CaptionConfig(vague_place_rate=0, missing_place_rate=0, object_synonym_rate=0)
    for c in sample_captions(_gt(ActionKind.PICK_UP), cfg, np.random.default_rng(0)):
        assert not c.noise
        assert parse_caption(c.text) == ParsedCaption(ActionKind.PICK_UP, "cup", "table")


def test_verb_synonyms_all_used() -> None:
    seen: set[str] = set()
    for seed in range(10):
        for kind in ActionKind:
            for t in generate_captions(_gt(kind), CaptionConfig(), np.random.default_rng(seed)):
                seen.update(normalize_caption(t))
    for verb in ("bring", "get", "fetch", "pick", "grab", "take", "drop", "let", "fall", "put", "place", "set",
                 "see", "look", "check", "brought", "picked", "dropped", "placed", "looked"):
        assert verb in seen, verb


def test_the_vocabulary_names_exactly_the_simulated_objects_and_places() -> None:
    assert sorted(DEFAULT_VOCABULARY.objects) == sorted(o.name for o in OBJECTS)
    assert sorted(DEFAULT_VOCABULARY.places) == sorted(p.name for p in PLACES)
