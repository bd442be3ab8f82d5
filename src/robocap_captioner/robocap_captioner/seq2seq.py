"""LSTM encoder-decoder captioner: the paper's four variants (sections 2.3 and 3).

| variant  | encoder input                                   | attention                   |
|----------|-------------------------------------------------|-----------------------------|
| vanilla  | standardized raw frame vectors [T, input_dim]   | none                        |
| explicit | BPE token ids [T] -> nn.Embedding               | none                        |
| implicit | standardized raw frame vectors [T, input_dim]   | Luong "general" (eq. 4)     |
| hybrid   | BPE token ids [T] -> nn.Embedding               | Luong "general" (eq. 4)     |

Encoder and decoder are one-layer LSTMs with 160 units (section 4.1); the decoder starts from the encoder's
final (h, c) in every variant. With attention, the score between encoder step i and decoder step j is
a_ij = h_e,i^T W_a h_d,j (Luong et al. 2015 "general"), softmax over the valid encoder steps (padding masked),
context c_j = sum_i a_ij h_e,i, and the attentional vector tanh(W_c [c_j; h_d,j]) feeds the output layer.
No input feeding: the decoder LSTM sees only the previous word, so teacher-forced training runs the decoder
over the whole caption at once.

Dropout (rate `dropout`, paper 0.5) is applied, as Chainer's NStepLSTM does, to the input of each LSTM (raw
frames or token embeddings; word embeddings) and to the vector fed to the output layer.

Decoding (`greedy_decode`, `beam_search`) never emits <pad> or <bos>; it stops at <eos> or after
`max_caption_length` words (then the caption is truncated and has no <eos> step).
"""

import contextlib
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, fields
from typing import Any, Final, NamedTuple

import numpy as np
import numpy.typing as npt
import torch
from torch import Tensor, nn
from torch.nn.utils.rnn import pack_padded_sequence, pad_packed_sequence

from robocap_captioner.vocabulary import BOS_ID, EOS_ID, PAD_ID, SPECIAL_TOKENS, WordVocabulary
from robocap_msgs_py.config import REQUIRED, ConfigError, check_value, fields_of, setting, validate

VARIANTS: Final[tuple[str, ...]] = ("vanilla", "explicit", "implicit", "hybrid")
TOKEN_VARIANTS: Final[frozenset[str]] = frozenset({"explicit", "hybrid"})
"""Variants whose encoder reads BPE token ids (explicit segmentation)."""
ATTENTION_VARIANTS: Final[frozenset[str]] = frozenset({"implicit", "hybrid"})
"""Variants with Luong attention (implicit segmentation)."""

LSTMState = tuple[Tensor, Tensor]


@dataclass(frozen=True)
class ArchitectureConfig:
    """The seq2seq hyper-parameters a user chooses; defaults are the paper's (one layer, 160 units, dropout 0.5).

    The embedding sizes are not given in the paper; they default to the hidden size, as in Chainer's seq2seq
    example that uses a single `n_units` for embeddings and LSTM.
    """

    hidden_size: int = setting(160, "LSTM units of encoder and decoder (paper: 160)", range=(1, 100_000))
    num_layers: int = setting(1, "Stacked LSTM layers (paper: 1)", range=(1, 16))
    dropout: float = setting(0.5, "Dropout probability (paper: 0.5)", range=(0.0, 1.0), open=(False, True))
    word_embedding_dim: int = setting(160, "Caption word embedding size", range=(1, 100_000))
    token_embedding_dim: int = setting(160, "BPE token embedding size (explicit, hybrid)", range=(1, 100_000))
    max_caption_length: int = setting(30, "Most words in a caption, in training data and in decoding (<eos> not "
                                          "counted)", range=(1, 10_000))

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True, kw_only=True)
class Seq2SeqConfig(ArchitectureConfig):
    """Architecture of one captioner: its hyper-parameters and the sizes that come from the data (a model
    bundle's `model_config`, one flat object)."""

    variant: str = setting(REQUIRED, "Seq2seq variant", choices=VARIANTS, derived=True)
    word_vocab_size: int = setting(REQUIRED, "Size of the caption word vocabulary, special tokens included",
                                   range=(len(SPECIAL_TOKENS) + 1, 10_000_000), derived=True)
    token_vocab_size: int = setting(0, "Number of BPE token ids (K-means k + merges); > 0 for the explicit and "
                                       "hybrid variants", range=(0, 10_000_000), derived=True)
    input_dim: int = setting(22, "Width of a raw frame vector (9 joints + 3 base twist + 10 CAE features); used by "
                                 "vanilla and implicit", range=(1, 100_000), derived=True)

    def __post_init__(self) -> None:
        validate(self)
        if self.variant in TOKEN_VARIANTS and self.token_vocab_size < 1:
            raise ConfigError("token_vocab_size", f"must be >= 1 for the {self.variant} variant (it reads BPE "
                                                  f"tokens), got {self.token_vocab_size}")

    @classmethod
    def of(cls, architecture: ArchitectureConfig, *, variant: str, word_vocab_size: int, token_vocab_size: int = 0,
           input_dim: int = 22) -> "Seq2SeqConfig":
        """The config of a `variant` model with these hyper-parameters and data sizes."""
        hyper = {f.name: getattr(architecture, f.name) for f in fields(ArchitectureConfig)}
        return cls(**hyper, variant=variant, word_vocab_size=word_vocab_size, token_vocab_size=token_vocab_size,
                   input_dim=input_dim)

    @property
    def architecture(self) -> ArchitectureConfig:
        """Its hyper-parameters alone."""
        return ArchitectureConfig(**{f.name: getattr(self, f.name) for f in fields(ArchitectureConfig)})

    @property
    def uses_tokens(self) -> bool:
        """True when the encoder reads BPE token ids rather than raw frame vectors."""
        return self.variant in TOKEN_VARIANTS

    @property
    def uses_attention(self) -> bool:
        """True for the implicit and hybrid variants."""
        return self.variant in ATTENTION_VARIANTS


@dataclass(frozen=True)
class DecodeConfig:
    """How captions are decoded: beam width and length penalty (a running captioner may change both)."""

    beam_size: int = setting(5, "Beam width of caption decoding (1 = greedy)", range=(1, 20), live=True)
    length_penalty: float = setting(1.0, "Beam ranking: sum of log-probabilities / length ** length_penalty (0 "
                                         "favours short captions)", range=(0.0, 5.0), live=True)

    def __post_init__(self) -> None:
        validate(self)


_MAX_LENGTH = next(i for i in fields_of(ArchitectureConfig) if i.attr == "max_caption_length")


class Encoded(NamedTuple):
    """Encoder result for a padded batch."""

    outputs: Tensor
    """[B, T, H] top-layer hidden states (zeros at padded steps)."""
    mask: Tensor
    """[B, T] bool, True at valid steps."""
    state: LSTMState
    """(h, c), each [num_layers, B, H], at each sequence's last valid step."""


class CaptionModel(nn.Module):
    """Encoder-decoder of one variant (see the module docstring)."""

    def __init__(self, config: Seq2SeqConfig) -> None:
        super().__init__()
        self.config = config
        h = config.hidden_size
        lstm_dropout = config.dropout if config.num_layers > 1 else 0.0
        self.token_embedding: nn.Embedding | None = None
        if config.uses_tokens:
            self.token_embedding = nn.Embedding(config.token_vocab_size, config.token_embedding_dim)
            encoder_input = config.token_embedding_dim
        else:
            encoder_input = config.input_dim
        self.encoder = nn.LSTM(encoder_input, h, config.num_layers, batch_first=True, dropout=lstm_dropout)
        self.word_embedding = nn.Embedding(config.word_vocab_size, config.word_embedding_dim, padding_idx=PAD_ID)
        self.decoder = nn.LSTM(
            config.word_embedding_dim, h, config.num_layers, batch_first=True, dropout=lstm_dropout
        )
        self.attention_score: nn.Linear | None = None
        self.attention_combine: nn.Linear | None = None
        if config.uses_attention:
            self.attention_score = nn.Linear(h, h, bias=False)  # W_a
            self.attention_combine = nn.Linear(2 * h, h, bias=False)  # W_c
        self.dropout = nn.Dropout(config.dropout)
        self.output = nn.Linear(h, config.word_vocab_size)

    def num_parameters(self) -> int:
        """Number of trainable scalars."""
        return sum(p.numel() for p in self.parameters())

    def encode(self, inputs: Tensor, lengths: Tensor) -> Encoded:
        """Encode a padded batch: inputs [B, T, input_dim] float (raw) or [B, T] int64 (tokens); lengths [B]."""
        cfg = self.config
        if cfg.uses_tokens:
            if inputs.dim() != 2 or inputs.dtype != torch.int64:
                raise ValueError(f"inputs: expected int64 [B, T] token ids, got {inputs.dtype} {list(inputs.shape)}")
            assert self.token_embedding is not None
            x = self.token_embedding(inputs)
        else:
            if inputs.dim() != 3 or inputs.shape[2] != cfg.input_dim or not inputs.is_floating_point():
                raise ValueError(
                    f"inputs: expected float [B, T, {cfg.input_dim}] frames, got {inputs.dtype} {list(inputs.shape)}"
                )
            x = inputs.float()
        x = self.dropout(x)
        total = inputs.shape[1]
        lengths_cpu = lengths.to("cpu", torch.int64)
        packed = pack_padded_sequence(x, lengths_cpu, batch_first=True, enforce_sorted=False)
        packed_out, state = self.encoder(packed)
        outputs, _ = pad_packed_sequence(packed_out, batch_first=True, total_length=total)
        mask = torch.arange(total, device=inputs.device)[None, :] < lengths_cpu.to(inputs.device)[:, None]
        return Encoded(outputs, mask, state)

    def decode(
        self, words_in: Tensor, state: LSTMState, encoded: Encoded
    ) -> tuple[Tensor, LSTMState, Tensor | None]:
        """Run the decoder over words_in [B, L] (teacher forcing or one step).

        Returns logits [B, L, V], the new (h, c) and the attention weights [B, L, T] (None without attention).
        """
        emb = self.dropout(self.word_embedding(words_in))
        dec_out, new_state = self.decoder(emb, state)
        attention: Tensor | None = None
        if self.attention_score is not None and self.attention_combine is not None:
            # scores[b, j, i] = (W_a h_d,j) . h_e,i = h_e,i^T W_a h_d,j
            scores = torch.bmm(self.attention_score(dec_out), encoded.outputs.transpose(1, 2))
            scores = scores.masked_fill(~encoded.mask[:, None, :], float("-inf"))
            attention = torch.softmax(scores, dim=-1)
            context = torch.bmm(attention, encoded.outputs)
            hidden = torch.tanh(self.attention_combine(torch.cat([context, dec_out], dim=-1)))
        else:
            hidden = dec_out
        logits = self.output(self.dropout(hidden))
        return logits, new_state, attention

    def forward(self, inputs: Tensor, lengths: Tensor, words_in: Tensor) -> Tensor:
        """Teacher-forced logits [B, L, V] for decoder inputs words_in [B, L] (<bos> + caption, padded)."""
        encoded = self.encode(inputs, lengths)
        logits, _, _ = self.decode(words_in, encoded.state, encoded)
        return logits


# ----------------------------------------------------------------------------------------------------------
# Input preparation


def check_input_sequence(config: Seq2SeqConfig, inputs: npt.NDArray[Any], where: str = "inputs") -> None:
    """Raise ValueError (naming `where`) unless `inputs` fits the variant: [T, input_dim] finite floats or
    [T] token ids in [0, token_vocab_size), with T >= 1."""
    if not isinstance(inputs, np.ndarray):
        raise ValueError(f"{where}: expected a numpy array, got {type(inputs).__name__}")
    if config.uses_tokens:
        if inputs.ndim != 1 or not np.issubdtype(inputs.dtype, np.integer):
            raise ValueError(f"{where}: expected integer token ids of shape [T], got {inputs.dtype} {inputs.shape}")
        if inputs.size and (inputs.min() < 0 or inputs.max() >= config.token_vocab_size):
            raise ValueError(
                f"{where}: token ids must be in [0, {config.token_vocab_size}), "
                f"got range [{inputs.min()}, {inputs.max()}]"
            )
    else:
        if inputs.ndim != 2 or inputs.shape[1] != config.input_dim or not np.issubdtype(inputs.dtype, np.floating):
            raise ValueError(
                f"{where}: expected float frames of shape [T, {config.input_dim}], got {inputs.dtype} {inputs.shape}"
            )
        if not np.isfinite(inputs).all():
            raise ValueError(f"{where}: contains NaN or infinite values")
    if inputs.shape[0] < 1:
        raise ValueError(f"{where}: empty sequence (T = 0)")


def pad_inputs(config: Seq2SeqConfig, sequences: Sequence[npt.NDArray[Any]]) -> tuple[Tensor, Tensor]:
    """Stack variable-length input sequences into a zero-padded batch and their lengths [B] (int64)."""
    if not sequences:
        raise ValueError("sequences: empty batch")
    for i, seq in enumerate(sequences):
        check_input_sequence(config, seq, where=f"sequences[{i}]")
    lengths = torch.tensor([s.shape[0] for s in sequences], dtype=torch.int64)
    total = int(lengths.max())
    if config.uses_tokens:
        batch = torch.zeros((len(sequences), total), dtype=torch.int64)
        for i, seq in enumerate(sequences):
            batch[i, : seq.shape[0]] = torch.from_numpy(seq.astype(np.int64, copy=False))
    else:
        batch = torch.zeros((len(sequences), total, config.input_dim), dtype=torch.float32)
        for i, seq in enumerate(sequences):
            batch[i, : seq.shape[0]] = torch.from_numpy(seq.astype(np.float32, copy=False))
    return batch, lengths


# ----------------------------------------------------------------------------------------------------------
# Decoding


@dataclass(frozen=True, eq=False)
class Decoded:
    """One generated caption."""

    ids: list[int]
    """Word ids, without <bos>/<eos>."""
    words: list[str]
    score: float
    """Mean log-probability per decoded token (the words, plus <eos> when it was produced)."""
    attention: npt.NDArray[np.float32] | None
    """[out_len, in_len] attention weights, one row per decoded token (the words, then <eos> if produced);
    None for variants without attention."""
    finished: bool
    """True when decoding ended with <eos>, False when it was truncated at the maximum length."""

    @property
    def text(self) -> str:
        """The words joined by single spaces."""
        return " ".join(self.words)


@contextlib.contextmanager
def _eval_mode(model: nn.Module) -> Iterator[None]:
    """Inference of one caption. oneDNN (mkldnn) is off: it caches a compiled LSTM primitive per input length, so
    a captioner's memory grew for hours with the variety of action lengths (soak), and for one short sequence
    torch's own kernels are faster anyway (6.2 vs 7.8 ms per caption, beam 5)."""
    was_training = model.training
    mkldnn = torch.backends.mkldnn.enabled
    model.eval()
    torch.backends.mkldnn.enabled = False  # type: ignore[assignment]  # (a ContextProp: assigning sets it)
    try:
        with torch.inference_mode():
            yield
    finally:
        torch.backends.mkldnn.enabled = mkldnn
        model.train(was_training)


def _step_log_probs(logits: Tensor) -> Tensor:
    """Log-probabilities over the words that may be emitted (<pad> and <bos> never are)."""
    masked = logits.clone()
    masked[..., PAD_ID] = float("-inf")
    masked[..., BOS_ID] = float("-inf")
    return torch.log_softmax(masked, dim=-1)


def _resolve_max_length(model: CaptionModel, max_length: int | None) -> int:
    limit = model.config.max_caption_length if max_length is None else max_length
    return int(check_value("max_length", limit, int, _MAX_LENGTH.spec))


def _encode_one(model: CaptionModel, inputs: npt.NDArray[Any]) -> Encoded:
    check_input_sequence(model.config, inputs, where="inputs")
    batch, lengths = pad_inputs(model.config, [inputs])
    return model.encode(batch, lengths)


def _check_vocab(model: CaptionModel, vocab: WordVocabulary) -> None:
    if len(vocab) != model.config.word_vocab_size:
        raise ValueError(
            f"vocab: has {len(vocab)} words but the model's word_vocab_size is {model.config.word_vocab_size}"
        )


def greedy_decode(
    model: CaptionModel, inputs: npt.NDArray[Any], vocab: WordVocabulary, *, max_length: int | None = None
) -> Decoded:
    """Caption one input sequence by taking the most probable word at each step."""
    _check_vocab(model, vocab)
    limit = _resolve_max_length(model, max_length)
    with _eval_mode(model):
        encoded = _encode_one(model, inputs)
        state = encoded.state
        prev = torch.tensor([[BOS_ID]], dtype=torch.int64)
        ids: list[int] = []
        total = 0.0
        steps = 0
        rows: list[npt.NDArray[np.float32]] = []
        finished = False
        while len(ids) < limit:
            logits, state, attention = model.decode(prev, state, encoded)
            log_probs = _step_log_probs(logits[0, 0])
            best = int(torch.argmax(log_probs))
            total += float(log_probs[best])
            steps += 1
            if attention is not None:
                rows.append(attention[0, 0].numpy().astype(np.float32))
            if best == EOS_ID:
                finished = True
                break
            ids.append(best)
            prev = torch.tensor([[best]], dtype=torch.int64)
    attn = np.stack(rows) if rows else None
    return Decoded(ids, vocab.decode(ids), total / steps, attn, finished)


@dataclass
class _Hypothesis:
    ids: list[int]
    total: float
    steps: int
    rows: list[npt.NDArray[np.float32]]
    finished: bool

    def rank(self, length_penalty: float) -> float:
        return self.total / (self.steps**length_penalty)


def beam_search(
    model: CaptionModel,
    inputs: npt.NDArray[Any],
    vocab: WordVocabulary,
    *,
    beam_size: int = 5,
    length_penalty: float = 1.0,
    max_length: int | None = None,
) -> Decoded:
    """Caption one input sequence with beam search.

    Hypotheses are ranked by (sum of log-probabilities) / (decoded tokens ** length_penalty): 1.0 ranks by mean
    log-probability, 0.0 by the raw sum (favouring short captions). Each step expands the live hypotheses,
    keeps the best `beam_size` that did not end; those ending with <eos> above them join the finished pool.
    Search stops when `beam_size` hypotheses have finished and the `beam_size`-th best of them ranks at
    least as high as the best live one, or when the live ones reach the maximum length (they are then kept
    as truncated captions). The best-ranked finished hypothesis is returned. With beam_size 1 the result is
    the greedy caption.
    """
    _check_vocab(model, vocab)
    penalty = DecodeConfig(beam_size=beam_size, length_penalty=length_penalty).length_penalty
    limit = _resolve_max_length(model, max_length)
    with _eval_mode(model):
        encoded = _encode_one(model, inputs)
        live = [_Hypothesis([], 0.0, 0, [], False)]
        finished: list[_Hypothesis] = []
        state = encoded.state
        beam_encoded = encoded
        prev = torch.tensor([[BOS_ID]], dtype=torch.int64)
        while live:
            logits, state, attention = model.decode(prev, state, beam_encoded)
            log_probs = _step_log_probs(logits[:, 0])  # [k, V]
            totals = torch.tensor([h.total for h in live], dtype=log_probs.dtype)[:, None] + log_probs
            vocab_size = log_probs.shape[1]
            n_candidates = min(2 * beam_size, totals.numel())
            cand_scores, cand_index = torch.topk(totals.reshape(-1), n_candidates)
            new_live: list[_Hypothesis] = []
            sources: list[int] = []
            for score, flat in zip(cand_scores.tolist(), cand_index.tolist(), strict=True):
                if math.isinf(score):
                    break
                src, word = divmod(flat, vocab_size)
                parent = live[src]
                rows = parent.rows
                if attention is not None:
                    rows = [*rows, attention[src, 0].numpy().astype(np.float32)]
                if word == EOS_ID:
                    finished.append(_Hypothesis(parent.ids, score, parent.steps + 1, rows, True))
                else:
                    new_live.append(_Hypothesis([*parent.ids, word], score, parent.steps + 1, rows, False))
                    sources.append(src)
                if len(new_live) == beam_size:
                    break
            if len(finished) >= beam_size:
                # Done when the beam_size-th best finished caption already ranks at least as high as the best
                # live one does now (the usual heuristic: longer continuations rarely rank higher).
                kth = sorted((h.rank(penalty) for h in finished), reverse=True)[beam_size - 1]
                if not new_live or kth >= max(h.rank(penalty) for h in new_live):
                    break
            if new_live and len(new_live[0].ids) >= limit:
                finished.extend(new_live)  # truncated at the maximum length
                break
            live = new_live
            if not live:
                break
            index = torch.tensor(sources, dtype=torch.int64)
            state = (state[0].index_select(1, index), state[1].index_select(1, index))
            beam_encoded = Encoded(
                encoded.outputs.expand(len(live), -1, -1),
                encoded.mask.expand(len(live), -1),
                state,
            )
            prev = torch.tensor([[h.ids[-1]] for h in live], dtype=torch.int64)
    best = max(finished, key=lambda h: h.rank(penalty))
    attn = np.stack(best.rows) if best.rows else None
    return Decoded(list(best.ids), vocab.decode(best.ids), best.total / best.steps, attn, best.finished)
