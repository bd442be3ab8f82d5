"""Entry points of the offline console scripts (see robocap_msgs_py.cli)."""

from typing import NoReturn

from robocap_msgs_py.entry import node_program, run_console_main


def generate_dataset() -> NoReturn:
    """`ros2 run robocap_sim generate_dataset`."""
    run_console_main("robocap_sim.generate_dataset", "generate_dataset")


def node() -> NoReturn:
    """`ros2 run robocap_sim node`."""
    node_program("robocap_sim.node", "robocap_sim")
