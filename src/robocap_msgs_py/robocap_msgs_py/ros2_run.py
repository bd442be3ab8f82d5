"""Starting robocap executables the way `ros2 run PACKAGE EXECUTABLE` does, for demos, benchmarks and tests.

`ros2 run` looks the package up in the ament index and executes `<prefix>/lib/<package>/<executable>`; this module
does the same without the ros2 CLI (not available from PyPI), so a colcon install is exercised exactly as users run it.
"""

import os
import signal
import subprocess
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from types import TracebackType

from ament_index_python.packages import PackageNotFoundError, get_package_prefix


class ExecutableNotFound(RuntimeError):
    """The package or executable is not in the ament index (is the workspace built and sourced?)."""


def find_executable(package: str, executable: str) -> Path:
    """`<prefix>/lib/<package>/<executable>` of an installed package."""
    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise ExecutableNotFound(
            f"package '{package}' is not in the ament index; run `make build` and `source install/setup.bash`"
        ) from None
    path = prefix / "lib" / package / executable
    if not (path.is_file() and os.access(path, os.X_OK)):
        raise ExecutableNotFound(f"no executable '{executable}' in {path.parent}")
    return path


def loopback_environment(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment that keeps DDS discovery on loopback and in its own domain."""
    env = dict(os.environ if base is None else base)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def ros_args(parameters: Mapping[str, object], namespace: str | None = None) -> list[str]:
    """`--ros-args [-r __ns:=namespace] -p name:=value ...` for the given parameters."""
    args = ["--ros-args"] + ([] if namespace is None else ["-r", f"__ns:={namespace}"])
    for name, value in parameters.items():
        if isinstance(value, bool):
            text = "true" if value else "false"
        elif isinstance(value, list | tuple):
            text = "[" + ",".join(str(v) for v in value) + "]"
        else:
            text = str(value)
        args += ["-p", f"{name}:={text}"]
    return args


READY_LINES = {"robocap_sim": "simulating seed=", "robocap_data": "replaying "}
"""What a package's node logs once it is up, where that is not the usual " ready: "."""


class RunningNode:
    """A node executable in its own process (and process group); stopped with SIGINT like Ctrl-C."""

    def __init__(
        self,
        package: str,
        executable: str,
        arguments: Sequence[str],
        env: Mapping[str, str],
        log_path: Path | None = None,
        program: Sequence[str] | None = None,
    ) -> None:
        """`program`: run that (e.g. `[sys.executable, "-m", MODULE]`) with `arguments` instead of the installed
        executable (`executable` then only names the node in messages)."""
        self.name = f"{package}/{executable}"
        self.package = package
        self.log_path = log_path
        self.command = [*(program or [str(find_executable(package, executable))]), *arguments]
        self._log = open(log_path, "wb") if log_path is not None else None  # noqa: SIM115
        self.process = subprocess.Popen(
            self.command,
            env=dict(env),
            stdout=self._log if self._log else subprocess.DEVNULL,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )

    def poll(self) -> int | None:
        return self.process.poll()

    def wait_ready(self, timeout_s: float, idle: Callable[[], None] = lambda: time.sleep(0.1)) -> float:
        """Wait until the node logged that it is up (needs `log_path`), calling `idle` between looks; returns the
        seconds waited. RuntimeError if it exits first, TimeoutError after `timeout_s`."""
        if self.log_path is None:
            raise ValueError(f"{self.name}: wait_ready needs a log_path")
        marker = READY_LINES.get(self.package, " ready: ")
        started = time.monotonic()
        while marker not in (self.log_path.read_text(errors="replace") if self.log_path.exists() else ""):
            if self.process.poll() is not None:
                raise RuntimeError(f"{self.name} exited during start-up with code {self.process.poll()}")
            if time.monotonic() > started + timeout_s:
                raise TimeoutError(f"{self.name} did not log {marker!r} within {timeout_s} s")
            idle()
        return time.monotonic() - started

    def stop(self, timeout_s: float = 30.0) -> int:
        """SIGINT, then SIGKILL after `timeout_s`; returns the exit code."""
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGINT)
            try:
                self.process.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()
        if self._log is not None:
            self._log.close()
            self._log = None
        return self.process.returncode

    def __enter__(self) -> "RunningNode":
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.stop()
