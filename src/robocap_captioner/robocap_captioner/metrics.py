"""Caption metrics on a 0-100 scale: BLEU (paper protocol and corpus) and diversity.

Tokens: every function takes captions already split into word tokens (robocap_data.language.tokens). What a caption
says (slot accuracy, the paper's a-e scale) is robocap_data.language.grading.
"""

import warnings
from collections.abc import Sequence
from typing import Final

from nltk.translate.bleu_score import SmoothingFunction, sentence_bleu
from sacrebleu.metrics import BLEU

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
