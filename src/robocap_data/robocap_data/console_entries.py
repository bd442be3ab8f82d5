"""Entry points of robocap_data's console scripts: heavy imports happen after a Ctrl-C handler is in place."""

from typing import NoReturn

from robocap_msgs_py.entry import node_program, run_console_main


def replay() -> NoReturn:
    """`ros2 run robocap_data replay` (a node)."""
    node_program("robocap_data.bags.replay", "robocap_data replay")


def record() -> NoReturn:
    """`ros2 run robocap_data record`."""
    run_console_main("robocap_data.bags.record", "record")


def bag_to_dataset() -> NoReturn:
    """`ros2 run robocap_data bag_to_dataset`."""
    run_console_main("robocap_data.bags.ingest", "bag_to_dataset")
