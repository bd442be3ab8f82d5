"""Ctrl-C in the offline CLIs: an interrupt that lands inside a library's `__del__` still reaches the program."""

import subprocess
import sys
import textwrap
from pathlib import Path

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
    done = _run(tmp_path, "from robocap_msgs_py.cli import run_console_main; "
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
    done = _python("from robocap_msgs_py.cli import run_console_main; run_console_main('bare_cli', 'bare')",
                   tmp_path)
    assert (done.returncode, done.stderr) == (130, "error: bare: interrupted\n")
