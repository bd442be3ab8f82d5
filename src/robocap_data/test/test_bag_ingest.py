"""Bags + captions CSV -> the standard dataset (robocap_data.bags.ingest), on tiny bags made here."""

from pathlib import Path

import numpy as np
import pytest
from std_msgs.msg import Header

from robocap_data.bags import io as bag_topics
from robocap_data.bags.ingest import BagDatasetError, bags_to_dataset, load_bag_frames, main, read_captions_csv
from robocap_data.bags.io import TOPIC_TYPES, write_bag
from robocap_data.dataset import load_dataset
from robocap_data.domain import ActionKind
from robocap_data.stream.resample import ResampleConfig
from robocap_msgs_py.conversions import array_to_image, array_to_joint_state, array_to_twist, ns_to_stamp
from robocap_msgs_py.frame_layout import JOINT_NAMES

T0 = 1_700_000_000_000_000_000
PERIOD_NS = 300_000_000
STILL, MOVING, TAIL = 11, 8, 14  # still for the 3 s hold first: the segmenter syncs on that
"""Frames: still, then moving (one action), then still for longer than the 3 s hold time."""


def _joints(i: int) -> np.ndarray:
    moved = min(max(i - STILL + 1, 0), MOVING)
    return np.full(9, 0.05 * moved)


def make_bag(path: Path, *, joint_topic: str = bag_topics.JOINT_STATES, names: tuple[str, ...] = JOINT_NAMES,
             image: bool = True, boundary: bool = False, image_every: int = 1) -> Path:
    """A bag of STILL + MOVING + TAIL frames, 0.3 s apart, recorded twice as fast as real time (with an image every
    `image_every` frames)."""
    rng = np.random.default_rng(0)
    messages: list[tuple[str, int, object]] = []
    for i in range(STILL + MOVING + TAIL):
        stamp = ns_to_stamp(T0 + i * PERIOD_NS)
        log = T0 + i * PERIOD_NS // 2
        messages.append((joint_topic, log, array_to_joint_state(_joints(i), stamp, names)))
        messages.append((bag_topics.BASE_VELOCITY, log + 1, array_to_twist(np.zeros(3))))
        if image and i % image_every == 0:
            pixels = rng.integers(0, 256, (120, 160, 3), dtype=np.uint8)
            messages.append((bag_topics.HAND_CAMERA_IMAGE, log + 2, array_to_image(pixels, stamp, "cam")))
        if boundary and i == STILL + MOVING:
            messages.append((bag_topics.ACTION_BOUNDARY, log + 3, Header(stamp=stamp, frame_id="0")))
    return write_bag(path, messages)


def _csv(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


def test_rows_become_episodes_with_their_references(tmp_path: Path) -> None:
    bag = make_bag(tmp_path / "demo")
    frames = load_bag_frames(bag)
    assert len(frames.frames) == STILL + MOVING + TAIL and frames.problems == []
    assert len(frames.actions) == 1  # stillness closed it (no boundary in this bag)
    csv = _csv(tmp_path / "c.csv",
               "bag,start,end,caption,kind,object_name,place\n"
               "demo,auto,auto,The robot picked up the cup.,pick_up,cup,living_room_floor\n"
               "demo,auto,auto,robot lifts a cup,pick_up,cup,living_room_floor\n"
               f"{bag},0.0,1.5,\"the robot waited, then moved\",go_to_see,,table\n")
    report = bags_to_dataset([str(bag)], csv, tmp_path / "ds")
    assert (report.episodes, report.captions) == (2, 3)
    assert abs(report.observation_period_s - 0.3) < 1e-9
    dataset = load_dataset(tmp_path / "ds")
    first, second = dataset.episodes
    assert first.captions == ("The robot picked up the cup.", "robot lifts a cup")
    assert first.caption_source == "human"
    assert first.ground_truth.kind is ActionKind.PICK_UP and first.ground_truth.place == "living_room_floor"
    action = frames.actions[0]
    assert first.frames == len(action.frames)
    assert first.recording.joints.shape == (first.frames, 9) and first.recording.image.shape[1:] == (120, 160, 3)
    assert first.recording.times[0] == pytest.approx((action.start_stamp_ns - T0) / 1e9)
    assert second.frames == 6 and second.recording.times[-1] == pytest.approx(1.5)
    assert second.ground_truth.object_name is None
    assert dataset.manifest.generator["name"] == "robocap_data.bag_to_dataset"


def test_topic_and_joint_maps_bring_another_robot_in(tmp_path: Path) -> None:
    names = tuple(f"hsr_{n}" for n in JOINT_NAMES)
    bag = make_bag(tmp_path / "hsr", joint_topic="/hsr/joint_states", names=names, boundary=True)
    csv = _csv(tmp_path / "c.csv", "bag,start,end,caption,kind,object_name,place\n"
                                   "hsr,auto:0,auto:0,the robot dropped the cup,drop,cup,living_room_floor\n")
    report = bags_to_dataset([str(bag)], csv, tmp_path / "ds", topic_map=["/hsr/joint_states:=/robot/joint_states"],
                             joint_map=[f"{h}:={n}" for h, n in zip(names, JOINT_NAMES, strict=True)])
    assert report.episodes == 1
    episode = load_dataset(tmp_path / "ds").episodes[0]
    assert episode.recording.times[-1] == pytest.approx((STILL + MOVING) * 0.3)  # closed by the boundary hint
    assert float(episode.recording.joints[-1, 0]) == pytest.approx(0.05 * MOVING)


def test_every_bad_row_is_reported_with_row_and_topic_and_nothing_is_written(tmp_path: Path) -> None:
    good = make_bag(tmp_path / "good")
    no_image = make_bag(tmp_path / "noimage", image=False)
    other_joints = make_bag(tmp_path / "other", names=tuple(f"x{i}" for i in range(9)))
    csv = _csv(tmp_path / "c.csv",
               "bag,start,end,caption\n"
               "good,1.0,3.0,the robot moved\n"        # 2: no ground truth in the bag, no slot columns
               "good,auto:3,auto:3,a caption\n"        # 3: unknown span
               "good,1.0,3.0,   \n"                    # 4: empty caption
               "noimage,1.0,3.0,a caption\n"           # 5: missing topic
               "other,1.0,3.0,a caption\n"             # 6: unknown joint names
               "good,50,60,a caption\n"                # 7: no frames there
               "good,abc,2,a caption\n"                # 8: not a number
               "nobag,1,2,a caption\n")                # 9: unknown bag
    with pytest.raises(BagDatasetError) as err:
        bags_to_dataset([str(good), str(no_image), str(other_joints)], csv, tmp_path / "ds")
    problems = err.value.problems
    text = "\n".join(problems)
    assert [int(p.split(":")[0].split()[1].rstrip(",")) for p in problems] == [2, 3, 4, 5, 6, 7, 8, 9], text
    assert "no kind/object_name/place" in problems[0]
    assert "auto:3" in problems[1] and "found 1 actions" in problems[1]
    assert "caption is empty" in problems[2]
    assert "/robot/hand_camera/image_raw: missing in bag" in problems[3] and "--topic-map" in problems[3]
    assert "/robot/joint_states:" in problems[4] and "none of the model's joints" in problems[4]
    assert "--joint-map" in problems[4]
    assert "holds 0 frame(s)" in problems[5]
    assert "expected seconds" in problems[6]
    assert "'nobag' is not among --bag" in problems[7]
    assert not (tmp_path / "ds").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.csv", "good", "noimage", "other"]


def test_csv_header_and_cli_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = _csv(tmp_path / "bad.csv", "bag,begin,end,caption\n")
    with pytest.raises(BagDatasetError, match="row 1: header"):
        read_captions_csv(bad)
    bag = make_bag(tmp_path / "b")
    assert main(["--bag", str(bag), "--captions", str(bad), "--out", str(tmp_path / "ds")]) == 2
    assert capsys.readouterr().err.startswith("error: --captions: ")
    good = _csv(tmp_path / "good.csv", "bag,start,end,caption,kind,object_name,place\n"
                                       "b,auto,auto,the robot went to see the shelf,go_to_see,,bedroom_shelf\n")
    with pytest.raises(SystemExit) as exit_:
        main(["--bag", str(tmp_path / "missing"), "--captions", str(good), "--out", str(tmp_path / "ds")])
    assert exit_.value.code == 2
    assert capsys.readouterr().err.startswith("error: --bag: ")
    assert main(["--bag", str(bag), "--list"]) == 0
    assert "auto:0" in capsys.readouterr().out
    assert main(["--bag", str(bag), "--captions", str(good), "--out", str(tmp_path / "ds")]) == 0
    assert "wrote 1 episodes (1 captions" in capsys.readouterr().out
    assert load_dataset(tmp_path / "ds").episodes[0].ground_truth.kind is ActionKind.GO_TO_SEE


def test_auto_rows_on_a_bag_with_unmapped_joints_name_the_joints_and_the_fix(tmp_path: Path) -> None:
    names = tuple(f"j{i}" for i in range(9))
    bag = make_bag(tmp_path / "foreign", names=names)
    csv = _csv(tmp_path / "c.csv", "bag,start,end,caption,kind,object_name,place\n"
                                   "foreign,auto:0,auto:0,pick up the cup,pick_up,cup,table\n")
    with pytest.raises(BagDatasetError) as info:
        bags_to_dataset([str(bag)], csv, tmp_path / "out")
    text = str(info.value)
    assert "none of the model's joints" in text and "--joint-map" in text and "found 0 actions" not in text, text


@pytest.mark.parametrize("truth", ['{"start_stamp_ns": null}', '{"end_stamp_ns": [1]}', "[" * 100000,
                                   '{"index":0,"kind":"bring","object_name":"cup","place":"table","start_time":0,'
                                   '"end_time":1,"start_stamp_ns":' + "9" * 5000 + ',"end_stamp_ns":1}'])
def test_bad_ground_truth_in_a_bag_is_reported_not_a_traceback(tmp_path: Path, truth: str,
                                                               capsys: pytest.CaptureFixture[str]) -> None:
    from std_msgs.msg import String

    from robocap_data.bags.io import read_messages

    bag = make_bag(tmp_path / "demo")
    messages = [(m.topic, m.log_ns, m.msg) for m in read_messages(bag, list(TOPIC_TYPES))]
    messages.append((bag_topics.GROUND_TRUTH, T0 + 5, String(data=truth)))
    bad = write_bag(tmp_path / "bad", messages)
    frames = load_bag_frames(bad)
    assert frames.truths == [] and any("ground truth not used" in p.problem for p in frames.problems)
    assert main(["--bag", str(bad), "--list"]) == 0
    assert "Traceback" not in capsys.readouterr().err


def test_a_slow_camera_needs_the_image_age_the_live_node_is_given_and_the_dataset_records_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = make_bag(tmp_path / "slow", image_every=3)  # an image every 0.9 s
    frames = STILL + MOVING + TAIL
    default = load_bag_frames(bag)  # max_image_age_s 0.5: two ticks in three have no image young enough
    assert len(default.frames) < frames and any("image" in p.problem for p in default.problems)
    patient = load_bag_frames(bag, resample=ResampleConfig(max_image_age_s=1.0))
    assert len(patient.frames) == frames and patient.problems == []
    csv = _csv(tmp_path / "c.csv", "bag,start,end,caption,kind,object_name,place\n"
                                   "slow,auto,auto,the robot picked up the cup,pick_up,cup,table\n")
    assert main(["--bag", str(bag), "--captions", str(csv), "--out", str(tmp_path / "ds"),
                 "--max-image-age-s", "1.0", "--joint-sampling", "hold"]) == 0
    generator = load_dataset(tmp_path / "ds").manifest.generator
    assert generator["resample"] == {"joint_sampling": "hold", "max_joint_age_s": 0.5, "max_image_age_s": 1.0,
                                     "max_twist_age_s": 1.0}
    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_:
        main(["--bag", str(bag), "--list", "--max-image-age-s", "0"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: --max-image-age-s: "), err
