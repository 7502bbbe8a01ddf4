import os
import sys

# Tests import the checkout, even when run without an editable install.
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)


# --- the last line of defence against a hung test --------------------------------------
# pytest-timeout (pyproject.toml: timeout, timeout_method = "thread") fails a slow test
# cleanly, but both its methods need the GIL, and a numba kernel (or any C call) that
# never returns holds it: neither SIGALRM nor the timer thread then ever runs. faulthandler's
# watchdog is a C thread that needs no GIL: GRACE_S after the test's pytest-timeout it
# dumps every thread's stack to the terminal and ends the process with exit code 1.
import faulthandler  # noqa: E402

import pytest  # noqa: E402

HANG_GRACE_S = 60.0
_HANG_FD = []


def pytest_configure(config):
    # capture is suspended while plugins configure: fd 2 is still the terminal here
    if not _HANG_FD:
        _HANG_FD.append(os.dup(sys.stderr.fileno()))


def _test_timeout(item) -> float:
    """The test's pytest-timeout: its marker, else --timeout, else the ini value."""
    marker = item.get_closest_marker("timeout")
    if marker is not None and marker.args:
        return float(marker.args[0])
    for value in (item.config.getoption("timeout", None), item.config.getini("timeout")):
        if value not in (None, ""):
            return float(value)
    return 0.0


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    limit = _test_timeout(item)
    if limit > 0 and _HANG_FD:
        faulthandler.dump_traceback_later(limit + HANG_GRACE_S, exit=True,
                                          file=_HANG_FD[0])
    try:
        yield
    finally:
        if limit > 0 and _HANG_FD:
            faulthandler.cancel_dump_traceback_later()
