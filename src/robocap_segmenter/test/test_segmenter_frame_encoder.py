"""FrameEncoder: fitting, safetensors + JSON round trip, live (frame by frame) == offline."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from robocap_segmenter.bpe import BPEConfig
from robocap_segmenter.cae import CAEConfig
from robocap_segmenter.errors import SegmenterInputError, SegmenterStateError
from robocap_segmenter.frame_encoder import FrameEncoder, fit_frame_encoder
from robocap_segmenter.quantizer import KMeansConfig
from robocap_segmenter.synthetic import coloured_shapes

torch.set_num_threads(1)

TINY_CAE = CAEConfig(channels=(4, 8), input_downsample=4, target_downsample=8, epochs=2, batch_size=8)


def _episodes(n: int, t: int, seed: int) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    rng = np.random.default_rng(seed)
    images, _ = coloured_shapes(n * t, seed=seed)
    eps = []
    for i in range(n):
        phase = np.linspace(0.0, 1.0, t)[:, None]
        joints = (np.sin(phase * (i + 1) * np.arange(1, 10)) + rng.normal(0, 0.01, (t, 9))).astype(np.float32)
        twist = np.round(rng.normal(0, 0.2, (t, 3)), 1).astype(np.float32)
        eps.append((joints, twist, images[i * t:(i + 1) * t]))
    return eps


@pytest.fixture(scope="module")
def fitted() -> tuple[FrameEncoder, object]:
    return fit_frame_encoder(_episodes(4, 12, seed=0), TINY_CAE, KMeansConfig(k=6, n_init=1),
                             BPEConfig(num_merges=10, min_frequency=2), seed=3, progress=False)


def test_fit_report(fitted: tuple[FrameEncoder, object]) -> None:
    enc, report = fitted
    assert enc.k == 6 and enc.frame_dim == 22
    assert report.k == 6 and report.num_frames == 48 and report.num_episodes == 4  # type: ignore[attr-defined]
    assert len(report.cae_losses) == 2 and report.elbow_ks == ()  # type: ignore[attr-defined]
    assert report.cae_config.seed == 3 and report.kmeans_config.seed == 3  # type: ignore[attr-defined]
    assert enc.vocab_size == 6 + report.num_merges  # type: ignore[attr-defined]
    json.dumps(report.to_dict())  # type: ignore[attr-defined]


def test_round_trip_through_safetensors_and_json(fitted: tuple[FrameEncoder, object], tmp_path: Path) -> None:
    enc, _ = fitted
    tensors = enc.state_tensors()
    assert {"scaler.mean", "scaler.std", "kmeans.centroids"} <= set(tensors)
    assert any(k.startswith("cae.encoder_conv.") for k in tensors)
    save_file(tensors, str(tmp_path / "segmenter.safetensors"))
    (tmp_path / "segmenter.json").write_text(json.dumps(enc.config_dict()))
    back = FrameEncoder.from_state(load_file(str(tmp_path / "segmenter.safetensors")),
                                   json.loads((tmp_path / "segmenter.json").read_text()))
    for joints, twist, images in _episodes(2, 9, seed=5):
        f1, f2 = enc.features(joints, twist, images), back.features(joints, twist, images)
        np.testing.assert_array_equal(f1, f2)
        np.testing.assert_array_equal(enc.cluster_ids(f1), back.cluster_ids(f2))
        assert enc.encode_episode(joints, twist, images) == back.encode_episode(joints, twist, images)
    assert back.config_dict() == enc.config_dict()


def test_live_frame_by_frame_equals_offline(fitted: tuple[FrameEncoder, object]) -> None:
    enc, _ = fitted
    for joints, twist, images in _episodes(3, 10, seed=6):
        offline_feats = enc.features(joints, twist, images)
        offline_tokens = enc.tokens(enc.cluster_ids(offline_feats))
        live = enc.incremental()
        tokens: list[int] = []
        for i in range(len(joints)):
            f = enc.features(joints[i:i + 1], twist[i:i + 1], images[i:i + 1])
            np.testing.assert_array_equal(f, offline_feats[i:i + 1])
            tokens += live.push(int(enc.cluster_ids(f)[0]))
        tokens += live.flush()
        assert tokens == offline_tokens


def test_inconsistent_state_is_rejected(fitted: tuple[FrameEncoder, object]) -> None:
    enc, _ = fitted
    tensors, config = enc.state_tensors(), enc.config_dict()
    with pytest.raises(SegmenterStateError, match=r"missing 'kmeans\.centroids'"):
        FrameEncoder.from_state({k: v for k, v in tensors.items() if k != "kmeans.centroids"}, config)
    with pytest.raises(SegmenterStateError, match=r"config\.k"):
        FrameEncoder.from_state(tensors, {**config, "k": 7})
    with pytest.raises(SegmenterStateError, match="CAE weights"):
        FrameEncoder.from_state(tensors, {**config, "cae": {**config["cae"], "channels": [4, 9]}})  # type: ignore[dict-item]
    with pytest.raises(SegmenterStateError, match="format"):
        FrameEncoder.from_state(tensors, {**config, "format": "x"})


def test_bad_episodes_are_rejected_with_their_index() -> None:
    eps = _episodes(2, 4, seed=7)
    joints, twist, images = eps[1]
    with pytest.raises(SegmenterInputError, match=r"train_episodes\[1\].twist: expected shape \[T, 3\] with T = 4"):
        fit_frame_encoder([eps[0], (joints, twist[:3], images)], TINY_CAE, progress=False)
    with pytest.raises(SegmenterInputError, match=r"KMeansConfig.k = 150 exceeds"):
        fit_frame_encoder(eps, TINY_CAE, progress=False)


def test_elbow_is_used_when_k_is_none() -> None:
    _, report = fit_frame_encoder(_episodes(3, 10, seed=8), TINY_CAE,
                                  KMeansConfig(k=None, k_range=(2, 4, 6, 8), n_init=1), progress=False)
    assert report.elbow_ks == (2, 4, 6, 8) and len(report.elbow_inertias) == 4
    assert report.k in report.elbow_ks
