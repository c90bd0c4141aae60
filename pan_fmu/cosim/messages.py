"""The FMUs' log messages of one co-simulation: kept for the result, handed to a logger.

Every message an FMU logs during a run becomes a :class:`Message` (component, FMI status,
category, text). The run keeps them, in the order logged, up to :data:`MAX_MESSAGES` (then it
counts the others), and calls the caller's ``logger`` with each one as it arrives. A logger that
raises is not called again; the run goes on and its result says so.

Examples
--------
>>> seen = []
>>> log = MessageLog(seen.append)
>>> log.sink("plant")(1, "logStatusWarning", "u is NaN")
>>> log.messages, seen == log.messages
([Message(component='plant', status=1, category='logStatusWarning', text='u is NaN')], True)
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

__all__ = ["MAX_MESSAGES", "Message", "MessageLog"]

#: most messages a result keeps (the logger sees every one)
MAX_MESSAGES = 100_000


class Message(NamedTuple):
    """One log message of an FMU."""

    component: str
    """Instance name of the FMU."""
    status: int
    """Its FMI status: 0 OK, 1 Warning, 2 Discard, 3 Error, 4 Fatal."""
    category: str
    text: str


class MessageLog:
    """The messages of one run.

    Parameters
    ----------
    logger : callable, optional
        Called with each :class:`Message` as it is logged.
    """

    def __init__(self, logger: Callable[[Message], object] | None = None):
        self.messages: list[Message] = []
        self.dropped = 0
        self.logger = logger
        #: what the logger raised (it is then no longer called)
        self.logger_error: BaseException | None = None

    def sink(self, component: str) -> Callable[[int, str, str], None]:
        """The function that takes ``(status, category, text)`` of ``component``'s messages."""
        def take(status: int, category: str, text: str) -> None:
            self.add(Message(component, int(status), category, text))
        return take

    def add(self, message: Message) -> None:
        """Keep ``message`` and hand it to the logger."""
        if len(self.messages) < MAX_MESSAGES:
            self.messages.append(message)
        else:
            self.dropped += 1
        if self.logger is not None and self.logger_error is None:
            try:
                self.logger(message)
            except Exception as error:  # raised inside an FMU's call: reported with the result
                self.logger_error = error

    def last(self, component: str, count: int = 5) -> list[str]:
        """The texts of ``component``'s last ``count`` messages."""
        texts = [m.text for m in self.messages if m.component == component]
        return texts[-count:]

    def notes(self) -> list[str]:
        """What the result should say about the log itself (dropped messages, a failed
        logger)."""
        notes = []
        if self.dropped:
            notes.append(f"{self.dropped} more FMU messages were logged than the result keeps "
                         f"({MAX_MESSAGES}); the logger saw them all")
        if self.logger_error is not None:
            notes.append(f"the logger raised {type(self.logger_error).__name__}: "
                         f"{self.logger_error}; it was not called again")
        return notes
