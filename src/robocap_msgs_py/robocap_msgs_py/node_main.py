"""The `main()` of every robocap node: init, construct, spin, clean shutdown (as in ros2/demos).

User mistakes (bad parameters, a missing model, a bad bag) end the process with one line on stderr and exit code
2; Ctrl-C, SIGTERM and external shutdown end it with 0 (also when they land while a callback is publishing);
anything else is a bug and shows its traceback.

Started as a program (robocap_msgs_py.entry.node_program, the nodes' console scripts), a node also
- exits promptly: once the node, the rclpy context and its DDS participant are destroyed (about 0.1 s after Ctrl-C),
  the process ends without the interpreter's own finalisation, which with torch loaded took 0.5 s more here;
- ends with its parent: a launch process killed with SIGTERM does not stop its children (rclpy launch's known
  limitation), so each node asks the kernel for a SIGTERM when its parent dies (Linux prctl PR_SET_PDEATHSIG);
- treats a Ctrl-C while its heavy modules (torch) are still importing as a stop: one line, exit 0, no traceback.
"""

import ctypes
import gc
import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import NoReturn, TypeVar

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node

NodeT = TypeVar("NodeT", bound=Node)
ErrorLabels = Sequence[tuple[type[BaseException], str]]
"""(exception type, what to call it in the one-line message); the first matching entry wins."""


def _label(exc: BaseException, labels: ErrorLabels) -> str | None:
    return next((label for kind, label in labels if isinstance(exc, kind)), None)


_AS_PROGRAM = False
"""Set by `node_program`: the process ends right after the node's clean shutdown."""

_PR_SET_PDEATHSIG = 1


def end_with_parent() -> None:
    """SIGTERM to this process when its parent dies (Linux only; elsewhere nothing)."""
    if not sys.platform.startswith("linux"):
        return
    try:
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):
        return
    if os.getppid() == 1:  # the parent died before the request took effect
        os.kill(os.getpid(), signal.SIGTERM)


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # (glibc's mallopt parameters, malloc.h)


def keep_freed_pages() -> bool:
    """glibc: keep freed memory for reuse (trim and mmap thresholds at 32 MB) instead of handing each image's buffer
    (921 KB for 640x480 bgr8) back to the kernel and faulting fresh pages in for the next one. False where that is
    not glibc. For a node that takes a camera: call it first thing, before the buffers are allocated."""
    try:
        libc = ctypes.CDLL("libc.so.6")
        return bool(libc.mallopt(M_MMAP_THRESHOLD, 32 << 20) and libc.mallopt(M_TRIM_THRESHOLD, 32 << 20))
    except (OSError, AttributeError):
        return False


def _end_process(code: int) -> NoReturn:
    """Destroy the rclpy context (its DDS participant says goodbye to the peers), flush, and end the process."""
    context = rclpy.utilities.get_default_context()
    gc.collect()
    context.destroy()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def run_node(
    program: str,
    make_node: Callable[[], NodeT],
    run: Callable[[NodeT], None] = rclpy.spin,
    args: list[str] | None = None,
    startup_errors: ErrorLabels = ((ValueError, "invalid parameter"),),
    run_errors: ErrorLabels = (),
) -> int:
    """Run one node; `startup_errors` are reported while constructing it, `run_errors` while it runs."""
    code = _run(program, make_node, run, args, startup_errors, run_errors)
    if _AS_PROGRAM:
        _end_process(code)
    return code


def _run(program: str, make_node: Callable[[], NodeT], run: Callable[[NodeT], None], args: list[str] | None,
         startup_errors: ErrorLabels, run_errors: ErrorLabels) -> int:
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


def run_as_program(main: Callable[[], int], program: str) -> NoReturn:
    """Run a node's `main()` as the process (robocap_msgs_py.entry.node_program, the nodes' console scripts, calls
    this once everything is imported): it ends with its parent and right after the node's clean shutdown. A Ctrl-C
    before the node's own handling is in place (e.g. inside rclpy.init) still ends it with one line and exit 0."""
    global _AS_PROGRAM
    try:
        end_with_parent()
        _AS_PROGRAM = True
        code = main()
    except KeyboardInterrupt:
        print(f"{program}: stopped while starting", file=sys.stderr)
        sys.stderr.flush()
        os._exit(0)
    sys.exit(code)
