"""The on-disk dataset: writer, validating loader, generator CLI and human-caption import."""

import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import robocap_sim.generate_dataset as gd
from robocap_sim.captions import CaptionConfig, parse_caption
from robocap_sim.catalog import OBJECTS, PLACES
from robocap_sim.dataset import (
    FORMAT_VERSION,
    CaptionCsvError,
    DatasetError,
    EpisodeToWrite,
    import_captions,
    load_dataset,
    load_episode,
    write_dataset,
)
from robocap_sim.episode import ACTION_KINDS, ActionKind, EpisodeRecording, GroundTruth

# ------------------------------------------------------------------------------------------------ helpers


def fake_recording(seed: int, kind: ActionKind, frames: int | None = None) -> EpisodeRecording:
    """A small deterministic stand-in for record_episode."""
    rng = np.random.default_rng(seed)
    t = frames or 4 + seed % 4
    obj = None if kind is ActionKind.GO_TO_SEE else OBJECTS[seed % len(OBJECTS)].name
    times = 0.5 + 0.3 * np.arange(t, dtype=np.float64)
    gt = GroundTruth(kind, obj, PLACES[seed % len(PLACES)].name, float(times[0]), float(times[-1]))
    image = np.zeros((t, 120, 160, 3), dtype=np.uint8)
    image[:, ::8, ::8, :] = rng.integers(0, 255, size=(t, 15, 20, 3), dtype=np.uint8)
    return EpisodeRecording(
        joints=rng.normal(size=(t, 9)).astype(np.float32),
        twist=rng.normal(size=(t, 3)).astype(np.float32),
        image=image, times=times, ground_truth=gt, seed=seed,
    )


def _fake_record(task: Any) -> Any:
    return task.index, fake_recording(task.seed, ActionKind(task.kind)), False


@pytest.fixture
def fake_sim(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Replace the simulator by fake_recording (in-process: use workers=1)."""
    monkeypatch.setattr(gd, "_record", _fake_record)
    monkeypatch.setattr(gd, "_sim_config_or_default", lambda c: {"fake": True})
    yield


def _files(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def _small_dataset(tmp_path: Path, name: str = "ds") -> Path:
    eps = [EpisodeToWrite(fake_recording(i, ACTION_KINDS[i % 5]), [f"Pick up the cup {i}.", "Drop it."])
           for i in range(3)]
    return write_dataset(tmp_path / name, eps, seed=1, caption_config=CaptionConfig())


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        code = gd.main(argv)
    except SystemExit as e:
        code = int(e.code or 0)
    err = capsys.readouterr().err
    return code, err


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".partial-" in p.name or ".old-" in p.name)


# ------------------------------------------------------------------------------------------------ format


def test_round_trip(tmp_path: Path) -> None:
    path = _small_dataset(tmp_path)
    ds = load_dataset(path)
    assert len(ds) == 3 and ds.manifest.seed == 1
    for i, ep in enumerate(ds):
        ref = fake_recording(i, ACTION_KINDS[i % 5])
        np.testing.assert_array_equal(ep.recording.joints, ref.joints)
        np.testing.assert_array_equal(ep.recording.image, ref.image)
        np.testing.assert_array_equal(ep.recording.times, ref.times)
        assert ep.ground_truth == ref.ground_truth and ep.episode_id == f"ep_{i:04d}"
        assert ep.captions[1] == "Drop it." and ep.caption_source == "grammar"
    one = load_episode(path, "ep_0002")
    assert one.recording.seed == 2 and load_episode(path, 2).captions == one.captions
    manifest = json.loads((path / "manifest.json").read_text())
    assert manifest["format"] == "robocap-dataset" and manifest["format_version"] == 1
    assert manifest["caption_config"]["captions_per_episode"] == 20
    assert "numpy" in manifest["library_versions"]
    with np.load(path / "episodes" / "ep_0000.npz", allow_pickle=False) as npz:
        assert sorted(npz.files) == ["image", "joint", "times", "twist"]


def test_existing_output_refused_and_overwrite_replaces(tmp_path: Path) -> None:
    path = _small_dataset(tmp_path)
    with pytest.raises(DatasetError, match="not empty; pass --overwrite"):
        _small_dataset(tmp_path)
    eps = [EpisodeToWrite(fake_recording(9, ActionKind.PUT), ["Put the cup on the table."])]
    write_dataset(path, eps, seed=2, overwrite=True)
    assert len(load_dataset(path)) == 1 and _leftovers(tmp_path) == []
    other = tmp_path / "notes"
    other.mkdir()
    (other / "keep.txt").write_text("mine")
    with pytest.raises(DatasetError, match="not a robocap dataset"):
        write_dataset(other, eps, seed=2, overwrite=True)
    assert (other / "keep.txt").read_text() == "mine"


def test_interrupted_write_leaves_nothing(tmp_path: Path) -> None:
    def episodes() -> Iterator[EpisodeToWrite]:
        yield EpisodeToWrite(fake_recording(0, ActionKind.BRING), ["Bring the cup."])
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_dataset(tmp_path / "a" / "b" / "ds", episodes(), seed=0)
    assert list(tmp_path.iterdir()) == []


def _assert_rejected(path: Path, file_part: str, field: str) -> None:
    with pytest.raises(DatasetError) as info:
        load_dataset(path)
    message = str(info.value)
    assert file_part in message and field in message, message


def _rehash(path: Path, rel: str) -> None:
    """Make the manifest agree with an edited file, so the loader must catch the content itself."""
    import hashlib

    manifest = json.loads((path / "manifest.json").read_text())
    for e in manifest["episodes"]:
        for key in ("npz", "json"):
            if e[key] == rel:
                e[key + "_sha256"] = hashlib.sha256((path / rel).read_bytes()).hexdigest()
    (path / "manifest.json").write_text(json.dumps(manifest))


def test_loader_rejects_truncated_npz(tmp_path: Path) -> None:
    path = _small_dataset(tmp_path)
    f = path / "episodes" / "ep_0001.npz"
    f.write_bytes(f.read_bytes()[:300])
    _assert_rejected(path, "ep_0001.npz", "npz: not a readable .npz archive")


def test_loader_rejects_wrong_dtype_and_shape(tmp_path: Path) -> None:
    path = _small_dataset(tmp_path)
    f = path / "episodes" / "ep_0000.npz"
    with np.load(f, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    np.savez_compressed(f, **{**arrays, "joint": arrays["joint"].astype(np.float64)})
    _rehash(path, "episodes/ep_0000.npz")
    _assert_rejected(path, "ep_0000.npz", "joint: dtype float64, expected float32")
    np.savez_compressed(f, **{**arrays, "twist": arrays["twist"][:-1]})
    _rehash(path, "episodes/ep_0000.npz")
    _assert_rejected(path, "ep_0000.npz", "T: arrays differ in length")
    bad = arrays["joint"].copy()
    bad[0, 0] = np.nan
    np.savez_compressed(f, **{**arrays, "joint": bad})
    _rehash(path, "episodes/ep_0000.npz")
    _assert_rejected(path, "ep_0000.npz", "joint: contains NaN")


def test_loader_rejects_hash_mismatch(tmp_path: Path) -> None:
    path = _small_dataset(tmp_path)
    f = path / "episodes" / "ep_0002.npz"
    with np.load(f, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["joint"][0, 0] += 1.0
    np.savez_compressed(f, **arrays)  # valid content, different bytes
    _assert_rejected(path, "ep_0002.npz", "sha256")
    path2 = _small_dataset(tmp_path, "ds2")
    j = path2 / "episodes" / "ep_0001.json"
    j.write_text(j.read_text().replace("Drop it.", "Drop it!"))
    _assert_rejected(path2, "ep_0001.json", "sha256")


def test_loader_rejects_wrong_format_version_and_bad_fields(tmp_path: Path) -> None:
    path = _small_dataset(tmp_path)
    m = path / "manifest.json"
    good = m.read_text()
    m.write_text(good.replace(f'"format_version": {FORMAT_VERSION}', '"format_version": 99'))
    _assert_rejected(path, "manifest.json", "format_version: is 99")
    m.write_text(good.replace('"robocap-dataset"', '"something-else"'))
    _assert_rejected(path, "manifest.json", "format: is 'something-else'")
    m.write_text(good[:-20])
    _assert_rejected(path, "manifest.json", "not valid JSON")
    m.write_text(good)
    j = path / "episodes" / "ep_0000.json"
    record = json.loads(j.read_text())
    for edit, field in (
        (lambda r: r.update(captions=[]), "captions"),
        (lambda r: r.update(captions=["ok", "  "]), "captions[1]"),
        (lambda r: r["ground_truth"].update(place="garage"), "ground_truth.place"),
        (lambda r: r["ground_truth"].pop("kind"), "ground_truth.kind: missing"),
        (lambda r: r.update(caption_source="robot"), "caption_source"),
    ):
        r = json.loads(json.dumps(record))
        edit(r)
        j.write_text(json.dumps(r))
        _rehash(path, "episodes/ep_0000.json")
        _assert_rejected(path, "ep_0000.json", field)
    (path / "manifest.json").unlink()
    _assert_rejected(path, "manifest.json", "missing")


# ------------------------------------------------------------------------------------------------ generator


def test_plan_balanced_and_seeded() -> None:
    plan = gd.plan_episodes(0, 50)
    assert [sum(p.kind is k for p in plan) for k in ACTION_KINDS] == [10] * 5
    assert plan == gd.plan_episodes(0, 50)
    other = gd.plan_episodes(1, 50)
    assert [p.kind for p in plan] != [p.kind for p in other]
    assert len({p.sim_seed for p in plan}) == 50


def test_same_seed_same_bytes_different_seed_differs(tmp_path: Path, fake_sim: None) -> None:
    cfg = gd.GeneratorConfig(episodes=5, seed=3, workers=1)
    a = gd.generate(tmp_path / "a", cfg, progress=False).path
    b = gd.generate(tmp_path / "b", cfg, progress=False).path
    c = gd.generate(tmp_path / "c", gd.GeneratorConfig(episodes=5, seed=4, workers=1), progress=False).path
    fa, fb, fc = _files(a), _files(b), _files(c)
    assert fa == fb
    assert fa.keys() == fc.keys()
    assert all(fa[k] != fc[k] for k in fa)
    ds = load_dataset(a)
    assert len(ds) == 5 and sorted(e.ground_truth.kind.value for e in ds) == sorted(k.value for k in ACTION_KINDS)
    for ep in ds:
        assert len(ep.captions) == 20 and len(set(ep.captions)) == 20
        for text in ep.captions:
            assert parse_caption(text).kind is ep.ground_truth.kind


def test_generation_error_leaves_nothing(tmp_path: Path, fake_sim: None, monkeypatch: pytest.MonkeyPatch) -> None:
    def failing(task: Any) -> Any:
        if task.index == 3:
            raise RuntimeError("physics exploded")
        return _fake_record(task)

    monkeypatch.setattr(gd, "_record", failing)
    with pytest.raises(RuntimeError, match="physics exploded"):
        gd.generate(tmp_path / "ds", gd.GeneratorConfig(episodes=5, workers=1), progress=False)
    assert list(tmp_path.iterdir()) == []


def test_cli_ok(tmp_path: Path, fake_sim: None, capsys: pytest.CaptureFixture[str]) -> None:
    code = gd.main(["--episodes", "5", "--captions-per-episode", "7", "--seed", "2", "--out",
                    str(tmp_path / "ds"), "--workers", "1", "--quiet"])
    assert code == 0
    assert "wrote 5 episodes" in capsys.readouterr().out
    ds = load_dataset(tmp_path / "ds")
    assert all(len(e.captions) == 7 for e in ds)
    assert ds.manifest.generator["config"]["seed"] == 2


@pytest.mark.parametrize(("argv", "needle"), [
    (["--episodes", "7"], "--episodes: must be a positive multiple of 5"),
    (["--episodes", "0"], "--episodes: must be >= 1"),
    (["--episodes", "ten"], "--episodes: expected an integer"),
    (["--workers", "-1"], "--workers: must be >= 0"),
    (["--captions-per-episode", "500"], "--captions-per-episode: must be in 1..200"),
    (["--frobnicate"], "unrecognized arguments: --frobnicate"),
])
def test_cli_usage_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], needle: str) -> None:
    code, err = _run([*argv, "--out", str(tmp_path / "ds")], capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("error: ") and needle in err, err
    assert list(tmp_path.iterdir()) == []


def test_cli_unwritable_and_existing_out(tmp_path: Path, fake_sim: None,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    blocker = tmp_path / "file.txt"
    blocker.write_text("x")
    code, err = _run(["--episodes", "5", "--workers", "1", "--quiet", "--out", str(blocker / "ds")], capsys)
    assert code == 2 and err.count("\n") == 1 and "--out:" in err and "not a directory" in err, err
    existing = tmp_path / "existing"
    existing.mkdir()
    (existing / "x").write_text("y")
    code, err = _run(["--episodes", "5", "--workers", "1", "--quiet", "--out", str(existing)], capsys)
    assert code == 2 and err.count("\n") == 1 and "--out:" in err and "--overwrite" in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["existing", "file.txt"]


# ------------------------------------------------------------------------------------------------ human captions


def test_import_captions(tmp_path: Path) -> None:
    f = tmp_path / "c.csv"
    f.write_text('episode,caption\nep_0001,"Drop the toy dog from the table."\n1,"Let it fall, please"\n\n'
                 "ep_0000,Bring me the cup\n", encoding="utf-8")
    got = import_captions(f, ["ep_0000", "ep_0001"])
    assert got == {"ep_0001": ("Drop the toy dog from the table.", "Let it fall, please"),
                   "ep_0000": ("Bring me the cup",)}


@pytest.mark.parametrize(("content", "needle"), [
    ("episode,caption\nep_0000,ok\nep_0042,Bring the cup\n", "row 3: unknown episode 'ep_0042'"),
    ("episode,caption\nep_0000,   \n", "row 2: empty caption"),
    ("episode,text\nep_0000,ok\n", "row 1: header"),
    ("episode,caption\nep_0000,Bring the cup, please\n", "row 2: 3 fields, expected 2"),
    ("", "is empty"),
])
def test_import_captions_errors_by_row(tmp_path: Path, content: str, needle: str) -> None:
    f = tmp_path / "c.csv"
    f.write_text(content)
    with pytest.raises(CaptionCsvError) as info:
        import_captions(f, ["ep_0000", "ep_0001"])
    assert needle in str(info.value) and "c.csv" in str(info.value)


def test_cli_captions_csv(tmp_path: Path, fake_sim: None, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "human.csv"
    buf = io.StringIO()
    buf.write("episode,caption\n")
    buf.write("ep_0002,Look at the table.\nep_0002,Check the dining table.\n")
    f.write_text(buf.getvalue())
    out = tmp_path / "ds"
    assert gd.main(["--episodes", "5", "--out", str(out), "--workers", "1", "--quiet",
                    "--captions-csv", str(f)]) == 0
    ds = load_dataset(out)
    assert ds[2].captions == ("Look at the table.", "Check the dining table.")
    assert ds[2].caption_source == "human" and ds[2].caption_seed is None
    assert ds[1].caption_source == "grammar" and len(ds[1].captions) == 20
    f.write_text("episode,caption\nep_0002,Look.\nep_0009,Bring the cup\n")
    code, err = _run(["--episodes", "5", "--out", str(tmp_path / "ds2"), "--workers", "1", "--quiet",
                      "--captions-csv", str(f)], capsys)
    assert code == 2 and err.count("\n") == 1 and "--captions-csv:" in err and "row 3" in err, err
    assert not (tmp_path / "ds2").exists() and _leftovers(tmp_path) == []


# ------------------------------------------------------------------------------------------------ real simulator


def _fast_sim_config() -> Any:
    """A quick simulator setting for tests (coarser physics, faster robot)."""
    config = pytest.importorskip("robocap_sim.config")
    pytest.importorskip("robocap_sim.simulator")
    return config.SimConfig(physics_hz=100, control_substeps=2, solver_iterations=10, base_speed=1.5,
                            base_turn_speed=3.0, arm_speed_scale=3.0, look_hold_s=0.3, settle_s=0.1,
                            speed_range=(1.0, 1.3))


def test_end_to_end_real_simulator_same_bytes_across_worker_counts(tmp_path: Path) -> None:
    sim = _fast_sim_config()
    a = gd.generate(tmp_path / "a", gd.GeneratorConfig(episodes=5, seed=5, workers=2), sim_config=sim,
                    progress=False)
    b = gd.generate(tmp_path / "b", gd.GeneratorConfig(episodes=5, seed=5, workers=1), sim_config=sim,
                    progress=False)
    assert a.workers == 2 and b.workers == 1
    assert _files(a.path) == _files(b.path)
    ds = load_dataset(a.path)
    assert sorted(e.ground_truth.kind.value for e in ds) == sorted(k.value for k in ACTION_KINDS)
    assert a.frames == sum(e.frames for e in ds) and a.simulated_seconds == pytest.approx(a.frames * 0.3)
    assert ds.manifest.sim_config["physics_hz"] == 100
    for ep in ds:
        assert len(ep.captions) == 20
        assert all(parse_caption(c).kind is ep.ground_truth.kind for c in ep.captions)


def test_video_matches_plain_recording(tmp_path: Path) -> None:
    import cv2
    from robocap_sim.simulator import record_episode

    sim = _fast_sim_config()
    plain = record_episode(4, ActionKind.GO_TO_SEE, sim)
    video = tmp_path / "v.mp4"
    with_video = gd.record_with_video(4, ActionKind.GO_TO_SEE, sim, video, (160, 120))
    for name in ("joints", "twist", "image", "times"):
        np.testing.assert_array_equal(getattr(plain, name), getattr(with_video, name))
    assert plain.ground_truth == with_video.ground_truth
    cap = cv2.VideoCapture(str(video))
    frames = 0
    while cap.read()[0]:
        frames += 1
    cap.release()
    assert frames == plain.times.shape[0]


def test_generate_with_video_files(tmp_path: Path, fake_sim: None, monkeypatch: pytest.MonkeyPatch) -> None:
    from robocap_sim.dataset import write_video

    def with_video(task: Any) -> Any:
        rec = fake_recording(task.seed, ActionKind(task.kind))
        assert task.video_path is not None
        write_video(Path(task.video_path), np.zeros((3, 48, 64, 3), dtype=np.uint8))
        return task.index, rec, True

    monkeypatch.setattr(gd, "_record", with_video)
    path = gd.generate(tmp_path / "ds", gd.GeneratorConfig(episodes=5, workers=1, video=True), progress=False).path
    assert sorted(p.name for p in (path / "videos").iterdir()) == [f"ep_{i:04d}.mp4" for i in range(5)]
    ds = load_dataset(path)
    assert ds[0].video == (path / "videos" / "ep_0000.mp4").absolute()
    (path / "videos" / "ep_0003.mp4").write_bytes(b"not a video")
    _assert_rejected(path, "ep_0003.mp4", "sha256")
