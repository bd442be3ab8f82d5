"""The dataset generator: seeded plans, same seed same bytes, the CLI, videos and the real simulator end to end."""

import io
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import robocap_sim.generate_dataset as gd
from robocap_data.dataset import DatasetError, load_dataset
from robocap_data.domain import ACTION_KINDS, ActionKind
from robocap_data.language.parser import parse_caption
from robocap_testing.episodes import fake_recording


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


def test_plan_balanced_and_seeded() -> None:
    plan = gd.plan_episodes(0, 50)
    assert [sum(p.kind is k for p in plan) for k in ACTION_KINDS] == [10] * 5
    assert plan == gd.plan_episodes(0, 50)
    other = gd.plan_episodes(1, 50)
    assert [p.kind for p in plan] != [p.kind for p in other]
    assert len({p.sim_seed for p in plan}) == 50


def test_layout_plan_is_seeded_even_and_leaves_the_rest_alone() -> None:
    plain = gd.plan_episodes(0, 50)
    with_layouts = gd.plan_episodes(0, 50, tuple(range(1, 41)))
    assert [(p.kind, p.sim_seed, p.caption_seed) for p in plain] == \
        [(p.kind, p.sim_seed, p.caption_seed) for p in with_layouts]
    assert all(p.layout_seed is None for p in plain)
    layouts = [p.layout_seed for p in with_layouts]
    assert set(layouts) == set(range(1, 41)) and max(layouts.count(s) for s in set(layouts)) == 2
    assert layouts == [p.layout_seed for p in gd.plan_episodes(0, 50, tuple(range(1, 41)))]
    assert layouts != [p.layout_seed for p in gd.plan_episodes(1, 50, tuple(range(1, 41)))]


@pytest.mark.parametrize(("spec", "needle"), [("3-1", "ends before it starts"), ("1,x", "'x' is not a seed"),
                                              ("1,1", "more than once"), ("-2", "is not a seed")])
def test_bad_layout_seeds_are_one_line_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str], spec: str,
                                              needle: str) -> None:
    code, err = _run(["--out", str(tmp_path / "x"), f"--layout-seeds={spec}"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert err.startswith("error: --layout-seeds: ") and needle in err and "e.g. --layout-seeds 1-40" in err


def test_layout_seeds_are_recorded_per_episode_and_in_the_manifest(tmp_path: Path, fake_sim: None) -> None:
    plain = gd.generate(tmp_path / "plain", gd.GeneratorConfig(episodes=5, seed=3, workers=1), progress=False)
    drawn = gd.generate(tmp_path / "drawn", gd.GeneratorConfig(episodes=5, seed=3, workers=1, layout_seeds="7,9-10"),
                        progress=False)
    a, b = load_dataset(plain.path), load_dataset(drawn.path)
    assert [e.layout_seed for e in a] == [None] * 5
    assert set(e.layout_seed for e in b) == {7, 9, 10}
    assert "layout_seeds" not in a.manifest.generator and "layout_seeds" not in a.manifest.generator["config"]
    assert b.manifest.generator["layout_seeds"] == [7, 9, 10]
    assert a.manifest.generator["config"] == b.manifest.generator["config"]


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
    (["--episodes", "0"], "--episodes: must be an integer in [1, 100000], got 0; pass e.g. --episodes 50"),
    (["--episodes", "1000000000000"], "--episodes: must be an integer in [1, 100000]"),
    (["--episodes", "ten"], "--episodes: must be an integer in [1, 100000], got 'ten'"),
    (["--workers", "-1"], "--workers: must be an integer in [0, 1024], got -1"),
    (["--captions-per-episode", "500"], "--captions-per-episode: must be an integer in [1, 200], got 500"),
    (["--vague-place-rate", "0.7", "--missing-place-rate", "0.7"],
     "--missing-place-rate: vague_place_rate + missing_place_rate must be <= 1, got 0.7 + 0.7"),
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


def test_real_simulator_records_in_the_planned_layouts(tmp_path: Path) -> None:
    """Episodes of a --layout-seeds dataset are those of record_episode in their layout's home."""
    import dataclasses

    from robocap_sim.simulator import record_episode

    sim = _fast_sim_config()
    report = gd.generate(tmp_path / "a", gd.GeneratorConfig(episodes=5, seed=5, workers=1, layout_seeds="1001-1003"),
                         sim_config=sim, progress=False)
    ds = load_dataset(report.path)
    plan = gd.plan_episodes(5, 5, (1001, 1002, 1003))
    assert [e.layout_seed for e in ds] == [p.layout_seed for p in plan]
    first = ds[0]
    again = record_episode(first.recording.seed, first.ground_truth.kind,
                           dataclasses.replace(sim, layout_seed=first.layout_seed))
    np.testing.assert_array_equal(again.image, first.recording.image)
    default_home = record_episode(first.recording.seed, first.ground_truth.kind, sim)
    assert default_home.image.shape != again.image.shape or not np.array_equal(default_home.image, again.image)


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
    from robocap_data.dataset import write_video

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
    with pytest.raises(DatasetError) as info:
        load_dataset(path)
    assert "ep_0003.mp4" in info.value.file and info.value.field == "sha256"


# ------------------------------------------------------------------------------------------------ stream mode


def test_isolated_manifest_records_the_mode_beside_an_unchanged_config(tmp_path: Path, fake_sim: None) -> None:
    report = gd.generate(tmp_path / "ds", gd.GeneratorConfig(episodes=5, seed=3, workers=1), progress=False)
    generator = load_dataset(report.path).manifest.generator
    assert generator["mode"] == "isolated"
    # (the episodes digest of an isolated dataset, which bundles record, reads this config: it must not change)
    assert sorted(generator["config"]) == ["episodes", "seed", "video", "video_height", "video_width"]


def test_stream_mode_takes_any_episode_count_but_no_video() -> None:
    assert gd.GeneratorConfig(episodes=7, mode="stream").episodes == 7
    with pytest.raises(ValueError, match="multiple of 5"):
        gd.GeneratorConfig(episodes=7)
    with pytest.raises(ValueError, match="stream"):
        gd.generate("unused", gd.GeneratorConfig(episodes=5, mode="stream", video=True), progress=False)


def test_stream_mode_chains_actions_loads_and_same_seed_same_bytes(tmp_path: Path) -> None:
    sim = _fast_sim_config()
    a = gd.generate(tmp_path / "a", gd.GeneratorConfig(episodes=6, seed=2, workers=2, mode="stream", stream_group=3),
                    sim_config=sim, progress=False)
    b = gd.generate(tmp_path / "b", gd.GeneratorConfig(episodes=6, seed=2, workers=1, mode="stream", stream_group=3),
                    sim_config=sim, progress=False)
    assert _files(a.path) == _files(b.path)
    ds = load_dataset(a.path)
    assert len(ds) == 6 and a.episodes == 6
    generator = ds.manifest.generator
    assert generator["mode"] == "stream" and "mode" not in generator["config"]
    assert generator["stream"]["group_actions"] == 3 and generator["stream"]["runs"] == 2
    assert generator["stream"]["split"] == generator["stream"]["merged"] == generator["stream"]["lost"] == 0
    chained = 0
    for prev, ep in zip(ds.episodes, ds.episodes[1:], strict=False):
        if ep.recording.seed != prev.recording.seed:  # the next run: a fresh world
            continue
        # The robot starts where the last action left it: one frame of motion away (the segment opens on the
        # first moving frame), except a put from an empty hand, which first puts the object into the gripper.
        if ep.ground_truth.kind is not ActionKind.PUT:
            assert float(np.max(np.abs(ep.recording.joints[0] - prev.recording.joints[-1]))) < 0.2
        if prev.ground_truth.kind is ActionKind.PICK_UP:  # still holding it: only put or drop of that object
            assert ep.ground_truth.kind in (ActionKind.PUT, ActionKind.DROP)
            assert ep.ground_truth.object_name == prev.ground_truth.object_name
            chained += 1
        assert ep.recording.times[0] > prev.recording.times[-1]
    assert chained >= 1  # (seed 2 has a pick-up followed by its drop)
    for ep in ds:
        assert ep.recording.times[0] <= ep.ground_truth.start_time <= ep.ground_truth.end_time
        assert all(parse_caption(c).kind is ep.ground_truth.kind for c in ep.captions)
