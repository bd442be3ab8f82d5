"""Helpers of the captioner tests: tiny datasets and a fake frame encoder."""

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from robocap_captioner.seq2seq import Seq2SeqConfig
from robocap_captioner.training import CaptionExample
from robocap_captioner.vocabulary import WordVocabulary
from robocap_segmenter.synthetic import OBJECT_COLOURS
from robocap_sim.captions import CaptionConfig, generate_captions
from robocap_sim.catalog import OBJECTS, PLACES
from robocap_sim.dataset import EpisodeToWrite, write_dataset
from robocap_sim.episode import ACTION_KINDS, ActionKind, EpisodeRecording, GroundTruth

TINY_CAPTIONS: tuple[str, ...] = (
    "bring the cup from the table",
    "pick up the apple on the floor",
    "drop the toy dog from the table",
    "put the can on the kitchen counter",
    "go to see the bedroom shelf",
    "bring the apple from the kitchen counter",
)
TOKEN_VOCAB = 30


class FakeFrameEncoder:
    """Same shape as robocap_segmenter.frame_encoder.FrameEncoder: state_tensors / config_dict / from_state."""

    def __init__(self, mean: torch.Tensor, std: torch.Tensor, k: int, merges: int) -> None:
        self.mean, self.std, self.k, self.merges = mean, std, k, merges

    @property
    def vocab_size(self) -> int:
        return self.k + self.merges

    @property
    def frame_dim(self) -> int:
        return int(self.mean.shape[0])

    def state_tensors(self) -> dict[str, torch.Tensor]:
        return {"standardizer.mean": self.mean, "standardizer.std": self.std}

    def config_dict(self) -> dict[str, Any]:
        return {"k": self.k, "merges": self.merges, "frame_dim": int(self.mean.shape[0])}

    @classmethod
    def from_state(cls, tensors: dict[str, torch.Tensor], config: dict[str, Any]) -> "FakeFrameEncoder":
        for name in ("standardizer.mean", "standardizer.std"):
            if name not in tensors:
                raise ValueError(f"{name}: missing tensor")
        return cls(tensors["standardizer.mean"], tensors["standardizer.std"], int(config["k"]), int(config["merges"]))


def tiny_inputs(uses_tokens: bool, seed: int = 0, n: int = len(TINY_CAPTIONS)) -> list[np.ndarray]:
    """n distinct input sequences of 6-12 steps."""
    rng = np.random.default_rng(seed)
    out: list[np.ndarray] = []
    for _ in range(n):
        t = int(rng.integers(6, 13))
        if uses_tokens:
            out.append(rng.integers(0, TOKEN_VOCAB, size=t).astype(np.int64))
        else:
            out.append(rng.standard_normal((t, 22)).astype(np.float32))
    return out


def tiny_config(variant: str, vocab: WordVocabulary, **overrides: Any) -> Seq2SeqConfig:
    base: dict[str, Any] = dict(
        variant=variant,
        word_vocab_size=len(vocab),
        token_vocab_size=TOKEN_VOCAB,
        hidden_size=32,
        word_embedding_dim=16,
        token_embedding_dim=16,
        dropout=0.0,
        max_caption_length=12,
    )
    base.update(overrides)
    return Seq2SeqConfig(**base)


def tiny_examples(
    uses_tokens: bool, vocab: WordVocabulary, captions: Sequence[str] = TINY_CAPTIONS
) -> list[CaptionExample]:
    inputs = tiny_inputs(uses_tokens, n=len(captions))
    return [CaptionExample(x, vocab.encode(c.split())) for x, c in zip(inputs, captions, strict=True)]


def tiny_vocab() -> WordVocabulary:
    return WordVocabulary.build([c.split() for c in TINY_CAPTIONS])


def fake_frame_encoder() -> FakeFrameEncoder:
    return FakeFrameEncoder(torch.linspace(-1, 1, 22), torch.linspace(0.5, 2, 22), k=20, merges=10)


# --- tiny synthetic datasets (no physics) ---------------------------------------------------------------

TINY_OPTIONS = ["--k", "8", "--bpe-merges", "10", "--cae-epochs", "1", "--cae-images", "64", "--hidden-size", "16",
                "--max-epochs", "2", "--patience", "1", "--beam-size", "2"]


def _synthetic_episode(index: int, kind: ActionKind, seed: int) -> EpisodeToWrite:
    rng = np.random.default_rng(seed)
    t = int(rng.integers(14, 22))
    obj = None if kind is ActionKind.GO_TO_SEE else OBJECTS[int(rng.integers(len(OBJECTS)))]
    place = PLACES[int(rng.integers(len(PLACES)))]
    k = ACTION_KINDS.index(kind)
    phase = np.linspace(0.0, 1.0, t)[:, None]
    joints = (0.5 * np.sin(np.pi * phase * (k + 1) * np.arange(1, 10) / 5) + rng.normal(0, 0.01, (t, 9)))
    twist = np.zeros((t, 3))
    twist[: t // 3, 2] = 0.3 * (PLACES.index(place) - 1.5)
    twist[t // 3 : 2 * t // 3, 0] = 0.4
    images = np.empty((t, 120, 160, 3), np.uint8)
    images[:] = (np.asarray(place.color_rgba[:3]) * 255).astype(np.uint8)
    if obj is not None:
        colour = (np.asarray(OBJECT_COLOURS[OBJECTS.index(obj)]) * 255).astype(np.uint8)
        images[t // 2 :, 40:100, 50:110] = colour
    times = 0.3 * np.arange(1, t + 1)
    gt = GroundTruth(kind, None if obj is None else obj.name, place.name, float(times[0]), float(times[-1]))
    rec = EpisodeRecording(joints.astype(np.float32), twist.astype(np.float32), images, times, gt, seed)
    captions = generate_captions(gt, CaptionConfig(captions_per_episode=6), np.random.default_rng(seed + 1))
    return EpisodeToWrite(rec, captions, caption_seed=seed + 1)


def write_synthetic_dataset(out: Path, per_kind: int, seed: int) -> Path:
    """`per_kind` synthetic episodes of each action kind, in a seeded order."""
    rng = np.random.default_rng(seed)
    kinds = [k for k in ACTION_KINDS for _ in range(per_kind)]
    order = rng.permutation(len(kinds))
    episodes = [_synthetic_episode(i, kinds[int(j)], seed * 1000 + i) for i, j in enumerate(order)]
    return write_dataset(out, episodes, seed=seed)
