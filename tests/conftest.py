import fcntl
import os
import tempfile
from pathlib import Path

import pytest

os.environ.setdefault("JAX_PLATFORMS", "cpu")


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    """Under pytest-xdist, a ``realtime`` test (whole trials paced by the wall clock against the
    loopback emulators) runs alone: it takes an exclusive flock that every other test holds
    shared, so no other worker loads the CPU while a 250 Hz EGM stream is being timed."""
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID")
    if run is None:  # not distributed: tests run one at a time anyway
        yield
        return
    path = Path(tempfile.gettempdir()) / f"agile-catching-pytest-{run}.lock"
    with open(path, "a") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX if item.get_closest_marker("realtime") else fcntl.LOCK_SH)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)
