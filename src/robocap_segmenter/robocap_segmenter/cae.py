"""Convolutional autoencoder (Masci et al. 2011 style) embedding one 160x120 RGB arm-camera image into 10 numbers.

Architecture (defaults): the image is scaled to [0, 1] and average-pooled by ``input_downsample`` (2: 60x80); the
encoder is strided 3x3 convolutions with ReLU (channels 16, 32, 64: 30x40, 15x20, 8x10) and one linear layer to the
embedding (linear, unbounded). The decoder mirrors it (linear, nearest upsampling + 3x3 conv + ReLU per stage, sigmoid
output) but only up to a small target: the input average-pooled by ``target_downsample`` (4: 30x40). Reconstructing a
small image makes the 10 numbers spend their capacity on coarse layout and colour instead of edges and texture.

Keeping object colour (our improvement over the paper, whose captions often named the wrong object): a plain 10-d
autoencoder spends its code on the large background and loses the small object's colour. So a linear head from the
embedding must also predict the square root of the image's coarse RGB histogram (``histogram_bins``^3 bins, fraction
of pixels per bin); the square root makes a small object's few pixels count, and the head being linear makes colour
presence linear in the embedding, i.e. visible to K-means' Euclidean distance. On synthetic coloured shapes
(``python -m robocap_segmenter.benchmark``; 1500 images, 30 epochs) ``histogram_weight`` 0 / 4 / 16 / 48 gave
held-out reconstruction MSE 0.0056 / 0.0081 / 0.0098 / 0.0152, 5-NN object-colour accuracy 0.34 / 0.49 / 0.53 / 0.61
and linear-probe accuracy 0.16 / 0.32 / 0.42 / 0.47 (chance 0.13); 16 is the default. ``chroma_weight`` (weight
``1 + w * (max(rgb) - min(rgb))`` per target pixel) did not help there and is off by default.

Only the encoder runs at inference time; the decoder is kept in the state so training can resume.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np
import numpy.typing as npt
import torch
import torch.nn.functional as F  # noqa: N812
from torch import nn
from tqdm import tqdm

from robocap_msgs_py.config import ConfigError, setting, validate
from robocap_msgs_py.frame_layout import IMAGE_CHANNELS, IMAGE_HEIGHT, IMAGE_WIDTH
from robocap_segmenter.errors import SegmenterInputError


@dataclass(frozen=True)
class CAEConfig:
    """Convolutional autoencoder and its training. ``embedding_dim`` = 10 as in the paper (section 2.2)."""

    embedding_dim: int = setting(10, "Width of the image embedding (paper: 10)", range=(1, 4096))
    channels: tuple[int, ...] = setting((16, 32, 64), "Output channels of the strided encoder convolutions (each "
                                                      "halves height and width), 1 to 5 of them", range=(1, 512))
    input_downsample: int = setting(2, "Average-pool factor of the 120x160 image before the encoder",
                                    choices=(1, 2, 4, 8))
    target_downsample: int = setting(4, "Average-pool factor of the reconstruction target (>= input_downsample, "
                                        "divides 120 and 160)", range=(1, IMAGE_HEIGHT))
    chroma_weight: float = setting(0.0, "Extra weight of saturated target pixels in the reconstruction loss "
                                        "(0 = plain MSE)", range=(0.0, 100.0))
    histogram_bins: int = setting(4, "Bins per RGB channel of the colour-histogram target (bins ** 3 in all)",
                                  range=(2, 8))
    histogram_weight: float = setting(16.0, "Weight of the colour-histogram loss (0 disables it and its head)",
                                      range=(0.0, 100.0))
    epochs: int = setting(20, "CAE training epochs", range=(1, 10_000))
    batch_size: int = setting(64, "CAE training images per batch", range=(1, 100_000))
    learning_rate: float = setting(1e-3, "Adam learning rate of the CAE", range=(0.0, 1.0), open=(True, False))
    weight_decay: float = setting(0.0, "Adam weight decay of the CAE", range=(0.0, 1.0), open=(False, True))
    seed: int = setting(0, "Seed of the CAE's initialisation, batch order and training subset", range=(0, 2**32 - 1),
                        derived=True)
    max_train_images: int = setting(10_000, "Train on at most this many images (a seeded random subset of all "
                                            "training frames)", range=(1, 10_000_000))

    def __post_init__(self) -> None:
        validate(self)
        if not 1 <= len(self.channels) <= 5:
            raise ConfigError("channels", f"must be 1 to 5 channel counts, got {len(self.channels)}")
        if (self.target_downsample < self.input_downsample or IMAGE_HEIGHT % self.target_downsample
                or IMAGE_WIDTH % self.target_downsample):
            raise ConfigError("target_downsample", f"must be >= input_downsample ({self.input_downsample}) and divide "
                                                   f"{IMAGE_HEIGHT} and {IMAGE_WIDTH}, got {self.target_downsample}")


def _conv_out(n: int) -> int:
    return (n + 1) // 2  # 3x3, stride 2, padding 1


class ConvAutoencoder(nn.Module):
    """Encoder ``[N,3,120,160] float in [0,1] -> [N, embedding_dim]`` and a decoder to the small target image."""

    def __init__(self, config: CAEConfig | None = None) -> None:
        super().__init__()
        self.config = config or CAEConfig()
        cfg = self.config
        h, w = IMAGE_HEIGHT // cfg.input_downsample, IMAGE_WIDTH // cfg.input_downsample
        sizes = [(h, w)]
        enc: list[nn.Module] = []
        in_c = IMAGE_CHANNELS
        for c in cfg.channels:
            enc += [nn.Conv2d(in_c, c, kernel_size=3, stride=2, padding=1), nn.ReLU()]
            in_c = c
            h, w = _conv_out(h), _conv_out(w)
            sizes.append((h, w))
        self.encoder_conv = nn.Sequential(*enc)
        self._bottleneck_shape = (in_c, h, w)
        self.encoder_fc = nn.Linear(in_c * h * w, cfg.embedding_dim)

        self.target_size = (IMAGE_HEIGHT // cfg.target_downsample, IMAGE_WIDTH // cfg.target_downsample)
        self.decoder_fc = nn.Linear(cfg.embedding_dim, in_c * h * w)
        # Walk the encoder sizes back up until the target resolution is reached.
        stages: list[nn.Module] = []
        self._up_sizes: list[tuple[int, int]] = []
        chans = [IMAGE_CHANNELS, *cfg.channels]
        c = in_c
        for level in range(len(cfg.channels) - 1, -1, -1):
            size = sizes[level]
            out_c = max(chans[level], 8)
            stages.append(nn.Conv2d(c, out_c, kernel_size=3, padding=1))
            self._up_sizes.append(size)
            c = out_c
            if size[0] >= self.target_size[0]:
                break
        self.decoder_convs = nn.ModuleList(stages)
        self.decoder_out = nn.Conv2d(c, IMAGE_CHANNELS, kernel_size=3, padding=1)
        self.histogram_head = nn.Linear(cfg.embedding_dim, cfg.histogram_bins ** 3)

    def trunk(self, x: torch.Tensor) -> torch.Tensor:
        """Convolutional part of the encoder: [N,3,120,160] -> flattened features [N, C*h*w]."""
        if self.config.input_downsample > 1:
            x = F.avg_pool2d(x, self.config.input_downsample)
        return self.encoder_conv(x).flatten(1)

    def trunk_of_image(self, image: npt.NDArray[np.uint8]) -> torch.Tensor:
        """``trunk(images_to_tensor(image[None]))`` of one uint8 [120,160,3] image, bit for bit, with the scaling
        and the 2x2 average pool done by OpenCV (a third of torch's time for one live frame: its 2x2 area resize of
        float32 adds a + b, then c, then d, and scales by 1/4, as torch's avg_pool2d does; test_segmenter_cae
        checks the two equal on random images)."""
        check_images(image[None], "image")
        if self.config.input_downsample != 2:
            return self.trunk(images_to_tensor(image[None]))
        scaled = cv2.LUT(image, _UNIT_SCALE)
        pooled = cv2.resize(scaled, (IMAGE_WIDTH // 2, IMAGE_HEIGHT // 2), interpolation=cv2.INTER_AREA)
        # (the strides torch's pool gives a channels-last input: [1, 3, 60, 80] over a [1, 60, 80, 3] buffer)
        x = torch.from_numpy(pooled.reshape(1, *pooled.shape)).permute(0, 3, 1, 2)
        # The layers called as functions, each ReLU in place: the same kernels and bits as encoder_conv(x), without
        # nn.Module's call machinery (a sixth of the live frame's convolution time, run cold between batches)
        for layer in self.encoder_conv:
            if type(layer) is nn.Conv2d:
                x = layer._conv_forward(x, layer.weight, layer.bias)
            elif type(layer) is nn.ReLU:
                x = torch.relu_(x) if not torch.is_grad_enabled() else torch.relu(x)
            else:
                x = layer(x)
        return x.flatten(1)

    def encode(self, x: torch.Tensor) -> torch.Tensor:
        """[N,3,120,160] float in [0,1] -> embedding [N, embedding_dim] (differentiable, used in training)."""
        return self.encoder_fc(self.trunk(x))

    def decode(self, z: torch.Tensor) -> torch.Tensor:
        """Embedding [N, E] -> reconstruction of the target image [N, 3, 120/td, 160/td] in [0, 1]."""
        y = F.relu(self.decoder_fc(z)).view(z.shape[0], *self._bottleneck_shape)
        for conv, size in zip(self.decoder_convs, self._up_sizes, strict=True):
            y = F.relu(conv(F.interpolate(y, size=size, mode="nearest")))
        y = torch.sigmoid(self.decoder_out(y))
        if tuple(y.shape[-2:]) != self.target_size:
            y = F.adaptive_avg_pool2d(y, self.target_size)
        return y

    def target(self, x: torch.Tensor) -> torch.Tensor:
        """The reconstruction target: the input average-pooled by ``target_downsample``."""
        return F.avg_pool2d(x, self.config.target_downsample) if self.config.target_downsample > 1 else x

    def colour_histogram(self, target: torch.Tensor) -> torch.Tensor:
        """Square root of the RGB histogram ``[N, bins**3]`` of a target batch (fraction of pixels per bin)."""
        bins = self.config.histogram_bins
        q = (target * bins).long().clamp_(0, bins - 1)
        idx = (q[:, 0] * bins + q[:, 1]) * bins + q[:, 2]
        n = target.shape[0]
        offsets = torch.arange(n, device=target.device).view(n, 1, 1) * bins ** 3
        counts = torch.bincount((idx + offsets).flatten(), minlength=n * bins ** 3).view(n, bins ** 3)
        return (counts.float() / idx[0].numel()).sqrt()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Reconstruction of ``target(x)``."""
        return self.decode(self.encode(x))


def check_images(images: npt.ArrayLike, name: str = "images") -> npt.NDArray[np.uint8]:
    """Validate a uint8 [N, 120, 160, 3] RGB batch."""
    a = np.asarray(images)
    want = (IMAGE_HEIGHT, IMAGE_WIDTH, IMAGE_CHANNELS)
    if a.ndim != 4 or tuple(a.shape[1:]) != want:
        raise SegmenterInputError(f"{name}: expected shape [N, {want[0]}, {want[1]}, {want[2]}], got {list(a.shape)}")
    if a.dtype != np.uint8:
        raise SegmenterInputError(f"{name}: expected dtype uint8 (rgb8), got {a.dtype}")
    return a


_UNIT_SCALE = np.arange(256, dtype=np.float32) / np.float32(255.0)
"""uint8 -> float32 in [0, 1]: the values images_to_tensor gives (float32 division by 255), as a lookup table."""


def images_to_tensor(images: npt.NDArray[np.uint8]) -> torch.Tensor:
    """uint8 [N, H, W, 3] -> float32 [N, 3, H, W] in [0, 1], laid out channels-last in memory. Always a private copy:
    the input may be a read-only message buffer (torch warns about those) or a view with negative strides (which
    torch refuses). Converted by numpy in one pass (4x faster than torch's permute + float for one live frame), to
    the very strides and values torch's conversion gave, so the convolutions see the same input bit for bit."""
    pixels = np.ascontiguousarray(images, dtype=np.uint8)
    # Canonical strides on size-1 axes too: ``image[None]`` has a batch stride of 0, which torch took for another
    # memory layout, and its convolutions then gave other bits than for the same image inside a batch.
    pixels = pixels.reshape(-1).reshape(pixels.shape).transpose(0, 3, 1, 2)
    return torch.from_numpy(pixels.astype(np.float32, order="K")).div_(255.0)


def reconstruction_loss(model: ConvAutoencoder, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(training loss, plain reconstruction MSE) of a float batch [N,3,120,160].

    Training loss = (chroma-weighted) MSE of the small target image + ``histogram_weight`` * MSE between the linear
    histogram head's output and the square-rooted colour histogram of the target.
    """
    cfg = model.config
    target = model.target(x)
    z = model.encode(x)
    err = (model.decode(z) - target).square()
    mse = err.mean()
    loss = mse
    if cfg.chroma_weight > 0:
        chroma = target.amax(dim=1, keepdim=True) - target.amin(dim=1, keepdim=True)
        weight = 1.0 + cfg.chroma_weight * chroma
        loss = (err * weight).sum() / (weight.sum() * err.shape[1])
    if cfg.histogram_weight > 0:
        hist = model.colour_histogram(target)
        loss = loss + cfg.histogram_weight * (model.histogram_head(z) - hist).square().mean()
    return loss, mse


@contextlib.contextmanager
def _deterministic() -> Iterator[None]:
    previous = torch.are_deterministic_algorithms_enabled()
    previous_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(previous, warn_only=previous_warn)


def train_cae(images: npt.ArrayLike, config: CAEConfig | None = None,
              progress: bool = True) -> tuple[ConvAutoencoder, list[float]]:
    """Train on uint8 images [N,120,160,3] with Adam; returns the model (eval mode) and mean loss per epoch.

    Deterministic for a seed on a given machine and torch thread count: the weights are initialised under
    ``torch.manual_seed(seed)`` (inside ``fork_rng``, so the caller's global RNG is untouched), batches are shuffled by
    a seeded ``torch.Generator`` and deterministic algorithms are requested during training.
    """
    config = config or CAEConfig()
    data = check_images(images)
    if data.shape[0] < 1:
        raise SegmenterInputError("images: need at least one image to train the CAE")
    if data.shape[0] > config.max_train_images:
        rng = np.random.default_rng(config.seed)
        keep = np.sort(rng.choice(data.shape[0], size=config.max_train_images, replace=False))
        data = data[keep]
    n = data.shape[0]
    with torch.random.fork_rng(devices=[]), _deterministic():
        torch.manual_seed(config.seed)
        model = ConvAutoencoder(config)
        gen = torch.Generator().manual_seed(config.seed)
        opt = torch.optim.Adam(model.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
        model.train()
        losses: list[float] = []
        bar = tqdm(range(config.epochs), desc="CAE training", disable=not progress)
        for _epoch in bar:
            order = torch.randperm(n, generator=gen).numpy()
            total = 0.0
            for s in range(0, n, config.batch_size):
                idx = np.sort(order[s:s + config.batch_size])
                x = images_to_tensor(data[idx])
                loss, _ = reconstruction_loss(model, x)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += float(loss.detach()) * len(idx)
            losses.append(total / n)
            bar.set_postfix(loss=f"{losses[-1]:.5f}")
    model.eval()
    return model, losses


def _fc_float64(model: ConvAutoencoder) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """The encoder's final linear layer (weight, bias) in float64, converted once per change of the weights (the
    live node embeds one frame at a time, and converting 51,200 weights each time cost more than the product)."""
    weight, bias = model.encoder_fc.weight, model.encoder_fc.bias
    key = (weight.data_ptr(), weight._version, bias.data_ptr(), bias._version)
    cached = model.__dict__.get("_fc_float64_cache")
    if cached is None or cached[0] != key:
        cached = (key, weight.detach().double().numpy(), bias.detach().double().numpy())
        model.__dict__["_fc_float64_cache"] = cached
    return cached[1], cached[2]


def _project_exact(model: ConvAutoencoder, feats: npt.NDArray[np.float32]) -> npt.NDArray[np.float32]:
    """The encoder's final linear layer in float64 with a fixed per-row summation order (batch-invariant)."""
    w, b = _fc_float64(model)
    prod = feats.astype(np.float64)[:, None, :] * w[None, :, :]
    return (np.add.reduce(prod, axis=2) + b).astype(np.float32)


def embed_images(model: ConvAutoencoder, images: npt.ArrayLike) -> npt.NDArray[np.float32]:
    """Embeddings float32 [N, embedding_dim] of uint8 images [N,120,160,3] (eval mode, no grad).

    Each image is embedded on its own, so the live node (one frame at a time) and offline code (whole episodes) get
    bitwise the same numbers on any CPU: oneDNN and torch's own convolutions pick kernels by batch size, and a batch of
    several images gave results 1e-8 apart from one image at a time on an AMD EPYC (Zen 3). One at a time costs nothing
    (0.6 ms per image, as fast as batches of 32 there), and gave the same bits with 1 or 2 threads, oneDNN on or off.
    The final linear layer, whose BLAS path differs between one row and many, is evaluated in float64 numpy with a fixed
    summation order.
    """
    data = check_images(images)
    out = np.empty((data.shape[0], model.config.embedding_dim), dtype=np.float32)
    was_training = model.training
    if was_training:  # (switching modes walks every submodule: 0.7 ms a call, more than the convolutions)
        model.eval()
    try:
        with torch.inference_mode():
            for i in range(data.shape[0]):
                feats = model.trunk_of_image(np.ascontiguousarray(data[i])).numpy()
                out[i:i + 1] = _project_exact(model, feats)
    finally:
        if was_training:
            model.train()
    return out


def reconstruction_mse(model: ConvAutoencoder, images: npt.ArrayLike, batch_size: int = 256) -> float:
    """Plain mean squared error (pixel values in [0, 1]) of the reconstruction of the downsampled target."""
    data = check_images(images)
    total = 0.0
    was_training = model.training
    model.eval()
    try:
        with torch.inference_mode():
            for s in range(0, data.shape[0], batch_size):
                x = images_to_tensor(data[s:s + batch_size])
                total += float(reconstruction_loss(model, x)[1]) * x.shape[0]
    finally:
        model.train(was_training)
    return total / max(1, data.shape[0])
