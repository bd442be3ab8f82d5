"""Non-neural slot captioners: trees exported to arrays, the grasp signatures (images and frames), save/load, the
template, folds."""

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from sklearn.ensemble import ExtraTreesClassifier

from robocap_captioner.experiment import ExperimentConfig, FoldResult, make_folds, pool_results, run_fold
from robocap_captioner.slot_classifier import (
    EMBEDDING_START,
    GRIP_RESOLUTION,
    HAND_JOINT,
    HELD_GRIP_RESOLUTION,
    SlotConfig,
    TreeEnsemble,
    episode_features,
    fit_slot_model,
    frame_features,
    frame_grasp_signature,
    frame_odometry,
    frame_place_view,
    frame_summary,
    grasp_signature,
    load_slot_model,
    slot_model_from,
    template_caption,
    within_class_whitening,
)
from robocap_data.dataset import load_dataset
from robocap_data.domain import ActionKind, has_object
from robocap_data.language.grading import grade_caption
from robocap_data.language.vocabulary import DEFAULT_VOCABULARY
from robocap_msgs_py.config import replace_path
from robocap_testing.captioner import GRASP_HAND_STD, grasp_action, grasp_frames
from robocap_testing.episodes import write_synthetic_dataset


def _episode(rng: np.random.Generator, width: float, colour: tuple[int, int, int], t: int = 30
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    joints = rng.normal(0, 0.01, (t, 9)).astype(np.float32)
    joints[:, HAND_JOINT] = 0.75
    joints[t // 2:, HAND_JOINT] = width  # the gripper closes at t // 2 on an object this wide
    twist = rng.normal(0, 0.01, (t, 3)).astype(np.float32)
    images = rng.integers(0, 40, (t, 12, 16, 3), dtype=np.uint8)
    images[t // 2 - 1] = np.asarray(colour, np.uint8)  # the object fills the camera just before the grasp
    return joints, twist, images


def test_tree_arrays_predict_exactly_like_sklearn() -> None:
    rng = np.random.default_rng(0)
    x = rng.normal(size=(60, 5))
    y = np.where(x[:, 0] + 0.5 * x[:, 1] > 0, "a", np.where(x[:, 2] > 0, "b", "c"))
    trees = TreeEnsemble.fit(x, list(y), 25, 7)
    ref = ExtraTreesClassifier(n_estimators=25, random_state=7).fit(x, list(y))
    probe = rng.normal(size=(40, 5))
    assert trees.classes == tuple(ref.classes_)
    np.testing.assert_allclose(trees.predict_proba(probe), ref.predict_proba(probe), atol=1e-12)
    assert trees.predict(probe) == list(ref.predict(probe))


def test_grasp_signature_reads_the_width_and_the_colour_before_the_grip_closes() -> None:
    joints, twist, images = _episode(np.random.default_rng(1), 0.12, (25, 100, 230))
    sig = grasp_signature(joints, images)
    np.testing.assert_allclose(sig, [0.12, 25 / 255, 100 / 255, 230 / 255], atol=1e-6)
    with pytest.raises(ValueError, match="episode arrays"):
        episode_features(joints, twist[:-1], images)


def _training_set(seed: int) -> tuple[list, list]:
    rng = np.random.default_rng(seed)
    objects = {"cup": (0.12, (25, 100, 230)), "can": (0.10, (240, 200, 25)), "apple": (0.18, (50, 200, 25))}
    eps, truths = [], []
    for i in range(18):
        name = list(objects)[i % 3]
        width, colour = objects[name]
        eps.append(_episode(rng, width + rng.normal(0, 0.003), colour))
        truths.append(("pick_up", name, "table") if i % 2 else ("bring", name, "kitchen_counter"))
    return [episode_features(*e) for e in eps], truths


@pytest.mark.parametrize("variant", ["reference", "slots_image"])
def test_saved_models_answer_like_the_fitted_ones_and_fits_are_deterministic(variant: str, tmp_path: Path) -> None:
    feats, truths = _training_set(2)
    cfg = SlotConfig(n_estimators=20, seed=3)
    model = fit_slot_model(feats, truths, variant, cfg)
    again = fit_slot_model(feats, truths, variant, cfg)
    np.testing.assert_array_equal(model.action.threshold, again.action.threshold)
    model.save(tmp_path / "m")
    assert sorted(p.name for p in (tmp_path / "m").iterdir()) == ["slot_model.json", "slot_model.safetensors"]
    loaded = load_slot_model(tmp_path / "m")
    probe, _ = _training_set(9)
    assert [loaded.predict_features(*f) for f in probe] == [model.predict_features(*f) for f in probe]
    if variant == "slots_image":  # the grasp signature names the object of unseen episodes
        assert [model.predict_features(*f)[1] for f in probe] == [t[1] for t in _training_set(9)[1]]
    (tmp_path / "m" / "slot_model.json").write_text("{}")
    with pytest.raises(ValueError, match="not a slot model"):
        load_slot_model(tmp_path / "m")


HAND_STD = GRASP_HAND_STD


def _frames(rng: np.random.Generator, width: float, code: np.ndarray, t: int = 30) -> np.ndarray:
    return grasp_action(rng, width, code, t)


_frame_set = grasp_frames


def test_frame_grasp_signature_reads_the_width_and_the_embedding_before_the_grip_closes() -> None:
    code = np.arange(10) / 10.0
    frames = _frames(np.random.default_rng(1), 0.12, code)
    sig = frame_grasp_signature(frames, HAND_STD)
    np.testing.assert_allclose(sig, [0.12 / GRIP_RESOLUTION, *code], rtol=1e-5)
    held = frames.copy()
    held[:, HAND_JOINT] = 0.12 / HAND_STD  # already holding: the first frame's embedding
    np.testing.assert_allclose(frame_grasp_signature(held, HAND_STD)[1:], held[0, EMBEDDING_START:])
    with pytest.raises(ValueError, match="frames"):
        frame_summary(frames[:, :10])
    bad = frames.copy()
    bad[3, 4] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        frame_features(bad, HAND_STD)
    with pytest.raises(ValueError, match="hand_std"):
        frame_grasp_signature(frames, 0.0)


def test_the_frame_model_names_objects_of_equal_width_and_saves_exactly(tmp_path: Path) -> None:
    frames, truths = _frame_set(2)
    cfg = SlotConfig(n_estimators=20, seed=3)
    model = fit_slot_model([frame_features(f, HAND_STD) for f in frames], truths, "slots", cfg, HAND_STD)
    assert model.reads_frames and model.input_dim == 22 and model.hand_std == HAND_STD
    probe, probe_truths = _frame_set(9)
    assert [model.predict_frames(f)[1] for f in probe] == [t[1] for t in probe_truths]
    model.save(tmp_path / "m")
    loaded = load_slot_model(tmp_path / "m")
    assert [loaded.caption_frames(f) for f in probe] == [model.caption_frames(f) for f in probe]
    assert [loaded.predict_scored(*loaded.frame_features(f)) for f in probe] == \
        [model.predict_scored(*model.frame_features(f)) for f in probe]
    with pytest.raises(ValueError, match="predict_frames"):
        model.predict(*_episode(np.random.default_rng(0), 0.1, (1, 2, 3)))
    with pytest.raises(ValueError, match=r"\[T, 22\]"):
        model.predict_frames(probe[0][:, :20])


def test_held_signature_averages_the_holding_frames_and_keeps_one_centroid_per_object(tmp_path: Path) -> None:
    """`held`: width in HELD_GRIP_RESOLUTION units and the mean embedding of the frames that hold the object; the
    model stores one centroid per object, saves the choice, and a default model's files do not mention it."""
    code = np.arange(10) / 10.0
    frames = _frames(np.random.default_rng(1), 0.12, code)
    frames[15:, EMBEDDING_START:] = code  # the frames holding the object show it
    sig = frame_grasp_signature(frames, HAND_STD, "held")
    np.testing.assert_allclose(sig, [0.12 / HELD_GRIP_RESOLUTION, *code], rtol=1e-5)
    with pytest.raises(ValueError, match="signature"):
        frame_grasp_signature(frames, HAND_STD, "middle")
    train, truths = _frame_set(2)
    cfg = SlotConfig(n_estimators=20, seed=3, object_signature="held")
    model = fit_slot_model([frame_features(f, HAND_STD, "held") for f in train], truths, "slots", cfg, HAND_STD)
    assert model.object_points is not None and len(model.object_labels) == len(set(t[1] for t in truths))
    model.save(tmp_path / "held")
    loaded = load_slot_model(tmp_path / "held")
    assert loaded.config.object_signature == "held"
    probe, _ = _frame_set(9)
    assert [loaded.caption_frames(f) for f in probe] == [model.caption_frames(f) for f in probe]
    default = fit_slot_model([frame_features(f, HAND_STD) for f in train], truths, "slots",
                             SlotConfig(n_estimators=20, seed=3), HAND_STD)
    default.save(tmp_path / "closing")
    assert "object_signature" not in (tmp_path / "closing" / "slot_model.json").read_text()


def _out_and_back() -> tuple[tuple[tuple[float, float, float], tuple[float, float, float]], np.ndarray]:
    """(twist statistics, 30 standardised frames): 0.5 m/s straight for 10 frames, turning back in place for 10,
    driving back for 10."""
    stats = ((0.1, 0.0, 0.0), (0.5, 0.2, 1.0))
    f = np.zeros((30, 22), np.float32)
    f[:, 9] = (0.0 - 0.1) / 0.5
    f[:10, 9] = (0.5 - 0.1) / 0.5
    f[10:20, 11] = np.pi / (10 * 0.3)
    f[20:, 9] = (0.5 - 0.1) / 0.5
    return stats, f


def test_odometry_dead_reckons_the_base_path_and_round_trips(tmp_path: Path) -> None:
    """Driving 0.5 m/s straight for 10 frames, turning back in place, driving back: the farthest point is 1.5 m
    ahead, the end near the start facing back; an odometry model saves its twist statistics and answers alike."""
    stats, f = _out_and_back()
    odo = frame_odometry(f, stats)
    np.testing.assert_allclose(odo[:2], [1.5, 0.0], atol=1e-6)
    np.testing.assert_allclose(odo[3], 1.5, atol=1e-6)
    np.testing.assert_allclose(odo[-3:], [0.0, 0.0, np.pi], atol=1e-5)
    train, truths = _frame_set(2)
    cfg = SlotConfig(n_estimators=10, seed=3, object_signature="held", odometry=True)
    with pytest.raises(ValueError, match="twist_stats"):
        fit_slot_model([frame_features(x, HAND_STD) for x in train], truths, "slots", cfg, HAND_STD)
    feats = [frame_features(x, HAND_STD, "held", stats) for x in train]
    model = fit_slot_model(feats, truths, "slots", cfg, HAND_STD, stats)
    assert model.input_dim == 22 and model.twist_stats == stats
    model.save(tmp_path / "m")
    loaded = load_slot_model(tmp_path / "m")
    probe, _ = _frame_set(9)
    assert [loaded.caption_frames(x) for x in probe] == [model.caption_frames(x) for x in probe]


def _two_look_alikes(rng: np.random.Generator, n: int) -> tuple[np.ndarray, list[str]]:
    """Signatures of two objects of one width (column 0) that differ only a little in column 1 (0.3, within-object
    spread 0.03) while column 2 varies a lot within each object (std 1): Euclidean distance is ruled by column 2."""
    labels = ["apple" if i % 2 else "blocks" for i in range(n)]
    x = np.stack([[5.0 + rng.normal(0, 0.01), (0.3 if v == "blocks" else 0.0) + rng.normal(0, 0.03),
                   rng.normal(0, 1.0)] for v in labels])
    return x, labels


def test_within_class_whitening_is_deterministic_and_separates_look_alikes(tmp_path: Path) -> None:
    """L L^T is the inverse of the shrunk pooled within-object covariance; with it the nearest centroid tells
    apart two objects that the Euclidean one (the `held` signature's) confuses; a whitened model round-trips."""
    x, labels = _two_look_alikes(np.random.default_rng(0), 40)
    w = within_class_whitening(x, labels, 0.25)
    assert w.shape == (3, 3) and np.allclose(w, np.tril(w))
    np.testing.assert_array_equal(w, within_class_whitening(x.copy(), list(labels), 0.25))
    names = np.asarray(labels)
    resid = x - np.stack([x[names == v].mean(0) for v in labels])
    cov = resid.T @ resid / (len(x) - 2)
    cov = 0.75 * cov + 0.25 * np.diag(np.diag(cov))
    np.testing.assert_allclose(w @ w.T, np.linalg.inv(cov + 1e-6 * np.trace(cov) / 3 * np.eye(3)), rtol=1e-6)
    np.testing.assert_allclose(within_class_whitening(np.ones((3, 2)), ["a", "b", "c"]), np.eye(2))  # no spread
    with pytest.raises(ValueError, match="points"):
        within_class_whitening(x[:, :2], labels[:-1])
    with pytest.raises(ValueError, match="shrinkage"):
        within_class_whitening(x, labels, 1.5)

    probe, truth = _two_look_alikes(np.random.default_rng(1), 40)
    summary = np.zeros(9 * 22 + 1)
    feats = [(summary, g) for g in x]
    truths = [("pick_up", v, "table") for v in labels]
    right = {}
    for whiten in (False, True):
        cfg = SlotConfig(n_estimators=5, seed=3, object_signature="held", object_whiten=whiten)
        model = fit_slot_model(feats, truths, "slots", cfg, HAND_STD)
        assert model.object_points is not None and model.object_points.shape == (2, 3)
        assert (model.object_transform is not None) == whiten
        right[whiten] = sum(model.predict_features(summary, g)[1] == v for g, v in zip(probe, truth, strict=True))
    assert right[False] < 30 <= 38 <= right[True]

    train, ftruths = _frame_set(2)
    cfg = SlotConfig(n_estimators=10, seed=3, object_signature="held", object_whiten=True)
    model = fit_slot_model([frame_features(f, HAND_STD, "held") for f in train], ftruths, "slots", cfg, HAND_STD)
    model.save(tmp_path / "w")
    assert json.loads((tmp_path / "w" / "slot_model.json").read_text())["config"]["object_whiten"] is True
    loaded = load_slot_model(tmp_path / "w")
    assert loaded.object_transform is not None
    np.testing.assert_array_equal(loaded.object_transform, model.object_transform)
    frames, _ = _frame_set(9)
    assert [loaded.caption_frames(f) for f in frames] == [model.caption_frames(f) for f in frames]
    arrays, meta = model.artifact()
    with pytest.raises(ValueError, match="object_transform"):
        slot_model_from({**arrays, "object_transform": np.eye(4)}, meta)


def test_place_view_is_the_frame_at_the_farthest_point_and_round_trips(tmp_path: Path) -> None:
    """Out 1.5 m and back: the view is a frame at the farthest point (frames 9-19, turning there); a place_view
    model reads 22-d frames, saves the choice and answers alike; place_view needs odometry."""
    stats, f = _out_and_back()
    f[:, EMBEDDING_START] = np.arange(30)
    view = frame_place_view(f, stats)
    assert view.shape == (22,) and 9 <= view[EMBEDDING_START] <= 19
    np.testing.assert_array_equal(view, f[int(view[EMBEDDING_START])])
    np.testing.assert_array_equal(view, frame_place_view(f.copy(), stats))
    with pytest.raises(ValueError, match="odometry"):
        SlotConfig(place_view=True)
    with pytest.raises(ValueError, match="twist_stats"):
        frame_features(f, HAND_STD, "held", None, True)
    train, truths = _frame_set(2)
    cfg = SlotConfig(n_estimators=10, seed=3, object_signature="held", odometry=True, object_whiten=True,
                     place_view=True)
    feats = [frame_features(x, HAND_STD, "held", stats, True) for x in train]
    assert feats[0][0].size == 9 * 22 + 1 + 17 + 22
    model = fit_slot_model(feats, truths, "slots", cfg, HAND_STD, stats)
    assert model.input_dim == 22
    model.save(tmp_path / "v")
    loaded = load_slot_model(tmp_path / "v")
    assert loaded.config.place_view
    probe, _ = _frame_set(9)
    assert [loaded.caption_frames(x) for x in probe] == [model.caption_frames(x) for x in probe]
    default = fit_slot_model([frame_features(x, HAND_STD) for x in train], truths, "slots",
                             SlotConfig(n_estimators=10, seed=3), HAND_STD)
    default.save(tmp_path / "d")
    text = (tmp_path / "d" / "slot_model.json").read_text()
    assert "object_whiten" not in text and "place_view" not in text and "object_transform" not in \
        (tmp_path / "d" / "slot_model.safetensors").read_bytes().decode("latin-1")


def test_format_1_models_load_with_their_image_variant(tmp_path: Path) -> None:
    feats, truths = _training_set(2)
    model = fit_slot_model(feats, truths, "slots_image", SlotConfig(n_estimators=5))
    model.save(tmp_path / "m")
    meta = json.loads((tmp_path / "m" / "slot_model.json").read_text())
    meta.update(format="robocap-slot-model/1", variant="slots")
    del meta["hand_std"]
    (tmp_path / "m" / "slot_model.json").write_text(json.dumps(meta))
    old = load_slot_model(tmp_path / "m")
    assert old.variant == "slots_image" and not old.reads_frames
    assert [old.predict_features(*f) for f in feats] == [model.predict_features(*f) for f in feats]


def test_damaged_tree_arrays_are_refused() -> None:
    feats, truths = _training_set(2)
    arrays, meta = fit_slot_model(feats, truths, "slots_image", SlotConfig(n_estimators=3)).artifact()
    assert slot_model_from(arrays, meta).action.input_width == feats[0][0].size
    for key, damage in (("action.left", lambda a: np.where(a >= 0, 0, a)),  # a loop back to the root
                        ("action.feature", lambda a: a + 10_000),  # a column the input does not have
                        ("place.value", lambda a: a[:, :1]),  # fewer classes than named
                        ("place.threshold", lambda a: np.full_like(a, np.nan))):
        bad = {**arrays, key: damage(arrays[key])}
        with pytest.raises(ValueError, match=r"place|action"):
            slot_model_from(bad, meta)
    with pytest.raises(ValueError, match="variant"):
        slot_model_from(arrays, {**meta, "variant": "lstm"})


def test_bad_fits_are_refused() -> None:
    feats, truths = _training_set(2)
    with pytest.raises(ValueError, match="variant"):
        fit_slot_model(feats, truths, "lstm")
    with pytest.raises(ValueError, match="truths"):
        fit_slot_model(feats, truths[:-1], "slots_image")


def test_the_template_is_graded_right_for_every_combination() -> None:
    for kind, obj, place in itertools.product(ActionKind, DEFAULT_VOCABULARY.objects, DEFAULT_VOCABULARY.places):
        o = obj if has_object(kind) else None
        assert grade_caption(template_caption(kind.value, o, place), (kind.value, o, place)) == "a"


def test_slot_rows_test_every_episode_once_on_the_report_folds(tmp_path: Path) -> None:
    ds = load_dataset(write_synthetic_dataset(tmp_path / "tiny", per_kind=2, seed=3))
    tiny = replace_path(ExperimentConfig(variants=("vanilla",)), {
        "folds.n_folds": 3, "encoder.cae.epochs": 1, "encoder.cae.max_train_images": 32, "encoder.kmeans.k": 4,
        "encoder.bpe.num_merges": 2, "captioner.hidden_size": 8, "captioner.word_embedding_dim": 8,
        "train.max_epochs": 1, "decode.beam_size": 1})
    folds = make_folds(ds, tiny)
    specs = ("reference", "slots_image", "slots", "slots:held+odometry+whiten+view")
    results = [run_fold(ds, f, tiny, slot_variants=specs) for f in folds]
    for spec in specs:
        pooled = pool_results(ds, results, spec)
        assert sorted(pooled.episodes) == list(range(10))
        assert len(pooled.fold_metrics) == 3 and 0.0 <= pooled.metrics["fully_correct"] <= 100.0
        assert pooled.metrics["parsed_rate"] == 100.0  # template captions always parse
    again = run_fold(ds, folds[1], tiny, slot_variants=specs)
    assert {s: again.slot_variants[s].captions for s in specs} == {s: results[1].slot_variants[s].captions
                                                                    for s in specs}
    back = FoldResult.from_dict(json.loads(json.dumps(results[0].to_dict())))
    assert back.to_dict() == results[0].to_dict() and set(back.slot_variants) == set(specs)
    with pytest.raises(ValueError, match="is not one of"):
        run_fold(ds, folds[0], tiny, slot_variants=("implicit",))


def test_heldout_references_are_another_style_that_the_strict_scorer_grades_right() -> None:
    from robocap_captioner.heldout_references import heldout_references
    from robocap_data.domain import GroundTruth
    from robocap_sim.captions import enumerate_captions

    for kind, obj, place in itertools.product(ActionKind, DEFAULT_VOCABULARY.objects, DEFAULT_VOCABULARY.places):
        truth = (kind.value, obj if has_object(kind) else None, place)
        refs = heldout_references(truth)
        assert refs == heldout_references(truth) and len(set(refs)) == 5
        for r in refs:
            assert grade_caption(r, truth) == "a", r
    grammar = {c.lower() for c in enumerate_captions(GroundTruth(ActionKind.BRING, "cup", "table", 0.0, 1.0))}
    assert not grammar & {r.lower() for r in heldout_references(("bring", "cup", "table"))}
