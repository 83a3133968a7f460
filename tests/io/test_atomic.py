import os
import stat

import pytest

from specdepth.io import atomic_write, write_color


def test_replaces_the_target_and_leaves_no_temporary_file(tmp_path):
    target = tmp_path / "depth.png"
    target.write_bytes(b"old")
    with atomic_write(target) as tmp:
        assert tmp.parent == tmp_path
        assert tmp.name.startswith(".depth.png.tmp-") and tmp.suffix == ".png"
        assert target.read_bytes() == b"old"  # untouched until the block succeeds
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["depth.png"]


def test_exception_removes_the_temporary_file_and_keeps_the_old_one(tmp_path):
    target = tmp_path / "cloud.ply"
    with pytest.raises(RuntimeError, match="boom"):
        with atomic_write(target) as tmp:
            tmp.write_bytes(b"partial")
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []

    target.write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt):
        with atomic_write(target) as tmp:
            tmp.write_bytes(b"partial")
            raise KeyboardInterrupt
    assert target.read_bytes() == b"old"
    assert [p.name for p in tmp_path.iterdir()] == ["cloud.ply"]


def test_final_file_gets_ordinary_permissions(tmp_path):
    umask = os.umask(0o022)
    os.umask(umask)
    with atomic_write(tmp_path / "a.txt") as tmp:
        tmp.write_text("x")
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o666 & ~umask


def test_a_failing_writer_leaves_nothing_behind(tmp_path):
    import numpy as np

    with pytest.raises(Exception):
        write_color(tmp_path / "image.unknownformat", np.zeros((2, 2, 3), np.uint8))
    assert list(tmp_path.iterdir()) == []
