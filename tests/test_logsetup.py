import io
import logging

import pytest

from runtime.logsetup import _HANDLER_NAME, setup_logging


@pytest.fixture(autouse=True)
def restore_root_logger():
    root = logging.getLogger()
    level = root.level
    yield
    for h in list(root.handlers):
        if h.get_name() == _HANDLER_NAME:
            root.removeHandler(h)
    root.setLevel(level)


class FakeTty(io.StringIO):
    def isatty(self):
        return True


def test_plain_format_without_colour_when_not_a_tty():
    stream = io.StringIO()
    setup_logging("INFO", "auto", stream=stream)
    logging.getLogger("grip.test").warning("wheel %s stalled", "left")
    logging.getLogger("grip.test").debug("hidden")
    assert stream.getvalue() == "WARNING grip.test: wheel left stalled\n"


def test_colour_and_timestamps_only_on_a_tty(monkeypatch):
    monkeypatch.delenv("JOURNAL_STREAM", raising=False)
    stream = FakeTty()
    setup_logging("DEBUG", "auto", stream=stream)
    logging.getLogger("grip.test").error("boom")
    out = stream.getvalue()
    assert "\033[31m" in out and "ERROR grip.test: boom" in out


def test_no_colour_under_journald_even_on_a_tty(monkeypatch):
    monkeypatch.setenv("JOURNAL_STREAM", "8:1234")
    stream = FakeTty()
    setup_logging("INFO", "auto", stream=stream)
    logging.getLogger("grip.test").error("boom")
    assert stream.getvalue() == "ERROR grip.test: boom\n"


def test_setup_is_idempotent():
    stream = io.StringIO()
    setup_logging("INFO", stream=stream)
    setup_logging("INFO", stream=stream)
    logging.getLogger("grip.test").info("once")
    assert stream.getvalue().count("once") == 1


def test_default_stream_follows_sys_stderr(monkeypatch):
    first, second = io.StringIO(), io.StringIO()
    monkeypatch.setattr("sys.stderr", first)
    setup_logging("INFO")
    first.close()                        # e.g. a test's captured stderr, gone
    monkeypatch.setattr("sys.stderr", second)
    logging.getLogger("grip.test").warning("still heard")
    assert second.getvalue() == "WARNING grip.test: still heard\n"
