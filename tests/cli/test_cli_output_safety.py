"""--out and --force through the real ``nhms`` entry point: never lose a user's data."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from tests.conftest import NhmsRunner, Snapshot


@pytest.fixture(scope="module")
def simulated(nhms: NhmsRunner, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One ``nhms simulate --duration 1`` result, written once: the tests that need previous
    nhms results to start from copy it (its manifest names files and hashes, not places)."""
    out = tmp_path_factory.mktemp("sim") / "s"
    r = nhms("simulate", "--out", str(out), "--duration", "1", "--quiet")
    assert r.returncode == 0, r.stderr
    return out


def _results_at(simulated: Path, out: Path) -> Path:
    """nhms's results (``simulated``'s copy) at ``out``, as a previous run would leave them."""
    shutil.copytree(simulated, out)
    return out


def test_force_on_empty_out_keeps_the_users_files(
    tmp_path: Path, nhms: NhmsRunner, snapshot: Snapshot
) -> None:
    w = tmp_path / "w"
    w.mkdir()
    (w / "data.txt").write_text("keep\n")
    before = snapshot(tmp_path)
    for out in ("", ".", "..", "~"):
        r = nhms("simulate", "--out", out, "--force", "--duration", "1", "--quiet", cwd=w)
        r.assert_user_error("--out")
    assert snapshot(tmp_path) == before


def test_force_never_deletes_the_input(
    tmp_path: Path, nhms: NhmsRunner, snapshot: Snapshot, simulated: Path
) -> None:
    d = _results_at(simulated, tmp_path / "d")
    before = snapshot(tmp_path)
    for cmd in ("validate", "detect"):
        r = nhms(cmd, str(d / "recording.csv"), "--out", str(d), "--force", "--quiet")
        r.assert_user_error("holds the input")
        r = nhms(cmd, str(d / "recording.csv"), "--out", str(tmp_path), "--force", "--quiet")
        r.assert_user_error("--out")
    assert snapshot(tmp_path) == before


def test_force_refuses_foreign_directories_and_links(
    tmp_path: Path, nhms: NhmsRunner, snapshot: Snapshot
) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("years of work")
    link = tmp_path / "link"
    link.symlink_to(mine)
    before = snapshot(tmp_path)
    for out in (mine, link):
        r = nhms("simulate", "--out", str(out), "--force", "--duration", "1", "--quiet")
        r.assert_user_error("--out")
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("change", ["added", "edited"])
def test_force_replaces_only_unchanged_nhms_results(
    tmp_path: Path,
    nhms: NhmsRunner,
    snapshot: Snapshot,
    simulated: Path,
    change: str,
) -> None:
    out = _results_at(simulated, tmp_path / "s")
    first = (out / "recording.csv").read_bytes()
    r = nhms("simulate", "--out", str(out), "--duration", "1", "--seed", "3", "--force", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (out / "recording.csv").read_bytes() != first
    if change == "added":
        (out / "notes.txt").write_text("mine")
    else:
        with (out / "recording.csv").open("a") as f:
            f.write("# my annotation\n")
    before = snapshot(tmp_path)
    r = nhms("simulate", "--out", str(out), "--duration", "1", "--force", "--quiet")
    r.assert_user_error("did not write")
    assert snapshot(tmp_path) == before


def test_a_command_that_fails_after_computing_leaves_out_as_it_was(tmp_path: Path) -> None:
    import subprocess
    import sys

    exe = Path(sys.executable).with_name("nhms")
    out = tmp_path / "s"
    with open("/dev/full", "w") as full:
        r = subprocess.run(
            [str(exe), "simulate", "--out", str(out), "--duration", "1", "--quiet"],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=300,
            check=False,
        )
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert list(tmp_path.iterdir()) == []


def _without_root_override() -> None:
    """preexec_fn: empty the capability bounding set, so that the exec'd nhms (uid 0 in CI)
    gets no capability, CAP_DAC_OVERRIDE included: file permissions apply to it as to any
    user. Needs nothing beyond libc's prctl (PR_CAPBSET_DROP); a no-op for a plain user."""
    import ctypes

    if os.geteuid() != 0:
        return
    prctl = ctypes.CDLL(None, use_errno=True).prctl
    for cap in range(64):
        if prctl(24, cap, 0, 0, 0) != 0:  # EINVAL past the last capability
            break


def _everything(root: Path) -> dict[str, bytes | None]:
    return {
        p.relative_to(root).as_posix(): (p.read_bytes() if p.is_file() else None)
        for p in sorted(root.rglob("*"))
    }


def _unprivileged(*args: str) -> subprocess.CompletedProcess[str]:
    exe = Path(sys.executable).with_name("nhms")  # as the conftest's nhms fixture runs it
    command = [str(exe)] if exe.exists() else [sys.executable, "-m", "nhms_env.cli"]
    return subprocess.run(
        [*command, *args], capture_output=True, text=True, timeout=300,
        env=dict(os.environ, MPLBACKEND="Agg"), preexec_fn=_without_root_override, check=False,
    )  # fmt: skip


@pytest.mark.skipif(sys.platform != "linux", reason="capabilities and prctl are Linux's")
def test_force_is_all_or_nothing_without_roots_permission_override(
    tmp_path: Path, simulated: Path
) -> None:
    out = _results_at(simulated, tmp_path / "s")
    out.chmod(0o555)  # the user's own results, made read-only
    try:
        probe = subprocess.run(
            [sys.executable, "-c", f"open({str(out / 'probe')!r}, 'w')"],
            capture_output=True, preexec_fn=_without_root_override, check=False,
        )  # fmt: skip
        assert probe.returncode != 0, "the capabilities were not dropped"
        before = _everything(tmp_path)
        args = ("simulate", "--out", str(out), "--duration", "1", "--seed", "3", "--force")
        r = _unprivileged(*args, "--quiet")
        lines = r.stderr.strip().splitlines()
        assert r.returncode == 2 and len(lines) == 1, r.stderr
        assert "--out" in lines[0] and "not writable" in lines[0], r.stderr
        assert _everything(tmp_path) == before  # nothing placed, nothing hidden left over
    finally:
        out.chmod(0o755)
    r = _unprivileged(*args, "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s"]
    assert _everything(tmp_path) != before


@pytest.mark.parametrize("size", [240, 255, 256])
def test_long_out_names_work_or_are_refused_before_any_work(
    tmp_path: Path, nhms: NhmsRunner, size: int
) -> None:
    out = tmp_path / ("r" * size)
    r = nhms("simulate", "--out", str(out), "--duration", "0.2", "--quiet")
    if size <= 255:  # the file system's NAME_MAX: the temporary name is cut to fit
        assert r.returncode == 0, r.stderr
        assert (out / "recording.csv").is_file()
        r = nhms("simulate", "--out", str(out), "--duration", "0.2", "--force", "--quiet")
        assert r.returncode == 0, r.stderr
        assert [p.name for p in tmp_path.iterdir()] == [out.name]
    else:
        r.assert_user_error("--out", "256-byte name", "allows 255")
        assert list(tmp_path.iterdir()) == []
