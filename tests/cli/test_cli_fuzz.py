"""Fuzzing the command line: random arguments and malformed recordings.

Every example ends in exit status 0 with the documented outputs in ``--out``, or 2 with one
line on stderr; never a traceback, an internal error (status 1), a hang or a file changed
outside ``--out``.

The examples call ``main([...])`` in this process rather than the console script: what is
fuzzed (parsing, reading, checking, reporting) is the same code, and an example then costs a
fraction of a second instead of the ~1.5 s of a fresh interpreter's imports, so a few dozen
fit in a short run. The console script's own behaviour (imports, signals, exit) is tested
through subprocesses in test_cli_interrupts.py and test_cli_edges.py.
"""

from __future__ import annotations

import contextlib
import gzip
import io
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from nhms_env.cli import main

#: One example running longer than this has hung (a bound, not a speed requirement).
HANG_S = 60

OUTPUTS = {
    "simulate": ({"trajectory.png"}, ("recording.csv", "recording.parquet")),
    "validate": ({"validation.txt", "validation.csv", "validation.parquet", "summary.json"}, ()),
    "detect": ({"detection.csv", "detection.parquet", "alarms.csv", "summary.json"}, ()),
}


class _Hang(BaseException):
    pass


def _alarm(signum: int, frame: Any) -> None:
    raise _Hang(f"an example ran longer than {HANG_S} s")


@pytest.fixture(scope="module")
def base(tmp_path_factory: pytest.TempPathFactory) -> pd.DataFrame:
    d = tmp_path_factory.mktemp("fuzzbase") / "sim"
    # longer than detect's default 1.2 s window
    args = ["simulate", "--out", str(d), "--duration", "1.6", "--leak", "0.9,0.2", "--quiet"]
    assert main([*args, "--valve", "0.4e-3"]) == 0
    return pd.read_csv(d / "recording.csv")


plausible = st.floats(min_value=1e-3, max_value=1e2).map(lambda v: f"{v:.6g}")
#: Values whose conversion overflows or is not finite: the usual escapes of a CLI.
extreme = st.sampled_from(["inf", "-inf", "nan", "1e309", "-1e309", "1e308", "-1e308", "1e-320"])
numbers = st.one_of(
    *[plausible] * 6,  # about half of the values are ordinary ones
    *[extreme] * 3,
    st.sampled_from(["-1e-3", "-.5", "5e-324", "0", "-0", "1_0", "0x10", "", " ", "1,5", "1e"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(10**30), max_value=10**30).map(str),
    st.text(max_size=6),
)

COLUMN_TARGETS = ["time", "position", "pressure", "valve", "supply", "fault_active", "residual"]
column_maps = st.lists(
    st.tuples(
        st.sampled_from(["pressure", "valve", '"p, 1"', "a b", "", '"', "x=y", "time"]),
        st.sampled_from([*COLUMN_TARGETS, "nope", ""]),
    ),
    min_size=1,
    max_size=3,
).map(lambda pairs: ",".join(f"{a}={b}" for a, b in pairs))

OPTIONS = {
    "simulate": ["--valve", "--supply", "--base-leakage", "--pressure-std", "--seed", "--leak"],
    "validate": ["--column", "--fs", "--alpha", "--columns"],
    "detect": [
        *("--fs", "--window", "--threshold", "--delta", "--h", "--gamma0", "--h1", "--h2"),
        *("--mode", "--columns"),
    ],
}


@st.composite
def cli_arguments(draw: st.DrawFn) -> tuple[str, list[str]]:
    cmd = draw(st.sampled_from(sorted(OPTIONS)))
    args: list[str] = []
    for opt in draw(st.lists(st.sampled_from(OPTIONS[cmd]), max_size=3)):
        if opt == "--columns":
            value = draw(column_maps)
        elif opt == "--leak":
            value = ",".join(draw(st.lists(numbers, min_size=1, max_size=5)))
        elif opt == "--seed":
            value = draw(st.one_of(st.integers(0, 2**64).map(str), numbers))
        elif opt == "--mode":
            value = draw(st.sampled_from(["sliding", "growing", "nope"]))
        elif opt == "--column":
            value = draw(st.sampled_from(["residual", "pressure", "time", "nope", ""]))
        else:
            value = draw(numbers)
        if draw(st.booleans()):
            args += [opt, value]
        else:
            args.append(f"{opt}={value}")
    if draw(st.integers(0, 9)) == 0:
        args.append(draw(st.sampled_from(["--nope", "-x", "--", "--force", "extra"])))
    return cmd, args


MUTATIONS = [
    *["none"] * 6,  # a well-formed file in about a third of the examples
    "drop",
    "rename",
    "nan",
    "inf",
    "text",
    "scale",
    "time",
    "short",
    "bytes",
    "delimiter",
    "truncate",
    "bool",
    "long_line",
    "long_field",
    "nuls",
]


@st.composite
def recordings(draw: st.DrawFn, base: pd.DataFrame) -> tuple[str, pd.DataFrame | bytes]:
    f = base.copy()
    kind = draw(st.sampled_from(MUTATIONS))
    col = draw(st.sampled_from(["time", "pressure", "valve", "supply", "fault_active"]))
    row = draw(st.integers(0, len(f) - 1))
    if kind == "drop":
        f = f.drop(columns=col)
    elif kind == "rename":
        f = f.rename(columns={col: draw(st.sampled_from([f" {col}", col.upper(), "a, b"]))})
    elif kind in ("nan", "inf", "text"):
        value: dict[str, float | str] = {
            "nan": np.nan,
            "inf": -np.inf,
            "text": draw(st.text(min_size=1, max_size=5)),
        }
        f[col] = f[col].astype(object)
        f.loc[row, col] = value[kind]
    elif kind == "scale":
        f[col] = f[col] * draw(st.sampled_from([1e300, 1e-300, -1.0, 0.0, 1e-320]))
    elif kind == "time":
        f["time"] = draw(st.sampled_from([f["time"][::-1].to_numpy(), f["time"].to_numpy() * 0]))
    elif kind == "short":
        f = f.head(draw(st.integers(0, 5)))
    elif kind == "bool":
        f[col] = f[col] > f[col].median()
    if kind == "bytes":
        return kind, draw(st.binary(max_size=200))
    if kind == "delimiter":
        return kind, f.to_csv(index=False, sep=";").encode()
    text = f.to_csv(index=False).encode()
    cut = text[: draw(st.integers(0, len(text)))]
    if kind == "truncate":
        return kind, cut
    if kind == "long_line":  # a line around the 1 MiB limit, in the header or a data row
        return kind, cut + b"9" * draw(st.integers((1 << 20) - 64, (1 << 20) + 64)) + b"\n"
    if kind == "long_field":  # a header name beyond the csv module's field limit
        return kind, b"time," + b"p" * draw(st.integers(131_000, 140_000)) + b"\n" + text
    if kind == "nuls":
        return kind, cut + b"\0" * draw(st.integers(0, 3 << 20))
    return kind, f


def _files_outside(root: Path, out: Path) -> dict[str, bytes | None]:
    return {
        p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
        if p != out and out not in p.parents
    }


def _run(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(HANG_S)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            rc = main(argv)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    return rc, out.getvalue(), err.getvalue()


def _check(cmd: str, rc: int, stdout: str, stderr: str, out: Path) -> None:
    lines = stderr.strip().splitlines()
    assert "Traceback" not in stderr, stderr
    assert rc in (0, 2), (rc, stderr)
    if rc == 2:
        # argparse's top-level parser reports unrecognised arguments as "nhms: error: ..."
        prefixes = (f"nhms {cmd}: error: ", "nhms: error: ")
        assert len(lines) == 1 and lines[0].startswith(prefixes), stderr
        assert not out.exists()
        return
    names = {p.name for p in out.iterdir()}
    need, one_of = OUTPUTS[cmd]
    assert {".nhms-output.json", *need} <= names, names
    assert not one_of or names & set(one_of), names
    assert all(line.startswith(f"nhms {cmd}: warning: ") for line in lines), stderr


@pytest.mark.slow
@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_fuzz_arguments_and_recordings(base: pd.DataFrame, data: st.DataObject) -> None:
    cmd, args = data.draw(cli_arguments())
    with tempfile.TemporaryDirectory() as d:
        root = Path(d)
        out = root / "out"
        argv = [cmd]
        if cmd == "simulate":
            # size and step are the simulator's to bound: keep every run short here
            argv += ["--duration", "0.05"]
        else:
            _, content = data.draw(recordings(base))
            src = root / "rec.csv"
            if isinstance(content, bytes):
                src.write_bytes(content)
            else:
                content.to_csv(src, index=False)
            argv.append(str(src))
        argv += [*args, "--out", str(out), "--quiet"]
        before = _files_outside(root, out)
        rc, stdout, stderr = _run(argv)
        event(f"{cmd} exit {rc}")
        _check(cmd, rc, stdout, stderr, out)
        after = _files_outside(root, out)
        assert after == before, "a file outside --out changed"
        assert not [p for p in root.iterdir() if ".nhms-partial-" in p.name]


# -- hostile files: refused in one line, in bounded memory -------------------------------------

#: Address-space cap of the subprocess (bytes): nhms's imports reserve ~2 GiB of virtual
#: memory; a reader that held a hostile file would need far more, and fail instead of refuse.
ADDRESS_SPACE = 3 << 30
#: Largest peak resident memory allowed while a hostile file is refused (bytes).
PEAK_RSS = 1 << 30
HEADER = b"time,position,pressure,valve,supply\n"


def _gzip(*blocks: tuple[bytes, int]) -> bytes:
    """A gzip file of ``count`` copies of each block: one member compressed once, repeated
    (a 3 GiB expansion costs a few MB and milliseconds)."""
    return b"".join(gzip.compress(block, 1) * count for block, count in blocks)


def hostile_file(kind: str, directory: Path) -> Path:
    """A recording a hostile but realistic user could hand to nhms."""
    if kind == "sparse NULs":  # a header, then 2 GiB of NUL bytes in a 4 KiB sparse file
        path = directory / "rec.csv"
        path.write_bytes(HEADER)
        os.truncate(path, 2 << 30)
    elif kind == "gzip of one 3 GiB line":
        path = directory / "rec.csv.gz"
        path.write_bytes(_gzip((HEADER, 1), (b"7" * (1 << 20), 3 << 10)))
    elif kind == "gzip of a 3 GiB header":
        path = directory / "rec.csv.gz"
        path.write_bytes(_gzip((b"t" * (1 << 20), 3 << 10)))
    elif kind == "header field beyond the csv limit":
        path = directory / "rec.csv"
        path.write_bytes(b"time," + b"p" * 200_000 + b"\n0,1\n0.001,2\n")
    else:  # many short rows (for a lowered memory budget)
        path = directory / "rec.csv.gz"
        path.write_bytes(_gzip((HEADER, 1), (b"0.001,1,2,3,4\n" * 75_000, 400)))
    return path


#: Starts nhms under the address-space cap and reports its exit status and peak RSS. A small
#: process of its own, because a forked child starts with its parent's resident size as its
#: high-water mark (Linux copies it at fork and keeps it over exec): forked straight from a
#: pytest worker that has grown past 1 GiB, nhms would report the worker's size, not its own.
_SPAWN = """
import os, resource, subprocess, sys
cap = int(sys.argv[1])
def limit():
    resource.setrlimit(resource.RLIMIT_AS, (cap, cap))
p = subprocess.Popen(sys.argv[2:], stdout=subprocess.DEVNULL, preexec_fn=limit)
_, status, usage = os.wait4(p.pid, 0)
print(os.waitstatus_to_exitcode(status), usage.ru_maxrss * 1024)
"""


_LOWER_BUDGET = """
import sys
import validation._source
validation._source.MEMORY_BUDGET = 64 << 20
sys.argv = ["nhms", *sys.argv[1:]]
from _nhms_launcher import run
run()
"""


def _run_capped(args: list[str], tmp: Path, script: str | None) -> tuple[int, str, int]:
    """Exit status, stderr and peak resident bytes of nhms ARGS under :data:`ADDRESS_SPACE`."""
    exe = Path(sys.executable).with_name("nhms")
    command = [sys.executable, "-c", script] if script else [str(exe)]
    if not script and not exe.exists():
        command = [sys.executable, "-m", "nhms_env.cli"]
    with open(tmp / "stderr", "w+") as err:
        out = subprocess.run(
            [sys.executable, "-c", _SPAWN, str(ADDRESS_SPACE), *command, *args],
            stdout=subprocess.PIPE, stderr=err, text=True, check=True,
            env=dict(os.environ, MPLBACKEND="Agg"),
        )  # fmt: skip
        status, peak = (int(v) for v in out.stdout.split())
        err.seek(0)
        return status, err.read(), peak


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_AS and wait4 as on Linux")
@pytest.mark.parametrize("command", ["validate", "detect"])
@pytest.mark.parametrize(
    ("kind", "limit"),
    [
        ("sparse NULs", "1 MiB"),
        ("gzip of one 3 GiB line", "1 MiB"),
        ("gzip of a 3 GiB header", "1 MiB"),
        ("header field beyond the csv limit", "field limit"),
        ("many rows", "64 MiB"),
    ],
)
def test_hostile_files_are_refused_in_one_line_and_bounded_memory(
    tmp_path: Path, command: str, kind: str, limit: str
) -> None:
    src = hostile_file(kind, tmp_path)
    args = [command, str(src), "--out", str(tmp_path / "out"), "--quiet"]
    status, stderr, peak = _run_capped(
        args, tmp_path, _LOWER_BUDGET if kind == "many rows" else None
    )
    lines = stderr.strip().splitlines()
    assert status == 2 and len(lines) == 1 and "Traceback" not in stderr, (status, stderr)
    assert lines[0].startswith(f"nhms {command}: error: ") and limit in lines[0], lines
    assert peak < PEAK_RSS, f"peak RSS {peak / 2**20:.0f} MiB"
    assert not (tmp_path / "out").exists()
