"""Helpers of the captioner tests: tiny datasets and a fake frame encoder."""

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from robocap_captioner.seq2seq import Seq2SeqConfig
from robocap_captioner.training import CaptionExample
from robocap_captioner.vocabulary import WordVocabulary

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
