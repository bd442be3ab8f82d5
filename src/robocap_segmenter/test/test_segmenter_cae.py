"""Convolutional autoencoder: shapes, deterministic training, decreasing loss, batch-invariant embeddings."""

from dataclasses import replace

import numpy as np
import pytest
import torch

from robocap_msgs_py.config import from_dict, to_dict
from robocap_msgs_py.frame_layout import IMAGE_HEIGHT, IMAGE_WIDTH
from robocap_segmenter.cae import (
    CAEConfig,
    ConvAutoencoder,
    embed_images,
    images_to_tensor,
    reconstruction_mse,
    train_cae,
)
from robocap_segmenter.errors import SegmenterInputError
from robocap_segmenter.synthetic import coloured_shapes

torch.set_num_threads(1)

TINY = CAEConfig(channels=(4, 8), input_downsample=4, target_downsample=8, epochs=5, batch_size=8,
                 learning_rate=3e-3, seed=7)


def test_shapes_of_the_default_model() -> None:
    model = ConvAutoencoder(CAEConfig()).eval()
    x = images_to_tensor(coloured_shapes(2, seed=0)[0])
    assert x.shape == (2, 3, 120, 160) and float(x.max()) <= 1.0
    assert model.encode(x).shape == (2, 10)
    assert model(x).shape == model.target(x).shape == (2, 3, 30, 40)


@pytest.mark.parametrize("cfg", [CAEConfig(input_downsample=1, target_downsample=5, channels=(4, 4, 4, 4)),
                                 CAEConfig(input_downsample=8, target_downsample=8, channels=(4,))])
def test_other_geometries_reconstruct_the_target_size(cfg: CAEConfig) -> None:
    model = ConvAutoencoder(cfg)
    x = torch.rand(1, 3, 120, 160)
    assert model(x).shape == model.target(x).shape


def test_training_is_deterministic_and_the_loss_decreases() -> None:
    images, _ = coloured_shapes(24, seed=1)
    state = torch.random.get_rng_state()
    m1, losses1 = train_cae(images, TINY, progress=False)
    assert torch.equal(torch.random.get_rng_state(), state)  # the caller's RNG is untouched
    m2, losses2 = train_cae(images, TINY, progress=False)
    assert losses1 == losses2
    for (k1, v1), (k2, v2) in zip(m1.state_dict().items(), m2.state_dict().items(), strict=True):
        assert k1 == k2 and torch.equal(v1, v2), k1
    assert len(losses1) == TINY.epochs
    assert losses1[-1] < losses1[0]
    _, losses3 = train_cae(images, replace(TINY, seed=8), progress=False)
    assert losses3 != losses1
    assert reconstruction_mse(m1, images) < 0.1
    assert not m1.training


def test_subsampling_caps_the_training_set() -> None:
    images, _ = coloured_shapes(12, seed=2)
    cfg = replace(TINY, epochs=1, max_train_images=5)
    _, losses = train_cae(images, cfg, progress=False)
    assert len(losses) == 1


def test_an_image_embeds_the_same_whatever_else_is_in_the_call() -> None:
    model = ConvAutoencoder(CAEConfig())
    images, _ = coloured_shapes(20, seed=3)
    full = embed_images(model, images)
    assert full.shape == (20, 10) and full.dtype == np.float32
    for i in (0, 7, 19):
        np.testing.assert_array_equal(embed_images(model, images[i:i + 1]), full[i:i + 1])
    np.testing.assert_array_equal(embed_images(model, images[::-1]), full[::-1])
    with torch.inference_mode():
        np.testing.assert_allclose(model.encode(images_to_tensor(images)).numpy(), full, rtol=1e-4, atol=1e-5)


def test_images_become_the_tensor_torchs_own_conversion_gives_bit_for_bit() -> None:
    images, _ = coloured_shapes(3, seed=4)
    # contiguous, one frame, one frame with a batch stride of 0 (image[None]), negative strides
    for batch in (images, images[:1], images[0][None], images[::-1], images[:, ::-1]):
        reference = torch.from_numpy(np.array(batch, dtype=np.uint8, order="C", copy=True)).permute(0, 3, 1, 2)
        reference = reference.float().div_(255.0)
        got = images_to_tensor(batch)
        assert torch.equal(got, reference) and got.stride() == reference.stride()
    frozen = np.frombuffer(images[0].tobytes(), dtype=np.uint8).reshape(1, *images.shape[1:])  # a read-only buffer
    got = images_to_tensor(frozen)
    got[0, 0, 0, 0] = 2.0  # a private copy: writable, the buffer unchanged
    assert frozen[0, 0, 0, 0] == images[0, 0, 0, 0]


def test_one_image_through_the_trunk_gives_torchs_own_bits() -> None:
    """trunk_of_image (OpenCV's scaling and 2x2 area pool) against torch's avg_pool2d path: the same bits, on
    random pixels (every uint8 value, every rounding case of the sums) and on shapes."""
    model = ConvAutoencoder(CAEConfig())
    rng = np.random.default_rng(6)
    images = [rng.integers(0, 256, (IMAGE_HEIGHT, IMAGE_WIDTH, 3), dtype=np.uint8) for _ in range(40)]
    images += list(coloured_shapes(5, seed=6)[0])
    with torch.inference_mode():
        for image in images:
            x = images_to_tensor(np.stack([image]))  # (a real batch of one: image[None]'s strides differ, below)
            pooled = torch.nn.functional.avg_pool2d(x, 2)
            assert torch.equal(model.trunk_of_image(image), model.encoder_conv(pooled).flatten(1))
            assert torch.equal(model.trunk_of_image(image), model.trunk(x))
        other = ConvAutoencoder(TINY)  # another pool factor: torch's own path
        assert torch.equal(other.trunk_of_image(images[0]), other.trunk(images_to_tensor(np.stack([images[0]]))))


def test_a_live_frame_embeds_as_its_episode_does_whatever_its_strides() -> None:
    """The live node embeds ``frame.image[None]`` (a batch axis of stride 0): torch once took that for another
    memory layout and its convolutions gave other bits than for the same image inside an episode."""
    model = ConvAutoencoder(CAEConfig())
    images, _ = coloured_shapes(4, seed=8)
    full = embed_images(model, images)
    for i in range(4):
        for one in (images[i][None], np.stack([images[i]]), images[i:i + 1], images[i][None, ::1, ::-1][:, :, ::-1]):
            np.testing.assert_array_equal(embed_images(model, one), full[i:i + 1])


def test_embeddings_follow_the_weights_when_they_change() -> None:
    model = ConvAutoencoder(TINY)
    images, _ = coloured_shapes(2, seed=5)
    before = embed_images(model, images)
    with torch.no_grad():
        model.encoder_fc.weight.mul_(2.0)  # in place, as an optimiser step or load_state_dict does
        model.encoder_fc.bias.add_(1.0)
    after = embed_images(model, images)
    fresh = ConvAutoencoder(TINY)
    fresh.load_state_dict(model.state_dict())
    np.testing.assert_array_equal(after, embed_images(fresh, images))
    assert not np.array_equal(before, after)


def test_bad_images_are_rejected_clearly() -> None:
    model = ConvAutoencoder(TINY)
    with pytest.raises(SegmenterInputError, match=r"images: expected shape \[N, 120, 160, 3\], got \[2, 160, 120, 3\]"):
        embed_images(model, np.zeros((2, 160, 120, 3), dtype=np.uint8))
    with pytest.raises(SegmenterInputError, match="dtype uint8"):
        embed_images(model, np.zeros((1, 120, 160, 3), dtype=np.float32))
    with pytest.raises(SegmenterInputError, match="at least one"):
        train_cae(np.zeros((0, 120, 160, 3), dtype=np.uint8), TINY, progress=False)


def test_config_validation() -> None:
    assert CAEConfig().embedding_dim == 10
    assert from_dict(CAEConfig, to_dict(CAEConfig())) == CAEConfig()
    with pytest.raises(ValueError, match="embedding_dim"):
        CAEConfig(embedding_dim=0)
    with pytest.raises(ValueError, match="target_downsample"):
        CAEConfig(input_downsample=4, target_downsample=2)
    with pytest.raises(ValueError, match="channels"):
        CAEConfig(channels=())
    with pytest.raises(ValueError, match="bogus: unknown field of CAEConfig"):
        from_dict(CAEConfig, {"bogus": 1})
