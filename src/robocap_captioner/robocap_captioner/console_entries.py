"""Entry points of the offline console scripts (see robocap_msgs_py.cli)."""

from typing import NoReturn

from robocap_msgs_py.entry import node_program, run_console_main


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
