"""Entry points of the console scripts (see robocap_msgs_py.entry)."""

from typing import NoReturn

from robocap_msgs_py.entry import node_program, run_console_main, run_plain_main


def train() -> NoReturn:
    """`ros2 run robocap_captioner train`."""
    run_console_main("robocap_captioner.train", "train")


def evaluate() -> NoReturn:
    """`ros2 run robocap_captioner evaluate`."""
    run_console_main("robocap_captioner.evaluate", "evaluate")


def verify_bundle() -> NoReturn:
    """`ros2 run robocap_captioner verify_bundle` (`make verify-bundle`)."""
    run_console_main("robocap_captioner.verify_bundle", "verify_bundle")


def node() -> NoReturn:
    """`ros2 run robocap_captioner node`."""
    node_program("robocap_captioner.node", "robocap_captioner")


def demo() -> NoReturn:
    """`ros2 run robocap_captioner demo`."""
    run_plain_main("robocap_captioner.demo", "demo")


def soak() -> NoReturn:
    """`ros2 run robocap_captioner soak`."""
    run_plain_main("robocap_captioner.soak", "soak")


def check_bundle() -> NoReturn:
    """`ros2 run robocap_captioner check_bundle`."""
    run_plain_main("robocap_captioner.model_bundle", "check_bundle")


def bench_live() -> NoReturn:
    """`ros2 run robocap_captioner bench_live`."""
    run_plain_main("robocap_captioner.bench_live", "bench_live")


def bench_end_live() -> NoReturn:
    """`ros2 run robocap_captioner bench_end_live`."""
    run_plain_main("robocap_captioner.bench_end_live", "bench_end_live")
