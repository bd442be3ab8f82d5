"""`train --bag BAG --captions CSV`: a bundle trained straight from a robot's bag and human captions."""

from pathlib import Path

import numpy as np
import pytest

from robocap_captioner.model_bundle import load_bundle
from robocap_captioner.train import main
from robocap_data.bags import io as bag_topics
from robocap_data.bags.io import write_bag
from robocap_msgs_py.conversions import array_to_image, array_to_joint_state, array_to_twist, ns_to_stamp

T0 = 1_700_000_000_000_000_000
PERIOD_NS = 300_000_000
FRAMES_PER_ACTION = 6
ACTIONS = [("bring", "cup", "table"), ("put", "apple", "kitchen_counter"), ("pick_up", "can", "bedroom_shelf"),
           ("drop", "teapot", "table"), ("go_to_see", "", "living_room_floor")] * 2
TINY = ["--max-epochs", "2", "--patience", "1", "--cae-epochs", "1", "--cae-images", "60", "--k", "6",
        "--bpe-merges", "4", "--hidden-size", "16", "--beam-size", "1", "--quiet"]


def _bag(path: Path) -> Path:
    rng = np.random.default_rng(0)
    messages: list[tuple[str, int, object]] = []
    for i in range(len(ACTIONS) * FRAMES_PER_ACTION):
        stamp = ns_to_stamp(T0 + i * PERIOD_NS)
        log = T0 + i * PERIOD_NS
        messages.append((bag_topics.JOINT_STATES, log, array_to_joint_state(np.full(9, 0.01 * i), stamp)))
        messages.append((bag_topics.BASE_VELOCITY, log + 1, array_to_twist(np.array([0.1, 0.0, 0.0]))))
        pixels = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
        messages.append((bag_topics.HAND_CAMERA_IMAGE, log + 2, array_to_image(pixels, stamp, "cam")))
    return write_bag(path, messages)


def _captions(path: Path, bag: Path) -> Path:
    rows = ["bag,start,end,caption,kind,object_name,place"]
    span = FRAMES_PER_ACTION * 0.3
    for n, (kind, obj, place) in enumerate(ACTIONS):
        start, end = n * span, n * span + span - 0.31
        words = f"{kind.replace('_', ' ')} the {obj or 'view'} at the {place.replace('_', ' ')}"
        rows += [f"{bag},{start:.2f},{end:.2f},{words},{kind},{obj},{place}",
                 f"{bag},{start:.2f},{end:.2f},the robot did {words},{kind},{obj},{place}"]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_train_from_a_bag_writes_a_loadable_bundle(tmp_path: Path) -> None:
    bag = _bag(tmp_path / "robot_run")
    csv = _captions(tmp_path / "captions.csv", bag)
    out = tmp_path / "bundle"
    assert main(["--bag", str(bag), "--captions", str(csv), "--out", str(out), "--variant", "explicit", *TINY]) == 0
    bundle = load_bundle(out)
    assert bundle.config.variant == "explicit"


def test_bag_without_captions_and_bad_rows_are_one_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bag = _bag(tmp_path / "robot_run")
    with pytest.raises(SystemExit) as info:
        main(["--bag", str(bag), "--out", str(tmp_path / "b")])
    assert info.value.code == 2
    assert "--captions" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text(f"bag,start,end,caption,kind,object_name,place\n{bag},0.0,1.0,,bring,cup,table\n")
    with pytest.raises(SystemExit) as info:
        main(["--bag", str(bag), "--captions", str(bad), "--out", str(tmp_path / "b")])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--captions" in err and "row" in err
    assert not (tmp_path / "b").exists()
