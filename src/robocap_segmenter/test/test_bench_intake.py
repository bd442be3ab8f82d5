"""bench_intake's node run: the messages go through a real SegmenterNode's own callbacks (default bundle), with no
intake thread of its own, back to back or in paused batches, and form the same frames either way (the benchmark's
figures themselves are not tested)."""

import threading

import numpy as np
import pytest
from rclpy.serialization import serialize_message
from sensor_msgs.msg import Image

from robocap_data.bundle import default_bundle_path, open_bundle
from robocap_msgs_py.conversions import MessageRejected, ns_to_stamp
from robocap_segmenter import bench_intake
from robocap_segmenter.frame_encoder import FrameEncoder


def test_the_node_run_forms_the_frames_back_to_back_and_in_paused_batches(ros_domain: int) -> None:
    messages = bench_intake._messages(3.0, False, np.random.default_rng(0))
    back_to_back = bench_intake._run_node(messages, False, domain_id=ros_domain)
    paused = bench_intake._run_node(messages, False, batch_pause_s=0.05, domain_id=ros_domain)
    assert back_to_back["frames"] == paused["frames"] >= 8  # (3 s of messages, a frame every 0.3 s)
    assert back_to_back["messages"] == len(messages) and paused["cpu_s"] > 0
    assert not any(t.name == "robocap_intake" for t in threading.enumerate())


@pytest.mark.parametrize("argv, message", [(["--repeat", "0"], "--repeat"), (["--batch-pause", "2"], "--batch-pause")])
def test_bad_arguments_name_the_argument(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exited:
        bench_intake.main(argv)
    assert exited.value.code == 2 and message in capsys.readouterr().err


def test_the_frame_path_timing_converts_a_camera_image_for_each_frame() -> None:
    bundle = open_bundle(default_bundle_path(), {"variant": str})
    encoder = FrameEncoder.from_bundle(bundle)
    camera = Image(height=48, width=64, encoding="bgr8", step=64 * 3, data=bytes(48 * 64 * 3))
    camera.header.stamp = ns_to_stamp(1)
    times = bench_intake.frame_encoder_cold(encoder, bundle.layout, calls=2, camera=serialize_message(camera))
    assert set(times) == {"back_to_back", "after_0.1s_sleep", "after_0.1s_busy_loop"}
    assert all(ms > 0 for ms in times.values())
    camera.step = 10
    with pytest.raises(MessageRejected, match="step"):  # (the image is converted each time: a bad one is refused)
        bench_intake.frame_encoder_cold(encoder, bundle.layout, calls=1, camera=serialize_message(camera))
