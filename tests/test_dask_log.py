"""Dask's log records as the sweep shows them (issue 30): one line each, none empty."""

from __future__ import annotations

import logging
import sys

from dipolarnav.experiments._sweep import _ToProjectLog


def _record(msg: str, level: int = logging.WARNING, exc: BaseException | None = None):
    info = (type(exc), exc, None) if exc is not None else None
    return logging.LogRecord("distributed.nanny", level, __file__, 1, msg, (), info)


class _Lines(logging.Handler):
    def __init__(self):
        super().__init__(logging.DEBUG)
        self.lines: list[tuple[str, str]] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.lines.append((record.levelname, record.getMessage()))


def _shown(records) -> list[tuple[str, str]]:
    """What the project's ``dipolarnav.dask`` logger receives for Dask's ``records``."""
    caught, logger = _Lines(), logging.getLogger("dipolarnav.dask")
    logger.addHandler(caught)
    level, logger.level = logger.level, logging.DEBUG
    try:
        handler = _ToProjectLog()
        for record in records:
            handler.emit(record)
    finally:
        logger.removeHandler(caught)
        logger.setLevel(level)
    return caught.lines


def test_empty_records_of_a_killed_worker_are_dropped():
    # A killed worker's nanny logs records with no text: they were shown as
    # "dipolarnav: warning: distributed.nanny", five lines that say nothing.
    assert _shown([_record(""), _record("   "), _record("\n"), _record("", logging.ERROR),
                   _record("", logging.INFO)]) == []


def test_records_with_text_or_an_exception_are_one_line_at_most_a_warning():
    try:
        raise OSError("Worker process 1234 was killed by signal 9\nmore")
    except OSError:
        exc = sys.exc_info()[1]
    assert _shown([_record("Restarting worker\nsecond line"),
                   _record("", logging.ERROR, exc),
                   _record("Worker process died", logging.CRITICAL)]) == [
        ("WARNING", "Restarting worker"),
        ("WARNING", "distributed.nanny: OSError: Worker process 1234 was killed by signal 9"),
        ("WARNING", "Worker process died"),
    ]
