"""Output directories: checked before work, never half-written, replaced only with force."""

from __future__ import annotations

import pytest

from nhms_env.experiments import OutputExistsError, check_output_dir, output_dir


def test_existing_results_need_force(tmp_path) -> None:
    out = tmp_path / "res"
    out.mkdir()
    (out / "old.txt").write_text("old")
    with pytest.raises(OutputExistsError, match="--force"):
        check_output_dir(out)
    with output_dir(out, force=True) as tmp:
        (tmp / "new.txt").write_text("new")
    assert sorted(p.name for p in out.iterdir()) == ["new.txt"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["res"]


def test_failure_leaves_nothing(tmp_path) -> None:
    out = tmp_path / "res"
    with pytest.raises(RuntimeError), output_dir(out) as tmp:
        (tmp / "half.txt").write_text("half")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []


def test_empty_dir_is_fine_and_file_is_not(tmp_path) -> None:
    (tmp_path / "empty").mkdir()
    check_output_dir(tmp_path / "empty")
    (tmp_path / "f").write_text("x")
    with pytest.raises(ValueError, match="not a directory"):
        check_output_dir(tmp_path / "f", force=True)
    with pytest.raises(ValueError, match="parent"):
        check_output_dir(tmp_path / "no" / "such")
