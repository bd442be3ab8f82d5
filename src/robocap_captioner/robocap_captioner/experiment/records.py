"""What the experiment produces, as JSON-able records: a fold's results per variant, the elbow curve, the pooled
captions of all folds and a captioned set of episodes."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final

from robocap_captioner.experiment.steps import Truth

RESULT_FORMAT: Final[str] = "robocap-fold-result/1"


@dataclass(frozen=True)
class ElbowResult:
    """K-means inertia per k on one fold's training frames, and the kneedle choice."""

    fold: int
    ks: tuple[int, ...]
    inertias: tuple[float, ...]
    chosen_k: int
    seconds: float

    def to_dict(self) -> dict[str, Any]:
        return {"fold": self.fold, "ks": list(self.ks), "inertias": list(self.inertias),
                "chosen_k": self.chosen_k, "seconds": self.seconds}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> ElbowResult:
        return ElbowResult(int(d["fold"]), tuple(int(k) for k in d["ks"]), tuple(float(v) for v in d["inertias"]),
                           int(d["chosen_k"]), float(d["seconds"]))


@dataclass(frozen=True)
class VariantResult:
    """One variant on one fold's test episodes (lists are in the order of `FoldResult.test`)."""

    variant: str
    captions: tuple[str, ...]
    grades: tuple[str, ...]
    metrics: dict[str, float]
    history: dict[str, Any]
    """`TrainHistory.to_dict()`."""
    attention: tuple[list[list[float]] | None, ...]
    """[out_len][in_len] attention weights per test episode (None without attention)."""
    train_seconds: float
    decode_seconds: float
    num_parameters: int

    def to_dict(self) -> dict[str, Any]:
        return {"variant": self.variant, "captions": list(self.captions), "grades": list(self.grades),
                "metrics": _json_floats(self.metrics), "history": self.history, "attention": list(self.attention),
                "train_seconds": self.train_seconds, "decode_seconds": self.decode_seconds,
                "num_parameters": self.num_parameters}

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> VariantResult:
        return VariantResult(
            variant=str(d["variant"]), captions=tuple(d["captions"]), grades=tuple(d["grades"]),
            metrics={k: (math.nan if v is None else float(v)) for k, v in d["metrics"].items()},
            history=dict(d["history"]), attention=tuple(d["attention"]), train_seconds=float(d["train_seconds"]),
            decode_seconds=float(d["decode_seconds"]), num_parameters=int(d["num_parameters"]))


@dataclass(frozen=True)
class FoldResult:
    """Everything one fold produced; JSON-able via `to_dict` (NaN -> null)."""

    fold: int
    train: tuple[int, ...]
    validation: tuple[int, ...]
    test: tuple[int, ...]
    truths: tuple[Truth, ...]
    """Ground truth of each test episode."""
    seed: int
    k: int
    num_merges: int
    token_vocab_size: int
    word_vocab_size: int
    mean_frames_per_episode: float
    mean_tokens_per_episode: float
    cae_losses: tuple[float, ...]
    segmentation: tuple[dict[str, list[int]], ...]
    """Per test episode: cluster_ids [T], tokens, token_lengths (frames per token)."""
    variants: dict[str, VariantResult]
    segmenter_seconds: float
    total_seconds: float
    elbow: ElbowResult | None = None
    slot_variants: dict[str, VariantResult] = field(default_factory=dict)
    """The non-neural rows on this fold (spec -> result; no history, attention or parameters)."""

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": RESULT_FORMAT, "fold": self.fold, "train": list(self.train),
            "validation": list(self.validation), "test": list(self.test), "truths": [list(t) for t in self.truths],
            "seed": self.seed, "k": self.k, "num_merges": self.num_merges, "token_vocab_size": self.token_vocab_size,
            "word_vocab_size": self.word_vocab_size, "mean_frames_per_episode": self.mean_frames_per_episode,
            "mean_tokens_per_episode": self.mean_tokens_per_episode, "cae_losses": list(self.cae_losses),
            "segmentation": list(self.segmentation),
            "variants": {v: r.to_dict() for v, r in self.variants.items()},
            "segmenter_seconds": self.segmenter_seconds, "total_seconds": self.total_seconds,
            "elbow": None if self.elbow is None else self.elbow.to_dict(),
            "slot_variants": {v: r.to_dict() for v, r in self.slot_variants.items()},
        }

    @staticmethod
    def from_dict(d: Mapping[str, Any]) -> FoldResult:
        if d.get("format") != RESULT_FORMAT:
            raise ValueError(f"format: expected {RESULT_FORMAT!r}, got {d.get('format')!r}")
        return FoldResult(
            fold=int(d["fold"]), train=tuple(d["train"]), validation=tuple(d["validation"]), test=tuple(d["test"]),
            truths=tuple((str(t[0]), None if t[1] is None else str(t[1]), str(t[2])) for t in d["truths"]),
            seed=int(d["seed"]), k=int(d["k"]), num_merges=int(d["num_merges"]),
            token_vocab_size=int(d["token_vocab_size"]), word_vocab_size=int(d["word_vocab_size"]),
            mean_frames_per_episode=float(d["mean_frames_per_episode"]),
            mean_tokens_per_episode=float(d["mean_tokens_per_episode"]),
            cae_losses=tuple(float(v) for v in d["cae_losses"]), segmentation=tuple(d["segmentation"]),
            variants={v: VariantResult.from_dict(r) for v, r in d["variants"].items()},
            segmenter_seconds=float(d["segmenter_seconds"]), total_seconds=float(d["total_seconds"]),
            elbow=None if d.get("elbow") is None else ElbowResult.from_dict(d["elbow"]),
            slot_variants={v: VariantResult.from_dict(r) for v, r in d.get("slot_variants", {}).items()})


def _json_floats(metrics: Mapping[str, float]) -> dict[str, float | None]:
    return {k: (float(v) if math.isfinite(float(v)) else None) for k, v in metrics.items()}


# ----------------------------------------------------------------------------------------------------------
# Elbow and fold


@dataclass(frozen=True)
class PooledResult:
    """A variant's test captions over all folds (each episode tested once) and their metrics."""

    variant: str
    episodes: tuple[int, ...]
    captions: tuple[str, ...]
    grades: tuple[str, ...]
    metrics: dict[str, float]
    """Metrics of all pooled captions at once (corpus BLEU over the whole pool)."""
    fold_metrics: tuple[dict[str, float], ...] = field(default_factory=tuple)



@dataclass(frozen=True)
class CaptionedSet:
    """Captions of a set of episodes by one model, and their scores."""

    episodes: tuple[int, ...]
    truths: tuple[Truth, ...]
    captions: tuple[str, ...]
    grades: tuple[str, ...]
    metrics: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        return {"episodes": list(self.episodes), "truths": [list(t) for t in self.truths],
                "captions": list(self.captions), "grades": list(self.grades), "metrics": _json_floats(self.metrics)}

