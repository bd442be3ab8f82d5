"""The bundle's golden caption: a fixed synthetic action and what a model makes of it, recorded in a bundle's
provenance when it is trained and compared by the tests (same bundle, same caption)."""

from typing import Any, Final

import numpy as np
import numpy.typing as npt

from robocap_captioner.experiment.steps import decode
from robocap_captioner.seq2seq import CaptionModel
from robocap_captioner.vocabulary import WordVocabulary
from robocap_segmenter.frame_encoder import FrameEncoder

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
