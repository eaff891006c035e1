"""How nhms's compiled kernels use threads, without touching anyone else's thread settings.

numba runs ``prange`` loops on one of three threading layers (``tbb``, ``omp``, ``workqueue``),
chosen once per process at the first parallel launch, in the order of
``numba.config.THREADING_LAYER_PRIORITY`` unless ``NUMBA_THREADING_LAYER`` names one. Only TBB
is safe for the way nhms is used (measured in ``benchmarks/env.py``):

* **Busy machines.** GNU OpenMP (numba's ``omp`` layer on Linux) spin-waits at the end of every
  parallel region. An env step is a ~0.1 ms region; with a second OpenMP process on the cores a
  descheduled thread holds every region for a scheduler time slice, and 256 plants stepped on
  2 threads ran 15-50x *slower* than on one. ``OMP_WAIT_POLICY=passive`` cures it but must be
  set before the OpenMP runtime starts and would change every other OpenMP library in the
  process. TBB's master thread takes over the work of a descheduled worker.
* **Other libraries' threads.** The ``omp`` layer calls ``omp_set_num_threads`` when it starts,
  which is the same runtime torch uses: ``torch.set_num_threads(1)`` is undone by the first
  env step on that layer.
* **fork.** A process that has used GNU OpenMP cannot fork a child that uses it again
  ("fork() called from a process already using GNU OpenMP"), which killed
  ``AsyncVectorEnv``/``SubprocVecEnv`` workers. TBB and ``workqueue`` are fork-safe;
  ``workqueue`` is not thread-safe (two threads launching kernels abort the process).

So nhms's default is: numba's thread count (``numba.get_num_threads()``) when the layer is TBB,
one thread (the serial kernels, which never start a threading layer) otherwise. An explicit
``num_threads`` is obeyed up to the size of numba's thread pool (``NUMBA_NUM_THREADS``). The
``tbb`` wheel puts ``libtbb`` in the environment's ``lib/`` directory, which the pip build of
numba does not search; :func:`_make_tbb_loadable` loads it by its path at import, before numba
picks a layer, so numba's own default choice (TBB first) can succeed. It changes no setting:
``NUMBA_THREADING_LAYER`` and ``NUMBA_THREADING_LAYER_PRIORITY`` still decide.
"""

from __future__ import annotations

import contextvars
import ctypes
import importlib
import importlib.metadata
import importlib.util
import sys
import types
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

import numba

__all__ = [
    "NumbaThreads",
    "compile_twice",
    "launch",
    "parallel_is_safe",
    "resolve_threads",
    "threading_layer",
]

_T = TypeVar("_T")
#: The thread count requested by the innermost enclosing :class:`NumbaThreads` block.
_REQUESTED: contextvars.ContextVar[int | None] = contextvars.ContextVar(
    "nhms_num_threads", default=None
)
_LIBTBB = ("libtbb.so.12", "libtbb.12.dylib")
_LAYER_MODULES = {
    "tbb": "numba.np.ufunc.tbbpool",
    "omp": "numba.np.ufunc.omppool",
    "workqueue": "numba.np.ufunc.workqueue",
}
_IS_LINUX = sys.platform.startswith("linux")
_CHUNKS_PER_THREAD = 8
_predicted: str | None = None


def _launched() -> bool:
    from numba.np.ufunc import parallel

    return bool(getattr(parallel, "_is_initialized", False))


def _candidates() -> tuple[str, ...]:
    """The layers numba would try, in its order (numba.np.ufunc.parallel._launch_threads)."""
    chosen = str(numba.config.THREADING_LAYER).lower()  # type: ignore[attr-defined]
    if chosen in _LAYER_MODULES:
        return (chosen,)
    if chosen == "safe":
        return ("tbb",)
    if chosen == "threadsafe":
        return ("tbb", "omp")
    if chosen == "forksafe":
        return ("tbb", "workqueue") if _IS_LINUX else ("tbb", "omp", "workqueue")
    return tuple(numba.config.THREADING_LAYER_PRIORITY)  # type: ignore[attr-defined]


def _tbb_usable() -> bool:
    """numba's own test for its TBB layer: libtbb loadable and recent enough."""
    from numba.np.ufunc import parallel

    check = getattr(parallel, "_check_tbb_version_compatible", None)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # numba warns about an old libtbb; we only ask
            if check is not None:
                check()
            importlib.import_module(_LAYER_MODULES["tbb"])
    except ImportError:
        return False
    return True


def _importable(name: str) -> bool:
    if name == "tbb":
        return _tbb_usable()
    # located, not imported: loading the OpenMP runtime is not needed to predict the choice
    return importlib.util.find_spec(_LAYER_MODULES[name]) is not None


def _make_tbb_loadable() -> None:
    """Load the ``tbb`` wheel's libtbb by path, so that numba's lookup by soname finds it
    (and not an older system copy numba would refuse)."""
    if _launched() or "tbb" not in _candidates():
        return
    try:
        files = importlib.metadata.distribution("tbb").files or []
    except importlib.metadata.PackageNotFoundError:
        return
    for f in files:
        if f.name in _LIBTBB:
            try:
                ctypes.CDLL(str(f.locate()), mode=ctypes.RTLD_GLOBAL)
            except OSError:
                continue
            return


def threading_layer() -> str:
    """The layer numba runs (or, before its first parallel launch, will run) kernels on.

    Predicted without starting a layer: starting the ``omp`` layer alone already resets the
    OpenMP thread count of other libraries (torch).
    """
    global _predicted
    if _launched():
        return str(numba.threading_layer())
    if _predicted is None:
        _predicted = next((n for n in _candidates() if _importable(n)), "workqueue")
    return _predicted


def parallel_is_safe() -> bool:
    """True when nhms's kernels may run in parallel by default (the TBB layer)."""
    return threading_layer() == "tbb"


def resolve_threads(requested: int | None = None) -> int:
    """Threads a kernel runs on: ``requested`` (at most numba's pool size,
    ``NUMBA_NUM_THREADS``), else the enclosing :class:`NumbaThreads` block's, else numba's
    count on TBB and 1 on any other layer (see the module docstring)."""
    if requested is None:
        requested = _REQUESTED.get()
    if requested is not None:
        return max(1, min(int(requested), numba.config.NUMBA_NUM_THREADS))  # type: ignore[attr-defined]
    if not parallel_is_safe():
        return 1
    return int(numba.get_num_threads())


class NumbaThreads:
    """Run nhms's kernels with ``n`` threads inside a ``with`` block, then restore.

    ``n = None`` changes nothing (the default policy of :func:`resolve_threads`). ``n = 1``
    selects the serial kernels without calling numba at all (so no threading layer starts);
    ``n > 1`` sets numba's thread count for the calling thread and restores it on exit.
    Re-entrant; one instance may be entered again after it exited.
    """

    __slots__ = ("_saved", "n")

    def __init__(self, n: int | None) -> None:
        self.n = n
        self._saved: list[tuple[contextvars.Token[int | None], int | None]] = []

    def __enter__(self) -> None:
        old: int | None = None
        if self.n is not None and self.n > 1:
            old = numba.get_num_threads()
            numba.set_num_threads(self.n)
        self._saved.append((_REQUESTED.set(self.n), old))

    def __exit__(self, *exc: object) -> None:
        token, old = self._saved.pop()
        _REQUESTED.reset(token)
        if old is not None:
            numba.set_num_threads(old)


def launch(
    parallel: Callable[..., _T],
    serial: Callable[..., _T],
    size: int,
    *args: Any,
    threads: int | None = None,
) -> _T:
    """Call ``parallel(*args)`` on :func:`resolve_threads` threads, or ``serial(*args)`` when
    that is one thread or there is at most one item (``size``) to spread."""
    if size <= 1:  # nothing to spread: skip resolving the thread count (a single env's step)
        return serial(*args)
    n = resolve_threads(threads)
    if n <= 1:
        return serial(*args)
    # Chunks of ~1/8 of a thread's share, taken as threads come free: numba's default splits
    # the range into one equal block per thread, and the items' costs differ (an episode after
    # its detection, a stiff bank copy), so one thread idled while the other finished its
    # block (posterior of 256 episodes on 2 threads: 1.4x the speed of one, 1.9x in chunks).
    # Every item is computed on its own, so the chunking changes no result.
    chunk = max(1, size // (_CHUNKS_PER_THREAD * n))
    if n == numba.get_num_threads():
        with numba.parallel_chunksize(chunk):
            return parallel(*args)
    with NumbaThreads(n), numba.parallel_chunksize(chunk):
        return parallel(*args)


def compile_twice(body: Callable[..., Any], **options: Any) -> tuple[Any, Any]:
    """The pair ``(parallel, serial)`` for :func:`launch`: one ``prange`` loop ``body``,
    named ``_NAME``, compiled by ``numba.njit(cache=True, **options)`` with and without
    ``parallel`` as ``NAME`` (``body``'s docstring) and ``NAME_serial``.

    Without ``parallel`` a ``prange`` is a plain ``range``, so both builds run the same code
    per item and give the same bits. Each build is a copy of ``body`` under its own name,
    because numba's cache index keys a function by its file, qualified name, line and
    bytecode but not by its ``parallel`` flag (numba issue 6845): under one name the build
    compiled first would be loaded for both.
    """
    name = body.__name__.lstrip("_")
    serial_doc = f":func:`{name}` on the calling thread (starts no threading layer)."
    out = []
    for parallel, suffix, doc in ((True, "", body.__doc__), (False, "_serial", serial_doc)):
        f = types.FunctionType(
            body.__code__, body.__globals__, name + suffix, body.__defaults__, body.__closure__
        )
        f.__qualname__ = name + suffix
        f.__doc__ = doc
        out.append(numba.njit(cache=True, parallel=parallel, **options)(f))
    return out[0], out[1]


_make_tbb_loadable()
