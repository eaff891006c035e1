"""Lost workers and lost clusters keep what finished; ``resume`` completes the same results."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
import pytest

from nhms_env.experiments.montecarlo import (
    BenchmarkConfig,
    BenchmarkIncompleteError,
    run_benchmark,
    run_chunk,
)
from nhms_env.experiments.montecarlo._checkpoint import checkpoint_path, load, save
from nhms_env.experiments.montecarlo._config import tasks

if TYPE_CHECKING:
    from tests.conftest import NhmsRunner

HERE = Path(__file__).parent
# the plugins, then the tree under test: every process a test starts runs the same nhms code
_PATH = os.pathsep.join([str(HERE), os.environ.get("PYTHONPATH", "")])
TABLES = ("summary", "runs", "roc", "arl")


@pytest.fixture
def plugins(monkeypatch: pytest.MonkeyPatch):
    monkeypatch.syspath_prepend(str(HERE))
    import mc_plugins

    return mc_plugins


def _cfg(runs: int = 6) -> BenchmarkConfig:
    return BenchmarkConfig.from_names(
        runs=runs, chunk_size=1, scenarios="fault_free", detectors="mc_plugins:Gate@2.2"
    )


def _same_tables(a: Path, b: Path) -> None:
    for t in TABLES:
        pd.testing.assert_frame_equal(pd.read_csv(a / f"{t}.csv"), pd.read_csv(b / f"{t}.csv"))


def test_checkpoint_round_trip_and_guards(plugins, tmp_path: Path) -> None:
    cfg = _cfg(3)
    chunks = [run_chunk(t) for t in tasks(cfg)[:2]]
    ckpt = checkpoint_path(tmp_path / "b")
    assert ckpt == tmp_path / "b.checkpoint"
    save(ckpt, cfg, chunks)
    back = load(ckpt, cfg)
    for c, d in zip(chunks, back, strict=True):
        assert (c["scenario"], c["lo"], c["hi"]) == (d["scenario"], d["lo"], d["hi"])
        for k in ("before", "after", "nominal"):
            pd.testing.assert_frame_equal(
                pd.DataFrame(c["det"]["mc_plugins:Gate@2.2"][k]),
                pd.DataFrame(d["det"]["mc_plugins:Gate@2.2"][k]),
            )
    with pytest.raises(ValueError, match="another benchmark configuration"):
        load(ckpt, replace(cfg, seed=1))
    with pytest.raises(ValueError, match="add --resume"):
        run_benchmark(cfg, out=tmp_path / "b", workers=1, progress=False)
    # resuming computes only the missing chunk and equals a run from scratch
    res = run_benchmark(cfg, out=tmp_path / "b", workers=1, progress=False, resume=True)
    assert not ckpt.exists()
    ref = run_benchmark(cfg, out=tmp_path / "ref", workers=1, progress=False)
    _same_tables(tmp_path / "b", tmp_path / "ref")
    assert res.summary() and ref.summary()


def test_foreign_checkpoint_directory_is_left_alone(plugins, tmp_path: Path) -> None:
    ckpt = tmp_path / "b.checkpoint"
    ckpt.mkdir()
    (ckpt / "mine.txt").write_text("keep")
    with pytest.raises(ValueError, match="nothing to resume"):
        run_benchmark(_cfg(2), out=tmp_path / "b", workers=1, progress=False, resume=True)
    assert (ckpt / "mine.txt").read_text() == "keep"


@pytest.mark.slow
def test_dead_worker_process_keeps_finished_chunks(
    plugins, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A worker process killed mid-run (OOM killer, kill -9): finished chunks are kept."""
    monkeypatch.setenv("NHMS_MC_GATE", f"kill:{tmp_path}:2")
    cfg = _cfg(8)
    out = tmp_path / "b"
    with pytest.raises(BenchmarkIncompleteError, match="a worker process died") as info:
        run_benchmark(cfg, out=out, workers=2, progress=False)
    err = info.value
    assert err.total == 8 and 2 <= err.finished < 8
    assert err.checkpoint == tmp_path / "b.checkpoint" and str(err.checkpoint) in str(err)
    assert not out.exists()
    assert len(load(err.checkpoint, cfg)) == err.finished
    (tmp_path / "open").touch()
    run_benchmark(cfg, out=out, workers=1, progress=False, resume=True)
    run_benchmark(cfg, out=tmp_path / "ref", workers=1, progress=False)
    _same_tables(out, tmp_path / "ref")
    assert not err.checkpoint.exists()


_CLUSTER = """
import sys, time
from distributed import LocalCluster

cluster = LocalCluster(n_workers=1, threads_per_worker=1, processes=False, protocol="tcp",
                       scheduler_kwargs={"host": "127.0.0.1"}, dashboard_address=None)
print(cluster.scheduler_address, flush=True)
time.sleep(3600)
"""


def _start_cluster(env: dict[str, str]) -> tuple[subprocess.Popen[str], str]:
    p = subprocess.Popen(
        [sys.executable, "-c", _CLUSTER], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
        text=True, env=env,
    )  # fmt: skip
    assert p.stdout is not None
    address = p.stdout.readline().strip()
    assert address.startswith("tcp://127.0.0.1:"), address
    return p, address


@pytest.mark.slow
def test_killed_scheduler_keeps_finished_chunks_and_resumes(
    nhms: NhmsRunner, plugins, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The scheduler killed mid-run ended in a FutureCancelledError traceback, all work lost."""
    env = dict(os.environ, PYTHONPATH=_PATH, NHMS_MC_GATE=f"block:{tmp_path}:3")
    monkeypatch.setenv("PYTHONPATH", _PATH)
    out = tmp_path / "b"
    args = ["benchmark", "--out", str(out), "--runs", "6", "--chunk-size", "1", "--quiet"]
    args += ["--scenarios", "fault_free", "--detectors", "mc_plugins:Gate@2.2"]
    clusters = []
    try:
        cluster, address = _start_cluster(env)
        clusters.append(cluster)
        run = subprocess.Popen(
            [sys.executable, "-m", "nhms_env.cli", *args, "--scheduler", address],
            stderr=subprocess.PIPE, text=True, env=dict(env, MPLBACKEND="Agg"),
        )  # fmt: skip
        deadline = time.monotonic() + 120
        while not (tmp_path / "reached").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert (tmp_path / "reached").exists(), "the gate was never reached"
        time.sleep(2.0)  # the three finished results reach the client
        cluster.kill()
        cluster.wait()
        _, err = run.communicate(timeout=120)
        lines = err.strip().splitlines()
        assert run.returncode == 2 and len(lines) == 1 and "Traceback" not in err, err
        assert "the Dask cluster was lost" in lines[0]
        assert "of 6 chunks" in lines[0] and "--resume" in lines[0]
        assert not out.exists()
        (tmp_path / "open").touch()
        cluster, address = _start_cluster(env)
        clusters.append(cluster)
        resumed = nhms(*args, "--scheduler", address, "--resume", timeout=300)
        assert resumed.returncode == 0, resumed.stderr
    finally:
        for c in clusters:
            c.kill()
            c.wait()
    assert not (tmp_path / "b.checkpoint").exists()
    # the reference, from scratch in this process (the gate is not set here): the CLI's
    # arguments above are _cfg(6), as the other resume tests' references
    monkeypatch.delenv("NHMS_MC_GATE", raising=False)
    run_benchmark(_cfg(6), out=tmp_path / "ref", workers=1, progress=False)
    _same_tables(out, tmp_path / "ref")


@pytest.mark.slow
def test_cluster_lost_during_the_calibration_is_one_line(tmp_path: Path) -> None:
    """A scheduler killed while --arl0 calibrated on it ended in a traceback (exit 1)."""
    env = dict(os.environ, PYTHONPATH=_PATH, NHMS_MC_GATE=f"block:{tmp_path}:3")
    out = tmp_path / "b"
    args = ["benchmark", "--out", str(out), "--runs", "2", "--quiet", "--arl0", "0.05"]
    args += ["--arl0-samples", "2e5", "--scenarios", "fault_free"]
    args += ["--detectors", "mc_plugins:Gate@2.2"]
    cluster, address = _start_cluster(env)
    try:
        run = subprocess.Popen(
            [sys.executable, "-m", "nhms_env.cli", *args, "--scheduler", address],
            stderr=subprocess.PIPE, text=True, env=dict(env, MPLBACKEND="Agg"),
        )  # fmt: skip
        deadline = time.monotonic() + 120
        while not (tmp_path / "reached").exists() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert (tmp_path / "reached").exists(), "the gate was never reached"
        cluster.kill()
        cluster.wait()
        _, err = run.communicate(timeout=120)
    finally:
        cluster.kill()
        cluster.wait()
    lines = err.strip().splitlines()
    assert run.returncode == 2 and len(lines) == 1 and "Traceback" not in err, err
    assert "the Dask cluster was lost" in lines[0] and "calibrating" in lines[0], lines[0]
    assert not out.exists()


# --- the checkpoint outlives every failure before the results are in place ----------------

_INJECT = """
import os, signal, sys
sys.path.insert(0, {here!r})
from nhms_env.experiments.montecarlo import _result

step, out = {step!r}, {out!r}
calls = []

def hit():
    os.kill(os.getpid(), signal.SIGINT)
    for _ in range(100000):
        pass

if step in ("staging", "occupied"):
    original_write = _result.BenchmarkResult.write
    def write(self, d):
        if step == "occupied":  # --out appears while the results are staged
            os.mkdir(out)
            open(os.path.join(out, "mine.txt"), "w").write("keep")
        else:
            hit()
        original_write(self, d)
    _result.BenchmarkResult.write = write
elif step == "commit":
    original_rename = os.rename
    def rename(a, b, **kw):
        if os.fspath(b) == out:
            hit()
        return original_rename(a, b, **kw)
    os.rename = rename
elif step == "removal":
    original_unlink = os.unlink
    def unlink(p, **kw):
        if str(p).endswith(".npz"):
            calls.append(p)
            if len(calls) == 2:
                hit()
        return original_unlink(p, **kw)
    os.unlink = unlink
sys.argv = ["nhms", *sys.argv[1:]]
from _nhms_launcher import run
run()
"""

_ARGS = ["--runs", "3", "--chunk-size", "1", "--scenarios", "fault_free"]
_ARGS += ["--detectors", "mc_plugins:Gate@2.2", "--workers", "1", "--quiet"]


def _tree(root: Path) -> dict[str, bytes | None]:
    return {
        p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
    }


def _resume(out: Path, step: str | None = None) -> subprocess.CompletedProcess[str]:
    script = _INJECT.format(here=str(HERE), step=step or "", out=str(out))
    return subprocess.run(
        [sys.executable, "-c", script, "benchmark", "--out", str(out), *_ARGS, "--resume"],
        capture_output=True, text=True, timeout=300,
        env=dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=_PATH),
        check=False,
    )  # fmt: skip


@pytest.fixture
def half_done(plugins, tmp_path: Path) -> tuple[Path, Path, dict[str, bytes | None]]:
    """A checkpoint holding 2 of the 3 chunks of ``_ARGS``, and a reference run."""
    cfg = _cfg(3)
    save(checkpoint_path(tmp_path / "b"), cfg, [run_chunk(t) for t in tasks(cfg)[:2]])
    run_benchmark(cfg, out=tmp_path / "ref", workers=1, progress=False)
    return tmp_path / "b", tmp_path / "ref", _tree(checkpoint_path(tmp_path / "b"))


@pytest.mark.parametrize("step", ["staging", "commit", "removal", "occupied"])
def test_resume_keeps_the_checkpoint_until_the_results_are_in_place(
    half_done: tuple[Path, Path, dict[str, bytes | None]], step: str
) -> None:
    out, ref, ckpt_before = half_done
    ckpt = checkpoint_path(out)
    r = _resume(out, step)
    lines = r.stderr.strip().splitlines()
    assert "Traceback" not in r.stderr and len(lines) == (r.returncode != 0), r.stderr
    if step == "occupied":
        assert r.returncode == 2 and "already holds results" in r.stderr, r.stderr
        assert _tree(out) == {"mine.txt": b"keep"}
        (out / "mine.txt").unlink()
        out.rmdir()
    else:
        assert r.returncode in (0, 130), r.stderr
    leftovers = [p.name for p in out.parent.iterdir() if ".nhms-" in p.name]
    assert leftovers == []
    if out.exists():  # complete results, and the checkpoint gone
        assert not ckpt.exists()
    else:  # an intact checkpoint that a second --resume completes
        assert _tree(ckpt) == ckpt_before
        again = _resume(out)
        assert again.returncode == 0, again.stderr
        assert not ckpt.exists()
    _same_tables(out, ref)


def test_library_resume_keeps_the_checkpoint_until_commit(
    half_done: tuple[Path, Path, dict[str, bytes | None]],
) -> None:
    from nhms_env.experiments._output import staged_outputs

    out, ref, before = half_done
    with staged_outputs() as staged:
        run_benchmark(_cfg(3), out=out, workers=1, progress=False, resume=True)
        assert _tree(checkpoint_path(out)) == before and not out.exists()
        staged.commit()
    assert not checkpoint_path(out).exists()
    _same_tables(out, ref)


def _rewrite_index(ckpt: Path, **changes: Any) -> None:
    """Edit checkpoint.json and its manifest entry, as a careless tool (or nhms) might."""
    import hashlib
    import json

    from nhms_env.experiments._output import MARKER

    index = json.loads((ckpt / "checkpoint.json").read_text())
    index.update(changes)
    data = (json.dumps(index) + "\n").encode()
    (ckpt / "checkpoint.json").write_bytes(data)
    manifest = json.loads((ckpt / MARKER).read_text())
    manifest["files"]["checkpoint.json"] = {
        "size": len(data), "sha256": hashlib.sha256(data).hexdigest()
    }  # fmt: skip
    (ckpt / MARKER).write_text(json.dumps(manifest))


@pytest.mark.parametrize("damage", ["duplicate", "count", "missing", "foreign", "truncated"])
def test_a_damaged_checkpoint_is_refused_before_any_work(
    plugins, tmp_path: Path, damage: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    from nhms_env.experiments.montecarlo import _run

    cfg = _cfg(4)
    ckpt = checkpoint_path(tmp_path / "b")
    save(ckpt, cfg, [run_chunk(t) for t in tasks(cfg)[:2]])
    names = sorted(p.name for p in ckpt.glob("*.npz"))
    if damage == "duplicate":
        _rewrite_index(ckpt, chunks=[names[0], names[0], names[1]], finished_chunks=3)
    elif damage == "count":
        _rewrite_index(ckpt, finished_chunks=3)
    elif damage == "missing":
        (ckpt / names[1]).unlink()
    elif damage == "foreign":
        (ckpt / "notes.txt").write_text("mine")
    else:
        data = (ckpt / names[1]).read_bytes()
        (ckpt / names[1]).write_bytes(data[: len(data) // 2])

    def no_work(*a: Any, **k: Any) -> Any:
        raise AssertionError("a chunk was computed before the checkpoint was checked")

    monkeypatch.setattr(_run, "execute_kept", no_work)
    with pytest.raises(ValueError, match="checkpoint") as info:
        run_benchmark(cfg, out=tmp_path / "b", workers=1, progress=False, resume=True)
    assert str(ckpt) in str(info.value) and "--out" not in str(info.value), info.value
    assert ckpt.exists() and not (tmp_path / "b").exists()


def test_a_long_out_name_keeps_its_checkpoint_beside_it(plugins, tmp_path: Path) -> None:
    cfg = _cfg(2)
    out = tmp_path / ("b" * 250)
    ckpt = checkpoint_path(out)
    assert ckpt.parent == tmp_path and len(ckpt.name) <= 255 and ckpt != checkpoint_path(
        tmp_path / ("b" * 249)
    )  # fmt: skip
    save(ckpt, cfg, [run_chunk(tasks(cfg)[0])])
    run_benchmark(cfg, out=out, workers=1, progress=False, resume=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == [out.name]


def test_an_arl0_checkpoint_for_another_configuration_is_refused_before_calibrating(
    plugins, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from nhms_env.experiments.montecarlo import _run

    given = replace(_cfg(2), arl0_s=60.0)
    ckpt = checkpoint_path(tmp_path / "b")
    save(ckpt, given, [], given)

    def calibrating(*a: Any, **k: Any) -> Any:
        raise AssertionError("calibrating")

    monkeypatch.setattr(_run, "calibrate_detectors", calibrating)
    with pytest.raises(ValueError, match="another benchmark configuration"):
        run_benchmark(replace(given, seed=1), out=tmp_path / "b", workers=1, progress=False,
                      resume=True)  # fmt: skip
    with pytest.raises(AssertionError, match="calibrating"):  # the same one passes the check
        run_benchmark(given, out=tmp_path / "b", workers=1, progress=False, resume=True)


def test_a_chunk_of_another_configuration_is_refused_even_when_empty(tmp_path: Path) -> None:
    """A chunk with no arrays under a name this configuration has no chunk for (index and
    manifest agreeing): a ValueError naming it, not a KeyError."""
    from nhms_env.experiments import _checkpoint as store

    path = tmp_path / "x.checkpoint"
    store.write(path, "fmt", {(9, 0, 1): {}}, fingerprint="fp")
    with pytest.raises(ValueError, match=r"'chunk-9-0-1\.npz' that does not fit"):
        store.read(path, "fmt", "fp", "another", {(0, 0, 1): {"a": (1,)}})
