"""``nhms benchmark`` at its edges, through the real entry point: Ctrl-C, services that are
not Dask schedulers, absurd sizes, a one-run benchmark, repeated names. The Ctrl-C test's
children run with faulthandler on and print their stacks if they hang (tests/_child_stacks.py)."""

from __future__ import annotations

import contextlib
import http.server
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pandas as pd
import psutil
import pytest
from _child_stacks import communicate, env

if TYPE_CHECKING:
    from tests.conftest import NhmsRunner

NHMS = Path(sys.executable).with_name("nhms")


def _entries(root: Path) -> set[str]:
    return {p.relative_to(root).as_posix() for p in root.rglob("*")}


@pytest.mark.parametrize(
    ("target", "workers"), [("process group", 2), ("parent only", 2), ("parent only", 1)]
)
def test_ctrl_c_stops_at_once_and_writes_nothing(tmp_path: Path, target: str, workers: int) -> None:
    """SIGINT while the workers compute: the run stops in seconds, not after the queue.

    The task is 2000 windowed-GLRT runs, over a minute of work for two workers even on an
    idle machine; the interrupted command must be gone within 10 s (a terminal's Ctrl-C
    reaches the whole process group, a ``kill -INT`` only the parent; with one worker the
    runs are computed in the parent itself).
    """
    work = tmp_path / "work"
    work.mkdir()
    before = _entries(tmp_path)
    cmd = [str(NHMS), "benchmark", "--out", str(work / "b"), "--runs", "2000"]
    cmd += ["--workers", str(workers), "--quiet", "--scenarios", "fault_free"]
    cmd += ["--detectors", "glrt_fixed"]
    p = subprocess.Popen(
        cmd,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
        env=env(MPLBACKEND="Agg"),
    )
    try:
        parent = psutil.Process(p.pid)
        deadline = time.monotonic() + 180
        procs: list[psutil.Process] = []
        while time.monotonic() < deadline and p.poll() is None:
            if workers == 1:
                procs = [parent]
            else:
                procs = [c for c in parent.children() if "spawn_main" in " ".join(c.cmdline())]
            # computing: the first chunks' simulations are past (seconds of CPU each)
            if len(procs) >= workers and sum(w.cpu_times().user for w in procs) > 6.0:
                break
            time.sleep(0.2)
        assert len(procs) >= workers, "the worker processes never started"
        workers_seen = [w for w in procs if w.pid != p.pid]
        t0 = time.monotonic()
        if target == "process group":
            os.killpg(p.pid, signal.SIGINT)
        else:
            p.send_signal(signal.SIGINT)
        _, err = communicate(p, 60)
        elapsed = time.monotonic() - t0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()
    assert elapsed < 10.0, f"exit took {elapsed:.1f} s after SIGINT"
    assert p.returncode in (130, -signal.SIGINT), (p.returncode, err)
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert _entries(tmp_path) == before, "something was written"
    time.sleep(0.5)
    assert not any(w.is_running() and w.status() != psutil.STATUS_ZOMBIE for w in workers_seen)


@contextlib.contextmanager
def _tcp_server(greeting: bytes = b"") -> Iterator[str]:
    """A TCP server on 127.0.0.1 that accepts connections, sends ``greeting`` (if any) and
    then says nothing; it stops with the block. The accept is timed: closing the socket does
    not wake a blocked accept() on Linux, so the thread would outlive the test."""
    srv = socket.create_server(("127.0.0.1", 0))
    held: list[socket.socket] = []
    stop = threading.Event()

    def serve() -> None:
        srv.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(conn := srv.accept()[0])
                if greeting:
                    conn.sendall(greeting)
            except TimeoutError:
                continue
            except OSError:
                return

    t = threading.Thread(target=serve, daemon=True)
    t.start()
    try:
        yield f"tcp://127.0.0.1:{srv.getsockname()[1]}"
    finally:
        stop.set()
        t.join(5)
        for c in held:
            c.close()
        srv.close()
    assert not t.is_alive()


@pytest.fixture
def silent_server() -> Iterator[str]:
    """A TCP server on 127.0.0.1 that accepts connections and never says a word."""
    with _tcp_server() as address:
        yield address


@pytest.fixture
def http_server(tmp_path: Path) -> Iterator[str]:
    """``python -m http.server`` on 127.0.0.1 (it answers a Dask handshake with HTTP)."""
    handler = lambda *a: http.server.SimpleHTTPRequestHandler(*a, directory=str(tmp_path))  # noqa: E731

    class Quiet(http.server.ThreadingHTTPServer):
        def handle_error(self, request, client_address) -> None:
            pass

    srv = Quiet(("127.0.0.1", 0), handler)
    t = threading.Thread(target=srv.serve_forever, daemon=True)
    t.start()
    yield f"tcp://127.0.0.1:{srv.server_address[1]}"
    srv.shutdown()
    srv.server_close()
    t.join(5)


@pytest.fixture
def banner_server() -> Iterator[str]:
    """A TCP server that speaks first, as SSH does, but is no Dask scheduler."""
    with _tcp_server(b"SSH-2.0-OpenSSH_9.6\r\n") as address:
        yield address


@pytest.fixture
def tls_unconfigured(silent_server: str) -> str:
    """A ``tls://`` address with no TLS configuration in dask's config."""
    return silent_server.replace("tcp://", "tls://")


@pytest.fixture
def refused() -> str:
    """An address on 127.0.0.1 where nothing listens."""
    with socket.create_server(("127.0.0.1", 0)) as s:
        port = s.getsockname()[1]
    return f"tcp://127.0.0.1:{port}"


@pytest.mark.parametrize(
    ("server", "needle"),
    [
        ("silent_server", "sent nothing within 10 s"),
        ("http_server", "sent nothing within 10 s"),
        ("refused", "cannot connect"),
        ("banner_server", "it answered, but not as a Dask scheduler (it sent b'SSH-2.0-')"),
        ("tls_unconfigured", "check your TLS configuration"),
    ],
)
def test_scheduler_that_is_not_dask(
    nhms: NhmsRunner, tmp_path: Path, request: pytest.FixtureRequest, server, needle
) -> None:
    """A silent TCP server hung for minutes and an HTTP server gave a MemoryError traceback.

    With the default timeout (10 s), as a user would run it.
    """
    address = request.getfixturevalue(server)
    out = tmp_path / "b"
    run = nhms("benchmark", "--out", str(out), "--runs", "1", "--scheduler", address, timeout=120)
    run.assert_user_error("nhms benchmark: error: scheduler", address, needle)
    assert not out.exists()


_TLS = Path(__file__).parent / "data"


@pytest.fixture
def tls_config(monkeypatch: pytest.MonkeyPatch) -> dict[str, str]:
    """dask's TLS settings (a self-signed test certificate), in the environment the ``nhms``
    fixture passes on, and as the dask config keys they set."""
    cert, key = str(_TLS / "tls-test-cert.pem"), str(_TLS / "tls-test-key.pem")
    keys = {"ca-file": cert, "client.cert": cert, "client.key": key}
    for k, v in keys.items():
        name = "DASK_DISTRIBUTED__COMM__TLS__" + k.upper().replace("-", "_").replace(".", "__")
        monkeypatch.setenv(name, v)
    return {f"distributed.comm.tls.{k}": v for k, v in keys.items()}


def test_a_tls_service_that_is_not_dask_is_named_in_bounded_time(
    nhms: NhmsRunner, tmp_path: Path, tls_config: dict[str, str]
) -> None:
    """An HTTPS server at a tls:// address: the client hung for good (still waiting after
    25 s with a 3 s timeout); it is probed over TLS as a tcp:// address is."""
    import ssl

    class Quiet(http.server.ThreadingHTTPServer):
        def handle_error(self, request, client_address) -> None:
            pass

    srv = Quiet(("127.0.0.1", 0), http.server.SimpleHTTPRequestHandler)
    ctx = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    ctx.load_cert_chain(_TLS / "tls-test-cert.pem", _TLS / "tls-test-key.pem")
    srv.socket = ctx.wrap_socket(srv.socket, server_side=True)
    t = threading.Thread(target=srv.serve_forever, daemon=True)
    t.start()
    address = f"tls://127.0.0.1:{srv.server_address[1]}"
    try:
        out = tmp_path / "b"
        args = ["--runs", "1", "--scheduler", address, "--scheduler-timeout", "2"]
        run = nhms("benchmark", "--out", str(out), *args, timeout=60)
    finally:
        srv.shutdown()
        srv.server_close()
        t.join(5)
    run.assert_user_error("nhms benchmark: error: scheduler", address, "sent nothing within 2 s")
    assert not out.exists()


def test_a_tls_scheduler_passes_the_probe(tls_config: dict[str, str]) -> None:
    """A real Dask scheduler over TLS answers the probe at once, and the client connects."""
    import dask
    from distributed import LocalCluster
    from distributed.security import Security

    from nhms_env.experiments.montecarlo._scheduler import connect_client

    cert, key = str(_TLS / "tls-test-cert.pem"), str(_TLS / "tls-test-key.pem")
    sec = Security(
        tls_ca_file=cert, tls_client_cert=cert, tls_client_key=key, tls_scheduler_cert=cert,
        tls_scheduler_key=key, tls_worker_cert=cert, tls_worker_key=key, require_encryption=True,
    )  # fmt: skip
    with (
        dask.config.set(tls_config),
        LocalCluster(n_workers=1, processes=False, protocol="tls", security=sec) as cluster,
        connect_client(cluster.scheduler_address, 10) as client,
    ):
        assert client.submit(sum, [1, 2]).result() == 3


def test_absurd_size_is_refused_up_front(nhms: NhmsRunner, tmp_path: Path) -> None:
    """--runs 1e12 grew to GBs before failing: now a one-line refusal naming size and limit."""
    out = tmp_path / "b"
    run = nhms("benchmark", "--out", str(out), "--runs", "1000000000000", timeout=60)
    run.assert_user_error("runs=1000000000000", "PiB of results in memory", "the limit is 2 GiB")
    assert list(tmp_path.iterdir()) == []


def test_one_run_benchmark_writes_every_table(nhms: NhmsRunner, tmp_path: Path) -> None:
    """The issue's command raised KeyError: 'detector' after all the work and wrote nothing."""
    out = tmp_path / "bx"
    run = nhms(
        "benchmark", "--out", str(out), "--runs", "1", "--workers", "1", "--quiet",
        "--scenarios", "fault_free,leak_step_0.1",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    arl = pd.read_csv(out / "arl.csv")
    assert len(arl) == 6 and arl["arl_s"].isna().all()
    assert (arl["method"] == "fewer than 2 fault-free runs").all()
    assert len(pd.read_csv(out / "summary.csv")) == 12
    assert {"roc.png", "delay_vs_far.png", "arl.png", "runs.parquet"} <= {
        p.name for p in out.iterdir()
    }


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--scenarios", "fault_free,leak_step_0.1,fault_free"], "'fault_free' is listed twice"),
        (["--detectors", "cusum,ewma,cusum"], "'cusum' is listed twice"),
        (["--seed", "-1"], "seed must be a non-negative integer"),
        (["--detectors", "nosuchmodule:Det"], "PYTHONPATH"),
    ],
)
def test_bad_lists_and_seeds(
    nhms: NhmsRunner, tmp_path: Path, args: list[str], needle: str
) -> None:
    out = tmp_path / "b"
    nhms("benchmark", "--out", str(out), "--runs", "2", *args).assert_user_error(needle)
    assert not out.exists()


def test_resume_without_checkpoint(nhms: NhmsRunner, tmp_path: Path) -> None:
    out = tmp_path / "b"
    run = nhms("benchmark", "--out", str(out), "--runs", "2", "--resume")
    run.assert_user_error("nothing to resume")
    assert list(tmp_path.iterdir()) == []


def test_plant_uncertainty_and_offset_from_the_command_line(
    nhms: NhmsRunner, tmp_path: Path
) -> None:
    """Issue 12's command: each run's drawn plant in plants.csv, the setting in the summary."""
    from nhms_env.experiments.scenarios import plant_parameters

    out = tmp_path / "b"
    run = nhms(
        "benchmark", "--out", str(out), "--runs", "3", "--workers", "1", "--quiet",
        "--scenarios", "fault_free", "--detectors", "cusum",
        "--plant-uncertainty", "cL=0.1,flow_gain=0.05", "--plant-offset", "beta=0.1",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    plants = pd.read_csv(out / "plants.csv")
    assert list(plants.columns[:5]) == ["scenario", "run", "beta", "cL", "flow_gain"]
    assert plants["run"].tolist() == [0, 1, 2] and plants["cL"].nunique() == 3
    assert np.allclose(plants["beta"], 1.1 * plant_parameters().beta, rtol=1e-12, atol=0)
    pd.testing.assert_frame_equal(plants, pd.read_parquet(out / "plants.parquet"))
    for text in (run.stdout, (out / "summary.txt").read_text(), (out / "README.md").read_text()):
        assert "relative sd cL=0.1, flow_gain=0.05" in text and "offset beta=+0.1" in text
        assert "valid on" in text and "excess kurtosis" in text


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (
            ["--plant-uncertainty", "cL=abc"],
            "--plant-uncertainty: plant_uncertainty: cL='abc' is not a number",
        ),
        (["--plant-uncertainty", "nope=0.1"], "unknown name(s) ['nope']"),
        (["--plant-uncertainty", "cL=-0.1"], "relative standard deviation"),
        (["--plant-uncertainty", " "], "--plant-uncertainty: give NAME=VALUE pairs"),
        (["--plant-offset", "cL=-2"], "--plant-offset: plant offset['cL'] must be in (-1, 10]"),
        (["--plant-offset", "cL"], "--plant-offset"),
    ],
)
def test_bad_plant_uncertainty(
    nhms: NhmsRunner, tmp_path: Path, args: list[str], needle: str
) -> None:
    out = tmp_path / "b"
    nhms("benchmark", "--out", str(out), "--runs", "2", *args).assert_user_error(needle)
    assert not out.exists()


def test_closed_stdout_is_not_an_error(tmp_path: Path) -> None:
    """A reader that closes stdout (``nhms benchmark ... | head -1``) made the command exit 2
    after its results were complete; now the results are kept and the status is 0."""
    out = tmp_path / "b"
    cmd = [str(NHMS), "benchmark", "--out", str(out), "--runs", "2", "--workers", "1"]
    cmd += ["--quiet", "--scenarios", "fault_free", "--detectors", "cusum"]
    p = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=dict(os.environ, MPLBACKEND="Agg")
    )
    assert p.stdout is not None
    p.stdout.close()
    _, err = p.communicate(timeout=300)
    assert p.returncode == 0, err
    assert err == b""
    assert (out / "summary.csv").is_file() and (out / "plants.csv").is_file()


def test_valve_gives_a_valid_operating_point(nhms: NhmsRunner, tmp_path: Path) -> None:
    out = tmp_path / "b"
    run = nhms(
        "benchmark", "--out", str(out), "--runs", "2", "--workers", "1", "--quiet",
        "--scenarios", "leak_step_0.1", "--detectors", "cusum,glr_cusum", "--valve", "2e-4",
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "valve 0.0002 m" in run.stdout and "valid on 100 % of the samples" in run.stdout
    assert "does not hold" not in run.stdout
    summary = pd.read_csv(out / "summary.csv").set_index(["scenario", "detector"])
    # a 0.1 leak is a many-sigma step where the residual is valid
    assert summary.loc[("leak_step_0.1", "glr_cusum"), "p_detect"] == 1.0


def test_in_control_from_choices(nhms: NhmsRunner, tmp_path: Path) -> None:
    out = tmp_path / "b"
    run = nhms("benchmark", "--out", str(out), "--runs", "2", "--in-control-from", "rig")
    run.assert_user_error("--in-control-from", "invalid choice: 'rig'")
    assert not out.exists()
