"""Command-line helpers of the console scripts: errors as one line that names the argument and the fix."""

import argparse
import re
import sys
from collections.abc import Callable
from typing import NoReturn


def fail(line: str, code: int = 2) -> NoReturn:
    """Print `error: line` on stderr and exit with `code` (2: usage or input error)."""
    print(f"error: {line}", file=sys.stderr)
    raise SystemExit(code)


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
