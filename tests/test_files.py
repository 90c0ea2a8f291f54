"""write_atomic: the whole new contents or the old ones, never a part, and no temporary file left."""

import os

import pytest

from halfcar_gym.support.files import write_atomic


def test_text_and_bytes_replace_the_file_and_leave_no_temporary(tmp_path):
    path = tmp_path / "cell.json"
    write_atomic(path, "first")
    assert path.read_text() == "first" and os.stat(path).st_mode & 0o077 != 0   # not mkstemp's private 0600
    os.chmod(path, 0o640)
    write_atomic(path, b"\x00second")
    assert path.read_bytes() == b"\x00second" and os.stat(path).st_mode & 0o777 == 0o640
    assert [p.name for p in tmp_path.iterdir()] == ["cell.json"]


def test_a_failed_write_keeps_the_old_contents(tmp_path):
    path = tmp_path / "cell.json"
    write_atomic(path, "old")
    with pytest.raises(TypeError):
        write_atomic(path, 12345)              # neither text nor bytes: fails while writing
    assert path.read_text() == "old" and [p.name for p in tmp_path.iterdir()] == ["cell.json"]
