"""Segmenter benchmark: per-frame latency of the live path and CAE quality on synthetic coloured shapes.

    python -m robocap_segmenter.benchmark --out segmenter_bench.json [--train-images 1500 --epochs 30 --threads 1]
        [--cae-histogram-weight 16 ...: any CAEConfig field]

Prints a table and writes the same numbers as JSON (atomically). Quality: reconstruction MSE of the downsampled target
(pixel values in [0, 1]) and how well the 10-d embedding keeps the object's colour (8 classes + "no object"): accuracy
of a logistic-regression probe and of a 5-nearest-neighbour probe on standardised embeddings of held-out images.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from sklearn.linear_model import LogisticRegression
from sklearn.neighbors import KNeighborsClassifier
from sklearn.preprocessing import StandardScaler

from robocap_msgs_py.cli import OneLineParser, int_option
from robocap_msgs_py.config import add_options, to_dict
from robocap_msgs_py.files import atomic_write_json
from robocap_segmenter.bpe import BPEConfig, IncrementalBPEEncoder, learn_bpe
from robocap_segmenter.cae import CAEConfig, ConvAutoencoder, embed_images, reconstruction_mse, train_cae
from robocap_segmenter.frame_features import Standardizer, build_frame_vectors
from robocap_segmenter.quantizer import NearestCentroidQuantizer
from robocap_segmenter.synthetic import coloured_shapes


def _time_ms(fn: Callable[[], object], repeats: int) -> float:
    fn()
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - t) / repeats * 1e3)
    return best


def latency(model: ConvAutoencoder, seed: int = 0) -> dict[str, float]:
    """Milliseconds per call: CAE single image, CAE batched (per image), quantiser, BPE push, whole live frame."""
    rng = np.random.default_rng(seed)
    images, _ = coloured_shapes(256, seed=seed)
    one = images[:1]
    scaler = Standardizer.fit(rng.normal(size=(100, 22)))
    quant = NearestCentroidQuantizer(rng.normal(size=(150, 22)))
    seqs = [rng.integers(0, 150, size=40).repeat(rng.integers(1, 6, size=40)).tolist() for _ in range(100)]
    bpe = learn_bpe(seqs, 150, BPEConfig())
    joints, twist = np.zeros((1, 9), np.float32), np.zeros((1, 3), np.float32)
    frame = rng.normal(size=(1, 22)).astype(np.float32)
    stream = iter(int(v) for s in seqs * 1000 for v in s)
    enc = IncrementalBPEEncoder(bpe)

    def live_frame() -> None:
        f = scaler.transform(build_frame_vectors(joints, twist, embed_images(model, one)))
        enc.push(int(quant.predict(f)[0]))

    return {
        "cae_single_ms": _time_ms(lambda: embed_images(model, one), 200),
        "cae_batched_ms_per_image": _time_ms(lambda: embed_images(model, images), 2) / len(images),
        "quantizer_single_ms": _time_ms(lambda: quant.predict(frame), 2000),
        "bpe_push_ms": _time_ms(lambda: enc.push(next(stream)), 2000),
        "live_frame_total_ms": _time_ms(live_frame, 200),
    }


BENCHMARK_CAE = CAEConfig(epochs=30)
"""The CAE the benchmark trains unless options change it (the cae.py docstring's figures: 30 epochs)."""


def quality(config: CAEConfig, train_images: int, seed: int,
            progress: bool) -> tuple[ConvAutoencoder, dict[str, object]]:
    """Train on synthetic shapes and measure reconstruction error and colour probes on held-out images."""
    tr, ytr = coloured_shapes(train_images, seed=seed, empty_fraction=0.1)
    te, yte = coloured_shapes(500, seed=seed + 1, empty_fraction=0.1)
    t = time.perf_counter()
    model, losses = train_cae(tr, config, progress=progress)
    train_s = time.perf_counter() - t
    etr, ete = embed_images(model, tr), embed_images(model, te)
    sc = StandardScaler().fit(etr)
    lin = LogisticRegression(max_iter=3000).fit(sc.transform(etr), ytr).score(sc.transform(ete), yte)
    knn = KNeighborsClassifier(5).fit(sc.transform(etr), ytr).score(sc.transform(ete), yte)
    return model, {"train_s": train_s, "final_loss": losses[-1], "recon_mse_train": reconstruction_mse(model, tr),
                   "recon_mse_test": reconstruction_mse(model, te), "colour_probe_linear": float(lin),
                   "colour_probe_knn5": float(knn), "chance": float(np.bincount(yte + 1).max() / len(yte))}


def main(argv: Sequence[str] | None = None) -> int:
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("segmenter_bench.json"))
    parser.add_argument("--train-images", type=int_option(1), default=1500, help="synthetic training images")
    parser.add_argument("--threads", type=int_option(1), default=1)
    parser.add_argument("--seed", type=int_option(0), default=0, help="seed of the images and the CAE")
    parser.add_argument("--skip-quality", action="store_true", help="latency only (untrained CAE)")
    options = add_options(parser, CAEConfig, prefix="cae.", aliases={"--epochs": ["epochs"]}, defaults=BENCHMARK_CAE,
                          title="the CAE (its config)")
    args = parser.parse_args(argv)
    torch.set_num_threads(args.threads)
    config = options.build(CAEConfig, args, replace(BENCHMARK_CAE, seed=args.seed))
    result: dict[str, object] = {"threads": args.threads, "cae_config": to_dict(config)}
    if args.skip_quality:
        model = ConvAutoencoder(config).eval()
    else:
        model, q = quality(config, args.train_images, args.seed, progress=True)
        result["quality"] = q
    result["latency"] = latency(model, args.seed)
    rows: list[tuple[str, object]] = []
    for section in ("latency", "quality"):
        values = result.get(section)
        if isinstance(values, dict):
            rows += list(values.items())
    width = max(len(k) for k, _ in rows)
    print(f"{'metric':<{width}}  value")
    for k, v in rows:
        print(f"{k:<{width}}  {v:.4f}" if isinstance(v, float) else f"{k:<{width}}  {v}")
    atomic_write_json(args.out, result)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
