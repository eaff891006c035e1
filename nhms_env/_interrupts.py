"""Interrupts (SIGINT, SIGTERM) of the ``nhms`` command line, and short sections they must not cut.

The command line installs an :class:`InterruptGuard` for the whole run. Its handler records the
first signal and raises :class:`Interrupted` (a ``KeyboardInterrupt``, so code that cleans up
after Ctrl-C cleans up after SIGTERM too). Because the signal is recorded as well as raised, an
interrupt that some library swallows (an ``except BaseException``, or an exception raised
inside a ``__del__`` method, which Python prints and ignores) is still seen when the results
would be moved into place, and the run ends with status 130 / 143 instead of 0.

:func:`deferred` marks a short section that an interrupt must not cut in half (moving results
into place, removing a temporary directory): inside it the handler only records the signal,
and the caller checks :func:`received` when the section ends. Without a guard (nhms used as a
library) it holds Ctrl-C back the same way while the section runs, if Python's default SIGINT
handler is installed, and raises ``KeyboardInterrupt`` when the section ends.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

__all__ = ["InterruptGuard", "Interrupted", "active_guard", "deferred", "received"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The run was interrupted by a signal (SIGINT or SIGTERM)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = int(signum)

    @property
    def name(self) -> str:
        """The signal's name, e.g. ``"SIGINT"``."""
        try:
            return signal.Signals(self.signum).name
        except ValueError:  # pragma: no cover - only SIGINT and SIGTERM are handled
            return f"signal {self.signum}"

    @property
    def exit_status(self) -> int:
        """The shell's convention: 128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum


_active: InterruptGuard | None = None


class InterruptGuard:
    """Record SIGINT and SIGTERM and raise :class:`Interrupted` outside deferred sections.

    Use as a context manager in the main thread: it installs the handler on entry and restores
    the previous handlers on exit. A signal received by a handler installed earlier that exposes
    a ``received`` attribute (the console script's import-time handler) is taken over, so an
    interrupt during the imports is not lost.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self._depth = 0
        self._previous: dict[int, Any] = {}
        self._unraisable: Any = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        if self.received is None:
            self.received = int(signum)
        if self._depth == 0:
            raise Interrupted(signum)

    def __enter__(self) -> InterruptGuard:
        global _active
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("InterruptGuard must be entered in the main thread")
        for s in SIGNALS:
            old = signal.getsignal(s)
            earlier = getattr(old, "received", None)
            if self.received is None and isinstance(earlier, int):
                self.received = earlier
            self._previous[s] = old
            signal.signal(s, self)
        self._unraisable = sys.unraisablehook
        sys.unraisablehook = self._unraisablehook
        _active = self
        return self

    def __exit__(self, *exc: object) -> None:
        global _active
        _active = None
        # After a signal the process only reports and exits: a half-built object's __del__
        # may still fail on the way out, and that must not print either
        sys.unraisablehook = self._unraisable if self.received is None else _quiet_unraisable
        for s, old in self._previous.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
        self._previous.clear()

    def _unraisablehook(self, unraisable: Any) -> None:
        # An interrupt raised inside a __del__ method or a weakref callback cannot propagate;
        # Python would print it with a traceback. It is recorded already: say nothing here.
        # Once a signal has arrived, an object whose constructor it cut (llvmlite's
        # OutputString while numba compiles) fails in its __del__ with an AttributeError
        # instead: a consequence of the interrupt, said nothing of either.
        if isinstance(unraisable.exc_value, KeyboardInterrupt) or self.received is not None:
            return
        self._unraisable(unraisable)

    def check(self) -> None:
        """Raise :class:`Interrupted` if a signal has been received (even if swallowed since)."""
        if self.received is not None:
            raise Interrupted(self.received)

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """Record signals without raising while the block runs (nestable)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1

    def finish(self) -> None:
        """From now on only record signals: the run has committed its results."""
        self._depth += 1


def _quiet_unraisable(unraisable: Any) -> None:
    """The unraisable hook once an interrupt has decided the exit: report nothing."""


def active_guard() -> InterruptGuard | None:
    """The guard installed by the command line, if any."""
    return _active


def received() -> int | None:
    """The signal the active guard has recorded, or None (also None without a guard)."""
    return None if _active is None else _active.received


@contextmanager
def deferred() -> Iterator[None]:
    """Hold interrupts back while a short section runs (see the module docstring)."""
    if _active is not None:
        with _active.deferred():
            yield
        return
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        # Someone else handles SIGINT (or we cannot install handlers here): leave it to them.
        yield
        return
    got: list[int] = []

    def record(signum: int, frame: FrameType | None) -> None:
        got.append(signum)

    signal.signal(signal.SIGINT, record)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if got:
        raise KeyboardInterrupt
