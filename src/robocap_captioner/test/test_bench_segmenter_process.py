"""bench_segmenter_process's pure parts: reading a process's CPU per thread from /proc, splitting it into Fast DDS's
threads and the others, and what the segmenter adds to a take-only node (the benchmark itself runs the simulator
and is not a test)."""

import os
import sys
import threading
import time

import pytest

from robocap_captioner import bench_segmenter_process as bench


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_thread_cpu_reads_every_thread_of_this_process_and_grows_with_work() -> None:
    stop = threading.Event()
    sleeper = threading.Thread(target=stop.wait)
    sleeper.start()
    try:
        before = bench.thread_cpu_s(os.getpid())
        end = time.thread_time() + 0.3
        while time.thread_time() < end:
            pass
        after = bench.thread_cpu_s(os.getpid())
    finally:
        stop.set()
        sleeper.join()
    assert all(v >= 0 for v in after.values())
    assert any(t.endswith(f"-{threading.get_native_id()}") for t in after)
    assert any(t.endswith(f"-{sleeper.native_id}") for t in after)
    assert bench.cpu_split(before, after)["total"] > 0.1
    assert bench.minor_faults(os.getpid()) > 0 and bench.process_cpu_s(os.getpid()) > 0.3


def test_cpu_split_counts_fast_dds_threads_apart_and_new_threads_whole() -> None:
    before = {"python3-10": 1.0, "dds.shm.7001-12": 0.5, "python3-15": 2.0}
    after = {"python3-10": 1.25, "dds.shm.7001-12": 0.75, "dds.udp.7401-13": 0.5, "python3-14": 0.125,
             "renamed-15": 2.25}  # (a thread renamed in between: matched by its tid)
    assert bench.cpu_split(before, after) == {"total": 1.375, "dds_threads": 0.75, "other_threads": 0.625}
    assert bench.cpu_split(before, after, total=1.5)["total"] == 1.5  # (the process's counter, exited threads in)


def test_what_the_segmenter_adds_is_per_case_against_its_own_take_only_run() -> None:
    runs = [{"case": "raw/fixed", "subject": "take_only", "total_cpu_ms_per_frame": 4.0},
            {"case": "raw/fixed", "subject": "segmenter", "total_cpu_ms_per_frame": 7.5},
            {"case": "compressed/fixed", "subject": "segmenter", "total_cpu_ms_per_frame": 9.0}]
    assert bench.added_by_segmenter(runs) == {"raw/fixed": [3.5]}  # (no take_only run for compressed: no figure)
    repeated = [*runs, {**runs[0], "repeat": 1}, {**runs[1], "repeat": 1, "total_cpu_ms_per_frame": 8.5}]
    assert bench.added_by_segmenter(repeated) == {"raw/fixed": [3.5, 4.5]}  # (each repeat against its own)


@pytest.mark.parametrize("argv, message", [(["--cases", "raw/sorted"], "--cases"),
                                           (["--cases", "raw/fixed", "--seconds", "0"], "--seconds"),
                                           (["--intake-poll-period", "2"], "--intake-poll-period"),
                                           (["--repeat", "0"], "--repeat")])
def test_bad_arguments_name_the_argument(argv: list[str], message: str, capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exited:
        bench.main(argv)
    assert exited.value.code == 2 and message in capsys.readouterr().err


def test_the_report_has_a_row_per_run_and_the_difference() -> None:
    runs = [{"case": "raw/fixed", "subject": s, "total_cpu_ms_per_frame": t, "dds_threads_cpu_ms_per_frame": 2.0,
             "other_threads_cpu_ms_per_frame": t - 2.0, "minor_faults_per_frame": 3.0}
            for s, t in (("take_only", 4.0), ("segmenter", 7.5))]
    report = bench.markdown(runs, (0.9, 1.1), "python -m robocap_captioner.bench_segmenter_process")
    assert "| raw/fixed | 1 | take_only | 4.00 ms | 2.00 ms | 2.00 ms | 3 |" in report
    assert "- raw/fixed: whole process 3.50; other threads 3.50" in report
    repeated = [*runs, *({**r, "repeat": 1, "total_cpu_ms_per_frame": 9.0, "other_threads_cpu_ms_per_frame": 7.0}
                         for r in runs if r["subject"] == "segmenter"),
                *({**r, "repeat": 1} for r in runs if r["subject"] == "take_only")]
    report = bench.markdown(repeated, (0.9, 1.1), "python -m robocap_captioner.bench_segmenter_process --repeat 2")
    assert "| raw/fixed | 2 | segmenter | 9.00 ms |" in report
    assert "- raw/fixed: whole process 4.25 (median of 2: 3.50, 5.00); other threads 4.25" in report
