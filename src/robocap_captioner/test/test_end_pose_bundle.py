"""The end-pose model is an optional bundle section: a bundle with one loads it in the segmenter, one without (every
bundle trained before it) loads as before, and a malformed one is refused naming the section."""

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from robocap_captioner.model_bundle import load_bundle
from robocap_data.bundle import BundleError, copy_with_section, default_bundle_path, open_bundle
from robocap_data.stream.end_pose import SECTION, EndPoseModel, fit_end_pose_model
from robocap_segmenter.node import _end_model

REST = np.array([0.05, 0.1, -0.35, 0.0, -1.85, 0.0, 0.0, -0.35, 0.75])


def _model() -> EndPoseModel:
    moving = [REST + 0.05 * k for k in range(1, 5)]
    work = [moving[-1]] * 4
    joints = np.stack([*moving, *work, *[REST + 0.02 * k for k in range(3, 0, -1)], REST, REST, REST])
    return fit_end_pose_model([(joints, np.zeros((len(joints), 3)))], 2e-3, 5e-3)


def _without_end_pose(bundle: Path, out: Path) -> Path:
    """A copy of `bundle` without its end-pose model: a bundle as trained before there was one."""
    shutil.copytree(bundle, out)
    manifest = json.loads((out / "manifest.json").read_text())
    manifest.pop(SECTION, None)
    (out / "manifest.json").write_text(json.dumps(manifest))
    return out


def test_the_shipped_bundle_closes_actions_with_its_end_pose_model() -> None:
    shipped = default_bundle_path()
    section = open_bundle(shipped).manifest[SECTION]
    model = _end_model(str(shipped), section, 9)
    assert model is not None and model.to_dict() == EndPoseModel.from_dict(section).to_dict()


def test_a_bundle_with_an_end_pose_model_loads_it_and_keeps_everything_else(tmp_path: Path) -> None:
    old = _without_end_pose(default_bundle_path(), tmp_path / "old")
    assert SECTION not in open_bundle(old).manifest  # bundles trained before: stillness only
    assert _end_model(str(old), None, 9) is None
    out = tmp_path / "bundle"
    model = _model()
    copy_with_section(old, out, SECTION, model.to_dict())
    reader = open_bundle(out)
    loaded = _end_model(str(out), reader.manifest[SECTION], 9)
    assert loaded is not None and loaded.to_dict() == model.to_dict()
    assert reader.manifest["files"] == open_bundle(old).manifest["files"]
    assert load_bundle(out).encoder_sha256 == load_bundle(old).encoder_sha256


@pytest.mark.parametrize(("section", "message"), [({"format": "nope"}, "format"), ([1, 2], "expected an object")])
def test_a_malformed_end_pose_model_stops_the_segmenter_naming_it(section: object, message: str) -> None:
    with pytest.raises(BundleError, match=f"end_pose_model: .*{message}"):
        _end_model("b", section, 9)


def test_an_end_pose_model_for_other_joints_is_refused() -> None:
    with pytest.raises(BundleError, match="9 joints but the frame layout has 7"):
        _end_model("b", _model().to_dict(), 7)
