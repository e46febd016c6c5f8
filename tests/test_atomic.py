import os
import stat

import pytest

from ordirl_batch import atomic


def test_atomic_write_replaces_whole_file_with_ordinary_permissions(tmp_path):
    path = tmp_path / "a.json"
    path.write_text("old")
    atomic.write_json(path, {"x": 1})
    assert path.read_text() == '{\n  "x": 1\n}\n'
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(path.stat().st_mode) == 0o666 & ~mask
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]  # no temp file left


def test_failed_write_keeps_the_old_file_and_leaves_no_temp(tmp_path):
    path = tmp_path / "a.txt"
    path.write_text("old")

    def boom(tmp):
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")

    with pytest.raises(RuntimeError):
        atomic.write_with(path, boom)
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_atomic_dir_swaps_a_whole_folder_or_nothing(tmp_path):
    target = tmp_path / "model"
    with atomic.atomic_dir(target) as d:
        (d / "f").write_text("1")
    assert (target / "f").read_text() == "1"
    with pytest.raises(RuntimeError), atomic.atomic_dir(target) as d:
        (d / "f").write_text("2")
        raise RuntimeError("crash")
    assert (target / "f").read_text() == "1"
    with atomic.atomic_dir(target) as d:
        (d / "g").write_text("3")
    assert sorted(p.name for p in target.iterdir()) == ["g"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model"]


def test_atomic_dir_without_replace_never_replaces_an_existing_folder(tmp_path):
    target = tmp_path / "iter_001"
    with pytest.raises(FileExistsError), atomic.atomic_dir(target, replace=False) as d:
        (d / "mine").write_text("new")
        target.mkdir()  # appears while we write: another process's batch
        (target / "theirs").write_text("old")
    assert [p.name for p in target.iterdir()] == ["theirs"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["iter_001"]  # temp folder removed
