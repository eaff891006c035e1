"""SIGINT and SIGTERM of the ``nhms`` command line, and short sections they must not cut.

:class:`InterruptGuard` records the first signal and raises :class:`Interrupted` (a
``KeyboardInterrupt``); because it is recorded, an interrupt a library swallows is still
seen when the results would be placed. Inside :func:`deferred` sections (placing results,
removing a directory) the signal is only recorded; the caller checks :func:`received`.
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType
from typing import Any

__all__ = ["InterruptGuard", "Interrupted", "deferred", "received"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """The run was interrupted by ``signum``; ``name`` e.g. "SIGINT", ``exit_status`` 128+n."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = int(signum)
        self.name = signal.Signals(self.signum).name
        self.exit_status = 128 + self.signum


_active: InterruptGuard | None = None


class InterruptGuard:
    """Record SIGINT/SIGTERM and raise :class:`Interrupted` outside deferred sections.

    A context manager for the main thread. A signal recorded by an earlier handler with a
    ``received`` attribute (the console script's import guard) is taken over. Once a signal
    has arrived, unraisable exceptions (an interrupt in a ``__del__``, or the failure of an
    object whose constructor it cut, as llvmlite's while numba compiles) print nothing.
    """

    def __init__(self) -> None:
        self.received: int | None = None
        self._depth = 0
        self._previous: dict[int, Any] = {}
        self._unraisable: Any = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        self.received = self.received or int(signum)
        if self._depth == 0:
            raise Interrupted(signum)

    def __enter__(self) -> InterruptGuard:
        global _active
        if threading.current_thread() is not threading.main_thread():
            raise RuntimeError("InterruptGuard must be entered in the main thread")
        for s in SIGNALS:
            self._previous[s] = old = signal.getsignal(s)
            earlier = getattr(old, "received", None)
            self.received = self.received or (earlier if isinstance(earlier, int) else None)
            signal.signal(s, self)
        self._unraisable, sys.unraisablehook = sys.unraisablehook, self._hook
        _active = self
        return self

    def __exit__(self, *exc: object) -> None:
        global _active
        _active = None
        if self.received is None:  # after a signal, a __del__ may still fail on the way out
            sys.unraisablehook = self._unraisable
        for s, old in self._previous.items():
            signal.signal(s, old if old is not None else signal.SIG_DFL)
        self._previous.clear()

    def _hook(self, unraisable: Any) -> None:
        if not isinstance(unraisable.exc_value, KeyboardInterrupt) and self.received is None:
            self._unraisable(unraisable)

    def check(self) -> None:
        """Raise :class:`Interrupted` if a signal has been received (even if swallowed)."""
        if self.received is not None:
            raise Interrupted(self.received)

    @contextmanager
    def deferred(self) -> Iterator[None]:
        """Only record signals while the block runs (nestable)."""
        self._depth += 1
        try:
            yield
        finally:
            self._depth -= 1

    def finish(self) -> None:
        """From now on only record signals: the run has decided its outcome."""
        self._depth += 1


def received() -> int | None:
    """The signal the active guard has recorded, or None (also None without a guard)."""
    return None if _active is None else _active.received


@contextmanager
def deferred() -> Iterator[None]:
    """Hold interrupts back while a short section runs. Without a guard (nhms as a library,
    Python's own SIGINT handler installed) Ctrl-C is held too, and raised when it ends."""
    if _active is not None:
        with _active.deferred():
            yield
        return
    if (
        threading.current_thread() is not threading.main_thread()
        or signal.getsignal(signal.SIGINT) is not signal.default_int_handler
    ):
        yield  # someone else handles SIGINT (or no handler can be installed here)
        return
    got: list[int] = []
    signal.signal(signal.SIGINT, lambda signum, frame: got.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    if got:
        raise KeyboardInterrupt
