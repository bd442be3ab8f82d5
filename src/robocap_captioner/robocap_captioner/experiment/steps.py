"""The steps of the experiment that fold runs and deployment training share: fit and apply the frame encoder,
build the vocabulary and examples, train a variant, decode and score captions."""

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from robocap_captioner.experiment.config import ExperimentConfig
from robocap_captioner.heldout_references import heldout_reference_tokens
from robocap_captioner.metrics import bleu_scores, distinct_captions_ratio, distinct_n
from robocap_captioner.seq2seq import CaptionModel, Decoded, beam_search, greedy_decode
from robocap_captioner.training import CaptionExample, TrainHistory, expand_examples, train_caption_model
from robocap_captioner.vocabulary import WordVocabulary
from robocap_data.dataset import DatasetEpisode
from robocap_data.language.grading import grade_caption, grade_distribution, semantic_scores
from robocap_data.language.tokens import normalize_caption
from robocap_segmenter.frame_encoder import FitReport, FrameEncoder, fit_frame_encoder

Truth = tuple[str, str | None, str]
"""(kind, object_name | None, place) of one episode."""


@dataclass(frozen=True, eq=False)
class EncodedEpisode:
    """An episode through the frame encoder."""

    features: npt.NDArray[np.float32]
    """[T, 22] standardized frames (vanilla, implicit input)."""
    cluster_ids: npt.NDArray[np.int64]
    """[T] K-means classes."""
    tokens: npt.NDArray[np.int64]
    """[n] BPE tokens (explicit, hybrid input)."""

    def inputs(self, variant: str) -> npt.NDArray[Any]:
        """What the variant's encoder reads."""
        return self.tokens if variant in ("explicit", "hybrid") else self.features


def episode_arrays(ep: DatasetEpisode) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32],
                                                npt.NDArray[np.uint8]]:
    """(joints, twist, images) of an episode, as the segmenter takes them."""
    rec = ep.recording
    return rec.joints, rec.twist, rec.image


def truth_of(ep: DatasetEpisode) -> Truth:
    gt = ep.ground_truth
    return (gt.kind.value, gt.object_name, gt.place)


def fit_fold_encoder(train: Sequence[DatasetEpisode], config: ExperimentConfig, seed: int, k: int | None = None,
                     progress: bool = False) -> tuple[FrameEncoder, FitReport]:
    """Frame encoder fitted on the training episodes only (k: override of the configured k, e.g. the elbow's)."""
    chosen = config.encoder.kmeans.k if k is None else k
    if chosen is None:
        raise ValueError("k: the experiment chooses k by the elbow method; pass the chosen k (see elbow_k)")
    return fit_frame_encoder([episode_arrays(ep) for ep in train], config.cae_config(seed),
                             config.kmeans_config(seed, chosen), config.bpe_config(), seed=seed, progress=progress)


def encode_episodes(encoder: FrameEncoder, episodes: Sequence[DatasetEpisode]) -> list[EncodedEpisode]:
    """Features, cluster ids and tokens of each episode."""
    out: list[EncodedEpisode] = []
    for ep in episodes:
        feats = encoder.features(*episode_arrays(ep))
        ids = encoder.cluster_ids(feats)
        out.append(EncodedEpisode(feats, ids, np.asarray(encoder.tokens(ids), dtype=np.int64)))
    return out


def reference_tokens(ep: DatasetEpisode) -> list[list[str]]:
    """The episode's reference captions as normalized word tokens (empty ones dropped)."""
    refs = [normalize_caption(c) for c in ep.captions]
    return [r for r in refs if r]


def build_vocabulary(train: Sequence[DatasetEpisode]) -> WordVocabulary:
    """Word vocabulary of the training captions only."""
    return WordVocabulary.build([r for ep in train for r in reference_tokens(ep)])


def build_examples(encoded: Sequence[EncodedEpisode], episodes: Sequence[DatasetEpisode], variant: str,
                   vocab: WordVocabulary, max_caption_length: int) -> list[CaptionExample]:
    """One example per (action, reference caption); references longer than the decoder's limit are cut."""
    refs = [[r[:max_caption_length] for r in reference_tokens(ep)] for ep in episodes]
    return expand_examples([e.inputs(variant) for e in encoded], refs, vocab)


def train_variant(variant: str, train_encoded: Sequence[EncodedEpisode], train_eps: Sequence[DatasetEpisode],
                  val_encoded: Sequence[EncodedEpisode], val_eps: Sequence[DatasetEpisode], vocab: WordVocabulary,
                  encoder: FrameEncoder, config: ExperimentConfig, seed: int,
                  progress: bool = False) -> tuple[CaptionModel, TrainHistory]:
    """Train one variant with early stopping on the validation loss."""
    model_cfg = config.model_config(variant, vocab, encoder)
    train = build_examples(train_encoded, train_eps, variant, vocab, config.captioner.max_caption_length)
    val = build_examples(val_encoded, val_eps, variant, vocab, config.captioner.max_caption_length)
    return train_caption_model(train, val, model_cfg, config.train_config(seed), progress=progress)


def decode(model: CaptionModel, inputs: npt.NDArray[Any], vocab: WordVocabulary, beam_size: int,
           length_penalty: float) -> Decoded:
    """Beam search (greedy when beam_size is 1)."""
    if beam_size == 1:
        return greedy_decode(model, inputs, vocab)
    return beam_search(model, inputs, vocab, beam_size=beam_size, length_penalty=length_penalty)


def score_captions(hypotheses: Sequence[Sequence[str]], references: Sequence[Sequence[Sequence[str]]],
                   truths: Sequence[Truth]) -> tuple[dict[str, float], list[str]]:
    """All metrics (0-100) of generated captions (word tokens) and their a-e grades.

    Keys: paper_bleu{2,3,4}, corpus_bleu{2,3,4}, action_accuracy, object_accuracy, place_accuracy,
    fully_correct, parsed_rate, rejected_rate, grade_{a..e}, grade_a-c, distinct_captions, distinct_1, distinct_2,
    n, and heldout_paper_bleu{2,3,4} / heldout_corpus_bleu4: BLEU against the independent phrasing set of
    `heldout_references` instead of the grammar's references.
    """
    texts = [" ".join(h) for h in hypotheses]
    metrics: dict[str, float] = dict(bleu_scores(hypotheses, references))
    heldout = [heldout_reference_tokens(t) for t in truths]
    metrics.update({f"heldout_{k}": v for k, v in bleu_scores(hypotheses, heldout).items()
                    if k in ("paper_bleu2", "paper_bleu3", "paper_bleu4", "corpus_bleu4")})
    metrics.update(semantic_scores(texts, truths))
    grades = [grade_caption(t, truth) for t, truth in zip(texts, truths, strict=True)]
    metrics.update({f"grade_{g}": v for g, v in grade_distribution(grades).items()})
    metrics["distinct_captions"] = distinct_captions_ratio([list(h) for h in hypotheses])
    metrics["distinct_1"] = distinct_n([list(h) for h in hypotheses], 1)
    metrics["distinct_2"] = distinct_n([list(h) for h in hypotheses], 2)
    return metrics, grades


# ----------------------------------------------------------------------------------------------------------
# Results

