"""One cross-validation fold of the paper's experiment (sections 3 and 4), as a pure function.

    run_fold(dataset, fold, config) -> FoldResult

For one fold (40/5/5 episodes, `cross_validation.stratified_folds`):

1. fit the frame encoder on the TRAIN episodes only: the CAE on a seeded subsample of the training images,
   the standardizer, K-means (k fixed per fold, see `ExperimentConfig.k`) and BPE on the training frames;
2. encode every episode of the fold with it (standardized 22-d frames, cluster ids, BPE tokens);
3. build the word vocabulary from the training captions and one example per (action, reference caption)
   (20 references per action -> 800 training pairs);
4. train each variant (vanilla / explicit / implicit / hybrid) with early stopping on the validation loss;
5. caption the test episodes (beam search) and score them: the paper's best-reference BLEU, sacrebleu
   multi-reference corpus BLEU, semantic slot accuracy, the automatic a-e grade, diversity.

Seeds: fold f uses segmenter seed `seed + f` and the same trainer seed `seed + f` for every variant, so a
FoldResult is a deterministic function of (dataset, fold, config) on a given machine and torch thread count.
No ROS here; `evaluate.py` runs the folds in parallel and `report.py` writes the report.
"""

from __future__ import annotations

import itertools
import math
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Final

import numpy as np
import numpy.typing as npt
from sklearn.exceptions import ConvergenceWarning

from robocap_captioner.cross_validation import Fold, stratified_folds
from robocap_captioner.metrics import bleu_scores, distinct_captions_ratio, distinct_n
from robocap_captioner.seq2seq import VARIANTS, CaptionModel, Decoded, Seq2SeqConfig, beam_search, greedy_decode
from robocap_captioner.training import CaptionExample, TrainConfig, TrainHistory, expand_examples, train_caption_model
from robocap_captioner.vocabulary import WordVocabulary
from robocap_data.dataset import Dataset, DatasetEpisode
from robocap_data.language.grading import grade_caption, grade_distribution, semantic_scores
from robocap_data.language.tokens import normalize_caption
from robocap_segmenter.bpe import BPEConfig
from robocap_segmenter.cae import CAEConfig
from robocap_segmenter.frame_encoder import FitReport, FrameEncoder, fit_frame_encoder
from robocap_segmenter.quantizer import DEFAULT_K_RANGE, KMeansConfig, choose_k_by_elbow, elbow_curve

RESULT_FORMAT: Final[str] = "robocap-fold-result/1"
Truth = tuple[str, str | None, str]
"""(kind, object_name | None, place) of one episode."""


def _check_int(name: str, value: object, low: int, high: int) -> None:
    if not isinstance(value, int) or isinstance(value, bool) or not low <= value <= high:
        raise ValueError(f"{name}: must be an integer in [{low}, {high}], got {value!r}")


def _check_float(name: str, value: object, low: float, high: float) -> None:
    ok = isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(float(value))
    if not ok or not low <= float(value) <= high:  # type: ignore[arg-type]
        raise ValueError(f"{name}: must be a number in [{low}, {high}], got {value!r}")


@dataclass(frozen=True)
class ExperimentConfig:
    """Everything that decides a fold's result. Paper values where the paper gives them (section 4.1:
    one-layer LSTM of 160 units, batch 64, dropout 0.5, Adam 0.001, weight decay 1e-6, epochs chosen on the
    validation set; section 3.1: k = 150 by the elbow method, BPE vocabulary 200; 10 folds of 40/5/5).

    The rest is ours and chosen for the 20-minute, 2-core budget of the full 4-variant 10-fold run
    (timings in the evaluation report): the CAE trains per fold on a subsample of that fold's
    training images for few epochs, and batches hold whole actions (`group_references`).
    """

    variants: tuple[str, ...] = VARIANTS
    n_folds: int = 10
    fold_seed: int = 0
    """Seed of the stratified fold assignment (`stratified_folds`)."""
    seed: int = 0
    """Base seed: fold f fits its segmenter and trains its captioners with seed + f."""
    # Segmenter (robocap_segmenter).
    k: int | None = 150
    """K-means classes per fold (paper: 150, found by the elbow method). None: choose k by the elbow method
    on fold 0's training frames once (`elbow_k`) and use it for every fold."""
    elbow_k_range: tuple[int, ...] = DEFAULT_K_RANGE
    kmeans_n_init: int = 4
    bpe_merges: int = 200
    """BPE merge operations (paper: "BPE vocabulary size 200")."""
    bpe_min_frequency: int = 2
    cae_epochs: int = 8
    cae_max_train_images: int = 1500
    """CAE training images per fold: a seeded subsample of that fold's training frames only."""
    cae_histogram_weight: float = 16.0
    """Weight of the CAE's colour-histogram head (robocap_segmenter.cae; 0 = the paper's plain CAE)."""
    # Captioner (seq2seq + training).
    hidden_size: int = 160
    embedding_dim: int = 160
    dropout: float = 0.5
    batch_size: int = 64
    learning_rate: float = 1e-3
    weight_decay: float = 1e-6
    max_epochs: int = 60
    patience: int = 10
    grad_clip_norm: float = 5.0
    group_references: bool = True
    """Batches of whole actions (3 actions x 20 references ~ 64) sharing one encoder pass per action."""
    max_caption_length: int = 30
    # Decoding.
    beam_size: int = 5
    length_penalty: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "variants", tuple(self.variants))
        object.__setattr__(self, "elbow_k_range", tuple(self.elbow_k_range))
        if not self.variants:
            raise ValueError(f"variants: must name at least one of {list(VARIANTS)}")
        for v in self.variants:
            if v not in VARIANTS:
                raise ValueError(f"variants: {v!r} is not one of {list(VARIANTS)}")
        if len(set(self.variants)) != len(self.variants):
            raise ValueError(f"variants: duplicates in {list(self.variants)}")
        _check_int("n_folds", self.n_folds, 3, 1000)
        _check_int("fold_seed", self.fold_seed, 0, 2**32 - 1)
        _check_int("seed", self.seed, 0, 2**32 - 1 - 1000)
        if self.k is not None:
            _check_int("k", self.k, 2, 100_000)
        ks = self.elbow_k_range
        bad_k = any(not isinstance(k, int) or k < 1 for k in ks)
        if len(ks) < 3 or bad_k or any(b <= a for a, b in itertools.pairwise(ks)):
            raise ValueError(f"elbow_k_range: must be >= 3 strictly increasing integers >= 1, got {list(ks)}")
        _check_int("kmeans_n_init", self.kmeans_n_init, 1, 100)
        _check_int("bpe_merges", self.bpe_merges, 0, 100_000)
        _check_int("bpe_min_frequency", self.bpe_min_frequency, 1, 100_000)
        _check_int("cae_epochs", self.cae_epochs, 1, 10_000)
        _check_int("cae_max_train_images", self.cae_max_train_images, 1, 10_000_000)
        _check_float("cae_histogram_weight", self.cae_histogram_weight, 0.0, 100.0)
        _check_int("hidden_size", self.hidden_size, 1, 100_000)
        _check_int("embedding_dim", self.embedding_dim, 1, 100_000)
        _check_float("dropout", self.dropout, 0.0, 0.99)
        _check_int("batch_size", self.batch_size, 1, 1_000_000)
        _check_float("learning_rate", self.learning_rate, 1e-9, 10.0)
        _check_float("weight_decay", self.weight_decay, 0.0, 1.0)
        _check_int("max_epochs", self.max_epochs, 1, 100_000)
        _check_int("patience", self.patience, 1, 100_000)
        _check_float("grad_clip_norm", self.grad_clip_norm, 0.0, 1e6)
        if not isinstance(self.group_references, bool):
            raise ValueError(f"group_references: must be a bool, got {self.group_references!r}")
        _check_int("max_caption_length", self.max_caption_length, 1, 10_000)
        _check_int("beam_size", self.beam_size, 1, 1000)
        _check_float("length_penalty", self.length_penalty, 0.0, 10.0)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (see `from_dict`)."""
        d = asdict(self)
        d["variants"] = list(self.variants)
        d["elbow_k_range"] = list(self.elbow_k_range)
        return d

    @staticmethod
    def from_dict(data: Mapping[str, Any]) -> ExperimentConfig:
        """Inverse of `to_dict`; unknown keys raise ValueError naming the key."""
        names = {f.name for f in fields(ExperimentConfig)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{unknown[0]}: unknown ExperimentConfig field (known: {sorted(names)})")
        kwargs = dict(data)
        for key in ("variants", "elbow_k_range"):
            if key in kwargs:
                kwargs[key] = tuple(kwargs[key])
        return ExperimentConfig(**kwargs)

    # Component configs -------------------------------------------------------------------------------

    def cae_config(self, seed: int) -> CAEConfig:
        return CAEConfig(epochs=self.cae_epochs, max_train_images=self.cae_max_train_images,
                         histogram_weight=self.cae_histogram_weight, seed=seed)

    def kmeans_config(self, seed: int, k: int | None = None) -> KMeansConfig:
        chosen = self.k if k is None else k
        return KMeansConfig(k=chosen, k_range=self.elbow_k_range, n_init=self.kmeans_n_init, seed=seed)

    def bpe_config(self) -> BPEConfig:
        return BPEConfig(num_merges=self.bpe_merges, min_frequency=self.bpe_min_frequency)

    def train_config(self, seed: int) -> TrainConfig:
        return TrainConfig(batch_size=self.batch_size, learning_rate=self.learning_rate,
                           weight_decay=self.weight_decay, max_epochs=self.max_epochs, patience=self.patience,
                           grad_clip_norm=self.grad_clip_norm, seed=seed, share_encoder=True,
                           group_references=self.group_references)

    def model_config(self, variant: str, vocab: WordVocabulary, encoder: FrameEncoder) -> Seq2SeqConfig:
        return Seq2SeqConfig(
            variant=variant, word_vocab_size=len(vocab),
            token_vocab_size=encoder.vocab_size if variant in ("explicit", "hybrid") else 0,
            input_dim=encoder.frame_dim, hidden_size=self.hidden_size, dropout=self.dropout,
            word_embedding_dim=self.embedding_dim, token_embedding_dim=self.embedding_dim,
            max_caption_length=self.max_caption_length)


def fold_seed(config: ExperimentConfig, fold: int) -> int:
    """Segmenter and trainer seed of fold `fold`."""
    return config.seed + fold


def make_folds(dataset: Dataset, config: ExperimentConfig) -> list[Fold]:
    """The stratified folds of the dataset (stratified by action kind)."""
    return stratified_folds([ep.ground_truth.kind.value for ep in dataset.episodes], config.n_folds,
                            config.fold_seed)


# ----------------------------------------------------------------------------------------------------------
# Building blocks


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


def fit_segmenter(train: Sequence[DatasetEpisode], config: ExperimentConfig, seed: int, k: int | None = None,
                  progress: bool = False) -> tuple[FrameEncoder, FitReport]:
    """Frame encoder fitted on the training episodes only (k: override of `config.k`, e.g. the elbow's)."""
    chosen = config.k if k is None else k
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
    train = build_examples(train_encoded, train_eps, variant, vocab, config.max_caption_length)
    val = build_examples(val_encoded, val_eps, variant, vocab, config.max_caption_length)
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
    fully_correct, parsed_rate, grade_{a..e}, grade_a-c, distinct_captions, distinct_1, distinct_2, n.
    """
    texts = [" ".join(h) for h in hypotheses]
    metrics: dict[str, float] = dict(bleu_scores(hypotheses, references))
    metrics.update(semantic_scores(texts, truths))
    grades = [grade_caption(t, truth) for t, truth in zip(texts, truths, strict=True)]
    metrics.update({f"grade_{g}": v for g, v in grade_distribution(grades).items()})
    metrics["distinct_captions"] = distinct_captions_ratio([list(h) for h in hypotheses])
    metrics["distinct_1"] = distinct_n([list(h) for h in hypotheses], 1)
    metrics["distinct_2"] = distinct_n([list(h) for h in hypotheses], 2)
    return metrics, grades


# ----------------------------------------------------------------------------------------------------------
# Results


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
            elbow=None if d.get("elbow") is None else ElbowResult.from_dict(d["elbow"]))


def _json_floats(metrics: Mapping[str, float]) -> dict[str, float | None]:
    return {k: (float(v) if math.isfinite(float(v)) else None) for k, v in metrics.items()}


# ----------------------------------------------------------------------------------------------------------
# Elbow and fold


def elbow_k(dataset: Dataset, fold: Fold, config: ExperimentConfig, progress: bool = False) -> ElbowResult:
    """The elbow curve on `fold`'s training frames (CAE fitted on that fold's training images, as in
    `run_fold`) and the kneedle's k. The report shows it; with `config.k` None its k is used for all folds."""
    start = time.perf_counter()
    seed = fold_seed(config, fold.index)
    train = [dataset.episodes[i] for i in fold.train]
    # k only matters after the CAE and the standardizer; the frames are recomputed from the fitted encoder.
    n_frames = sum(ep.frames for ep in train)
    ks = tuple(k for k in config.elbow_k_range if k <= n_frames)
    if len(ks) < 3:
        raise ValueError(f"elbow_k_range: fewer than 3 values <= the {n_frames} training frames of fold {fold.index}")
    encoder, _ = fit_segmenter(train, config, seed, k=min(ks[0], n_frames), progress=progress)
    frames = np.concatenate([e.features for e in encode_episodes(encoder, train)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        inertias = elbow_curve(frames, ks, seed, config.kmeans_n_init, progress=progress)
    chosen = choose_k_by_elbow(ks, inertias)
    return ElbowResult(fold.index, ks, tuple(inertias), chosen, time.perf_counter() - start)


def run_fold(dataset: Dataset, fold: Fold, config: ExperimentConfig, *, k: int | None = None,
             with_elbow: bool = False, progress: bool = False) -> FoldResult:
    """Fit, train every variant of `config.variants`, decode and score one fold (see the module docstring).

    `k` overrides `config.k` (the elbow's choice when `config.k` is None). `with_elbow` also computes the
    elbow curve on this fold's training frames (reusing this fold's CAE and standardizer).
    """
    start = time.perf_counter()
    seed = fold_seed(config, fold.index)
    eps = dataset.episodes
    for name, ids in (("train", fold.train), ("validation", fold.validation), ("test", fold.test)):
        if not ids:
            raise ValueError(f"fold {fold.index}: empty {name} split")
        bad = [i for i in ids if not 0 <= i < len(eps)]
        if bad:
            raise ValueError(f"fold {fold.index}: {name} episode {bad[0]} is not in the dataset (0..{len(eps) - 1})")
    train_eps = [eps[i] for i in fold.train]
    val_eps = [eps[i] for i in fold.validation]
    test_eps = [eps[i] for i in fold.test]

    encoder, report = fit_segmenter(train_eps, config, seed, k=k, progress=progress)
    train_enc = encode_episodes(encoder, train_eps)
    val_enc = encode_episodes(encoder, val_eps)
    test_enc = encode_episodes(encoder, test_eps)
    elbow: ElbowResult | None = None
    if with_elbow:
        e_start = time.perf_counter()
        n_frames = report.num_frames
        ks = tuple(kk for kk in config.elbow_k_range if kk <= n_frames)
        if len(ks) >= 3:
            with warnings.catch_warnings():  # k near the number of distinct frames: sklearn warns, harmless
                warnings.simplefilter("ignore", ConvergenceWarning)
                inertias = elbow_curve(np.concatenate([e.features for e in train_enc]), ks, seed,
                                       config.kmeans_n_init, progress=progress)
            elbow = ElbowResult(fold.index, ks, tuple(inertias), choose_k_by_elbow(ks, inertias),
                                time.perf_counter() - e_start)
    segmenter_seconds = time.perf_counter() - start

    vocab = build_vocabulary(train_eps)
    references = [reference_tokens(ep) for ep in test_eps]
    truths = tuple(truth_of(ep) for ep in test_eps)
    results: dict[str, VariantResult] = {}
    for variant in config.variants:
        t0 = time.perf_counter()
        model, history = train_variant(variant, train_enc, train_eps, val_enc, val_eps, vocab, encoder, config,
                                       seed, progress=progress)
        t1 = time.perf_counter()
        decoded = [decode(model, e.inputs(variant), vocab, config.beam_size, config.length_penalty) for e in test_enc]
        t2 = time.perf_counter()
        metrics, grades = score_captions([d.words for d in decoded], references, truths)
        results[variant] = VariantResult(
            variant=variant, captions=tuple(d.text for d in decoded), grades=tuple(grades), metrics=metrics,
            history=history.to_dict(),
            attention=tuple(None if d.attention is None else np.round(d.attention, 4).tolist() for d in decoded),
            train_seconds=t1 - t0, decode_seconds=t2 - t1, num_parameters=model.num_parameters())
    segmentation = tuple(
        {"cluster_ids": e.cluster_ids.tolist(), "tokens": e.tokens.tolist(),
         "token_lengths": [encoder.bpe.token_length(int(t)) for t in e.tokens]}
        for e in test_enc)
    return FoldResult(
        fold=fold.index, train=tuple(fold.train), validation=tuple(fold.validation), test=tuple(fold.test),
        truths=truths, seed=seed, k=report.k, num_merges=report.num_merges, token_vocab_size=encoder.vocab_size,
        word_vocab_size=len(vocab), mean_frames_per_episode=report.num_frames / max(1, report.num_episodes),
        mean_tokens_per_episode=report.mean_tokens_per_episode, cae_losses=report.cae_losses,
        segmentation=segmentation, variants=results, segmenter_seconds=segmenter_seconds,
        total_seconds=time.perf_counter() - start, elbow=elbow)


# ----------------------------------------------------------------------------------------------------------
# Pooling over folds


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


def pool_results(dataset: Dataset, folds: Sequence[FoldResult], variant: str) -> PooledResult:
    """Pool one variant's test captions of all folds and score them together."""
    episodes: list[int] = []
    captions: list[str] = []
    fold_metrics: list[dict[str, float]] = []
    for fr in sorted(folds, key=lambda f: f.fold):
        vr = fr.variants.get(variant)
        if vr is None:
            raise ValueError(f"fold {fr.fold}: has no result for variant {variant!r}")
        episodes.extend(fr.test)
        captions.extend(vr.captions)
        fold_metrics.append(vr.metrics)
    if len(set(episodes)) != len(episodes):
        raise ValueError("folds: an episode is tested in more than one fold")
    eps = [dataset.episodes[i] for i in episodes]
    metrics, grades = score_captions([c.split() for c in captions], [reference_tokens(ep) for ep in eps],
                                     [truth_of(ep) for ep in eps])
    return PooledResult(variant, tuple(episodes), tuple(captions), tuple(grades), metrics, tuple(fold_metrics))


def with_k(config: ExperimentConfig, k: int) -> ExperimentConfig:
    """The config with k fixed (e.g. to the elbow's choice)."""
    return replace(config, k=k)


# ----------------------------------------------------------------------------------------------------------
# One model for deployment (train.py) and scoring a bundle (evaluate.py)


def train_validation_split(dataset: Dataset, n_groups: int = 10, seed: int = 0,
                           group: int = 0) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """(train, validation) episode indices: the stratified group `group` of `n_groups` validates (early
    stopping), all other episodes train (45/5 with the paper's 50 episodes)."""
    _check_int("group", group, 0, n_groups - 1)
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
class TrainedSegmenter:
    encoder: FrameEncoder
    report: FitReport
    seconds: float


def fit_deployment_segmenter(dataset: Dataset, train_ids: Sequence[int], config: ExperimentConfig,
                             progress: bool = False) -> TrainedSegmenter:
    """Frame encoder on the training episodes of a train/validation split, seed `config.seed`."""
    if config.k is None:
        raise ValueError("k: fix k for a deployment model (the elbow choice of the evaluation, or 150)")
    start = time.perf_counter()
    encoder, report = fit_segmenter([dataset.episodes[i] for i in train_ids], config, config.seed,
                                    progress=progress)
    return TrainedSegmenter(encoder, report, time.perf_counter() - start)


def train_deployment_model(dataset: Dataset, train_ids: Sequence[int], val_ids: Sequence[int],
                           segmenter: FrameEncoder, variant: str, config: ExperimentConfig,
                           progress: bool = False) -> TrainedModel:
    """One variant trained on `train_ids` with early stopping on `val_ids`, seed `config.seed`."""
    start = time.perf_counter()
    train_eps = [dataset.episodes[i] for i in train_ids]
    val_eps = [dataset.episodes[i] for i in val_ids]
    vocab = build_vocabulary(train_eps)
    model, history = train_variant(variant, encode_episodes(segmenter, train_eps), train_eps,
                                   encode_episodes(segmenter, val_eps), val_eps, vocab, segmenter, config,
                                   config.seed, progress=progress)
    return TrainedModel(variant, model, vocab, history, time.perf_counter() - start)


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


def caption_and_score(model: CaptionModel, vocab: WordVocabulary, encoder: FrameEncoder,
                      episodes: Sequence[DatasetEpisode], beam_size: int = 5,
                      length_penalty: float = 1.0) -> CaptionedSet:
    """Caption each episode (whole action, offline) with a model and its frame encoder, and score them."""
    if not episodes:
        raise ValueError("episodes: empty")
    variant = model.config.variant
    decoded = [decode(model, e.inputs(variant), vocab, beam_size, length_penalty)
               for e in encode_episodes(encoder, episodes)]
    truths = tuple(truth_of(ep) for ep in episodes)
    metrics, grades = score_captions([d.words for d in decoded], [reference_tokens(ep) for ep in episodes], truths)
    return CaptionedSet(tuple(ep.index for ep in episodes), truths, tuple(d.text for d in decoded), tuple(grades),
                        metrics)


GOLDEN_FRAMES: Final[int] = 40


def golden_input(seed: int = 0, frames: int = GOLDEN_FRAMES) -> tuple[npt.NDArray[np.float32],
                                                                       npt.NDArray[np.float32],
                                                                       npt.NDArray[np.uint8]]:
    """A fixed synthetic action (joints, twist, images) for the bundle's golden caption: smooth joint
    ramps, a base that drives then turns, and coloured-shape images (robocap_segmenter.synthetic)."""
    from robocap_segmenter.synthetic import coloured_shapes

    rng = np.random.default_rng(seed)
    phase = np.linspace(0.0, 1.0, frames, dtype=np.float64)[:, None]
    joints = (0.3 * np.sin(np.pi * phase * np.arange(1, 10)) + rng.normal(0, 0.01, (frames, 9))).astype(np.float32)
    twist = np.zeros((frames, 3), np.float32)
    twist[: frames // 2, 0] = 0.3
    twist[frames // 2 :, 2] = 0.5
    images, _ = coloured_shapes(frames, seed=seed)
    return joints, twist, images


def golden_caption(model: CaptionModel, vocab: WordVocabulary, encoder: FrameEncoder, beam_size: int = 5,
                   seed: int = 0) -> dict[str, Any]:
    """The model's caption of `golden_input(seed)`, with the cluster ids and tokens on the way."""
    joints, twist, images = golden_input(seed)
    feats = encoder.features(joints, twist, images)
    ids = encoder.cluster_ids(feats)
    tokens = np.asarray(encoder.tokens(ids), dtype=np.int64)
    inputs = tokens if model.config.uses_tokens else feats
    d = decode(model, inputs, vocab, beam_size, 1.0)
    return {"seed": seed, "frames": int(joints.shape[0]), "beam_size": beam_size, "cluster_ids": ids.tolist(),
            "tokens": tokens.tolist(), "feature_sum": float(np.abs(feats).astype(np.float64).sum()),
            "caption": d.text}
