"""The whole segmenter: images -> CAE embedding -> 22-d standardised frames -> cluster ids -> BPE tokens.

The same object runs offline (batches of whole episodes) and live (one frame at a time, with
``IncrementalBPEEncoder``) with bitwise identical features, cluster ids and tokens.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import numpy.typing as npt
import safetensors
import safetensors.torch
import torch

from robocap_data.bundle import BundleError, BundleReader
from robocap_msgs_py.config import from_dict, group, to_dict, validate
from robocap_msgs_py.frame_layout import IMAGE_CHANNELS, IMAGE_HEIGHT, IMAGE_WIDTH
from robocap_msgs_py.jsonable import to_jsonable
from robocap_segmenter.bpe import BPEConfig, BPEModel, IncrementalBPEEncoder, learn_bpe
from robocap_segmenter.cae import CAEConfig, ConvAutoencoder, embed_images, train_cae
from robocap_segmenter.errors import SegmenterInputError, SegmenterStateError
from robocap_segmenter.frame_features import NUM_JOINTS, NUM_TWIST, Standardizer, build_frame_vectors
from robocap_segmenter.quantizer import (
    KMeansConfig,
    NearestCentroidQuantizer,
    choose_k_by_elbow,
    elbow_curve,
    fit_kmeans,
)

FRAME_ENCODER_FORMAT = "robocap-frame-encoder/1"
FRAME_ENCODER_FILE = "frame_encoder.safetensors"
"""The frame encoder's file in a model bundle (its manifest section is FRAME_ENCODER_SECTION)."""
FRAME_ENCODER_SECTION = "frame_encoder_config"
CAE_PREFIX = "cae."
SCALER_MEAN = "scaler.mean"
SCALER_STD = "scaler.std"
CENTROIDS = "kmeans.centroids"

Episode = tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.uint8]]
"""(joints [T,9], twist [T,3], images [T,120,160,3] uint8) of one action."""


@dataclass(frozen=True)
class EncoderConfig:
    """How a frame encoder is fitted: its CAE, K-means and BPE, each with its own config."""

    cae: CAEConfig = group(CAEConfig, "Convolutional autoencoder of the hand-camera images")
    kmeans: KMeansConfig = group(KMeansConfig, "K-means quantisation of the standardised frames")
    bpe: BPEConfig = group(BPEConfig, "Byte-pair encoding of the cluster-id sequences")

    def __post_init__(self) -> None:
        validate(self)


class FrameEncoder:
    """CAE + Standardizer + NearestCentroidQuantizer + BPEModel, with safetensors/JSON-able state."""

    def __init__(self, cae: ConvAutoencoder, scaler: Standardizer, quantizer: NearestCentroidQuantizer,
                 bpe: BPEModel) -> None:
        frame_dim = NUM_JOINTS + NUM_TWIST + cae.config.embedding_dim
        if scaler.dim != frame_dim or quantizer.dim != frame_dim:
            raise SegmenterStateError(
                f"FrameEncoder: frame size {frame_dim} (9 + 3 + embedding {cae.config.embedding_dim}) but scaler has "
                f"{scaler.dim} and centroids have {quantizer.dim} columns")
        if bpe.base_vocab_size != quantizer.k:
            raise SegmenterStateError(
                f"FrameEncoder: BPE base vocabulary {bpe.base_vocab_size} != number of clusters {quantizer.k}")
        self.cae = cae.eval()
        self.scaler = scaler
        self.quantizer = quantizer
        self.bpe = bpe

    @property
    def frame_dim(self) -> int:
        return self.scaler.dim

    @property
    def k(self) -> int:
        return self.quantizer.k

    @property
    def vocab_size(self) -> int:
        """Token vocabulary: k cluster ids + one per BPE merge."""
        return self.bpe.vocab_size

    def features(self, joints: npt.ArrayLike, twist: npt.ArrayLike, images: npt.ArrayLike) -> npt.NDArray[np.float32]:
        """Standardised frame vectors float32 [T, 22]; call with T = 1 in the live node."""
        embedding = embed_images(self.cae, images)
        return self.scaler.transform(build_frame_vectors(joints, twist, embedding))

    def cluster_ids(self, features: npt.ArrayLike) -> npt.NDArray[np.int64]:
        """Nearest-centroid id int64 [T] of standardised frames [T, 22]."""
        return self.quantizer.predict(features)

    def tokens(self, cluster_ids: Sequence[int] | npt.NDArray[np.int64]) -> list[int]:
        """BPE tokens of one whole action's cluster ids."""
        return self.bpe.encode([int(c) for c in cluster_ids])

    def encode_episode(self, joints: npt.ArrayLike, twist: npt.ArrayLike, images: npt.ArrayLike) -> list[int]:
        """Tokens of one whole action: features -> cluster ids -> BPE."""
        return self.tokens(self.cluster_ids(self.features(joints, twist, images)))

    def incremental(self) -> IncrementalBPEEncoder:
        """A fresh live BPE encoder for this model (push cluster ids, flush at the end of an action)."""
        return IncrementalBPEEncoder(self.bpe)

    def state_tensors(self) -> dict[str, torch.Tensor]:
        """All numeric state: ``cae.<param>`` (encoder and decoder), ``scaler.mean``, ``scaler.std``,
        ``kmeans.centroids`` (contiguous CPU tensors, ready for ``safetensors.torch.save_file``)."""
        out = {CAE_PREFIX + k: v.detach().cpu().clone().contiguous() for k, v in self.cae.state_dict().items()}
        scaler = self.scaler.to_tensors()
        out[SCALER_MEAN] = scaler["mean"].contiguous()
        out[SCALER_STD] = scaler["std"].contiguous()
        out[CENTROIDS] = torch.from_numpy(self.quantizer.centroids.copy()).contiguous()
        return out

    def config_dict(self) -> dict[str, object]:
        """JSON-able configuration: format tag, CAE config, frame size, k, BPE (base vocabulary and merges)."""
        return {"format": FRAME_ENCODER_FORMAT, "cae": to_dict(self.cae.config), "frame_dim": self.frame_dim,
                "k": self.k, "vocab_size": self.vocab_size, "bpe": self.bpe.to_dict()}

    def artifact(self) -> tuple[dict[str, bytes], dict[str, Any]]:
        """What a model bundle embeds of the frame encoder: its file (safetensors bytes) and manifest section."""
        data = safetensors.torch.save(
            {k: v.detach().to("cpu").contiguous().clone() for k, v in self.state_tensors().items()},
            # One metadata key only: safetensors writes several keys in hash-map order, and two saves would differ.
            metadata={"format": "robocap-frame-encoder"})
        return {FRAME_ENCODER_FILE: data}, {FRAME_ENCODER_SECTION: to_jsonable(self.config_dict())}

    @classmethod
    def from_bundle(cls, bundle: BundleReader) -> FrameEncoder:
        """The frame encoder a model bundle embeds; BundleError naming the file and field when it is not usable."""
        config = bundle.section(FRAME_ENCODER_SECTION)
        fpath = bundle.root / FRAME_ENCODER_FILE
        tensors = read_tensors(bundle, FRAME_ENCODER_FILE)
        for name, tensor in tensors.items():
            if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
                raise BundleError(fpath, "contains NaN or infinite values", f"tensor {name}")
        try:
            encoder = cls.from_state(tensors, config)
        except (SegmenterStateError, ValueError, KeyError, TypeError, RuntimeError) as e:
            raise BundleError(fpath, f"cannot rebuild the frame encoder ({e})", FRAME_ENCODER_SECTION) from None
        if encoder.frame_dim != bundle.layout.width or encoder.cae.config.embedding_dim != bundle.layout.embedding_dim:
            raise BundleError(bundle.manifest_path, f"frames of {bundle.layout.width} numbers, but the frame encoder "
                                                    f"makes {encoder.frame_dim}", "frame_layout")
        return encoder

    @classmethod
    def from_state(cls, tensors: dict[str, torch.Tensor], config: dict[str, object]) -> FrameEncoder:
        """Rebuild from ``state_tensors()`` and ``config_dict()``; raises SegmenterStateError if they disagree."""
        if config.get("format") != FRAME_ENCODER_FORMAT:
            raise SegmenterStateError(
                f"config.format: expected {FRAME_ENCODER_FORMAT!r}, got {config.get('format')!r}")
        cae_cfg = config.get("cae")
        bpe_cfg = config.get("bpe")
        if not isinstance(cae_cfg, dict) or not isinstance(bpe_cfg, dict):
            raise SegmenterStateError("config: 'cae' and 'bpe' must be objects")
        try:
            cae = ConvAutoencoder(from_dict(CAEConfig, cae_cfg))
        except (TypeError, ValueError) as exc:
            raise SegmenterStateError(f"config.cae: {exc}") from exc
        for name in (SCALER_MEAN, SCALER_STD, CENTROIDS):
            if name not in tensors:
                raise SegmenterStateError(f"tensors: missing {name!r}")
        cae_state = {k[len(CAE_PREFIX):]: v for k, v in tensors.items() if k.startswith(CAE_PREFIX)}
        try:
            cae.load_state_dict(cae_state, strict=True)
        except RuntimeError as exc:
            raise SegmenterStateError(f"tensors: CAE weights do not match config.cae: {exc}") from exc
        scaler = Standardizer.from_tensors({"mean": tensors[SCALER_MEAN], "std": tensors[SCALER_STD]})
        quantizer = NearestCentroidQuantizer(tensors[CENTROIDS].detach().cpu().double().numpy())
        bpe = BPEModel.from_dict(bpe_cfg)
        if config.get("k") != quantizer.k:
            raise SegmenterStateError(f"config.k = {config.get('k')!r} but kmeans.centroids has {quantizer.k} rows")
        return cls(cae, scaler, quantizer, bpe)


@dataclass(frozen=True)
class FitReport:
    """What ``fit_frame_encoder`` did, for logs and the training manifest."""

    cae_losses: tuple[float, ...]
    """Mean CAE training loss per epoch."""
    elbow_ks: tuple[int, ...]
    """k values tried by the elbow method (empty when k was given)."""
    elbow_inertias: tuple[float, ...]
    k: int
    num_merges: int
    """Merges actually learnt (can be fewer than asked when pairs become rare)."""
    num_frames: int
    num_episodes: int
    mean_tokens_per_episode: float
    cae_config: CAEConfig
    kmeans_config: KMeansConfig
    bpe_config: BPEConfig

    def to_dict(self) -> dict[str, object]:
        return {"cae_losses": list(self.cae_losses), "elbow_ks": list(self.elbow_ks),
                "elbow_inertias": list(self.elbow_inertias), "k": self.k, "num_merges": self.num_merges,
                "num_frames": self.num_frames, "num_episodes": self.num_episodes,
                "mean_frames_per_episode": self.num_frames / max(1, self.num_episodes),
                "mean_tokens_per_episode": self.mean_tokens_per_episode, "cae_config": to_dict(self.cae_config),
                "kmeans_config": to_dict(self.kmeans_config), "bpe_config": to_dict(self.bpe_config)}


def _check_episode(i: int, ep: object) -> int:
    if not isinstance(ep, tuple | list) or len(ep) != 3:
        raise SegmenterInputError(f"train_episodes[{i}]: expected (joints, twist, images), got {type(ep).__name__}")
    joints, twist, images = (np.asarray(a) for a in ep)
    t = joints.shape[0] if joints.ndim >= 1 else -1
    checks = (("joints", joints, (NUM_JOINTS,)), ("twist", twist, (NUM_TWIST,)),
              ("images", images, (IMAGE_HEIGHT, IMAGE_WIDTH, IMAGE_CHANNELS)))
    for name, arr, tail in checks:
        if arr.ndim != 1 + len(tail) or tuple(arr.shape[1:]) != tail or arr.shape[0] != t:
            raise SegmenterInputError(
                f"train_episodes[{i}].{name}: expected shape [T, {', '.join(map(str, tail))}] with T = {t} "
                f"(frames of joints), got {list(arr.shape)}")
    if images.dtype != np.uint8:
        raise SegmenterInputError(f"train_episodes[{i}].images: expected dtype uint8, got {images.dtype}")
    if t < 1:
        raise SegmenterInputError(f"train_episodes[{i}]: has no frames")
    return int(t)


def fit_frame_encoder(train_episodes: Sequence[Episode], cae_config: CAEConfig | None = None,
                      kmeans_config: KMeansConfig | None = None, bpe_config: BPEConfig | None = None,
                      seed: int | None = None, progress: bool = True) -> tuple[FrameEncoder, FitReport]:
    """Fit CAE, Standardizer, K-means (k given or by elbow) and BPE on the training episodes only.

    ``seed``, when given, replaces the seeds of ``cae_config`` and ``kmeans_config``. Only the CAE training images
    (at most ``cae_config.max_train_images``, a seeded subset) are gathered at once; features are computed episode by
    episode, so ``train_episodes`` may be a lazy sequence.
    """
    cae_config = cae_config or CAEConfig()
    kmeans_config = kmeans_config or KMeansConfig()
    bpe_config = bpe_config or BPEConfig()
    if seed is not None:
        cae_config = replace(cae_config, seed=seed)
        kmeans_config = replace(kmeans_config, seed=seed)
    if len(train_episodes) < 1:
        raise SegmenterInputError("train_episodes: need at least one episode")
    lengths = [_check_episode(i, ep) for i, ep in enumerate(train_episodes)]
    total = int(sum(lengths))
    if kmeans_config.k is not None and kmeans_config.k > total:
        raise SegmenterInputError(
            f"KMeansConfig.k = {kmeans_config.k} exceeds the number of training frames ({total}); "
            "use a smaller k or more episodes")
    if kmeans_config.k is None and sum(k <= total for k in kmeans_config.k_range) < 3:
        raise SegmenterInputError(
            f"train_episodes: only {total} frames, too few for the elbow method over KMeansConfig.k_range "
            f"(needs 3 candidates <= {total}); give KMeansConfig.k or more data")

    # 1. CAE on a seeded subset of all training frames.
    rng = np.random.default_rng(cae_config.seed)
    n_img = min(total, cae_config.max_train_images)
    chosen = np.sort(rng.choice(total, size=n_img, replace=False)) if n_img < total else np.arange(total)
    starts = np.concatenate([[0], np.cumsum(lengths)])
    parts: list[npt.NDArray[np.uint8]] = []
    for i in range(len(lengths)):
        local = chosen[(chosen >= starts[i]) & (chosen < starts[i + 1])] - starts[i]
        if local.size:
            parts.append(np.asarray(train_episodes[i][2])[local])
    cae, losses = train_cae(np.concatenate(parts), cae_config, progress=progress)

    # 2. Raw frame vectors, standardised with training statistics.
    raw = [build_frame_vectors(ep[0], ep[1], embed_images(cae, ep[2])) for ep in train_episodes]
    scaler = Standardizer.fit(np.concatenate(raw))
    feats = [scaler.transform(r) for r in raw]
    x_all = np.concatenate(feats)

    # 3. K-means, k by the elbow method when not given.
    elbow_ks: tuple[int, ...] = ()
    inertias: tuple[float, ...] = ()
    if kmeans_config.k is None:
        elbow_ks = tuple(k for k in kmeans_config.k_range if k <= total)
        inertias = tuple(elbow_curve(x_all, elbow_ks, kmeans_config.seed, kmeans_config.n_init,
                                     kmeans_config.max_iter, progress=progress))
        k = choose_k_by_elbow(elbow_ks, inertias)
    else:
        k = kmeans_config.k
    centroids = fit_kmeans(x_all, k, kmeans_config.seed, kmeans_config.n_init, kmeans_config.max_iter)
    quantizer = NearestCentroidQuantizer(centroids)

    # 4. BPE over the training cluster-id sequences (one sequence per action).
    sequences = [quantizer.predict(f).tolist() for f in feats]
    bpe = learn_bpe(sequences, k, bpe_config)
    encoder = FrameEncoder(cae, scaler, quantizer, bpe)
    n_tokens = sum(len(bpe.encode(s)) for s in sequences)
    report = FitReport(cae_losses=tuple(losses), elbow_ks=elbow_ks, elbow_inertias=inertias, k=k,
                       num_merges=len(bpe.merges), num_frames=total, num_episodes=len(lengths),
                       mean_tokens_per_episode=n_tokens / len(lengths), cae_config=cae_config,
                       kmeans_config=kmeans_config, bpe_config=bpe_config)
    return encoder, report


def read_tensors(bundle: BundleReader, name: str) -> dict[str, torch.Tensor]:
    """The tensors of safetensors file `name` of a bundle (checked bytes; never pickle)."""
    data = bundle.read(name)
    try:
        return safetensors.torch.load(data)
    except (safetensors.SafetensorError, ValueError, RuntimeError, OSError) as e:
        raise BundleError(bundle.root / name, f"not a valid safetensors file ({e})") from None
