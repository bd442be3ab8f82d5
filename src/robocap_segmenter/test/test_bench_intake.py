"""bench_intake's node run: the messages go through a real SegmenterNode's own callbacks (default bundle), with no
intake thread of its own, back to back or in paused batches, and form the same frames either way (the benchmark's
figures themselves are not tested)."""

import threading

import numpy as np
import pytest

from robocap_segmenter import bench_intake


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
