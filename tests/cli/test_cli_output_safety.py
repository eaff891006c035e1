"""--out and --force through the real ``nhms`` entry point: never lose a user's data."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from tests.conftest import NhmsRunner, Snapshot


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
    tmp_path: Path, nhms: NhmsRunner, snapshot: Snapshot
) -> None:
    d = tmp_path / "d"
    r = nhms("simulate", "--out", str(d), "--duration", "2", "--quiet")
    assert r.returncode == 0, r.stderr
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
    change: str,
) -> None:
    out = tmp_path / "s"
    assert nhms("simulate", "--out", str(out), "--duration", "1", "--quiet").returncode == 0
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
