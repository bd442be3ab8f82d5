"""Console-script entry that keeps Ctrl-C quiet while a heavy CLI module (torch, pybullet) is still importing.

A console script imports its module before `main()` can catch anything, so an interrupt in those first seconds
would print a traceback (or, raised inside some library's `__del__`, be printed and swallowed); entry points of
long offline jobs go through `run_console_main` instead.
"""

import importlib
import signal
import sys
from types import FrameType
from typing import NoReturn

from robocap_msgs_py.cli_args import fail


def run_console_main(module: str, program: str) -> NoReturn:
    """Import `module` and exit with the status of its `main()`. A SIGINT while importing is only noted (so no
    library sees a KeyboardInterrupt mid-import); once the import is done the program exits 130 with one line."""
    interrupted = False

    def note(signum: int, frame: FrameType | None) -> None:
        nonlocal interrupted
        interrupted = True

    previous = signal.signal(signal.SIGINT, note)
    try:
        main = importlib.import_module(module).main
    finally:
        signal.signal(signal.SIGINT, previous)
    if interrupted:
        fail(f"{program}: interrupted while starting; nothing was done", 130)
    sys.exit(main())
