"""SIGINT and SIGTERM at any moment of a run of the real ``nhms`` console script.

Whatever the moment (the imports, the computation, the writing of the results, the move into
place), an interrupted run ends with 130 (SIGINT) or 143 (SIGTERM), one line on stderr and no
traceback, and leaves the folder exactly as it was: no new results, no hidden partial
directory, previous results intact. The moments are spread over a whole run, so the test is
statistical: every try must hold, over many interrupt times. The children run with
faulthandler on, and one that hangs is made to print its stacks (tests/_child_stacks.py), so
that a rare crash or hang says where it was.
"""

from __future__ import annotations

import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from _child_stacks import communicate, env

from nhms_env.cli import main

pytestmark = pytest.mark.skipif(sys.platform != "linux", reason="reads /proc/PID/status")

#: A console script still running after this long has hung (not a speed requirement).
HANG = 120.0


def _everything(root: Path) -> dict[str, bytes | None]:
    """Every entry under ``root``, hidden ones included: files with content, directories."""
    return {
        p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
    }


def _handles_sigterm(pid: int) -> bool:
    """True once the process catches SIGTERM (nhms's handler is installed: Python's is not)."""
    try:
        with open(f"/proc/{pid}/status") as f:
            for line in f:
                if line.startswith("SigCgt:"):
                    return bool((int(line.split()[1], 16) >> (signal.SIGTERM - 1)) & 1)
    except OSError:
        pass
    return False


def _cpu(pid: int | None = None) -> float:
    """CPU seconds (user + system) that ``pid`` has used so far (/proc/PID/stat), or without
    ``pid``, that the children this process has waited for used."""
    if pid is None:
        r = resource.getrusage(resource.RUSAGE_CHILDREN)
        return r.ru_utime + r.ru_stime
    with open(f"/proc/{pid}/stat") as f:
        utime, stime = f.read().rpartition(")")[2].split()[11:13]
    return (int(utime) + int(stime)) / os.sysconf("SC_CLK_TCK")


def _nhms_command() -> list[str]:
    exe = Path(sys.executable).with_name("nhms")  # as the conftest's nhms fixture runs it
    return [str(exe)] if exe.exists() else [sys.executable, "-m", "nhms_env.cli"]


def _start(args: list[str], cwd: Path) -> tuple[subprocess.Popen[str], float]:
    p = subprocess.Popen(
        [*_nhms_command(), *args],
        cwd=cwd,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env(MPLBACKEND="Agg"),
    )
    # Before nhms's first line runs, the interpreter's own start-up (a few ms) is out of
    # nhms's reach; the delays count from the moment its handler is in place.
    deadline = time.monotonic() + 2.0
    while not _handles_sigterm(p.pid) and p.poll() is None and time.monotonic() < deadline:
        time.sleep(0.001)
    return p, time.monotonic()


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("rec") / "sim"
    assert main(["simulate", "--out", str(d), "--duration", "3", "--quiet"]) == 0
    return d / "recording.csv"


def _interrupt_many(args: list[str], root: Path, tries: int, force_every: int) -> None:
    """Run ``nhms ARGS --out root/out`` ``tries`` times, each interrupted at its own moment."""
    out = root / "out"
    # How long an uninterrupted run takes here, from the handler's installation to the exit:
    # the shorter of two, as the first may compile numba's kernels into an empty cache (a
    # fresh environment running this module first), which would put most tries after the exit.
    spans, cpus = [], []
    for _ in range(2):
        if out.exists():
            shutil.rmtree(out)
        cpu0 = _cpu()
        p, ready = _start([*args, "--out", str(out)], root)
        _, err = communicate(p, HANG)
        assert p.returncode == 0, err
        spans.append(time.monotonic() - ready)
        cpus.append(_cpu() - cpu0)
    span, cpu_run = min(spans), min(cpus)
    complete = _everything(root)  # the folder after an uninterrupted run: --out alone, whole
    outcomes: Counter[str] = Counter()
    for i in range(tries):
        replace = i % force_every == 0
        # previous results for a --force try, an absent --out for the others; written only
        # when the try before left none (an interrupted run leaves --out as it was)
        if replace and not out.exists():
            assert main([*args, "--out", str(out)]) == 0
        elif not replace and out.exists():
            shutil.rmtree(out)
        before = _everything(root)
        sig = signal.SIGINT if i % 2 == 0 else signal.SIGTERM
        delay = 1.1 * span * (i + 0.5) / tries
        extra = ["--force"] if replace else []
        cpu0 = _cpu()
        p, ready = _start([*args, "--out", str(out), *extra], root)
        time.sleep(max(0.0, ready + delay - time.monotonic()))
        sent = p.poll() is None
        if sent:
            cpu_at_signal = _cpu(p.pid)  # a zombie's too: it is reaped only below
            p.send_signal(sig)
        stdout, stderr = communicate(p, HANG)
        lines = stderr.strip().splitlines()
        assert "Traceback" not in stderr, (delay, stderr)
        if not sent or p.returncode == 0:
            # Finished, or the signal came once the results were being placed or were in
            # place: the run ends normally (docs/safety.md, "Interrupts"), and that is right
            # only if nothing is lost: the results whole, as an uninterrupted run leaves them.
            outcomes["finished before the signal" if not sent else "signal after the commit"] += 1
            assert p.returncode == 0 and "wrote" in stdout, (p.returncode, stdout, stderr)
            assert _everything(root) == complete, (delay, sig.name, "--out is not whole")
            # ... and only if the signal came after the run's last decision: then it used next
            # to no CPU after it (the commit and the exit: about 0.04 s measured), whereas a
            # signal lost during the work would leave the rest of the work after it. CPU time,
            # unlike the wall clock, does not stretch on a loaded machine.
            after = _cpu() - cpu0 - cpu_at_signal if sent else 0.0
            assert after < 0.05 + 0.1 * cpu_run, (delay, sig.name, after, cpu_run, "signal lost")
        else:
            outcomes[sig.name] += 1
            assert p.returncode == 128 + sig, (delay, p.returncode, stderr)
            assert len(lines) == 1 and f"interrupted by {sig.name}" in lines[0], stderr
            assert _everything(root) == before, (delay, sig.name, "--out or its folder changed")
    # the tries are spread so that most fall in the work, and those must end in 130 / 143
    assert outcomes["SIGINT"] + outcomes["SIGTERM"] >= tries // 2, outcomes


@pytest.mark.slow
def test_interrupt_at_any_moment_of_simulate(tmp_path: Path) -> None:
    _interrupt_many(["simulate", "--duration", "2", "--quiet"], tmp_path, tries=18, force_every=3)


@pytest.mark.slow
def test_interrupt_at_any_moment_of_detect(tmp_path: Path, recording: Path) -> None:
    _interrupt_many(["detect", str(recording), "--quiet"], tmp_path, tries=12, force_every=2)


_SWALLOW = """
import os, signal, sys
import nhms_env.experiments.recordings as rec

original = rec.write_json

def write_json(path, data):
    # A library that catches everything: the interrupt raised here never propagates.
    try:
        os.kill(os.getpid(), signal.{sig})
        for _ in range(10000):
            pass
    except BaseException:
        pass
    original(path, data)

rec.write_json = write_json
sys.argv = ["nhms", *sys.argv[1:]]
from _nhms_launcher import run
run()
"""


def _run_script(script: str, recording: Path, out: Path) -> subprocess.CompletedProcess[str]:
    """Run the launcher through ``script`` as ``nhms detect RECORDING --out OUT --quiet``."""
    args = [sys.executable, "-c", script, "detect", str(recording), "--out", str(out), "--quiet"]
    p = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env(MPLBACKEND="Agg")
    )
    stdout, stderr = communicate(p, HANG)
    return subprocess.CompletedProcess(args, p.returncode, stdout, stderr)


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_swallowed_interrupt_still_ends_the_run(
    tmp_path: Path,
    recording: Path,
    sig: str,
) -> None:
    _ends_the_run(_SWALLOW, sig, tmp_path, recording)


def _ends_the_run(script: str, sig: str, tmp_path: Path, recording: Path) -> None:
    """``script`` (a launcher run with ``{sig}`` in it) ends with one line and 128 + sig,
    leaving ``tmp_path`` as it was."""
    before = _everything(tmp_path)
    r = _run_script(script.replace("{sig}", sig), recording, tmp_path / "out")
    assert r.returncode == 128 + getattr(signal, sig), (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"interrupted by {sig}" in lines[0], r.stderr
    assert _everything(tmp_path) == before


_HALF_BUILT = """
import os, signal, sys
import nhms_env.experiments.recordings as rec

original = rec.write_json

class HalfBuilt:
    # as llvmlite's OutputString: the signal cuts __init__, then __del__ fails
    def __init__(self):
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(10000):
            pass
        self._ptr = None

    def __del__(self):
        if self._ptr is not None:
            pass

def write_json(path, data):
    HalfBuilt()
    original(path, data)

rec.write_json = write_json
sys.argv = ["nhms", *sys.argv[1:]]
from _nhms_launcher import run
run()
"""


def test_a_destructor_failing_after_the_interrupt_prints_nothing(
    tmp_path: Path, recording: Path
) -> None:
    """Seen once in a clean-clone CI run: SIGTERM while numba compiled left an llvmlite
    object half built, and its __del__ printed 'Exception ignored ... AttributeError' with a
    traceback after the one-line message."""
    out = tmp_path / "out"
    before = _everything(tmp_path)
    r = _run_script(_HALF_BUILT, recording, out)
    assert r.returncode == 128 + signal.SIGTERM, (r.returncode, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "interrupted by SIGTERM" in lines[0], r.stderr
    assert _everything(tmp_path) == before


_PRINTED_BY_C = """
import ctypes, sys

class Hit:
    # C code that runs Python and prints what it raised: numpy's import_array (in every
    # extension module's init) prints a failed import with PyErr_Print, and so does
    # PyRun_SimpleString; the signal lands inside it, during the command's work
    def find_spec(self, name, path=None, target=None):
        if name == "matplotlib.figure":
            sys.meta_path.remove(self)
            ctypes.pythonapi.PyRun_SimpleString(
                b"import os, signal\\nos.kill(os.getpid(), signal.{sig})\\n[0 for _ in range(9999)]"
                if {as_import_error} is False else
                b"import os, signal\\ntry:\\n os.kill(os.getpid(), signal.{sig})\\n"
                b" [0 for _ in range(9999)]\\nexcept KeyboardInterrupt:\\n"
                b" raise ImportError('PyCapsule_Import could not import module')"
            )
        return None

sys.meta_path.insert(0, Hit())
sys.argv = ["nhms", *sys.argv[1:]]
from _nhms_launcher import run
run()
"""


@pytest.mark.parametrize("as_import_error", [False, True])
@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_an_interrupt_that_c_code_prints_prints_nothing(
    tmp_path: Path, recording: Path, sig: str, as_import_error: bool
) -> None:
    """Seen in clean-clone runs: SIGINT during an import printed a traceback ending in the
    guard's KeyboardInterrupt, and once numba's init printed 'ImportError: PyCapsule_Import
    could not import module "numba"', before the one-line message (C code printing through
    sys.excepthook)."""
    script = _PRINTED_BY_C.replace("{as_import_error}", str(as_import_error))
    _ends_the_run(script, sig, tmp_path, recording)


_DURING_IMPORTS = """
import os, signal, sys

class Hit:
    # a signal while the launcher imports the command line: its guard, entered first,
    # records it, and the command line then ends the run
    def find_spec(self, name, path=None, target=None):
        if name == "nhms_env.cli":
            os.kill(os.getpid(), signal.{sig})
        return None

sys.meta_path.insert(0, Hit())
sys.argv = ["nhms", *sys.argv[1:]]
from _nhms_launcher import run
run()
"""


@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_signal_during_the_imports_ends_the_run(
    tmp_path: Path, recording: Path, sig: str
) -> None:
    _ends_the_run(_DURING_IMPORTS, sig, tmp_path, recording)


def test_in_process_main_restores_the_signal_handlers(tmp_path: Path) -> None:
    handlers = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    assert main(["simulate", "--duration", "-1", "--out", str(tmp_path / "x")]) == 2
    assert {s: signal.getsignal(s) for s in handlers} == handlers


@pytest.mark.parametrize(
    ("exc", "status"),
    [(ImportError("initialization failed"), 130), (ValueError("half-read"), 130)],
)
def test_an_arrived_signal_wins_over_the_exception_it_caused(
    exc: BaseException, status: int, capsys: pytest.CaptureFixture[str]
) -> None:
    # numpy/numba load inside the command; a SIGINT during an extension's initialisation
    # comes out as ImportError("initialization failed"), seen once in 18 interrupt tries
    from types import SimpleNamespace

    from nhms_env.cli import _report

    assert _report(exc, "simulate", SimpleNamespace(received=2)) == status
    err = capsys.readouterr().err
    assert err == "nhms simulate: interrupted by SIGINT; --out was left as it was\n"
    assert _report(exc, "simulate", SimpleNamespace(received=None)) in (1, 2)
