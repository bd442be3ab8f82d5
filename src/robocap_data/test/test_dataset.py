"""The on-disk dataset: writer, validating loader and human-caption import (no simulator: fake recordings)."""

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from robocap_data.dataset import (
    FORMAT_VERSION,
    CaptionCsvError,
    DatasetError,
    EpisodeToWrite,
    import_captions,
    load_dataset,
    load_episode,
    write_dataset,
)
from robocap_data.domain import ACTION_KINDS, ActionKind
from robocap_testing.episodes import fake_recording


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.iterdir() if ".partial-" in p.name or ".old-" in p.name)

# ------------------------------------------------------------------------------------------------ helpers


def _small_dataset(tmp_path: Path, name: str = "ds") -> Path:
    eps = [EpisodeToWrite(fake_recording(i, ACTION_KINDS[i % 5]), [f"Pick up the cup {i}.", "Drop it."])
           for i in range(3)]
    return write_dataset(tmp_path / name, eps, seed=1, caption_config={"captions_per_episode": 2})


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
    assert manifest["caption_config"]["captions_per_episode"] == 2
    assert manifest["joint_names"][0] == "torso_lift_joint" and manifest["image_shape"] == [120, 160, 3]
    assert "numpy" in manifest["library_versions"]
    with np.load(path / "episodes" / "ep_0000.npz", allow_pickle=False) as npz:
        assert sorted(npz.files) == ["image", "joint", "times", "twist"]


def test_layout_seed_round_trips_and_is_optional(tmp_path: Path) -> None:
    """An episode's layout_seed is written when given and read back; without one the record has no key (as
    older datasets) and loads as None; a bad value is refused on load."""
    eps = [EpisodeToWrite(fake_recording(i, ACTION_KINDS[i]), ["Drop it."], layout_seed=s)
           for i, s in enumerate((None, 0, 1041))]
    path = write_dataset(tmp_path / "ds", eps, seed=1)
    assert [ep.layout_seed for ep in load_dataset(path)] == [None, 0, 1041]
    assert "layout_seed" not in json.loads((path / "episodes" / "ep_0000.json").read_text())
    j = path / "episodes" / "ep_0001.json"
    record = json.loads(j.read_text())
    assert record["layout_seed"] == 0
    for bad in (-3, "7", True):
        j.write_text(json.dumps({**record, "layout_seed": bad}))
        _rehash(path, "episodes/ep_0001.json")
        _assert_rejected(path, "ep_0001.json", "layout_seed")
    with pytest.raises(ValueError, match="layout_seed"):
        write_dataset(tmp_path / "bad", [EpisodeToWrite(fake_recording(0, ACTION_KINDS[0]), ["x"], layout_seed=-1)],
                      seed=1)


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
