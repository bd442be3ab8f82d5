"""Ctrl-C in the offline CLIs and nodes: an interrupt that lands inside a library's `__del__` still reaches the program;
one while the program is still importing is one line (robocap_msgs_py.entry)."""

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

_MODULE = textwrap.dedent(
    """
    import signal
    import time


    class Finalised:
        def __del__(self):
            signal.raise_signal(signal.SIGINT)  # the KeyboardInterrupt is raised here, inside __del__


    def main():
        try:
            item = Finalised()
            del item
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline:
                time.sleep(0.01)
        except KeyboardInterrupt:
            print("caught", flush=True)
            return 130
        return 0
    """
)


def _python(code: str, tmp_path: Path) -> subprocess.CompletedProcess[str]:
    """Run `code` with `tmp_path` importable and SIGINT at Python's usual handler (this test may itself run with
    SIGINT ignored, as a background job does, and children inherit that)."""
    prelude = f"import signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); " \
              f"sys.path.insert(0, {str(tmp_path)!r}); "
    return subprocess.run([sys.executable, "-c", prelude + code], capture_output=True, text=True, timeout=60)


def _run(tmp_path: Path, entry: str) -> subprocess.CompletedProcess[str]:
    (tmp_path / "finaliser_cli.py").write_text(_MODULE)
    return _python(entry, tmp_path)


def test_interrupt_raised_inside_a_finaliser_reaches_main(tmp_path: Path) -> None:
    done = _run(tmp_path, "from robocap_msgs_py.entry import run_console_main; "
                          "run_console_main('finaliser_cli', 'finaliser')")
    assert done.returncode == 130, done
    assert done.stdout == "caught\n"
    assert "Exception ignored" not in done.stderr and "Traceback" not in done.stderr, done.stderr


def test_without_the_hook_python_swallows_it(tmp_path: Path) -> None:
    """The failure the hook exists for (if Python ever stops swallowing these, the hook can go)."""
    done = _run(tmp_path, "import finaliser_cli; sys.exit(finaliser_cli.main())")
    assert done.returncode == 0
    assert "Exception ignored" in done.stderr and "KeyboardInterrupt" in done.stderr


def test_interrupt_outside_mains_own_handler_is_one_line(tmp_path: Path) -> None:
    (tmp_path / "bare_cli.py").write_text("import signal\n\ndef main():\n    signal.raise_signal(signal.SIGINT)\n")
    done = _python("from robocap_msgs_py.entry import run_console_main; run_console_main('bare_cli', 'bare')",
                   tmp_path)
    assert (done.returncode, done.stderr) == (130, "error: bare: interrupted\n")


_SLOW_IMPORT = ("import signal\nsignal.raise_signal(signal.SIGINT)\nimport json  # the import goes on\n\n"
                "def main():\n    return 0\n")


def test_interrupt_while_a_tool_is_importing_is_one_line_and_130(tmp_path: Path) -> None:
    (tmp_path / "slow_cli.py").write_text(_SLOW_IMPORT)
    done = _python("from robocap_msgs_py.entry import run_console_main; run_console_main('slow_cli', 'slow')",
                   tmp_path)
    assert (done.returncode, done.stderr) == (130, "error: slow: interrupted while starting; nothing was done\n")


def test_interrupt_while_a_plain_tool_is_importing_is_one_line_and_130(tmp_path: Path) -> None:
    (tmp_path / "slow_plain.py").write_text(_SLOW_IMPORT)
    done = _python("from robocap_msgs_py.entry import run_plain_main; run_plain_main('slow_plain', 'plain')",
                   tmp_path)
    assert (done.returncode, done.stderr) == (130, "error: plain: interrupted while starting; nothing was done\n")


def test_interrupt_or_sigterm_while_a_node_is_importing_is_one_line_and_0(tmp_path: Path) -> None:
    for sig in ("SIGINT", "SIGTERM"):
        (tmp_path / "slow_node.py").write_text(_SLOW_IMPORT.replace("SIGINT", sig))
        done = _python("from robocap_msgs_py.entry import node_program; node_program('slow_node', 'slow')",
                       tmp_path)
        assert (done.returncode, done.stderr) == (0, "slow: stopped while starting\n"), (sig, done)


LIGHT = {"_typing", "collections.abc", "contextlib", "importlib", "importlib._bootstrap",
         "importlib._bootstrap_external", "typing", "typing.io", "typing.re"}
"""What importing robocap_msgs_py.entry may load besides itself (typing is loaded by the console script already)."""


@pytest.mark.parametrize("module", ["robocap_msgs_py.entry", "robocap_data.console_entries",
                                    "robocap_sim.console_entries", "robocap_segmenter.console_entries",
                                    "robocap_captioner.console_entries"])
def test_the_console_entries_import_nothing_heavy(module: str) -> None:
    """Every console script imports one of these first: until it has imported the program, robocap's handler is all
    that stands between a Ctrl-C and a traceback, so it must be in place at once (not after rclpy, numpy, torch)."""
    code = (f"import sys; before = set(sys.modules); import {module}; "
            "print(' '.join(sorted(m for m in set(sys.modules) - before if not m.startswith('robocap_'))))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    assert set(done.stdout.split()) <= LIGHT, done.stdout
