"""Ctrl-C between two plant steps: SIGINT noted when it comes, raised where the loop is whole.

Python's own SIGINT handler raises KeyboardInterrupt wherever the interpreter next checks
for signals, and that can be inside a library call that clears the errors it sees (a
converter trying its overloads, a finaliser): the interrupt is then lost and the run goes
on. ``interrupt_between_steps`` replaces the handler for the length of a run with one that
only notes the signal; ``StepInterrupt.check``, called by the simulation loop after every
plant step, raises the KeyboardInterrupt there, where the log holds every step taken. A
second Ctrl-C before that check raises at once, as Python's handler does (a way out of a
long solve).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator


class StepInterrupt:
    """A SIGINT noted by ``handle`` and raised as KeyboardInterrupt by ``check``."""

    def __init__(self) -> None:
        self.pending = False

    def handle(self, signum, frame) -> None:
        """The SIGINT handler: note the first, raise at the second."""
        if self.pending:
            self.check()
        self.pending = True

    def check(self) -> None:
        """Raise KeyboardInterrupt if a SIGINT came since the last check."""
        if self.pending:
            self.pending = False
            raise KeyboardInterrupt


@contextlib.contextmanager
def interrupt_between_steps() -> Iterator[StepInterrupt]:
    """SIGINT handled by a ``StepInterrupt`` inside the block, Python's handler restored after.

    It applies only in the main thread and where SIGINT has Python's default handler (not
    under a handler of the user's, nor where the signal is ignored); elsewhere the block runs
    as it would without it and ``check`` never raises. A SIGINT that comes after the last
    check is raised when the block ends.
    """
    interrupt = StepInterrupt()
    if (threading.current_thread() is not threading.main_thread()
            or signal.getsignal(signal.SIGINT) is not signal.default_int_handler):
        yield interrupt
        return
    previous = signal.signal(signal.SIGINT, interrupt.handle)
    try:
        yield interrupt
    finally:
        signal.signal(signal.SIGINT, previous)
    interrupt.check()
