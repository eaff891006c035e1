"""Where a child process was when a test saw it crash or hang, for the failure message.

The interrupt tests' rare failures (a segmentation fault instead of exit 130 once in many
runs, a benchmark that did not exit after Ctrl-C once) must say where they were the next
time. :func:`env` runs a child with faulthandler on (``PYTHONFAULTHANDLER=1``): a fatal
signal such as SIGSEGV prints every thread's Python stack on its stderr, which the tests'
assertion messages show. :func:`communicate` waits like ``Popen.communicate``; past the
timeout it sends SIGABRT to the child and then to each of its descendants, which
faulthandler answers the same way, and fails the test with what they printed.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess

import psutil
import pytest

#: Seconds a child that was sent SIGABRT gets to print its stacks and die.
DUMP_WAIT = 30.0


def env(**extra: str) -> dict[str, str]:
    """This process's environment with faulthandler on in the child, plus ``extra``."""
    return dict(os.environ, PYTHONFAULTHANDLER="1", **extra)


def communicate(p: subprocess.Popen[str], timeout: float) -> tuple[str, str]:
    """``p.communicate(timeout=timeout)``; past ``timeout`` s, every thread's stack of ``p``
    and of its descendants on the failure message (they need :func:`env`)."""
    try:
        return p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    try:
        tree = [psutil.Process(p.pid)]
        tree += tree[0].children(recursive=True)
        named = [f"{proc.pid} {' '.join(proc.cmdline())[:120]}" for proc in tree]
    except psutil.Error:
        tree, named = [], []
    # one at a time, so that their stacks do not interleave; the child first, before the end
    # of a descendant it waits for can change where it is
    for proc in tree:
        with contextlib.suppress(psutil.Error):
            proc.send_signal(signal.SIGABRT)
            proc.wait(DUMP_WAIT / max(1, len(tree)))
    try:
        out, err = p.communicate(timeout=DUMP_WAIT)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
    pytest.fail(
        f"{p.args!r} still ran after {timeout:g} s; the stacks that faulthandler printed on "
        "SIGABRT to each of these processes, in this order:\n"
        + "\n".join(named)
        + f"\n--- stderr ---\n{err}\n--- stdout ---\n{out}",
        pytrace=False,
    )
