"""Entry point of the ``nhms`` console script, and the interrupt guard of every nhms run.

SIGINT and SIGTERM at any moment, and the short sections they must not cut (how and why:
docs/safety.md, "Interrupts"). Standard library only, so that the console script's first act
puts the guard in place, milliseconds after the interpreter starts and before the imports;
nhms's modules use it from here (a guard that lived in ``nhms_env`` would come after them).
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Iterator
from contextlib import contextmanager, suppress

__all__ = ["SIGNALS", "InterruptGuard", "deferred", "raise_if_received", "run"]

SIGNALS = (signal.SIGINT, signal.SIGTERM)


class InterruptGuard:
    """Record the first SIGINT/SIGTERM (``received``: its number) and raise KeyboardInterrupt
    unless deferred (``depth`` > 0). For the main thread; once a signal has arrived,
    unraisable exceptions print nothing, nor does what C code prints (numpy's ``import_array``,
    in every extension module's init, prints a failed import, the interrupt or an ImportError
    made of it, with ``PyErr_Print``, which calls ``sys.excepthook``)."""

    def __init__(self) -> None:
        self.received: int | None = None
        self.depth = 0

    def __call__(self, signum: int, frame: object) -> None:
        self.received = self.received or int(signum)
        if self.depth == 0:
            raise KeyboardInterrupt(self.received)

    def __enter__(self) -> InterruptGuard:
        global _active
        self._previous = {s: signal.signal(s, self) for s in SIGNALS}
        self._unraisable, sys.unraisablehook = sys.unraisablehook, self._hook
        self._excepthook, sys.excepthook = sys.excepthook, self._print
        _active = self
        return self

    def __exit__(self, *exc: object) -> None:
        global _active
        _active, sys.unraisablehook, sys.excepthook = None, self._unraisable, self._excepthook
        for s, old in self._previous.items():
            signal.signal(s, signal.SIG_DFL if old is None else old)

    def _hook(self, unraisable: sys.UnraisableHookArgs) -> None:
        if self.received is None and not isinstance(unraisable.exc_value, KeyboardInterrupt):
            self._unraisable(unraisable)

    def _print(self, kind: type[BaseException], value: BaseException, tb: object) -> None:
        if self.received is None:
            self._excepthook(kind, value, tb)  # type: ignore[arg-type]

    def finish(self) -> None:
        """From now on only record signals: the run has decided its outcome."""
        self.depth += 1


_active: InterruptGuard | None = None


def raise_if_received() -> None:
    """Raise KeyboardInterrupt if the active guard has recorded a signal (even one swallowed)."""
    if _active is not None and _active.received is not None:
        raise KeyboardInterrupt(_active.received)


@contextmanager
def deferred() -> Iterator[None]:
    """Only record SIGINT/SIGTERM while a short section runs (nestable). Without a guard (nhms
    as a library) a guard is entered for the section, and raises the signal when it ends."""
    import threading  # here, not at the top: this module loads before the guard is in place

    guard = _active
    if guard is None and threading.current_thread() is threading.main_thread():
        with InterruptGuard() as guard, deferred():
            yield
        if guard.received is not None:
            raise KeyboardInterrupt(guard.received)
    elif guard is None:
        yield
    else:
        guard.depth += 1
        try:
            yield
        finally:
            guard.depth -= 1


def run() -> None:
    """Run ``nhms`` with the process's arguments under a guard entered first, and end the
    process with its status at once (``os._exit``), so that no signal can arrive in a long
    interpreter shutdown."""
    guard = InterruptGuard().__enter__()
    status = 1
    with suppress(BaseException):  # a closed stream, or whatever escaped the report
        try:
            with deferred():  # a signal now is recorded; the command line ends the run with it
                from nhms_env.cli import console_main
        except Exception as exc:  # a broken installation
            msg = " ".join(str(exc).split())
            print(f"nhms: could not start: {type(exc).__name__}: {msg}", file=sys.stderr)
        else:
            status = console_main(guard)
        # what a normal exit releases and os._exit skips: logging, and multiprocessing's
        # finalizers (a pool's semaphores, which its resource tracker would report as leaked)
        if "logging" in sys.modules:
            sys.modules["logging"].shutdown()
        if "multiprocessing.util" in sys.modules:
            sys.modules["multiprocessing.util"]._run_finalizers(0)
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
    os._exit(status)


if __name__ == "__main__":  # pragma: no cover
    run()
