"""Output directories: checked before work, never half-written, and --force replaces only
what nhms itself wrote."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import pytest

from nhms_env.experiments import OutputExistsError, check_output_dir, output_dir
from nhms_env.experiments._output import MARKER, write_json


def _write(out: Path, force: bool = False, **files: str) -> None:
    with output_dir(out, force=force) as tmp:
        for name, text in files.items():
            (tmp / name).write_text(text)


def test_existing_results_need_force(tmp_path: Path) -> None:
    out = tmp_path / "res"
    _write(out, old="old")
    with pytest.raises(OutputExistsError, match="--force"):
        check_output_dir(out)
    _write(out, force=True, new="new")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "new"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_marker_lists_every_file_written(tmp_path: Path) -> None:
    out = tmp_path / "res"
    with output_dir(out) as tmp:
        (tmp / "a.txt").write_text("a")
        (tmp / "sub").mkdir()
        (tmp / "sub" / "b.bin").write_bytes(b"\0" * 10)
    data = json.loads((out / MARKER).read_text())
    assert data["format"] == "nhms-output"
    assert set(data["files"]) == {"a.txt", "sub/b.bin"}
    assert data["files"]["sub/b.bin"]["size"] == 10
    # nested results are replaced as a whole with force
    _write(out, force=True, c="c")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "c"]


def test_failure_leaves_nothing(tmp_path: Path) -> None:
    out = tmp_path / "res"
    with pytest.raises(RuntimeError), output_dir(out) as tmp:
        (tmp / "half.txt").write_text("half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_interrupt_leaves_old_results(tmp_path: Path) -> None:
    out = tmp_path / "res"
    _write(out, keep="v1")
    with pytest.raises(KeyboardInterrupt), output_dir(out, force=True) as tmp:
        (tmp / "keep").write_text("v2")
        raise KeyboardInterrupt
    assert (out / "keep").read_text() == "v1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_empty_dir_is_fine_and_file_is_not(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    check_output_dir(tmp_path / "empty")
    (tmp_path / "f").write_text("x")
    with pytest.raises(ValueError, match="not a directory"):
        check_output_dir(tmp_path / "f", force=True)
    with pytest.raises(ValueError, match="parent"):
        check_output_dir(tmp_path / "no" / "such")


def test_force_refuses_a_directory_nhms_did_not_write(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    out.mkdir()
    (out / "data.txt").write_text("keep")
    with pytest.raises(ValueError, match="did not write"):
        check_output_dir(out, force=True)
    with pytest.raises(ValueError, match="did not write"), output_dir(out, force=True) as tmp:
        (tmp / "x").write_text("x")  # pragma: no cover - never reached
    assert (out / "data.txt").read_text() == "keep"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mine"]


@pytest.mark.parametrize("change", ["added", "edited", "subdir", "symlink", "marker_only"])
def test_force_refuses_results_a_user_changed(tmp_path: Path, change: str) -> None:
    out = tmp_path / "res"
    _write(out, r="result")
    outside = tmp_path / "outside.txt"
    outside.write_text("precious")
    if change == "added":
        (out / "notes.txt").write_text("mine")
    elif change == "edited":
        (out / "r").write_text("hand-edited")
    elif change == "subdir":
        (out / "d").mkdir()
    elif change == "symlink":
        (out / "link").symlink_to(outside)
    else:
        (out / "r").unlink()
        (out / "other").write_text("x")
    with pytest.raises(ValueError, match="did not write"):
        check_output_dir(out, force=True)
    assert outside.read_text() == "precious"


def test_unreadable_marker_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "res"
    out.mkdir()
    (out / MARKER).write_text("{not json")
    with pytest.raises(ValueError, match="unreadable or foreign"):
        check_output_dir(out, force=True)
    (out / MARKER).write_text(json.dumps({"format": "nhms-output", "files": {"../x": {}}}))
    with pytest.raises(ValueError, match="unreadable or foreign"):
        check_output_dir(out, force=True)


@pytest.mark.parametrize("force", [False, True])
def test_protected_directories_are_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, force: bool
) -> None:
    work = tmp_path / "w"
    work.mkdir()
    monkeypatch.chdir(work)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    (tmp_path / "home").mkdir()
    for out, what in (
        ("", "empty"),
        ("   ", "empty"),
        (".", "current directory"),
        ("..", "ancestor of the current directory"),
        ("~", "home directory"),
        ("/", "root"),
    ):
        with pytest.raises(ValueError, match=what):
            check_output_dir(out, force=force)


def test_symlink_out_is_refused(tmp_path: Path) -> None:
    target = tmp_path / "target"
    _write(target, r="x")
    link = tmp_path / "link"
    link.symlink_to(target)
    with pytest.raises(ValueError, match="symbolic link"):
        check_output_dir(link, force=True)
    assert (target / "r").read_text() == "x"


def test_directory_holding_an_input_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "d"
    (out / "rec.csv").parent.mkdir(parents=True, exist_ok=True)
    (out / "rec.csv").write_text("time,pressure\n")
    for o in (out, tmp_path):
        with pytest.raises(ValueError, match="holds the input"):
            check_output_dir(o, force=True, inputs=[out / "rec.csv"])


def test_results_follow_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        _write(tmp_path / "res", r="x")
    finally:
        os.umask(old)
    assert (tmp_path / "res").stat().st_mode & 0o777 == 0o755


def test_write_json_non_finite(tmp_path: Path) -> None:
    p = tmp_path / "x.json"
    write_json(p, {"a": float("inf"), "b": [float("-inf"), float("nan")], "c": 1.5})
    assert json.loads(p.read_text()) == {"a": "inf", "b": ["-inf", None], "c": 1.5}


def test_deletion_by_manifest_never_follows_a_swapped_in_link(tmp_path: Path) -> None:
    from nhms_env.experiments._output import _delete

    root = tmp_path / "old"
    with output_dir(root) as tmp:
        (tmp / "sub").mkdir()
        (tmp / "sub" / "f.txt").write_text("same")
        (tmp / "g.txt").write_text("mine")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    (elsewhere / "f.txt").write_text("same")  # same name, size and hash
    import shutil

    shutil.rmtree(root / "sub")
    (root / "sub").symlink_to(elsewhere, target_is_directory=True)
    (root / "g.txt").write_text("edited")  # changed after the check
    with pytest.warns(RuntimeWarning, match="left in place"):
        _delete(root)
    assert (elsewhere / "f.txt").read_text() == "same"
    assert (root / "g.txt").read_text() == "edited"


def test_the_swap_restores_out_when_the_second_rename_fails(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    out = tmp_path / "r"
    _write(out, keep="v1")
    real = os.rename
    calls = {"n": 0}

    def flaky(src: Any, dst: Any) -> Any:
        calls["n"] += 1
        if calls["n"] == 2:  # the move of the new results into place, after the old went aside
            raise OSError("disk gone")
        return real(src, dst)

    monkeypatch.setattr(os, "rename", flaky)
    with pytest.raises(OSError, match="disk gone"):
        _write(out, force=True, keep="v2")
    monkeypatch.setattr(os, "rename", real)
    assert (out / "keep").read_text() == "v1"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r"]
