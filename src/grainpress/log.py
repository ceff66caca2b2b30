"""The ``grainpress`` logger: warnings and notes of the engines and the run machinery.

Every module logs to a child of the ``grainpress`` logger (``grainpress.lab``,
``grainpress.runner``, ...); nothing is printed with ``print`` or ``warnings.warn``.
The command line calls :func:`configure_logging`, which sends the records to stderr as
``grainpress: warning: ...`` lines, above the progress bar when one is shown (through
``tqdm.write``, so that a message never lands inside the bar).  From Python, configure
``logging`` as usual (without any configuration Python prints warnings and errors to
stderr and drops the rest)::

    import logging
    logging.getLogger("grainpress").setLevel(logging.INFO)
    logging.basicConfig()
"""

from __future__ import annotations

import logging
import sys
from typing import TextIO

NAME = "grainpress"


def get_logger(name: str | None = None) -> logging.Logger:
    """``grainpress`` or its child ``grainpress.<name>``."""
    return logging.getLogger(NAME if not name else f"{NAME}.{name}")


class _Formatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        msg = record.getMessage()
        if record.exc_info:
            msg += "\n" + self.formatException(record.exc_info)
        if record.levelno >= logging.WARNING:
            return f"{NAME}: {record.levelname.lower()}: {msg}"
        return f"{NAME}: {msg}"


class ProgressAwareHandler(logging.Handler):
    """Write records to a stream (stderr by default) with ``tqdm.write``, which clears a
    progress bar drawn on the same stream, writes the line and draws the bar again."""

    def __init__(self, stream: TextIO | None = None):
        super().__init__()
        self._stream = stream
        self.setFormatter(_Formatter())

    @property
    def stream(self) -> TextIO:
        return self._stream if self._stream is not None else sys.stderr

    def emit(self, record: logging.LogRecord) -> None:
        try:
            msg = self.format(record)
            try:
                from tqdm import tqdm
            except ImportError:  # pragma: no cover - tqdm is a dependency
                self.stream.write(msg + "\n")
            else:
                tqdm.write(msg, file=self.stream)
            self.stream.flush()
        except Exception:
            self.handleError(record)


def configure_logging(quiet: bool = False, stream: TextIO | None = None) -> logging.Logger:
    """What the command line does: INFO and above (WARNING and above with ``quiet``) to
    stderr through :class:`ProgressAwareHandler`; replaces a handler set by an earlier call.
    Python warnings of the libraries (numpy, numba, ...) are captured and go the same way,
    so that none lands inside the progress bar either."""
    logger = get_logger()
    for name in (NAME, "py.warnings"):
        target = logging.getLogger(name)
        for h in list(target.handlers):
            if isinstance(h, ProgressAwareHandler):
                target.removeHandler(h)
        target.addHandler(ProgressAwareHandler(stream))
        target.propagate = False
    logger.setLevel(logging.WARNING if quiet else logging.INFO)
    logging.captureWarnings(True)
    return logger
