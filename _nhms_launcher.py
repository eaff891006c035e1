"""Entry point of the ``nhms`` console script (standard library only; docs/safety.md).

Its first act blocks SIGINT and SIGTERM, so that the kernel holds a signal that arrives during
the imports; :func:`nhms_env.cli.console_main` unblocks them once its guard is in place.
"""

from __future__ import annotations

import os
import signal
import sys

__all__ = ["run"]


def run() -> None:
    """Run ``nhms`` with the process's arguments and end the process with its status at once
    (``os._exit``), so that no signal can arrive in a long interpreter shutdown."""
    if hasattr(signal, "pthread_sigmask"):  # POSIX
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    status = 1
    try:
        try:
            from nhms_env.cli import console_main
        except Exception as exc:  # a broken installation
            msg = " ".join(str(exc).split())
            print(f"nhms: could not start: {type(exc).__name__}: {msg}", file=sys.stderr)
        else:
            status = console_main()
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
