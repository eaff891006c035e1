"""Entry point of the ``nhms`` console script: guards the imports against interrupts.

Standard library only, so that its handler is in place milliseconds after the interpreter
starts; :func:`nhms_env.cli.console_main` takes the signal it recorded over (docs/safety.md).
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["run"]


class _ImportGuard:
    """Record the first signal, then stop the imports (``received`` is read by the CLI)."""

    received: int | None = None

    def __call__(self, signum: int, frame: object) -> None:
        self.received = self.received or int(signum)
        raise KeyboardInterrupt


def run() -> None:
    """Run ``nhms`` with the process's arguments and end the process with its status at once
    (``os._exit``), so that no signal can arrive in a long interpreter shutdown."""
    guard = _ImportGuard()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, guard)
    status = 1
    try:
        try:
            from nhms_env.cli import console_main

            status = console_main()
        except BaseException as exc:  # an interrupt, or an import it cut (numpy: ImportError)
            if guard.received is None and not isinstance(exc, KeyboardInterrupt):
                msg = " ".join(str(exc).split())  # a broken installation
                print(f"nhms: could not start: {type(exc).__name__}: {msg}", file=sys.stderr)
            else:
                status = 128 + (guard.received or signal.SIGINT)
                print(f"nhms: interrupted by {signal.Signals(status - 128).name}", file=sys.stderr)
        # what a normal exit releases and os._exit skips: logging, and multiprocessing's
        # finalizers (a pool's semaphores, which its resource tracker would report as leaked)
        if "logging" in sys.modules:
            sys.modules["logging"].shutdown()
        if "multiprocessing.util" in sys.modules:
            sys.modules["multiprocessing.util"]._run_finalizers(0)
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
    except BaseException:  # a second signal while the first was reported, or a closed stream
        pass
    os._exit(status)


if __name__ == "__main__":  # pragma: no cover
    run()
