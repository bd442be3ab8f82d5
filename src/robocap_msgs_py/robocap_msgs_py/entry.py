"""The first robocap code of every executable: the console_entries modules import only this, so a Ctrl-C (or, for a
node, a SIGTERM) is caught by robocap from the moment the console script hands over, not only once rclpy, torch or
numpy have been imported (which takes about a second on a loaded machine, and a Ctrl-C in that second used to be a
KeyboardInterrupt traceback). This module imports nothing at load time but builtins and importlib.

`node_program` (the nodes): interrupted while starting -> one line, exit 0; then robocap_msgs_py.node_main runs the
node as a program. `run_console_main` (the offline tools): interrupted while starting -> one line, exit 130; then
robocap_msgs_py.cli runs `main()` with Ctrl-C delivered reliably (see there). `run_plain_main` (demo, soak,
benchmarks, check_bundle, which handle Ctrl-C themselves): interrupted while starting -> one line, exit 130; then
`main()` as is.

What is left before robocap's handler: the interpreter's start-up and setuptools' console-script loader (it imports
importlib.metadata and scans the installed distributions: about 0.2 s on a loaded machine).
"""

import _signal
import importlib
import os
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

TRACE_STARTUP_ENV = "ROBOCAP_TRACE_STARTUP"
"""Set (to anything) in an executable's environment: it says on stderr when robocap's own start-up handling has
begun ("PROGRAM: importing MODULE"), so that a test can interrupt it there rather than after a guessed delay."""


def _import_noting(modules: Sequence[str], signals: Sequence[int]) -> tuple[list[Any], bool]:
    """Import `modules` in order with `signals` only noted meanwhile (no library sees a KeyboardInterrupt mid-import);
    the modules and whether a signal came. The previous handlers are back afterwards."""
    seen: list[int] = []

    def note(signum: int, frame: object) -> None:
        seen.append(signum)

    previous = {s: _signal.signal(s, note) for s in signals}
    if os.environ.get(TRACE_STARTUP_ENV):
        sys.stderr.write(f"{os.path.basename(sys.argv[0])}: importing {modules[-1]}\n")
        sys.stderr.flush()
    try:
        imported = [importlib.import_module(m) for m in modules]
    finally:
        for s, handler in previous.items():
            _signal.signal(s, handler)
    return imported, bool(seen)


def _stop(line: str, code: int) -> NoReturn:
    sys.stderr.write(line + "\n")
    sys.stderr.flush()
    os._exit(code)


def node_program(module: str, program: str) -> NoReturn:
    """The console script of a node: import robocap_msgs_py.node_main and `module` (a Ctrl-C or SIGTERM meanwhile
    stops quietly: one line, exit 0), then run the module's `main()` as a program (see node_main)."""
    (node_main, target), interrupted = _import_noting(["robocap_msgs_py.node_main", module],
                                                      [_signal.SIGINT, _signal.SIGTERM])
    if interrupted:
        _stop(f"{program}: stopped while starting", 0)
    run: Callable[[Callable[[], int], str], NoReturn] = node_main.run_as_program
    run(target.main, program)


def run_console_main(module: str, program: str) -> NoReturn:
    """The console script of an offline tool: import `module` and robocap_msgs_py.cli (a Ctrl-C meanwhile: one line,
    exit 130, nothing done), then exit with the status of `main()` (cli.run_main)."""
    (cli, target), interrupted = _import_noting(["robocap_msgs_py.cli", module], [_signal.SIGINT])
    if interrupted:
        _stop(f"error: {program}: interrupted while starting; nothing was done", 130)
    run: Callable[[Callable[[], int | None], str], NoReturn] = cli.run_main
    run(target.main, program)


def run_plain_main(module: str, program: str) -> NoReturn:
    """The console script of a tool that handles Ctrl-C itself: import `module` (a Ctrl-C meanwhile: one line, exit
    130), then exit with the status of its `main()`."""
    (target,), interrupted = _import_noting([module], [_signal.SIGINT])
    if interrupted:
        _stop(f"error: {program}: interrupted while starting; nothing was done", 130)
    sys.exit(target.main())
