"""Structured logs: one JSON object per line (journald and log shippers read them as is),
or plain text for a terminal.

Example:
    >>> import logging
    >>> record = logging.LogRecord("coego", logging.WARNING, __file__, 1, "hi %s", ("you",), None)
    >>> json.loads(JsonFormatter().format(record))["msg"]
    'hi you'
"""

from __future__ import annotations

import json
import logging
import sys
import time


class JsonFormatter(logging.Formatter):
    """`{"t", "level", "logger", "msg", "thread"[, "exc"]}` per record."""

    def format(self, record: logging.LogRecord) -> str:
        out = {"t": time.strftime("%Y-%m-%dT%H:%M:%S", time.gmtime(record.created))
               + f".{int(record.msecs):03d}Z",
               "level": record.levelname.lower(), "logger": record.name,
               "msg": record.getMessage(), "thread": record.threadName}
        if record.exc_info:
            out["exc"] = self.formatException(record.exc_info)
        return json.dumps(out)


class _Stderr(logging.StreamHandler):
    """Writes to whatever `sys.stderr` is at the time (it may be swapped, e.g. by tests)."""

    @property
    def stream(self):
        return sys.stderr

    @stream.setter
    def stream(self, _value) -> None:
        pass


def setup_logging(fmt: str = "text", level: str = "info") -> None:
    """Send the root logger to stderr, as JSON lines or text; calling it again replaces the
    handler it installed before, and leaves any other handler alone."""
    handler = _Stderr()
    handler.setFormatter(JsonFormatter() if fmt == "json" else
                         logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root = logging.getLogger()
    for old in [h for h in root.handlers if isinstance(h, _Stderr)]:
        root.removeHandler(old)
    root.addHandler(handler)
    root.setLevel(level.upper())
