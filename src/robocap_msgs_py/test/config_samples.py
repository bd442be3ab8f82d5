"""Copies of robocap's configs declared with robocap_msgs_py.config, to prove the design in the tests: the node
configs (flattened groups keep today's flat ROS names) and the experiment config composed of the component
configs (not a flat copy), with the migration that reads today's flat ExperimentConfig dict."""

from dataclasses import dataclass
from itertools import pairwise

from robocap_msgs_py.config import ConfigError, fmt, group, moved, setting, validate

VARIANTS = ("vanilla", "explicit", "implicit", "hybrid")


@dataclass(frozen=True)
class AssemblySample:
    """Like robocap_segmenter.frame_assembly.AssemblyConfig."""

    reorder_window_s: float = setting(
        1.0, "A frame missing its image or joints this long (stamp time) after newer stamps arrived is dropped",
        unit="s", range=(0.0, 60.0), open=(True, False))
    clock_jump_s: float = setting(10.0, "A stamp this far behind the newest one means the publisher's clock "
                                        "restarted", unit="s", range=(0.0, None), open=(True, False))
    clock_reset_frames: int = setting(3, "This many consecutive increasing JointState stamps behind the last frame "
                                         "also mean a clock restart", range=(2, None))

    def __post_init__(self) -> None:
        validate(self)
        if self.clock_jump_s <= self.reorder_window_s:
            raise ConfigError("clock_jump_s", f"must be larger than reorder_window_s ({fmt(self.reorder_window_s)}), "
                                              f"got {fmt(self.clock_jump_s)}")


@dataclass(frozen=True)
class BoundarySample:
    """Like robocap_segmenter.action_boundaries.BoundaryConfig; the thresholds may change live."""

    hold_time_s: float = setting(3.0, "Still this long (stamp time) after the last motion: the action has ended",
                                 unit="s", range=(0.1, 60.0), live=True)
    joint_tolerance: float = setting(2e-3, "Largest per-frame joint change that counts as still", unit="rad or m",
                                     range=(0.0, None), open=(True, False), live=True)
    twist_tolerance: float = setting(5e-3, "Largest base speed component that counts as still", unit="m/s, rad/s",
                                     range=(0.0, None), open=(True, False), live=True)
    min_action_frames: int = setting(3, "Moving bursts shorter than this are jitter, not actions", range=(1, None))
    max_action_s: float = setting(180.0, "An action still open after this long is closed anyway", unit="s",
                                  range=(0.0, None), open=(True, False), live=True)
    boundary_fallback_factor: float = setting(4.0, "With executive boundary hints present, stillness closes an "
                                                   "action only after hold_time_s times this", range=(1.0, None))
    max_frame_gap_s: float = setting(2.0, "Frames further apart than this (stamp time): the stream broke, the open "
                                          "action is lost", unit="s", range=(0.0, 600.0), open=(True, False))

    def __post_init__(self) -> None:
        validate(self)
        if self.max_action_s <= self.hold_time_s:
            raise ConfigError("max_action_s", f"must exceed hold_time_s ({fmt(self.hold_time_s)}), "
                                              f"got {fmt(self.max_action_s)}")


@dataclass(frozen=True)
class SegmenterNodeSample:
    """Like robocap_segmenter.node.SegmenterNodeConfig, composing the cores' configs with today's flat names."""

    model: str = setting("", "Model bundle directory; empty = the default bundle shipped with robocap_captioner")
    use_boundary_topic: bool = setting(True, "Close actions on the executive's boundary hints when published")
    diagnostics_period_s: float = setting(1.0, "Period of /diagnostics reports", unit="s", range=(0.05, 60.0))
    warn_throttle_s: float = setting(5.0, "Least time between two warnings about rejected messages", unit="s",
                                     range=(0.0, None), live=True)
    assembly: AssemblySample = group(AssemblySample, "Pairing joint states, twists and images into frames",
                                     flatten=True)
    boundary: BoundarySample = group(BoundarySample, "Closing actions by stillness or boundary hints", flatten=True)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class SimNodeSample:
    """Like robocap_sim.node.SimNodeConfig plus the SimConfig fields the node exposes."""

    seed: int = setting(0, "Seed of the world layout and of every action drawn", range=(0, 2**31 - 1))
    num_actions: int = setting(0, "Actions to perform, then stop (0 = endless)", range=(0, None))
    speed_factor: float = setting(1.0, "Simulated seconds per wall second", range=(0.01, 1000.0), live=True)
    frame_id: str = setting("hand_camera_frame", "frame_id of the camera image and joint state headers")
    action_mix: tuple[float, float, float, float, float] = setting(
        (1.0, 1.0, 1.0, 1.0, 1.0), "Relative weights of bring, put, pick_up, drop, go_to_see", range=(0.0, None),
        live=True)
    topic_map: tuple[str, ...] = setting((), "'FROM:=TO' topic renames")
    retries: tuple[int, ...] = setting((1, 2), "Back-off steps", range=(1, 10))
    wait_for_subscribers: int = setting(0, "Start simulating only once this many nodes subscribe", range=(0, 100))
    internal_hz: int = setting(240, "Physics steps per simulated second", range=(30, 2000), ros=False)

    def __post_init__(self) -> None:
        validate(self)
        if sum(self.action_mix) <= 0.0:
            raise ConfigError("action_mix", f"at least one weight must be > 0, got {fmt(self.action_mix)}")


# The experiment, composed ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class CAESample:
    """Like robocap_segmenter.cae.CAEConfig."""

    embedding_dim: int = setting(10, "Width of the image embedding", range=(1, 4096))
    channels: tuple[int, ...] = setting((16, 32, 64), "Output channels of the strided encoder convolutions",
                                        range=(1, 512))
    input_downsample: int = setting(2, "Average-pool factor of the image before the encoder", choices=(1, 2, 4, 8))
    target_downsample: int = setting(4, "Average-pool factor of the reconstruction target", range=(1, 120))
    histogram_weight: float = setting(16.0, "Weight of the colour-histogram loss (0 disables it)", range=(0.0, 100.0))
    epochs: int = setting(20, "CAE training epochs", range=(1, 10_000))
    learning_rate: float = setting(1e-3, "Adam learning rate of the CAE", range=(0.0, 1.0), open=(True, False))
    max_train_images: int = setting(10_000, "Train on at most this many images (a seeded subset)",
                                    range=(1, 10_000_000))
    seed: int = setting(0, "Seed of the CAE (per fold: the experiment seed + fold)", range=(0, 2**32 - 1),
                        derived=True)

    def __post_init__(self) -> None:
        validate(self)
        if not 1 <= len(self.channels) <= 5:
            raise ConfigError("channels", f"must be 1 to 5 channel counts, got {len(self.channels)}")
        if self.target_downsample < self.input_downsample or 120 % self.target_downsample \
                or 160 % self.target_downsample:
            raise ConfigError("target_downsample", f"must be >= input_downsample ({self.input_downsample}) and "
                                                   f"divide 120 and 160, got {self.target_downsample}")


@dataclass(frozen=True)
class KMeansSample:
    """Like robocap_segmenter.quantizer.KMeansConfig: k = None means 'choose it by the elbow method'."""

    k: int | None = setting(150, "K-means classes (paper: 150)", range=(2, 100_000),
                            none_means="elbow", ros=False)
    k_range: tuple[int, ...] = setting(tuple(range(10, 301, 10)), "Candidates of the elbow method, increasing",
                                       range=(1, None))
    n_init: int = setting(4, "K-means++ restarts; the lowest inertia is kept", range=(1, 100))

    def __post_init__(self) -> None:
        validate(self)
        if len(self.k_range) < 3 or any(b <= a for a, b in pairwise(self.k_range)):
            raise ConfigError("k_range", f"must be >= 3 strictly increasing integers, got {list(self.k_range)}")


@dataclass(frozen=True)
class BPESample:
    """Like robocap_segmenter.bpe.BPEConfig; `num_merges` was once called `symbols` (subword-nmt)."""

    num_merges: int = setting(200, "BPE merge operations (paper: vocabulary 200)", range=(0, 100_000), key="symbols")
    min_frequency: int = setting(2, "Stop when the most frequent pair occurs fewer times", range=(1, 100_000))

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class EncoderSample:
    """The frame encoder: CAE, K-means and BPE, each its own config."""

    cae: CAESample = group(lambda: CAESample(epochs=8, max_train_images=1500), "Convolutional autoencoder")
    kmeans: KMeansSample = group(KMeansSample, "K-means quantisation")
    bpe: BPESample = group(BPESample, "Byte-pair encoding of the cluster ids")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class CaptionerSample:
    """Like the hyper-parameters of robocap_captioner.seq2seq.Seq2SeqConfig (sizes from the data are derived)."""

    hidden_size: int = setting(160, "LSTM units", range=(1, 100_000))
    word_embedding_dim: int = setting(160, "Caption word embedding size", range=(1, 100_000))
    token_embedding_dim: int = setting(160, "BPE token embedding size", range=(1, 100_000))
    dropout: float = setting(0.5, "Dropout probability", range=(0.0, 1.0), open=(False, True))
    max_caption_length: int = setting(30, "Most words in a caption (<eos> not counted)", range=(1, 10_000))
    input_dim: int = setting(22, "Width of a raw frame vector", range=(1, 100_000), derived=True)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class TrainSample:
    """Like robocap_captioner.training.TrainConfig."""

    batch_size: int = setting(64, "Examples per batch", range=(1, 1_000_000))
    learning_rate: float = setting(1e-3, "Adam learning rate", range=(0.0, 10.0), open=(True, False))
    weight_decay: float = setting(1e-6, "L2 penalty", range=(0.0, 1.0))
    max_epochs: int = setting(60, "Most epochs", range=(1, 100_000))
    patience: int = setting(10, "Early stopping: epochs without a validation-loss improvement", range=(1, 100_000))
    grad_clip_norm: float = setting(5.0, "Clip the global gradient norm to this (0 disables)", range=(0.0, 1e6))
    group_references: bool = setting(True, "Batches of whole actions sharing one encoder pass")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class ExperimentSample:
    """Like robocap_captioner.experiment.ExperimentConfig, composed instead of copied."""

    variants: tuple[str, ...] = setting(VARIANTS, "Seq2seq variants to train", choices=VARIANTS)
    n_folds: int = setting(10, "Cross-validation folds", range=(3, 1000))
    seed: int = setting(0, "Base seed: fold f uses seed + f", range=(0, 2**32 - 1 - 1000))
    encoder: EncoderSample = group(EncoderSample, "Frame encoder", flatten=True)
    captioner: CaptionerSample = group(CaptionerSample, "Seq2seq architecture")
    train: TrainSample = group(TrainSample, "Seq2seq training", flatten=True)
    beam_size: int = setting(5, "Beam width (1 = greedy)", range=(1, 1000))

    def __post_init__(self) -> None:
        validate(self)
        if not self.variants:
            raise ConfigError("variants", f"must name at least one of {list(VARIANTS)}")
        if len(set(self.variants)) != len(self.variants):
            raise ConfigError("variants", f"duplicates in {list(self.variants)}")


FLAT_EXPERIMENT = moved({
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
})
"""ExperimentConfig.to_dict() of today (flat) -> the composed layout."""

TRAIN_ALIASES = {
    "--k": ["encoder.kmeans.k"],
    "--cae-images": ["encoder.cae.max_train_images"],
    "--bpe-merges": ["encoder.bpe.num_merges"],
    "--hidden-size": ["captioner.hidden_size", "captioner.word_embedding_dim", "captioner.token_embedding_dim"],
    "--folds": ["n_folds"],
    "--variant": ["variants"],
}
"""train.py's option names of today."""
