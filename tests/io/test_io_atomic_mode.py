import os
import stat

from rocksight.io.atomic import write_text_atomic


def test_atomic_write_gives_the_umask_mode(tmp_path):
    old = os.umask(0o022)
    try:
        write_text_atomic(tmp_path / "a.txt", "x")
    finally:
        os.umask(old)
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o644
    assert [p.name for p in tmp_path.iterdir()] == ["a.txt"]


def test_temporary_is_a_new_private_file_beside_the_target_and_tempfile_is_not_imported(tmp_path):
    import subprocess
    import sys

    import pytest

    from rocksight.io.atomic import atomic_path

    (tmp_path / "keep.txt").write_text("old")
    with pytest.raises(RuntimeError), atomic_path(tmp_path / "keep.txt") as tmp:
        assert tmp.parent == tmp_path and tmp.name.startswith(".keep.txt.") and tmp.name.endswith(".tmp.txt")
        assert stat.S_IMODE(tmp.stat().st_mode) == 0o600 and tmp.stat().st_size == 0
        raise RuntimeError("fail")
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"] and (tmp_path / "keep.txt").read_text() == "old"
    with atomic_path(tmp_path / "a.txt") as first, atomic_path(tmp_path / "a.txt") as second:
        assert first != second  # two writers never share a temporary
        first.write_text("1")
        second.write_text("2")
    assert (tmp_path / "a.txt").read_text() == "1"  # the outer one renamed last
    code = "import sys, rocksight.pipeline, rocksight.io.ply, rocksight.cli.direct; print('tempfile' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip() == "False"
