"""Where a file came from: library versions, the source commit and the CPU, recorded in datasets and bundles."""

import platform
import subprocess
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path


def library_versions(distributions: Sequence[str]) -> dict[str, str]:
    """{"python": X.Y.Z, distribution: version, ...} for the installed ones among `distributions`."""
    versions = {"python": platform.python_version()}
    for dist in distributions:
        try:
            versions[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            continue
    return versions


def git_commit(path: str | Path) -> str | None:
    """The git commit of the checkout holding `path`, if it is one."""
    try:
        out = subprocess.run(["git", "-C", str(path), "rev-parse", "HEAD"], capture_output=True, text=True,
                             timeout=10, check=False)
    except (OSError, subprocess.SubprocessError):
        return None
    return (out.stdout.strip() or None) if out.returncode == 0 else None


def cpu_model() -> str:
    """The CPU's model name. Physics, rendering and training are bitwise reproducible on one CPU model, not always
    across models, so a file made by them records where it was made."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.partition(":")[2].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"
