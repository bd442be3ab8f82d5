"""Entry points of the offline console scripts (see robocap_msgs_py.cli)."""

from typing import NoReturn

from robocap_msgs_py.cli import run_console_main
from robocap_msgs_py.node_main import node_program


def generate_dataset() -> NoReturn:
    """`ros2 run robocap_sim generate_dataset`."""
    run_console_main("robocap_sim.generate_dataset", "generate_dataset")


def node() -> NoReturn:
    """`ros2 run robocap_sim node`."""
    node_program("robocap_sim.node", "robocap_sim")
