"""The experiment's configuration: the component configs composed, with the experiment's own values set here.

    ExperimentConfig
      variants, seed
      folds      FoldConfig          n_folds, fold_seed                    (robocap_captioner.cross_validation)
      encoder    EncoderConfig       cae: CAEConfig, kmeans: KMeansConfig, bpe: BPEConfig
                                                                          (robocap_segmenter.frame_encoder)
      captioner  ArchitectureConfig  hidden_size, num_layers, dropout, ... (robocap_captioner.seq2seq)
      train      TrainConfig         batch_size, learning_rate, ...        (robocap_captioner.training)
      decode     DecodeConfig        beam_size, length_penalty             (robocap_captioner.seq2seq)

Each field is declared once, in its component's config (help, range, default). Where the experiment differs from
a component's default, the group's factory below says so, in this one place: the CAE trains for 8 epochs on at
most 1500 images per fold (CAEConfig: 20 and 10000) and batches hold whole actions (TrainConfig: plain
minibatches), for the 20-minute, 2-core budget of the full 4-variant 10-fold run; the shipped bundle was trained
with these values.

Bundles and reports written before this layout store the experiment config flat (`cae_epochs`, `embedding_dim`,
...): `read_experiment_config` reads both layouts (FLAT_EXPERIMENT moves the old keys to their paths).
"""

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import Any

from robocap_captioner.cross_validation import FoldConfig
from robocap_captioner.seq2seq import VARIANTS, ArchitectureConfig, DecodeConfig, Seq2SeqConfig
from robocap_captioner.training import TrainConfig
from robocap_captioner.vocabulary import WordVocabulary
from robocap_msgs_py.config import ConfigError, Migration, from_dict, group, moved, setting, validate
from robocap_segmenter.bpe import BPEConfig
from robocap_segmenter.cae import CAEConfig
from robocap_segmenter.frame_encoder import EncoderConfig, FrameEncoder
from robocap_segmenter.quantizer import KMeansConfig


def _experiment_encoder() -> EncoderConfig:
    """The frame encoder of the experiment: a CAE of 8 epochs on at most 1500 images per fold (our speed
    setting); K-means and BPE as their defaults (the paper's k = 150 and 200 merges)."""
    return EncoderConfig(cae=CAEConfig(epochs=8, max_train_images=1500))


def _experiment_training() -> TrainConfig:
    """Seq2seq training of the experiment: the paper's optimiser settings, batches of whole actions (3 actions x
    20 references ~ 64) sharing one encoder pass per action (our speed setting)."""
    return TrainConfig(group_references=True)


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that decides a fold's result. Paper values where the paper gives them (section 4.1:
    one-layer LSTM of 160 units, batch 64, dropout 0.5, Adam 0.001, weight decay 1e-6, epochs chosen on the
    validation set; section 3.1: k = 150 by the elbow method, BPE vocabulary 200; 10 folds of 40/5/5).
    The rest is ours (see the module docstring)."""

    variants: tuple[str, ...] = setting(VARIANTS, "Seq2seq variants to train", choices=VARIANTS, cli=False)
    seed: int = setting(0, "Base seed: fold f fits its frame encoder and trains its captioners with seed + f",
                        range=(0, 2**32 - 1 - 1000))
    folds: FoldConfig = group(FoldConfig, "Cross-validation folds", flatten=True)
    encoder: EncoderConfig = group(_experiment_encoder, "Frame encoder, fitted per fold on its training episodes",
                                   flatten=True)
    captioner: ArchitectureConfig = group(ArchitectureConfig, "Seq2seq architecture", flatten=True)
    train: TrainConfig = group(_experiment_training, "Seq2seq training", flatten=True)
    decode: DecodeConfig = group(DecodeConfig, "Caption decoding (beam search)", flatten=True)

    def __post_init__(self) -> None:
        validate(self)
        if not self.variants:
            raise ConfigError("variants", f"must name at least one of {list(VARIANTS)}")
        if len(set(self.variants)) != len(self.variants):
            raise ConfigError("variants", f"duplicates in {list(self.variants)}")

    # Component configs with a fold's seed -------------------------------------------------------------

    def cae_config(self, seed: int) -> CAEConfig:
        return replace(self.encoder.cae, seed=seed)

    def kmeans_config(self, seed: int, k: int | None = None) -> KMeansConfig:
        """K-means with `seed`, and `k` instead of the configured one when given (e.g. the elbow's choice)."""
        return replace(self.encoder.kmeans, seed=seed, k=self.encoder.kmeans.k if k is None else k)

    def bpe_config(self) -> BPEConfig:
        return self.encoder.bpe

    def train_config(self, seed: int) -> TrainConfig:
        return replace(self.train, seed=seed)

    def model_config(self, variant: str, vocab: WordVocabulary, encoder: FrameEncoder) -> Seq2SeqConfig:
        return Seq2SeqConfig.of(self.captioner, variant=variant, word_vocab_size=len(vocab),
                                token_vocab_size=encoder.vocab_size if variant in ("explicit", "hybrid") else 0,
                                input_dim=encoder.frame_dim)


FLAT_EXPERIMENT: Migration = moved({
    "n_folds": "folds.n_folds", "fold_seed": "folds.fold_seed",
    "k": "encoder.kmeans.k", "elbow_k_range": "encoder.kmeans.k_range", "kmeans_n_init": "encoder.kmeans.n_init",
    "bpe_merges": "encoder.bpe.num_merges", "bpe_min_frequency": "encoder.bpe.min_frequency",
    "cae_epochs": "encoder.cae.epochs", "cae_max_train_images": "encoder.cae.max_train_images",
    "cae_histogram_weight": "encoder.cae.histogram_weight",
    "hidden_size": "captioner.hidden_size",
    "embedding_dim": ["captioner.word_embedding_dim", "captioner.token_embedding_dim"],
    "dropout": "captioner.dropout", "max_caption_length": "captioner.max_caption_length",
    "batch_size": "train.batch_size", "learning_rate": "train.learning_rate", "weight_decay": "train.weight_decay",
    "max_epochs": "train.max_epochs", "patience": "train.patience", "grad_clip_norm": "train.grad_clip_norm",
    "group_references": "train.group_references",
    "beam_size": "decode.beam_size", "length_penalty": "decode.length_penalty",
})
"""The flat ExperimentConfig dict of bundles' `provenance.experiment_config` and reports' `results.json` written
before the composed layout, moved to the composed layout (a dict already in that layout passes unchanged)."""


def read_experiment_config(data: Mapping[str, Any]) -> ExperimentConfig:
    """An ExperimentConfig from its dict, in the composed layout (`to_dict`) or the old flat one; ConfigError
    naming the field otherwise."""
    return from_dict(ExperimentConfig, data, migrations=[FLAT_EXPERIMENT])


def with_k(config: ExperimentConfig, k: int) -> ExperimentConfig:
    """The config with k fixed (e.g. to the elbow's choice)."""
    return replace(config, encoder=replace(config.encoder, kmeans=replace(config.encoder.kmeans, k=k)))
