"""Caption metrics, all on a 0-100 scale: BLEU (paper protocol and corpus), semantic slot accuracy, the
paper's a-e human scale reproduced automatically, and diversity.

Tokens: every function takes captions already split into lowercase word tokens (use
`robocap_sim.captions.normalize_caption`), except the semantic and grade functions, which take the caption
text because they parse it with `robocap_sim.captions.parse_caption`.
"""

import re
import warnings
from collections.abc import Callable, Sequence
from enum import Enum
from typing import Any, Final, Protocol

from nltk.translate.bleu_score import SmoothingFunction, sentence_bleu
from sacrebleu.metrics import BLEU

GRADES: Final[tuple[str, ...]] = ("a", "b", "c", "d", "e")
NO_OBJECT_KINDS: Final[frozenset[str]] = frozenset({"go_to_see"})
"""Action kinds whose ground truth has no object (the object slot is ignored)."""

_SMOOTHING: Final = SmoothingFunction(epsilon=0.1).method1


# ----------------------------------------------------------------------------------------------------------
# BLEU


def _check_bleu_args(
    hypotheses: Sequence[Sequence[str]], references: Sequence[Sequence[Sequence[str]]], n: int
) -> None:
    if not isinstance(n, int) or isinstance(n, bool) or not 1 <= n <= 9:
        raise ValueError(f"n: must be an integer in [1, 9], got {n!r}")
    if len(hypotheses) != len(references):
        raise ValueError(f"references: {len(references)} reference lists for {len(hypotheses)} hypotheses")
    if not hypotheses:
        raise ValueError("hypotheses: empty")
    for i, hyp in enumerate(hypotheses):
        if isinstance(hyp, str):
            raise ValueError(f"hypotheses[{i}]: expected a list of word tokens, got a string")
        refs = references[i]
        if isinstance(refs, str) or len(refs) == 0:
            raise ValueError(f"references[{i}]: expected a non-empty list of token lists")
        for j, ref in enumerate(refs):
            if isinstance(ref, str) or len(ref) == 0:
                raise ValueError(f"references[{i}][{j}]: expected a non-empty list of word tokens")


def sentence_bleu_single(hypothesis: Sequence[str], reference: Sequence[str], n: int) -> float:
    """BLEU-n (0-100) of one hypothesis against ONE reference, with uniform weights 1/n.

    nltk's `sentence_bleu` with Chen & Cherry (2014) smoothing method 1: an n-gram order with no match gets
    precision 0.1 / (number of hypothesis n-grams) instead of 0. No unigram match (or an empty hypothesis)
    gives 0. Brevity penalty exp(1 - r/c) when the hypothesis is shorter than the reference.
    """
    if len(hypothesis) == 0:
        return 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        score = sentence_bleu(
            [list(reference)], list(hypothesis), weights=tuple([1.0 / n] * n), smoothing_function=_SMOOTHING
        )
    return 100.0 * float(score)  # type: ignore[arg-type]


def paper_bleu(
    hypotheses: Sequence[Sequence[str]], references: Sequence[Sequence[Sequence[str]]], n: int
) -> float:
    """The paper's BLEU-n protocol (section 4.2), 0-100.

    For each generated caption, BLEU-n is computed against each of its references separately
    (`sentence_bleu_single`), the best reference is kept, and the best scores are averaged over captions.
    """
    _check_bleu_args(hypotheses, references, n)
    best = [
        max(sentence_bleu_single(hyp, ref, n) for ref in refs)
        for hyp, refs in zip(hypotheses, references, strict=True)
    ]
    return sum(best) / len(best)


def corpus_bleu(
    hypotheses: Sequence[Sequence[str]], references: Sequence[Sequence[Sequence[str]]], n: int
) -> float:
    """Standard multi-reference corpus BLEU-n (Papineni et al. 2002) computed by sacrebleu, 0-100.

    Tokens are joined with single spaces and sacrebleu runs with tokenize="none" (it splits on whitespace
    again, so the n-grams are exactly our word tokens), lowercase=False, smooth_method="exp" (sacrebleu's
    default), max_ngram_order=n, effective_order=False. n-gram counts are clipped by the maximum count over
    the references and summed over the corpus; the brevity penalty uses the closest reference length (ties:
    the shorter). Captions may have different numbers of references.
    """
    _check_bleu_args(hypotheses, references, n)
    for i, hyp in enumerate(hypotheses):
        for tok in hyp:
            if not tok or any(c.isspace() for c in tok):
                raise ValueError(f"hypotheses[{i}]: token {tok!r} is empty or contains whitespace")
    hyp_lines = [" ".join(h) for h in hypotheses]
    most = max(len(r) for r in references)
    # sacrebleu wants reference *streams*: stream k holds the k-th reference of every caption (None = absent).
    streams: list[list[str | None]] = [
        [" ".join(refs[k]) if k < len(refs) else None for refs in references] for k in range(most)
    ]
    metric = BLEU(tokenize="none", lowercase=False, smooth_method="exp", max_ngram_order=n, effective_order=False)
    return float(metric.corpus_score(hyp_lines, streams).score)  # type: ignore[arg-type]


def bleu_scores(
    hypotheses: Sequence[Sequence[str]],
    references: Sequence[Sequence[Sequence[str]]],
    orders: Sequence[int] = (2, 3, 4),
) -> dict[str, float]:
    """Both BLEU flavours for each order: keys 'paper_bleu2', 'corpus_bleu2', ... (0-100)."""
    out: dict[str, float] = {}
    for n in orders:
        out[f"paper_bleu{n}"] = paper_bleu(hypotheses, references, n)
        out[f"corpus_bleu{n}"] = corpus_bleu(hypotheses, references, n)
    return out


# ----------------------------------------------------------------------------------------------------------
# Semantic slots


class ParsedLike(Protocol):
    """Shape of `robocap_sim.captions.ParsedCaption` (read-only slots; enums are read by their value)."""

    @property
    def kind(self) -> Any: ...

    @property
    def object_name(self) -> Any: ...

    @property
    def place(self) -> Any: ...


CaptionParser = Callable[[str], ParsedLike | None]
Slots = tuple[str | None, str | None, str | None]


def _slot(value: object) -> str | None:
    if value is None:
        return None
    if isinstance(value, Enum):
        return str(value.value)
    return str(value)


def _default_parser() -> CaptionParser:
    from robocap_sim.captions import parse_caption  # type: ignore[import-not-found,unused-ignore]

    return parse_caption  # type: ignore[no-any-return,unused-ignore]


def _parse(parse: CaptionParser, text: str) -> Slots:
    """(kind, object_name, place) read from a caption; all None when no action is recognised.

    `parse` returning None, a result whose kind is None, or raising ValueError all mean "not parsed".
    """
    try:
        parsed = parse(text)
    except ValueError:
        return (None, None, None)
    if parsed is None or parsed.kind is None:
        return (None, None, None)
    return (_slot(parsed.kind), _slot(parsed.object_name), _slot(parsed.place))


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
    return k, (None if k in NO_OBJECT_KINDS else o), p


def semantic_scores(
    generated: Sequence[str], truth: Sequence[Any], parse: CaptionParser | None = None
) -> dict[str, float]:
    """Slot accuracies (0-100) of generated captions against ground truth (kind, object_name | None, place).

    Keys: action_accuracy, object_accuracy (over captions whose truth has an object, i.e. not go_to_see),
    place_accuracy, fully_correct (action, place and, where the truth has one, object all right),
    parsed_rate (an action was recognised), and the counts n and n_with_object.
    `parse` defaults to `robocap_sim.captions.parse_caption`.
    """
    if len(generated) != len(truth):
        raise ValueError(f"truth: {len(truth)} entries for {len(generated)} captions")
    if not generated:
        raise ValueError("generated: empty")
    parser = parse if parse is not None else _default_parser()
    action = obj_right = place_right = full = parsed = with_object = 0
    for i, (text, t) in enumerate(zip(generated, truth, strict=True)):
        kind, obj, place = _truth_slots(t, f"truth[{i}]")
        g_kind, g_obj, g_place = _parse(parser, text)
        parsed += g_kind is not None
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
        "n": float(n),
        "n_with_object": float(with_object),
    }


# ----------------------------------------------------------------------------------------------------------
# The paper's a-e scale


_TOKEN = re.compile(r"[a-z0-9_']+")


def caption_tokens(text: str) -> list[str]:
    """Lowercase word tokens of a caption, punctuation dropped (used for the degeneracy check)."""
    return _TOKEN.findall(text.lower())


def is_degenerate(tokens: Sequence[str]) -> bool:
    """True for repetition no fluent caption has: a word twice in a row ("the the") or a pair of words
    repeated immediately ("the cup the cup")."""
    for i in range(len(tokens) - 1):
        if tokens[i] == tokens[i + 1]:
            return True
    return any(tokens[i : i + 2] == tokens[i + 2 : i + 4] for i in range(len(tokens) - 3))


def grade_caption(generated: str, truth: Any, parse: CaptionParser | None = None) -> str:
    """Automatic stand-in for the paper's human a-e grade (section 4.3) of one caption.

    - e: broken - empty, degenerate repetition (`is_degenerate`), or no recognisable action (parse fails);
    - d: fluent (parses as a caption with an action verb) but the action is wrong;
    - c: action right, but the target is wrong or missing: the object (actions with an object) or, for
      go_to_see whose target is the place looked at, the place;
    - b: action and object right, place wrong or missing;
    - a: action, object (where the truth has one) and place all right.

    `truth` is (kind, object_name | None, place) or an object with those attributes (GroundTruth).
    """
    kind, obj, place = _truth_slots(truth, "truth")
    tokens = caption_tokens(generated)
    if not tokens or is_degenerate(tokens):
        return "e"
    g_kind, g_obj, g_place = _parse(parse if parse is not None else _default_parser(), generated)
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


# ----------------------------------------------------------------------------------------------------------
# Diversity


def _as_tokens(caption: Sequence[str] | str) -> tuple[str, ...]:
    return tuple(caption.split()) if isinstance(caption, str) else tuple(caption)


def distinct_captions_ratio(captions: Sequence[Sequence[str] | str]) -> float:
    """Percentage (0-100) of distinct captions among the generated ones (100 = all different)."""
    if not captions:
        raise ValueError("captions: empty")
    return 100.0 * len({_as_tokens(c) for c in captions}) / len(captions)


def distinct_n(hypotheses: Sequence[Sequence[str] | str], n: int) -> float:
    """distinct-n (Li et al. 2016), 0-100: distinct n-grams / all n-grams over the generated captions
    (0 when there are no n-grams)."""
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ValueError(f"n: must be an integer >= 1, got {n!r}")
    grams: list[tuple[str, ...]] = []
    for caption in hypotheses:
        toks = _as_tokens(caption)
        grams.extend(toks[i : i + n] for i in range(len(toks) - n + 1))
    return 100.0 * len(set(grams)) / len(grams) if grams else 0.0
