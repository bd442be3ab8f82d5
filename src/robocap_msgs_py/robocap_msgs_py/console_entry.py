"""Console-script entry that keeps Ctrl-C quiet while a heavy CLI module (torch, pybullet) is still importing.

A console script imports its module before `main()` can catch anything, so an interrupt in those first seconds
would print a traceback; entry points of long offline jobs go through `run_console_main` instead.
"""

import importlib
import sys
from typing import NoReturn

from robocap_msgs_py.cli_args import fail


def run_console_main(module: str, program: str) -> NoReturn:
    """Import `module` and exit with the status of its `main()`; an interrupt while importing exits 130 with one
    line on stderr (nothing has been done yet)."""
    try:
        main = importlib.import_module(module).main
    except KeyboardInterrupt:
        fail(f"{program}: interrupted while starting; nothing was done", 130)
    sys.exit(main())
