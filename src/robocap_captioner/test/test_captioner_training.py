"""Training: every variant overfits a tiny dataset; training is deterministic; bad examples are named."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from robocap_captioner.seq2seq import VARIANTS, beam_search, greedy_decode
from robocap_captioner.training import CaptionExample, TrainConfig, expand_examples, train_caption_model
from robocap_testing.captioner import TINY_CAPTIONS, tiny_config, tiny_examples, tiny_vocab

FAST = TrainConfig(batch_size=6, learning_rate=0.02, weight_decay=0.0, max_epochs=200, patience=200, seed=3)


@pytest.mark.parametrize("variant", VARIANTS)
def test_each_variant_overfits_six_distinct_actions(variant: str) -> None:
    vocab = tiny_vocab()
    config = tiny_config(variant, vocab)
    examples = tiny_examples(config.uses_tokens, vocab)
    model, history = train_caption_model(examples, examples, config, FAST, progress=False)
    assert history.best_val_loss < 0.05
    assert history.val_loss[history.best_epoch - 1] == history.best_val_loss
    for ex, caption in zip(examples, TINY_CAPTIONS, strict=True):
        assert greedy_decode(model, ex.inputs, vocab).text == caption
        assert beam_search(model, ex.inputs, vocab, beam_size=3).text == caption


def test_same_seed_gives_identical_weights_and_other_seed_differs() -> None:
    vocab = tiny_vocab()
    config = tiny_config("hybrid", vocab, dropout=0.5)
    examples = tiny_examples(True, vocab)
    short = TrainConfig(batch_size=4, max_epochs=3, patience=3, seed=11)
    torch.manual_seed(123)
    outside = torch.rand(1)
    a, hist_a = train_caption_model(examples, examples[:2], config, short, progress=False)
    b, hist_b = train_caption_model(examples, examples[:2], config, short, progress=False)
    c, _ = train_caption_model(examples, examples[:2], config, replace(short, seed=12), False)
    sa, sb, sc = a.state_dict(), b.state_dict(), c.state_dict()
    assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert hist_a == hist_b
    assert not all(torch.equal(sa[k], sc[k]) for k in sa)
    # the caller's global RNG stream is untouched by training
    torch.manual_seed(123)
    assert torch.equal(torch.rand(1), outside)


def test_shared_encoder_pass_trains_like_separate_passes_without_dropout() -> None:
    vocab = tiny_vocab()
    config = tiny_config("implicit", vocab)
    inputs = tiny_examples(False, vocab)
    # three references per action, sharing the input array as expand_examples does
    examples = [CaptionExample(ex.inputs, ex.caption_ids[:k]) for ex in inputs for k in (2, 4, 6)]
    cfg = TrainConfig(batch_size=7, max_epochs=2, patience=2, seed=5)
    shared, h1 = train_caption_model(examples, examples, config, cfg, progress=False)
    separate, h2 = train_caption_model(
        examples, examples, config, replace(cfg, share_encoder=False), progress=False
    )
    for name, t in shared.state_dict().items():
        torch.testing.assert_close(t, separate.state_dict()[name], rtol=1e-4, atol=1e-5)
    assert h1.val_loss == pytest.approx(h2.val_loss, rel=1e-5)


def test_best_validation_weights_are_restored_and_early_stopping() -> None:
    vocab = tiny_vocab()
    config = tiny_config("vanilla", vocab)
    train = tiny_examples(False, vocab)
    # validation inputs unrelated to training: val loss bottoms out early, then rises -> early stop
    rng = np.random.default_rng(99)
    val = [CaptionExample(rng.standard_normal((8, 22)).astype(np.float32), ex.caption_ids[::-1]) for ex in train]
    cfg = TrainConfig(batch_size=6, learning_rate=0.02, max_epochs=200, patience=5, seed=0)
    model, history = train_caption_model(train, val, config, cfg, progress=False)
    assert history.stopped_early
    assert history.epochs_run == history.best_epoch + 5
    from robocap_captioner.training import caption_loss

    assert caption_loss(model, val) == pytest.approx(history.best_val_loss, rel=1e-5)
    assert not model.training


def test_bad_examples_are_rejected_with_their_index() -> None:
    vocab = tiny_vocab()
    config = tiny_config("implicit", vocab)
    good = tiny_examples(False, vocab)
    bad_shape = [*good, CaptionExample(np.zeros((5, 7), np.float32), [4])]
    with pytest.raises(ValueError, match=r"train\[6\]\.inputs"):
        train_caption_model(bad_shape, good, config, FAST, progress=False)
    bad_ids = [*good, CaptionExample(good[0].inputs, [2])]
    with pytest.raises(ValueError, match=r"val\[6\]\.caption_ids"):
        train_caption_model(good, bad_ids, config, FAST, progress=False)
    too_long = [CaptionExample(good[0].inputs, [4] * 13)]
    with pytest.raises(ValueError, match="max_caption_length"):
        train_caption_model(too_long, good, config, FAST, progress=False)
    with pytest.raises(ValueError, match="val: no examples"):
        train_caption_model(good, [], config, FAST, progress=False)


def test_expand_examples_pairs_each_reference_with_its_input() -> None:
    vocab = tiny_vocab()
    inputs = [np.zeros((3, 22), np.float32), np.ones((4, 22), np.float32)]
    refs = [[["bring", "the", "cup"], ["get", "the", "cup"]], [["drop", "the", "can"]]]
    examples = expand_examples(inputs, refs, vocab)
    assert len(examples) == 3
    assert examples[1].inputs is inputs[0] and examples[2].inputs is inputs[1]
    assert examples[1].caption_ids[0] == 3  # "get" is not in the training vocabulary -> <unk>


def test_train_config_validation_names_the_field() -> None:
    with pytest.raises(ValueError, match="batch_size"):
        TrainConfig(batch_size=0)
    with pytest.raises(ValueError, match="learning_rate"):
        TrainConfig(learning_rate=0.0)
    with pytest.raises(ValueError, match="patience"):
        TrainConfig(patience=0)
    assert TrainConfig() == TrainConfig(64, 1e-3, 1e-6, 60, 10, 0.0, 5.0, 0)
