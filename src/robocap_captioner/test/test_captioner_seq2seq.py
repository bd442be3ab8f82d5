"""Seq2seq model: config validation, packing/masking, attention, greedy vs beam search, input checks."""


import numpy as np
import pytest
import torch

from robocap_captioner.seq2seq import (
    VARIANTS,
    CaptionModel,
    Seq2SeqConfig,
    beam_search,
    greedy_decode,
    pad_inputs,
)
from robocap_captioner.vocabulary import BOS_ID, WordVocabulary
from robocap_msgs_py.config import from_dict, to_dict
from robocap_testing.captioner import tiny_config, tiny_inputs, tiny_vocab


def _model(variant: str, vocab: WordVocabulary, seed: int = 0, **kw: object) -> CaptionModel:
    torch.manual_seed(seed)
    return CaptionModel(tiny_config(variant, vocab, **kw)).eval()


def test_config_defaults_follow_the_paper_and_validate() -> None:
    cfg = Seq2SeqConfig(variant="hybrid", word_vocab_size=50, token_vocab_size=350)
    assert (cfg.hidden_size, cfg.num_layers, cfg.dropout, cfg.input_dim) == (160, 1, 0.5, 22)
    assert cfg.uses_tokens and cfg.uses_attention
    assert from_dict(Seq2SeqConfig, to_dict(cfg)) == cfg
    assert Seq2SeqConfig.of(cfg.architecture, variant="hybrid", word_vocab_size=50, token_vocab_size=350) == cfg
    vanilla = Seq2SeqConfig(variant="vanilla", word_vocab_size=50)
    assert not vanilla.uses_tokens and not vanilla.uses_attention
    with pytest.raises(ValueError, match="variant"):
        Seq2SeqConfig(variant="attention", word_vocab_size=50)
    with pytest.raises(ValueError, match="token_vocab_size"):
        Seq2SeqConfig(variant="explicit", word_vocab_size=50)
    with pytest.raises(ValueError, match="dropout"):
        Seq2SeqConfig(variant="vanilla", word_vocab_size=50, dropout=1.0)
    with pytest.raises(ValueError, match="hidden_size"):
        Seq2SeqConfig(variant="vanilla", word_vocab_size=50, hidden_size=0)
    with pytest.raises(ValueError, match="colour: unknown field"):
        from_dict(Seq2SeqConfig, {**to_dict(cfg), "colour": 1})
    with pytest.raises(ValueError, match="word_vocab_size: missing"):
        from_dict(Seq2SeqConfig, {"variant": "vanilla"})


@pytest.mark.parametrize("variant", VARIANTS)
def test_padding_does_not_change_a_sequence_result(variant: str) -> None:
    vocab = tiny_vocab()
    model = _model(variant, vocab)
    seqs = tiny_inputs(model.config.uses_tokens, seed=1, n=3)
    seqs[1] = seqs[1][:2]  # much shorter than the others
    batch, lengths = pad_inputs(model.config, seqs)
    words_in = torch.tensor([[BOS_ID, 5, 6, 7]] * 3)
    with torch.no_grad():
        full = model(batch, lengths, words_in)
        for i, seq in enumerate(seqs):
            alone_x, alone_len = pad_inputs(model.config, [seq])
            alone = model(alone_x, alone_len, words_in[:1])
            torch.testing.assert_close(full[i : i + 1], alone, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("variant", ["implicit", "hybrid"])
def test_attention_weights_sum_to_one_and_skip_padding(variant: str) -> None:
    vocab = tiny_vocab()
    model = _model(variant, vocab)
    seqs = tiny_inputs(model.config.uses_tokens, seed=2, n=2)
    seqs[0] = seqs[0][:3]
    batch, lengths = pad_inputs(model.config, seqs)
    with torch.no_grad():
        enc = model.encode(batch, lengths)
        _, _, attention = model.decode(torch.tensor([[BOS_ID, 4, 5]] * 2), enc.state, enc)
    assert attention is not None and attention.shape == (2, 3, batch.shape[1])
    torch.testing.assert_close(attention.sum(-1), torch.ones(2, 3))
    assert torch.all(attention[0, :, 3:] == 0)
    assert torch.all(attention[0, :, :3] > 0)
    decoded = greedy_decode(model, seqs[1], vocab, max_length=5)
    assert decoded.attention is not None
    assert decoded.attention.shape == (len(decoded.ids) + int(decoded.finished), seqs[1].shape[0])
    np.testing.assert_allclose(decoded.attention.sum(1), 1.0, rtol=1e-5)


@pytest.mark.parametrize("variant", ["vanilla", "explicit"])
def test_no_attention_variants_have_no_attention_parameters(variant: str) -> None:
    vocab = tiny_vocab()
    model = _model(variant, vocab)
    assert not any(k.startswith("attention") for k in model.state_dict())
    x = tiny_inputs(model.config.uses_tokens, n=1)[0]
    assert greedy_decode(model, x, vocab).attention is None
    assert beam_search(model, x, vocab).attention is None


@pytest.mark.parametrize("variant", VARIANTS)
def test_beam_of_one_is_greedy(variant: str) -> None:
    vocab = tiny_vocab()
    for seed in range(3):
        model = _model(variant, vocab, seed=seed)
        for x in tiny_inputs(model.config.uses_tokens, seed=seed, n=2):
            g = greedy_decode(model, x, vocab)
            b = beam_search(model, x, vocab, beam_size=1)
            assert b.ids == g.ids and b.words == g.words and b.finished == g.finished
            assert b.score == pytest.approx(g.score, abs=1e-5)
            if g.attention is not None:
                assert b.attention is not None
                np.testing.assert_allclose(b.attention, g.attention, atol=1e-6)


def test_decoding_is_truncated_at_max_length_and_never_emits_specials() -> None:
    vocab = tiny_vocab()
    model = _model("implicit", vocab)
    with torch.no_grad():
        model.output.bias[BOS_ID] = 50.0  # would always win without the mask
        model.output.bias[0] = 50.0
    x = tiny_inputs(False, n=1)[0]
    for decoded in (greedy_decode(model, x, vocab, max_length=4), beam_search(model, x, vocab, max_length=4)):
        assert len(decoded.ids) <= 4
        assert all(t > 2 for t in decoded.ids)
        if not decoded.finished:
            assert len(decoded.ids) == 4
        assert decoded.score <= 0.0
        assert decoded.text == " ".join(decoded.words)


def test_inputs_are_checked_against_the_variant() -> None:
    vocab = tiny_vocab()
    raw = _model("vanilla", vocab)
    tok = _model("explicit", vocab)
    with pytest.raises(ValueError, match=r"inputs: expected float frames of shape \[T, 22\]"):
        greedy_decode(raw, np.zeros((5, 21), np.float32), vocab)
    with pytest.raises(ValueError, match="NaN"):
        greedy_decode(raw, np.full((5, 22), np.nan, np.float32), vocab)
    with pytest.raises(ValueError, match="empty sequence"):
        greedy_decode(raw, np.zeros((0, 22), np.float32), vocab)
    with pytest.raises(ValueError, match="integer token ids"):
        greedy_decode(tok, np.zeros((5, 22), np.float32), vocab)
    with pytest.raises(ValueError, match=r"token ids must be in \[0, 30\)"):
        beam_search(tok, np.array([1, 30]), vocab)
    with pytest.raises(ValueError, match="vocab"):
        greedy_decode(raw, np.zeros((5, 22), np.float32), WordVocabulary.build([["a"]]))
    with pytest.raises(ValueError, match="beam_size"):
        beam_search(raw, np.zeros((5, 22), np.float32), vocab, beam_size=0)


def test_paper_sized_model_captions_a_long_action() -> None:
    """A 130-token action through a paper-sized model (its speed is measured by decode_benchmark and bench_live)."""
    vocab = WordVocabulary.build([[f"w{i}" for i in range(80)]])
    torch.manual_seed(0)
    model = CaptionModel(Seq2SeqConfig(variant="hybrid", word_vocab_size=len(vocab), token_vocab_size=350)).eval()
    x = np.random.default_rng(0).integers(0, 350, size=130)
    greedy = greedy_decode(model, x, vocab)
    beam = beam_search(model, x, vocab, beam_size=5)
    for decoded in (greedy, beam):
        assert np.isfinite(decoded.score) and decoded.attention is not None
    assert beam_search(model, x, vocab, beam_size=5).words == beam.words  # deterministic
