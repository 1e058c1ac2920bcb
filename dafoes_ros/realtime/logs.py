"""Logging from a real-time thread: the record is queued, another thread writes it.

A log call that reaches rcutils costs about 0.3 ms and may block on the console; from the loop
it goes through the standard library's ``QueueHandler`` instead, and a ``QueueListener``
thread hands it to the real logger (the node's).
"""

from __future__ import annotations

import logging
import queue
from logging.handlers import QueueHandler, QueueListener


class DeferredLogger:
    """A logger whose records are written by a listener thread (see the module docstring).

    Args:
        target: The logger that finally writes the records.

    """

    def __init__(self, target: logging.Logger) -> None:
        records: queue.SimpleQueue[logging.LogRecord] = queue.SimpleQueue()
        self.logger = logging.getLogger(f'{target.name}.deferred.{id(self):x}')
        self.logger.handlers = [QueueHandler(records)]
        self.logger.setLevel(logging.DEBUG)
        self.logger.propagate = False
        self._listener = QueueListener(records, _Forward(target))

    def start(self) -> None:
        """Start the listener thread."""
        self._listener.start()

    def stop(self) -> None:
        """Write what is queued, then stop the listener thread."""
        self._listener.stop()


class _Forward(logging.Handler):
    """Hands each record to ``target`` as if logged there."""

    def __init__(self, target: logging.Logger) -> None:
        super().__init__(logging.DEBUG)
        self._target = target

    def emit(self, record: logging.LogRecord) -> None:
        self._target.log(record.levelno, '%s', record.getMessage())
