"""`slots` model bundles: the slot classifier beside its frame encoder, saved and loaded exactly (golden captions),
damaged ones refused by file and field, and captions through `ModelBundle.caption` and the captioner node."""

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from robocap_captioner.model_bundle import (
    SLOT_MODEL_FILE,
    BundleError,
    check_bundle,
    load_bundle,
    save_bundle,
    save_slot_bundle,
)
from robocap_captioner.seq2seq import CaptionModel
from robocap_captioner.slot_classifier import (
    BEST_SLOTS,
    SlotConfig,
    SlotModel,
    fit_slot_model,
    frame_features,
    parse_variant,
)
from robocap_data.bundle import MANIFEST_FILE
from robocap_testing.captioner import (
    GRASP_HAND_STD,
    FakeFrameEncoder,
    fake_frame_encoder,
    grasp_frames,
    tiny_config,
    tiny_vocab,
)

PROVENANCE = {"dataset_seed": 7, "fold": -1, "train_seed": 0}
GOLDEN = [
    "bring the ornament from the kitchen counter",
    "pick up the toy dog from the table",
    "bring the apple from the kitchen counter",
    "pick up the blocks from the table",
]
"""The captions of the first four `grasp_frames(9)` probes (both pairs of objects of about the same width)."""


def _model(seed: int = 2) -> SlotModel:
    frames, truths = grasp_frames(seed)
    return fit_slot_model([frame_features(f, GRASP_HAND_STD) for f in frames], truths, "slots",
                          SlotConfig(n_estimators=20, seed=3), GRASP_HAND_STD)


def _load(path: Path) -> Any:
    return load_bundle(path, frame_encoder_loader=FakeFrameEncoder.from_bundle)


def test_a_slots_bundle_round_trips_and_captions_its_golden_captions(tmp_path: Path) -> None:
    model = _model()
    save_slot_bundle(tmp_path / "b", model, fake_frame_encoder(), PROVENANCE, {"fully_correct": 100.0})
    assert (tmp_path / "b" / SLOT_MODEL_FILE).is_file() and not (tmp_path / "b" / "seq2seq.safetensors").exists()
    b = _load(tmp_path / "b")
    assert b.variant == "slots" and not b.uses_tokens and b.input_dim == 22 and isinstance(b.model, SlotModel)
    probe, _ = grasp_frames(9)
    captions = [b.caption(f).text for f in probe]
    assert captions == [model.caption_frames(f) for f in probe]
    assert captions[:4] == GOLDEN
    decoded = b.caption(probe[0], beam_size=1)
    assert decoded.finished and decoded.attention is None and decoded.score <= 0.0
    assert b.vocab.decode(decoded.ids) == decoded.words  # every word it writes is in the bundle's vocabulary
    assert b.warm_up() >= 0.0
    assert "variant=slots" in check_bundle(tmp_path / "b", frame_encoder_loader=FakeFrameEncoder.from_bundle)
    with pytest.raises(TypeError, match="slot classifier"):
        _ = b.config
    with pytest.raises(ValueError, match=r"\[T >= 1, 22\]"):
        b.check_inputs(np.zeros(5, np.int64), "action 3")
    bad = probe[0].copy()
    bad[0, 0] = np.inf
    with pytest.raises(ValueError, match="action 3: contains NaN"):
        b.check_inputs(bad, "action 3")


def test_seq2seq_bundles_load_as_before_beside_slots_ones(tmp_path: Path) -> None:
    vocab = tiny_vocab()
    model = CaptionModel(tiny_config("implicit", vocab)).eval()
    save_bundle(tmp_path / "s", model, vocab, fake_frame_encoder(), PROVENANCE, {})
    b = _load(tmp_path / "s")
    assert b.variant == "implicit" and b.config == model.config and isinstance(b.model, CaptionModel)
    assert b.input_dim == 22 and not b.uses_tokens


def _edit(path: Path, change: Any) -> None:
    m = json.loads((path / MANIFEST_FILE).read_text())
    change(m)
    (path / MANIFEST_FILE).write_text(json.dumps(m))


@pytest.mark.parametrize("damage, field", [
    (lambda m: m["slot_model"].update(variant="reference"), "slot_model.variant"),
    (lambda m: m["slot_model"].update(hand_std=-1), "slot_model"),
    (lambda m: m["slot_model"]["place_classes"].pop(), "slot_model"),
    (lambda m: m["model_config"].update(n_estimators=0), "model_config"),
    (lambda m: m["word_vocabulary"].update(words=["<pad>", "<bos>", "<eos>", "<unk>", "the"]), "word_vocabulary"),
])
def test_damaged_slots_bundles_are_refused_by_field(tmp_path: Path, damage: Any, field: str) -> None:
    save_slot_bundle(tmp_path / "b", _model(), fake_frame_encoder(), PROVENANCE, {})
    _edit(tmp_path / "b", damage)
    with pytest.raises(BundleError) as err:
        _load(tmp_path / "b")
    assert field in str(err.value)


def test_a_tampered_slot_model_file_is_refused(tmp_path: Path) -> None:
    save_slot_bundle(tmp_path / "b", _model(), fake_frame_encoder(), PROVENANCE, {})
    path = tmp_path / "b" / SLOT_MODEL_FILE
    data = bytearray(path.read_bytes())
    data[-3] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(BundleError, match=SLOT_MODEL_FILE):
        _load(tmp_path / "b")


def test_image_models_and_mismatched_encoders_are_not_bundled(tmp_path: Path) -> None:
    from robocap_captioner.slot_classifier import episode_features

    rng = np.random.default_rng(0)
    eps = [(rng.normal(size=(8, 9)), rng.normal(size=(8, 3)), rng.integers(0, 255, (8, 12, 16, 3), dtype=np.uint8))
           for _ in range(4)]
    image_model = fit_slot_model([episode_features(*e) for e in eps], [("bring", "cup", "table")] * 4, "slots_image",
                                 SlotConfig(n_estimators=2))
    with pytest.raises(ValueError, match="camera images"):
        save_slot_bundle(tmp_path / "a", image_model, fake_frame_encoder(), PROVENANCE, {})
    narrow = FakeFrameEncoder(torch.ones(16), torch.ones(16), k=4, merges=0)
    with pytest.raises(ValueError, match="16-d"):
        save_slot_bundle(tmp_path / "b", _model(), narrow, PROVENANCE, {})


@pytest.mark.ros
def test_the_captioner_node_captions_closed_actions_with_a_slots_bundle(tmp_path: Path, ros_domain: int) -> None:
    """The node's real path (ClosedAction on the wire -> ModelBundle.caption -> /robot/caption and its detail) with a
    slots bundle whose frame encoder is a real (tiny) one."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    from std_msgs.msg import String

    from robocap_captioner.experiment import ExperimentConfig, fit_slot_frame_encoder, fit_slot_variant
    from robocap_captioner.experiment.steps import episode_arrays
    from robocap_captioner.node import CaptionerNode
    from robocap_data.dataset import load_dataset
    from robocap_msgs_py import topics
    from robocap_msgs_py.config import replace_path
    from robocap_msgs_py.qos import ACTION_QOS, EVENT_QOS
    from robocap_msgs_py.wire import CaptionDetail, ClosedAction
    from robocap_testing.episodes import write_synthetic_dataset

    ds = load_dataset(write_synthetic_dataset(tmp_path / "tiny", per_kind=2, seed=3))
    config = replace_path(ExperimentConfig(), {"encoder.cae.epochs": 1, "encoder.cae.max_train_images": 32})
    encoder = fit_slot_frame_encoder(ds.episodes, config, seed=0)
    model = fit_slot_variant("slots", ds.episodes, SlotConfig(n_estimators=10), encoder)
    save_slot_bundle(tmp_path / "bundle", model, encoder, PROVENANCE, {})
    bundle = load_bundle(tmp_path / "bundle")
    features = encoder.features(*episode_arrays(ds.episodes[0]))
    expected = bundle.caption(features).text

    rclpy.init(args=["--ros-args", "-p", f"model:={tmp_path / 'bundle'}"], domain_id=ros_domain)
    try:
        captioner = CaptionerNode()
        probe = Node("slots_probe", namespace=topics.DEFAULT_NAMESPACE)  # the captioner's own
        captions: list[str] = []
        details: list[CaptionDetail] = []
        probe.create_subscription(String, topics.CAPTION, lambda m: captions.append(str(getattr(m, "data", ""))),
                                  EVENT_QOS)
        probe.create_subscription(String, topics.CAPTION_DETAIL, lambda m: details.append(CaptionDetail.from_msg(m)),
                                  EVENT_QOS)
        pub = probe.create_publisher(String, topics.CLOSED_ACTION, ACTION_QOS)
        executor = SingleThreadedExecutor()
        executor.add_node(captioner)
        executor.add_node(probe)
        action = ClosedAction(session=1, action_id=0, start_stamp_ns=1, end_stamp_ns=2, closed_by="hold",
                              cluster_ids=tuple(range(features.shape[0])), tokens=(1,), features=features,
                              encoder_sha256=bundle.encoder_sha256)
        deadline = time.monotonic() + 300.0  # an event deadline, not a verdict on speed
        while not details and time.monotonic() < deadline:
            if pub.get_subscription_count():
                pub.publish(action.to_msg())
            for _ in range(20):
                executor.spin_once(timeout_sec=0.05)
        assert details, "no caption within 300 s"
        assert captions[0] == expected == details[0].caption
        assert details[0].variant == "slots" and details[0].attention is None and details[0].num_frames == len(features)
        executor.shutdown()
        captioner.destroy_node()
        probe.destroy_node()
    finally:
        rclpy.try_shutdown()


@pytest.mark.parametrize("spec", ["slots", BEST_SLOTS])
def test_train_writes_a_slots_bundle_whose_recipe_replays(tmp_path: Path, spec: str) -> None:
    from robocap_captioner import train, verify_bundle
    from robocap_data.dataset import load_dataset
    from robocap_testing.captioner import TINY_OPTIONS
    from robocap_testing.episodes import write_synthetic_dataset

    data = write_synthetic_dataset(tmp_path / "tiny", per_kind=2, seed=3)
    argv = ["--dataset", str(data), "--out", str(tmp_path / "b"), "--variant", spec, "--quiet", *TINY_OPTIONS]
    assert train.main(argv) == 0
    b = load_bundle(tmp_path / "b")
    assert b.variant == "slots" and b.input_dim == b.frame_encoder.frame_dim
    prov = b.provenance
    assert prov["slot_variant"] == spec and len(prov["split"]["validation"]) == 1
    assert isinstance(b.model, SlotModel) and b.model.config == SlotConfig(seed=0, **parse_variant(spec)[1])
    assert "val_fully_correct" in b.metrics
    recipe = verify_bundle.recipe_arguments(prov)
    assert recipe[:2] == ["--variant", spec]
    ds = load_dataset(data)
    from robocap_captioner.experiment.steps import episode_arrays

    # Live and offline agree: the bundle captions the frame encoder's frames of an episode as the model does.
    feats = b.frame_encoder.features(*episode_arrays(ds.episodes[0]))
    assert isinstance(b.model, SlotModel) and b.caption(feats).text == b.model.caption_frames(feats)
    # The recorded recipe replays to the same bundle: the slot model file is bit-identical.
    assert train.main(["--dataset", str(data), "--out", str(tmp_path / "again"), "--quiet", *recipe]) == 0
    assert (tmp_path / "again" / SLOT_MODEL_FILE).read_bytes() == (tmp_path / "b" / SLOT_MODEL_FILE).read_bytes()


def test_a_whiten_and_view_slots_bundle_captions_live_like_its_model(tmp_path: Path) -> None:
    """The held-out-layout options (held, odometry, object_whiten, place_view) survive the bundle: ModelBundle.caption,
    what the captioner node calls on a closed action's frames, answers as the fitted model."""
    stats = ((0.1, 0.0, 0.0), (0.5, 0.2, 1.0))
    frames, truths = grasp_frames(2)
    cfg = SlotConfig(n_estimators=20, seed=3, object_signature="held", odometry=True, object_whiten=True,
                     place_view=True)
    model = fit_slot_model([frame_features(f, GRASP_HAND_STD, "held", stats, True) for f in frames], truths, "slots",
                           cfg, GRASP_HAND_STD, stats)
    save_slot_bundle(tmp_path / "b", model, fake_frame_encoder(), PROVENANCE, {"fully_correct": 100.0})
    b = _load(tmp_path / "b")
    assert b.input_dim == 22 and isinstance(b.model, SlotModel) and b.model.config == cfg
    assert b.model.object_transform is not None
    probe, _ = grasp_frames(9)
    assert [b.caption(f).text for f in probe] == [model.caption_frames(f) for f in probe]


def test_train_refuses_a_variant_a_bundle_cannot_serve(capsys: pytest.CaptureFixture[str]) -> None:
    from robocap_captioner import train

    for bad, message in (("slots_image", "camera images"), ("slots:nope", "only slots takes options"),
                         ("implicit:held", "only slots takes options")):
        with pytest.raises(SystemExit) as exc:
            train.main(["--dataset", "x", "--out", "y", "--variant", bad])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "--variant" in err and message in err, err
