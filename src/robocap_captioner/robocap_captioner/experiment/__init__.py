"""The paper's experiment, one module per job:

- `config`: ExperimentConfig, composed of the component configs (and the reader of older, flat layouts);
- `steps`: what fold runs and deployment training share (fit the frame encoder, encode, train, decode, score);
- `folds`: one cross-validation fold (`run_fold`), the elbow curve, folds pooled;
- `records`: the JSON-able results (FoldResult, VariantResult, ElbowResult, PooledResult, CaptionedSet);
- `deployment`: the train/validation split and one model trained for a bundle;
- `golden`: the bundle's golden caption.

The names other modules use are importable from here (`from robocap_captioner.experiment import run_fold`).
"""

from robocap_captioner.experiment.config import (
    FLAT_EXPERIMENT,
    ExperimentConfig,
    read_experiment_config,
    with_k,
)
from robocap_captioner.experiment.deployment import (
    TrainedEncoder,
    TrainedModel,
    caption_and_score,
    fit_deployment_encoder,
    train_deployment_model,
    train_validation_split,
)
from robocap_captioner.experiment.folds import (
    caption_slot_variant,
    elbow_k,
    fit_slot_frame_encoder,
    fit_slot_variant,
    fold_seed,
    make_folds,
    pool_results,
    run_fold,
)
from robocap_captioner.experiment.golden import GOLDEN_FRAMES, golden_caption, golden_input
from robocap_captioner.experiment.records import (
    RESULT_FORMAT,
    CaptionedSet,
    ElbowResult,
    FoldResult,
    PooledResult,
    VariantResult,
)
from robocap_captioner.experiment.steps import (
    EncodedEpisode,
    Truth,
    build_examples,
    build_vocabulary,
    decode,
    encode_episodes,
    fit_fold_encoder,
    reference_tokens,
    score_captions,
    train_variant,
)

__all__ = [
    "FLAT_EXPERIMENT", "GOLDEN_FRAMES", "RESULT_FORMAT", "CaptionedSet", "ElbowResult", "EncodedEpisode",
    "ExperimentConfig", "FoldResult", "PooledResult", "TrainedEncoder", "TrainedModel", "Truth", "VariantResult",
    "build_examples", "build_vocabulary", "caption_and_score", "caption_slot_variant", "decode", "elbow_k",
    "encode_episodes",
    "fit_deployment_encoder", "fit_fold_encoder", "fit_slot_frame_encoder", "fit_slot_variant", "fold_seed",
    "golden_caption", "golden_input", "make_folds", "pool_results", "read_experiment_config", "reference_tokens",
    "run_fold", "score_captions", "train_deployment_model", "train_validation_split",
    "train_variant", "with_k",
]
