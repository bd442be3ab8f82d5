"""The command line of every robocap tool: errors as one line that names the argument and the fix, and a console-script
entry that keeps Ctrl-C reliable and quiet in the long offline CLIs (train, evaluate, generate_dataset, ...).

Two ways a Ctrl-C goes wrong in plain Python: while a heavy module (torch, nltk) is still importing, the console
script cannot catch it yet and prints a traceback; and a KeyboardInterrupt that happens to be raised while the
garbage collector runs some library's `__del__` is printed as "Exception ignored in ..." and then swallowed, so
the program goes on as if nothing was pressed. robocap_msgs_py.entry.run_console_main and `run_main` handle both.
"""

import _thread
import argparse
import contextlib
import re
import signal
import sys
from collections.abc import Callable
from typing import NoReturn


def fail(line: str, code: int = 2) -> NoReturn:
    """Print `error: line` on stderr and exit with `code` (2: usage or input error)."""
    print(f"error: {line}", file=sys.stderr)
    raise SystemExit(code)


MAX_SEED_SET: int = 1_000_000
"""Most seeds a seed set may name."""


def parse_seed_set(text: str) -> tuple[int, ...]:
    """Seeds named as ranges and single values, e.g. '1-40', '3,5,9' or '1-20,501' (in that order, no repeats);
    ValueError saying what is wrong."""
    seeds: list[int] = []
    for part in text.replace(" ", "").split(","):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if m is None:
            raise ValueError(f"{part!r} is not a seed (>= 0) or a range LOW-HIGH, in {text!r}")
        low, high = int(m.group(1)), int(m.group(2) if m.group(2) is not None else m.group(1))
        if high < low:
            raise ValueError(f"range {part!r} ends before it starts")
        if len(seeds) + high - low + 1 > MAX_SEED_SET:
            raise ValueError(f"{text!r} names more than {MAX_SEED_SET} seeds")
        seeds.extend(range(low, high + 1))
    if len(set(seeds)) != len(seeds):
        repeated = sorted({s for s in seeds if seeds.count(s) > 1})[:5]
        raise ValueError(f"{text!r} names seeds more than once ({', '.join(map(str, repeated))})")
    return tuple(seeds)


def usage_error_line(message: str) -> str:
    """argparse's message as `--opt: problem` (or `--opt: required`)."""
    m = re.match(r"argument (\S+?)(?:/\S+)?: (.*)", message)
    if m:
        return f"{m.group(1)}: {m.group(2)}"
    required = re.match(r"the following arguments are required: (.*)", message)
    return f"{required.group(1)}: required" if required else message


class OneLineParser(argparse.ArgumentParser):
    """argparse that reports errors as one line `error: --opt: problem; run with --help for usage`, exit 2."""

    def error(self, message: str) -> NoReturn:
        fail(f"{usage_error_line(message)}; run with --help for usage")


def int_option(minimum: int) -> Callable[[str], int]:
    """argparse type: an integer >= minimum."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {value}")
        return value

    parse.__name__ = "integer"
    return parse


def redeliver_swallowed_interrupts() -> None:
    """Install a `sys.unraisablehook` that, instead of printing a KeyboardInterrupt raised inside a `__del__` (or any
    other place Python cannot propagate it from), raises SIGINT again in the main thread, so it reaches the program.
    Other unraisable exceptions go to the previous hook."""
    previous = sys.unraisablehook

    def hook(unraisable: "sys.UnraisableHookArgs") -> None:
        if unraisable.exc_type is not None and issubclass(unraisable.exc_type, KeyboardInterrupt):
            # From the main thread interrupt_main() would raise right here, inside the hook, and be swallowed again;
            # from another thread it only marks SIGINT pending, handled once the finaliser has returned. (The raw
            # _thread call because threading.Thread.start() waits for the thread, and that wait would take the signal.)
            with contextlib.suppress(RuntimeError):  # raised at interpreter shutdown, when the program ends anyway
                _thread.start_new_thread(_thread.interrupt_main, (signal.SIGINT,))
            return
        previous(unraisable)

    sys.unraisablehook = hook


def run_main(main: Callable[[], int | None], program: str) -> NoReturn:
    """Exit with the status of `main()` (robocap_msgs_py.entry.run_console_main, the tools' console scripts, calls
    this once everything is imported, a Ctrl-C meanwhile having been handled there). While `main()` runs, an
    interrupt swallowed by a `__del__` is delivered again (`redeliver_swallowed_interrupts`)."""
    try:
        redeliver_swallowed_interrupts()
        status = main()
    except KeyboardInterrupt:  # one that came before main() had its own handler in place
        fail(f"{program}: interrupted", 130)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the work is done: a Ctrl-C now must not print from finalisers
    sys.exit(status)
