"""Entry points of the console scripts (see robocap_msgs_py.entry)."""

from typing import NoReturn

from robocap_msgs_py.entry import node_program, run_console_main, run_plain_main


def generate_dataset() -> NoReturn:
    """`ros2 run robocap_sim generate_dataset`."""
    run_console_main("robocap_sim.generate_dataset", "generate_dataset")


def node() -> NoReturn:
    """`ros2 run robocap_sim node`."""
    node_program("robocap_sim.node", "robocap_sim")


def bench_generator() -> NoReturn:
    """`ros2 run robocap_sim bench_generator`."""
    run_plain_main("robocap_sim.bench_generator", "bench_generator")


def bench_end() -> NoReturn:
    """`ros2 run robocap_sim bench_end`."""
    run_plain_main("robocap_sim.bench_end", "bench_end")


def captions_csv() -> NoReturn:
    """`ros2 run robocap_sim captions_csv`."""
    run_console_main("robocap_sim.captions_csv", "captions_csv")
