"""Shared fixtures of the cross-package tests: each test gets its own ROS domain on loopback."""

import itertools
import os
import signal
from collections.abc import Iterator

import pytest

_domains = itertools.count((os.getpid() % 50) * 4 + 10)


@pytest.fixture
def ros_domain() -> Iterator[int]:
    """A fresh ROS_DOMAIN_ID (loopback discovery) exported to this process and its children."""
    domain = next(_domains) % 200 + 10
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE")}
    os.environ["ROS_DOMAIN_ID"] = str(domain)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    yield domain
    for key, value in saved.items():
        if value is None:
            os.environ.pop(key, None)
        else:
            os.environ[key] = value


def pytest_configure(config: pytest.Config) -> None:
    """Run as a background job (`make test &`, nohup), pytest starts with SIGINT ignored, and every child would
    inherit that, so the tests that Ctrl-C a node or `train` would test nothing; give SIGINT back its usual meaning."""
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
