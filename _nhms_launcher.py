"""Entry point of the ``nhms`` console script: guards the imports against interrupts.

Importing ``nhms_env`` takes about a second (numpy, numba, scipy, pandas, gymnasium), and a
Ctrl-C or SIGTERM during that second would print a traceback or kill the process silently.
This module imports nothing but the standard library, so its handler is in place a few
milliseconds after the interpreter starts; :func:`nhms_env.cli.console_main` takes over the
signal it may have recorded. The process ends with ``os._exit`` once the command line has
decided its exit status, so that no signal can arrive in a long interpreter shutdown after
that decision (everything the commands open is closed before they return; logging and
multiprocessing's finalizers are run first, see :func:`_release_resources`).
"""

from __future__ import annotations

import os
import signal
import sys
from types import FrameType

__all__ = ["run"]


class _ImportGuard:
    """SIGINT/SIGTERM handler while nhms is imported: record the signal, then stop."""

    def __init__(self) -> None:
        self.received: int | None = None

    def __call__(self, signum: int, frame: FrameType | None) -> None:
        if self.received is None:
            self.received = int(signum)
        raise KeyboardInterrupt


def _interrupted(signum: int) -> int:
    name = signal.Signals(signum).name
    try:
        print(f"nhms: interrupted by {name}", file=sys.stderr, flush=True)
    except Exception:  # a closed stderr must not change the exit status
        pass
    return 128 + signum


def _release_resources() -> None:
    """What a normal interpreter exit would release and ``os._exit`` skips.

    Logging handlers are flushed and closed, and multiprocessing's finalizers run: they unlink
    the semaphores of a process pool (a benchmark interrupted while its workers ran), which
    its resource tracker would otherwise report as leaked on the shared stderr.
    """
    logging = sys.modules.get("logging")
    if logging is not None:
        logging.shutdown()
    mp_util = sys.modules.get("multiprocessing.util")
    if mp_util is not None:
        mp_util._run_finalizers(0)  # exitpriority >= 0: semaphores, queues, managers


def run() -> None:
    """Run ``nhms`` with the process's arguments and exit with its status."""
    guard = _ImportGuard()
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, guard)
    status = 1
    try:
        try:
            from nhms_env.cli import console_main

            status = console_main()
        except KeyboardInterrupt:
            status = _interrupted(guard.received or signal.SIGINT)
        except Exception as exc:
            if guard.received is not None:
                # an import that failed because the interrupt cut it (numpy reports an
                # ImportError then)
                status = _interrupted(guard.received)
            else:  # nhms_env itself could not be imported: a broken installation
                status = 1
                msg = " ".join(str(exc).split())
                print(f"nhms: could not start: {type(exc).__name__}: {msg}", file=sys.stderr)
        _release_resources()
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
    except BaseException:  # a second signal while the first was reported, or a closed stream
        if guard.received is not None and status == 0:
            status = 128 + guard.received
    os._exit(status)


if __name__ == "__main__":  # pragma: no cover
    run()
