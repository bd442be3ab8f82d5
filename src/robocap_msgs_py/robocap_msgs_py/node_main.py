"""The `main()` of every robocap node: init, construct, spin, clean shutdown (as in ros2/demos).

User mistakes (bad parameters, a missing model, a bad bag) end the process with one line on stderr and exit code
2; Ctrl-C, SIGTERM and external shutdown end it with 0 (also when they land while a callback is publishing);
anything else is a bug and shows its traceback.
"""

import sys
from collections.abc import Callable, Sequence
from typing import TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

NodeT = TypeVar("NodeT", bound=Node)
ErrorLabels = Sequence[tuple[type[BaseException], str]]
"""(exception type, what to call it in the one-line message); the first matching entry wins."""


def _label(exc: BaseException, labels: ErrorLabels) -> str | None:
    return next((label for kind, label in labels if isinstance(exc, kind)), None)


def run_node(
    program: str,
    make_node: Callable[[], NodeT],
    run: Callable[[NodeT], None] = rclpy.spin,
    args: list[str] | None = None,
    startup_errors: ErrorLabels = ((ValueError, "invalid parameter"),),
    run_errors: ErrorLabels = (),
) -> int:
    """Run one node; `startup_errors` are reported while constructing it, `run_errors` while it runs."""
    rclpy.init(args=args)
    node: NodeT | None = None
    try:
        try:
            node = make_node()
            run(node)
        except Exception as exc:
            if node is not None and not node.context.ok():
                # Shut down (SIGTERM, SIGINT) while a callback was still publishing: rclpy raises "publisher's
                # context is invalid" from it. That is the shutdown, not an error.
                return 0
            label = _label(exc, startup_errors if node is None else run_errors)
            if label is None:
                raise
            print(f"{program}: {label}: {exc}", file=sys.stderr)
            return 2
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
