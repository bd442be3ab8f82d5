"""Training of a captioner with teacher forcing, Adam and early stopping on the validation loss.

Paper, section 4.1: batch 64, dropout 0.5 (in `Seq2SeqConfig`), learning rate 0.001, weight decay "1e-0.6"
(read as 1e-6), number of epochs decided by the validation set. Every action appears once per reference
caption (20 references -> 20 examples sharing one input), which gives the paper's 800 training pairs.
The loss is the cross entropy per caption token (words and the final <eos>).

Determinism: the model initialisation, dropout masks and batch order all come from `TrainConfig.seed`
(the caller's global torch RNG state is saved and restored), so the same data, configs and seed give
identical weights on the same machine and thread count.
"""

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor
from tqdm import tqdm

from robocap_captioner.seq2seq import CaptionModel, Encoded, Seq2SeqConfig, check_input_sequence, pad_inputs
from robocap_captioner.vocabulary import BOS_ID, EOS_ID, PAD_ID, UNK_ID, WordVocabulary
from robocap_msgs_py.config import setting, validate


@dataclass(frozen=True)
class CaptionExample:
    """One (action input, reference caption) pair."""

    inputs: npt.NDArray[Any]
    """[T, input_dim] float32 standardized frames (vanilla, implicit) or [T] int64 BPE token ids
    (explicit, hybrid)."""
    caption_ids: Sequence[int]
    """Word ids of the reference caption, without <bos>/<eos> (see `WordVocabulary.encode`)."""


def expand_examples(
    inputs: Sequence[npt.NDArray[Any]], references: Sequence[Sequence[Sequence[str]]], vocab: WordVocabulary
) -> list[CaptionExample]:
    """One example per (action, reference caption): inputs[i] is paired with each caption of references[i]."""
    if len(inputs) != len(references):
        raise ValueError(f"references: {len(references)} lists for {len(inputs)} inputs")
    return [
        CaptionExample(x, vocab.encode(list(caption)))
        for x, captions in zip(inputs, references, strict=True)
        for caption in captions
    ]


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings; defaults follow the paper where it gives them."""

    batch_size: int = setting(64, "Examples per batch (paper: 64)", range=(1, 1_000_000))
    learning_rate: float = setting(1e-3, "Adam learning rate (paper: 0.001)", range=(0.0, 10.0), open=(True, False))
    weight_decay: float = setting(1e-6, "L2 penalty added to the gradient (torch Adam weight_decay, like Chainer's "
                                        "WeightDecay hook; paper: 1e-6)", range=(0.0, 1.0))
    max_epochs: int = setting(60, "Most training epochs", range=(1, 100_000))
    patience: int = setting(10, "Early stopping: stop after this many epochs without a validation-loss "
                                "improvement larger than min_delta", range=(1, 100_000))
    min_delta: float = setting(0.0, "Smallest validation-loss decrease that counts as an improvement",
                               range=(0.0, 1e6))
    grad_clip_norm: float = setting(5.0, "Clip the global gradient norm to this (0 disables clipping; not in the "
                                         "paper)", range=(0.0, 1e6))
    seed: int = setting(0, "Seed of the initialisation, dropout masks and batch order", range=(0, 2**63 - 1),
                        derived=True)
    share_encoder: bool = setting(
        True, "Encode each distinct action input once per batch and share it among its reference captions (same "
              "loss and gradients, except that the copies share one encoder-input dropout mask; about twice as "
              "fast with 20 references per action); false: one encoder pass per example")
    group_references: bool = setting(
        False, "Batches of whole actions: all reference captions of an action in the same batch, batch_size // "
               "references actions per batch, reshuffled every epoch (with share_encoder about 10x faster with 20 "
               "references and batch 64); false: the paper's plain minibatches of independently shuffled examples")

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class TrainHistory:
    """Per-epoch losses (mean cross entropy per caption token) and the epoch whose weights were kept."""

    train_loss: tuple[float, ...]
    val_loss: tuple[float, ...]
    best_epoch: int
    """1-based epoch with the lowest validation loss; its weights are the returned ones."""
    best_val_loss: float
    stopped_early: bool

    @property
    def epochs_run(self) -> int:
        return len(self.train_loss)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able form (for bundle provenance)."""
        return {
            "train_loss": list(self.train_loss),
            "val_loss": list(self.val_loss),
            "best_epoch": self.best_epoch,
            "best_val_loss": self.best_val_loss,
            "stopped_early": self.stopped_early,
            "epochs_run": self.epochs_run,
        }


def _check_examples(name: str, examples: Sequence[CaptionExample], config: Seq2SeqConfig) -> None:
    if len(examples) == 0:
        raise ValueError(f"{name}: no examples")
    for i, ex in enumerate(examples):
        check_input_sequence(config, ex.inputs, where=f"{name}[{i}].inputs")
        ids = list(ex.caption_ids)
        if not 1 <= len(ids) <= config.max_caption_length:
            raise ValueError(
                f"{name}[{i}].caption_ids: length {len(ids)} outside [1, {config.max_caption_length}] "
                "(raise max_caption_length or shorten the caption)"
            )
        for t in ids:
            if not isinstance(t, int | np.integer) or not (t == UNK_ID or EOS_ID < t < config.word_vocab_size):
                raise ValueError(
                    f"{name}[{i}].caption_ids: {t!r} is not a word id in [{UNK_ID}, {config.word_vocab_size}) "
                    "(ids exclude <pad>, <bos>, <eos>)"
                )


def _targets(examples: Sequence[CaptionExample]) -> tuple[Tensor, Tensor]:
    """Decoder inputs (<bos> + words) and targets (words + <eos>), padded with <pad>, each [B, L+1]."""
    longest = max(len(ex.caption_ids) for ex in examples) + 1
    words_in = torch.full((len(examples), longest), PAD_ID, dtype=torch.int64)
    words_out = torch.full((len(examples), longest), PAD_ID, dtype=torch.int64)
    for i, ex in enumerate(examples):
        ids = [int(t) for t in ex.caption_ids]
        words_in[i, : len(ids) + 1] = torch.tensor([BOS_ID, *ids])
        words_out[i, : len(ids) + 1] = torch.tensor([*ids, EOS_ID])
    return words_in, words_out


def _epoch_batches(
    train: Sequence[CaptionExample], cfg: "TrainConfig", rng: np.random.Generator
) -> list[list[int]]:
    """Example indices of each batch of one epoch (see `TrainConfig.group_references`)."""
    if not cfg.group_references:
        order = rng.permutation(len(train))
        return [[int(j) for j in order[s : s + cfg.batch_size]] for s in range(0, len(order), cfg.batch_size)]
    slot: dict[int, int] = {}
    groups: list[list[int]] = []
    for i, ex in enumerate(train):
        key = id(ex.inputs)
        if key not in slot:
            slot[key] = len(groups)
            groups.append([])
        groups[slot[key]].append(i)
    mean_size = len(train) / len(groups)
    per_batch = max(1, int(cfg.batch_size // mean_size))
    batches: list[list[int]] = []
    order = rng.permutation(len(groups))
    for start in range(0, len(order), per_batch):
        batch: list[int] = []
        for g in order[start : start + per_batch]:
            members = groups[int(g)]
            batch.extend(members[int(j)] for j in rng.permutation(len(members)))
        batches.append(batch)
    return batches


def _batch_loss(model: CaptionModel, batch: Sequence[CaptionExample], share_encoder: bool) -> tuple[Tensor, int]:
    """Summed token cross entropy of a batch and its number of target tokens.

    With `share_encoder`, examples whose `inputs` is the same array object (the references of one action,
    see `expand_examples`) share one encoder pass.
    """
    words_in, words_out = _targets(batch)
    if share_encoder:
        slot: dict[int, int] = {}
        unique: list[npt.NDArray[Any]] = []
        index: list[int] = []
        for ex in batch:
            key = id(ex.inputs)
            if key not in slot:
                slot[key] = len(unique)
                unique.append(ex.inputs)
            index.append(slot[key])
        inputs, lengths = pad_inputs(model.config, unique)
        enc = model.encode(inputs, lengths)
        pick = torch.tensor(index, dtype=torch.int64)
        h, c = enc.state
        enc = Encoded(enc.outputs[pick], enc.mask[pick], (h[:, pick], c[:, pick]))
        logits, _, _ = model.decode(words_in, enc.state, enc)
    else:
        inputs, lengths = pad_inputs(model.config, [ex.inputs for ex in batch])
        logits = model(inputs, lengths, words_in)
    loss = F.cross_entropy(
        logits.reshape(-1, logits.shape[-1]), words_out.reshape(-1), ignore_index=PAD_ID, reduction="sum"
    )
    return loss, int((words_out != PAD_ID).sum())


def caption_loss(model: CaptionModel, examples: Sequence[CaptionExample], batch_size: int = 64) -> float:
    """Mean cross entropy per caption token of `examples`, dropout off."""
    was_training = model.training
    model.eval()
    total, tokens = 0.0, 0
    try:
        with torch.no_grad():
            for start in range(0, len(examples), batch_size):
                loss, n = _batch_loss(model, examples[start : start + batch_size], share_encoder=True)
                total += float(loss)
                tokens += n
    finally:
        model.train(was_training)
    return total / max(tokens, 1)


def train_caption_model(
    train: Sequence[CaptionExample],
    val: Sequence[CaptionExample],
    model_config: Seq2SeqConfig,
    train_config: TrainConfig | None = None,
    progress: bool = True,
) -> tuple[CaptionModel, TrainHistory]:
    """Train a fresh `CaptionModel`; returns it (eval mode) with the best-validation-loss weights restored."""
    cfg = train_config if train_config is not None else TrainConfig()
    _check_examples("train", train, model_config)
    _check_examples("val", val, model_config)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        rng = np.random.default_rng(cfg.seed)
        model = CaptionModel(model_config)
        optimizer = torch.optim.Adam(model.parameters(), lr=cfg.learning_rate, weight_decay=cfg.weight_decay)
        train_losses: list[float] = []
        val_losses: list[float] = []
        best_val = math.inf
        best_epoch = 0
        best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        waited = 0
        stopped_early = False
        bar = tqdm(
            range(1, cfg.max_epochs + 1), desc=f"train {model_config.variant}", unit="epoch", disable=not progress
        )
        for epoch in bar:
            model.train()
            total, tokens = 0.0, 0
            for indices in _epoch_batches(train, cfg, rng):
                batch = [train[j] for j in indices]
                loss_sum, n = _batch_loss(model, batch, cfg.share_encoder)
                optimizer.zero_grad(set_to_none=True)
                (loss_sum / n).backward()
                if cfg.grad_clip_norm > 0:
                    torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip_norm)
                optimizer.step()
                total += float(loss_sum.detach())
                tokens += n
            train_loss = total / tokens
            val_loss = caption_loss(model, val, cfg.batch_size)
            if not (math.isfinite(train_loss) and math.isfinite(val_loss)):
                raise FloatingPointError(
                    f"epoch {epoch}: loss is not finite (train {train_loss}, val {val_loss}); "
                    "lower learning_rate or enable grad_clip_norm"
                )
            train_losses.append(train_loss)
            val_losses.append(val_loss)
            if val_loss < best_val - cfg.min_delta:
                best_val, best_epoch, waited = val_loss, epoch, 0
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
            else:
                waited += 1
            bar.set_postfix(train=f"{train_loss:.3f}", val=f"{val_loss:.3f}", best=best_epoch)
            if waited >= cfg.patience:
                stopped_early = True
                break
        bar.close()
    model.load_state_dict(best_state)
    model.eval()
    history = TrainHistory(tuple(train_losses), tuple(val_losses), best_epoch, best_val, stopped_early)
    return model, history
