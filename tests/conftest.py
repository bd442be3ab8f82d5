"""Shared fixtures of the cross-package tests: each test gets its own ROS domain on loopback."""

import contextlib
import itertools
import os
import signal
from collections.abc import Iterator

import pytest


def _first_domain() -> int:
    """Each pytest-xdist worker (gw0, gw1, ...) draws from its own block of 40 domains (10..169 for 4 workers), so
    parallel tests never share one; a run without xdist uses the first block."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    index = int(worker[2:]) if worker.startswith("gw") and worker[2:].isdigit() else 0
    return 10 + 40 * (index % 4)


_FIRST_DOMAIN = _first_domain()
_domains = itertools.count()


@contextlib.contextmanager
def _exported_domain() -> Iterator[int]:
    domain = _FIRST_DOMAIN + next(_domains) % 40
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    try:
        yield domain
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A fresh ROS_DOMAIN_ID (loopback discovery) exported to this process and its children."""
    with _exported_domain() as domain:
        yield domain


@pytest.fixture(scope="module")
def module_ros_domain() -> Iterator[int]:
    """Like `ros_domain`, for a module-scoped fixture (e.g. one graph run that several tests watch)."""
    with _exported_domain() as domain:
        yield domain


SLOW_FIRST = ("test_soak.py", "test_live_graph.py", "test_bag_replay.py", "test_faults.py", "test_fuzz_nodes.py",
              "test_robustness.py", "test_sim_node.py")
"""Files whose tests take the longest, longest first: pytest-xdist hands tests out in collection order, and a long
test started last would be the whole run's tail."""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Start the long tests first (see SLOW_FIRST); the order within a file is kept."""
    def rank(item: pytest.Item) -> int:
        name = item.path.name
        return SLOW_FIRST.index(name) if name in SLOW_FIRST else len(SLOW_FIRST)

    items.sort(key=rank)


def pytest_configure(config: pytest.Config) -> None:
    """Run as a background job (`make test &`, nohup), pytest starts with SIGINT ignored, and every child would
    inherit that, so the tests that Ctrl-C a node or `train` would test nothing; give SIGINT back its usual meaning."""
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
