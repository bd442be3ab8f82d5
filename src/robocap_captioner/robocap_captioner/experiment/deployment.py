"""One model for deployment (train.py) and scoring a bundle (evaluate.py): a stratified train/validation split,
the frame encoder and one variant trained on it, and captions of a set of episodes with their scores."""

import time
from collections.abc import Sequence
from dataclasses import dataclass

from robocap_captioner.cross_validation import stratified_folds
from robocap_captioner.experiment.config import ExperimentConfig
from robocap_captioner.experiment.records import CaptionedSet
from robocap_captioner.experiment.steps import (
    build_vocabulary,
    decode,
    encode_episodes,
    episode_arrays,
    fit_fold_encoder,
    reference_tokens,
    score_captions,
    train_variant,
    truth_of,
)
from robocap_captioner.seq2seq import CaptionModel
from robocap_captioner.slot_classifier import SlotModel
from robocap_captioner.training import TrainHistory
from robocap_captioner.vocabulary import WordVocabulary
from robocap_data.dataset import Dataset, DatasetEpisode
from robocap_segmenter.frame_encoder import FitReport, FrameEncoder


def train_validation_split(dataset: Dataset, n_groups: int = 10, seed: int = 0,
                           group: int = 0) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(train, validation) episode indices: the stratified group `group` of `n_groups` validates (early
    stopping), all other episodes train (45/5 with the paper's 50 episodes)."""
    if isinstance(group, bool) or not isinstance(group, int) or not 0 <= group < n_groups:
        raise ValueError(f"group: must be an integer in [0, {n_groups - 1}], got {group!r}")
    folds = stratified_folds([ep.ground_truth.kind.value for ep in dataset.episodes], n_groups, seed)
    val = folds[group].test
    train = tuple(i for i in range(len(dataset.episodes)) if i not in set(val))
    return train, tuple(val)


@dataclass(frozen=True, eq=False)
class TrainedModel:
    """A captioner trained for deployment, with what went into it."""

    variant: str
    model: CaptionModel
    vocab: WordVocabulary
    history: TrainHistory
    seconds: float


@dataclass(frozen=True, eq=False)
class TrainedEncoder:
    """A frame encoder fitted for deployment, with its fit report."""

    encoder: FrameEncoder
    report: FitReport
    seconds: float


def fit_deployment_encoder(dataset: Dataset, train_ids: Sequence[int], config: ExperimentConfig,
                           progress: bool = False) -> TrainedEncoder:
    """Frame encoder on the training episodes of a train/validation split, seed `config.seed`."""
    if config.encoder.kmeans.k is None:
        raise ValueError("k: fix k for a deployment model (the elbow choice of the evaluation, or 150)")
    start = time.perf_counter()
    encoder, report = fit_fold_encoder([dataset.episodes[i] for i in train_ids], config, config.seed,
                                       progress=progress)
    return TrainedEncoder(encoder, report, time.perf_counter() - start)


def train_deployment_model(dataset: Dataset, train_ids: Sequence[int], val_ids: Sequence[int],
                           encoder: FrameEncoder, variant: str, config: ExperimentConfig,
                           progress: bool = False) -> TrainedModel:
    """One variant trained on `train_ids` with early stopping on `val_ids`, seed `config.seed`."""
    start = time.perf_counter()
    train_eps = [dataset.episodes[i] for i in train_ids]
    val_eps = [dataset.episodes[i] for i in val_ids]
    vocab = build_vocabulary(train_eps)
    model, history = train_variant(variant, encode_episodes(encoder, train_eps), train_eps,
                                   encode_episodes(encoder, val_eps), val_eps, vocab, encoder, config,
                                   config.seed, progress=progress)
    return TrainedModel(variant, model, vocab, history, time.perf_counter() - start)



def caption_and_score(model: CaptionModel | SlotModel, vocab: WordVocabulary, encoder: FrameEncoder,
                      episodes: Sequence[DatasetEpisode], beam_size: int = 5,
                      length_penalty: float = 1.0) -> CaptionedSet:
    """Caption each episode (whole action, offline) with a model (seq2seq, or a frame-reading slot classifier)
    and its frame encoder, and score them."""
    if not episodes:
        raise ValueError("episodes: empty")
    if isinstance(model, SlotModel):
        words = [model.caption_frames(encoder.features(*episode_arrays(ep))).split() for ep in episodes]
    else:
        variant = model.config.variant
        words = [decode(model, e.inputs(variant), vocab, beam_size, length_penalty).words
                 for e in encode_episodes(encoder, episodes)]
    truths = tuple(truth_of(ep) for ep in episodes)
    metrics, grades = score_captions(words, [reference_tokens(ep) for ep in episodes], truths)
    return CaptionedSet(tuple(ep.index for ep in episodes), truths, tuple(" ".join(w) for w in words),
                        tuple(grades), metrics)

