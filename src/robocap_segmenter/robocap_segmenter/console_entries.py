"""Entry points of the segmenter's console scripts (see robocap_msgs_py.entry)."""

from typing import NoReturn

from robocap_msgs_py.entry import node_program


def node() -> NoReturn:
    """`ros2 run robocap_segmenter node`."""
    node_program("robocap_segmenter.node", "robocap_segmenter")
