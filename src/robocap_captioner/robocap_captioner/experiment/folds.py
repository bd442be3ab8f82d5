"""One cross-validation fold of the paper's experiment (sections 3 and 4), as a pure function.

    run_fold(dataset, fold, config) -> FoldResult

For one fold (40/5/5 episodes, `cross_validation.stratified_folds`):

1. fit the frame encoder on the TRAIN episodes only: the CAE on a seeded subsample of the training images,
   the standardizer, K-means (k fixed per fold, see `KMeansConfig.k`) and BPE on the training frames;
2. encode every episode of the fold with it (standardized 22-d frames, cluster ids, BPE tokens);
3. build the word vocabulary from the training captions and one example per (action, reference caption)
   (20 references per action -> 800 training pairs);
4. train each variant (vanilla / explicit / implicit / hybrid) with early stopping on the validation loss;
5. caption the test episodes (beam search) and score them: the paper's best-reference BLEU, sacrebleu
   multi-reference corpus BLEU, semantic slot accuracy, the automatic a-e grade, diversity;
6. the non-neural rows of `slot_variants` (reference, slots, ...): fitted on the training and validation episodes
   (the frame-reading ones on their frames through this fold's frame encoder), scored on the test episodes alike.

Seeds: fold f uses frame-encoder seed `seed + f` and the same trainer seed `seed + f` for every variant (the slot
rows' trees: SlotConfig's seed), so a FoldResult is a deterministic function of (dataset, fold, config,
slot_variants) on a given machine and torch thread count.
No ROS here; `evaluate.py` runs the folds in parallel and `report.py` writes the report.
"""

import time
import warnings
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
import numpy.typing as npt
from sklearn.exceptions import ConvergenceWarning

from robocap_captioner.cross_validation import Fold, stratified_folds
from robocap_captioner.experiment.config import ExperimentConfig
from robocap_captioner.experiment.records import ElbowResult, FoldResult, PooledResult, VariantResult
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
from robocap_captioner.slot_classifier import (
    FRAME_VARIANTS,
    HAND_JOINT,
    SlotConfig,
    SlotModel,
    TwistStats,
    episode_features,
    fit_slot_model,
    frame_features,
    slot_spec,
    template_caption,
)
from robocap_data.dataset import Dataset, DatasetEpisode
from robocap_data.language.tokens import normalize_caption
from robocap_segmenter.bpe import BPEConfig
from robocap_segmenter.frame_encoder import FrameEncoder, fit_frame_encoder
from robocap_segmenter.frame_features import NUM_JOINTS, NUM_TWIST
from robocap_segmenter.quantizer import choose_k_by_elbow, elbow_curve


def fold_seed(config: ExperimentConfig, fold: int) -> int:
    """Segmenter and trainer seed of fold `fold`."""
    return config.seed + fold


def make_folds(dataset: Dataset, config: ExperimentConfig) -> list[Fold]:
    """The stratified folds of the dataset (stratified by action kind)."""
    return stratified_folds([ep.ground_truth.kind.value for ep in dataset.episodes], config.folds.n_folds,
                            config.folds.fold_seed)


# ----------------------------------------------------------------------------------------------------------
# Building blocks


def elbow_k(dataset: Dataset, fold: Fold, config: ExperimentConfig, progress: bool = False) -> ElbowResult:
    """The elbow curve on `fold`'s training frames (CAE fitted on that fold's training images, as in
    `run_fold`) and the kneedle's k. The report shows it; with k None in the config its k is used for all folds."""
    start = time.perf_counter()
    seed = fold_seed(config, fold.index)
    train = [dataset.episodes[i] for i in fold.train]
    # k only matters after the CAE and the standardizer; the frames are recomputed from the fitted encoder.
    n_frames = sum(ep.frames for ep in train)
    ks = tuple(k for k in config.encoder.kmeans.k_range if k <= n_frames)
    if len(ks) < 3:
        raise ValueError(f"elbow_k_range: fewer than 3 values <= the {n_frames} training frames of fold {fold.index}")
    encoder, _ = fit_fold_encoder(train, config, seed, k=min(ks[0], n_frames), progress=progress)
    frames = np.concatenate([e.features for e in encode_episodes(encoder, train)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        inertias = elbow_curve(frames, ks, seed, config.encoder.kmeans.n_init, progress=progress)
    chosen = choose_k_by_elbow(ks, inertias)
    return ElbowResult(fold.index, ks, tuple(inertias), chosen, time.perf_counter() - start)


def run_fold(dataset: Dataset, fold: Fold, config: ExperimentConfig, *, k: int | None = None,
             with_elbow: bool = False, progress: bool = False, slot_variants: Sequence[str] = ()) -> FoldResult:
    """Fit, train every variant of `config.variants`, decode and score one fold (see the module docstring).

    `k` overrides the configured k (the elbow's choice when that is None). `with_elbow` also computes the
    elbow curve on this fold's training frames (reusing this fold's CAE and standardizer). `slot_variants`: specs
    of non-neural rows (`slot_classifier.parse_variant`, e.g. `reference`, `slots:held+odometry`) fitted on the
    fold's training and validation episodes (no early stopping needs the validation split) and scored on its test
    episodes; the frame-reading ones read the frames through this fold's frame encoder.
    """
    start = time.perf_counter()
    seed = fold_seed(config, fold.index)
    eps = dataset.episodes
    for spec in slot_variants:
        slot_spec(spec)  # ValueError before any fitting
    for name, ids in (("train", fold.train), ("validation", fold.validation), ("test", fold.test)):
        if not ids:
            raise ValueError(f"fold {fold.index}: empty {name} split")
        bad = [i for i in ids if not 0 <= i < len(eps)]
        if bad:
            raise ValueError(f"fold {fold.index}: {name} episode {bad[0]} is not in the dataset (0..{len(eps) - 1})")
    train_eps = [eps[i] for i in fold.train]
    val_eps = [eps[i] for i in fold.validation]
    test_eps = [eps[i] for i in fold.test]

    encoder, report = fit_fold_encoder(train_eps, config, seed, k=k, progress=progress)
    train_enc = encode_episodes(encoder, train_eps)
    val_enc = encode_episodes(encoder, val_eps)
    test_enc = encode_episodes(encoder, test_eps)
    elbow: ElbowResult | None = None
    if with_elbow:
        e_start = time.perf_counter()
        n_frames = report.num_frames
        ks = tuple(kk for kk in config.encoder.kmeans.k_range if kk <= n_frames)
        if len(ks) >= 3:
            with warnings.catch_warnings():  # k near the number of distinct frames: sklearn warns, harmless
                warnings.simplefilter("ignore", ConvergenceWarning)
                inertias = elbow_curve(np.concatenate([e.features for e in train_enc]), ks, seed,
                                       config.encoder.kmeans.n_init, progress=progress)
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
        decoded = [decode(model, e.inputs(variant), vocab, config.decode.beam_size, config.decode.length_penalty)
                   for e in test_enc]
        t2 = time.perf_counter()
        metrics, grades = score_captions([d.words for d in decoded], references, truths)
        results[variant] = VariantResult(
            variant=variant, captions=tuple(d.text for d in decoded), grades=tuple(grades), metrics=metrics,
            history=history.to_dict(),
            attention=tuple(None if d.attention is None else np.round(d.attention, 4).tolist() for d in decoded),
            train_seconds=t1 - t0, decode_seconds=t2 - t1, num_parameters=model.num_parameters())
    slot_results: dict[str, VariantResult] = {}
    for spec in slot_variants:
        t0 = time.perf_counter()
        captions = caption_slot_variant(spec, [*train_eps, *val_eps], test_eps, encoder,
                                        [e.features for e in (*train_enc, *val_enc)], [e.features for e in test_enc])
        metrics, grades = score_captions([normalize_caption(c) for c in captions], references, truths)
        slot_results[spec] = VariantResult(
            variant=spec, captions=captions, grades=tuple(grades), metrics=metrics, history={},
            attention=tuple(None for _ in captions), train_seconds=time.perf_counter() - t0, decode_seconds=0.0,
            num_parameters=0)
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
        total_seconds=time.perf_counter() - start, elbow=elbow, slot_variants=slot_results)


# ----------------------------------------------------------------------------------------------------------
# Pooling over folds


def pool_results(dataset: Dataset, folds: Sequence[FoldResult], variant: str) -> PooledResult:
    """Pool one variant's (or slot row's) test captions of all folds and score them together."""
    episodes: list[int] = []
    captions: list[str] = []
    fold_metrics: list[dict[str, float]] = []
    for fr in sorted(folds, key=lambda f: f.fold):
        vr = fr.variants.get(variant, fr.slot_variants.get(variant))
        if vr is None:
            raise ValueError(f"fold {fr.fold}: has no result for variant {variant!r}")
        episodes.extend(fr.test)
        captions.extend(vr.captions)
        fold_metrics.append(vr.metrics)
    if len(set(episodes)) != len(episodes):
        raise ValueError("folds: an episode is tested in more than one fold")
    eps = [dataset.episodes[i] for i in episodes]
    metrics, grades = score_captions([normalize_caption(c) for c in captions], [reference_tokens(ep) for ep in eps],
                                     [truth_of(ep) for ep in eps])
    return PooledResult(variant, tuple(episodes), tuple(captions), tuple(grades), metrics, tuple(fold_metrics))



# ----------------------------------------------------------------------------------------------------------
# Non-neural slot rows (robocap_captioner.slot_classifier)


def fit_slot_frame_encoder(episodes: Sequence[DatasetEpisode], config: ExperimentConfig, seed: int) -> FrameEncoder:
    """A frame encoder for a `slots` model fitted outside the folds (`learning_curve`): the experiment's CAE and
    standardizer fitted on `episodes` with `seed`. `slots` reads only the standardised frames, so K-means and BPE
    are fitted at their smallest (k = 2, no merges) to save time; the CAE and standardizer do not depend on them.
    (In the folds, the slot rows read frames through the fold's own frame encoder, `run_fold`.)"""
    n = sum(ep.frames for ep in episodes)
    encoder, _ = fit_frame_encoder([episode_arrays(ep) for ep in episodes], config.cae_config(seed),
                                   replace(config.kmeans_config(seed, min(2, n)), n_init=1), BPEConfig(num_merges=0),
                                   seed=seed, progress=False)
    return encoder


def _slot_scales(variant: str, config: SlotConfig, encoder: FrameEncoder | None) -> tuple[float, TwistStats | None]:
    """(gripper std, twist statistics) a slot model of `variant` un-standardises frames with: the encoder's for the
    frame-reading variants (ValueError without one), (1.0, None) for the others."""
    if variant not in FRAME_VARIANTS:
        return 1.0, None
    if encoder is None:
        raise ValueError(f"variant {variant!r} reads standardised frames: give the frame encoder")
    return float(encoder.scaler.std[HAND_JOINT]), twist_stats(encoder) if config.odometry else None


Features = list[tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]]


def slot_features(variant: str, episodes: Sequence[DatasetEpisode], config: SlotConfig,
                  encoder: FrameEncoder | None = None,
                  frames: Sequence[npt.NDArray[np.float32]] | None = None) -> Features:
    """The (summary, grasp signature) inputs of `variant` for each episode: `episode_features` for the episode
    variants; for `slots` (which needs `encoder`), the `frame_features` of the episodes' standardised frames through
    it, or of `frames` when given (those frames, already encoded, one array per episode)."""
    hand_std, twist = _slot_scales(variant, config, encoder)
    if variant not in FRAME_VARIANTS:
        return [episode_features(*episode_arrays(ep), config) for ep in episodes]
    assert encoder is not None  # (_slot_scales)
    if frames is not None and len(frames) != len(episodes):
        raise ValueError(f"frames: {len(frames)} arrays for {len(episodes)} episodes")
    encoded = frames if frames is not None else [encoder.features(*episode_arrays(ep)) for ep in episodes]
    return [frame_features(f, hand_std, config.object_signature, twist, config.place_view) for f in encoded]


def twist_stats(encoder: FrameEncoder) -> TwistStats:
    """The standardizer's (mean, std) of the twist columns (what slots' odometry features un-standardise with)."""
    cols = slice(NUM_JOINTS, NUM_JOINTS + NUM_TWIST)
    mean, std = (tuple(float(v) for v in np.asarray(a, np.float64)[cols]) for a in (encoder.scaler.mean,
                                                                                   encoder.scaler.std))
    return mean, std  # type: ignore[return-value]


def fit_slot_variant(variant: str, episodes: Sequence[DatasetEpisode], config: SlotConfig,
                     encoder: FrameEncoder | None = None, features: Features | None = None) -> SlotModel:
    """`variant` fitted on `episodes` (for `slots`, on frames through `encoder`); `features`: their
    `slot_features`, when already computed."""
    hand_std, twist = _slot_scales(variant, config, encoder)
    return fit_slot_model(features if features is not None else slot_features(variant, episodes, config, encoder),
                          [truth_of(ep) for ep in episodes], variant, config, hand_std, twist)


def caption_slot_variant(spec: str, fit: Sequence[DatasetEpisode], test: Sequence[DatasetEpisode],
                         encoder: FrameEncoder, fit_frames: Sequence[npt.NDArray[np.float32]],
                         test_frames: Sequence[npt.NDArray[np.float32]]) -> tuple[str, ...]:
    """The template captions of `test` by the slot variant `spec` (`slot_classifier.slot_spec`) fitted on `fit`.

    The frame-reading variants (`FRAME_VARIANTS`) read `fit_frames` / `test_frames`, the episodes' standardised
    frames through `encoder` (whose standardizer also gives the gripper and twist scales); the others read the
    episodes' raw arrays. ValueError for a spec that is not a slot variant."""
    variant, cfg = slot_spec(spec)
    features = slot_features(variant, [*fit, *test], cfg, encoder, [*fit_frames, *test_frames])
    model = fit_slot_variant(variant, fit, cfg, encoder, features[:len(fit)])
    return tuple(template_caption(*model.predict_features(*x)) for x in features[len(fit):])
