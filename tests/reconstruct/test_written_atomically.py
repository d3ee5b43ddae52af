"""reconstruct.files.written_atomically: the whole file or the old one, never half."""

import numpy as np
import pytest

from reconstruct.files import written_atomically


def test_the_file_appears_whole_and_no_temporary_is_left(tmp_path):
    path = tmp_path / "new" / "folder" / "a.npz"
    with written_atomically(path, ".npz") as tmp:
        assert tmp.parent == path.parent and tmp.name.endswith(".npz") and tmp != path
        np.savez(tmp, x=np.arange(5))
        assert not path.exists()
    with np.load(path) as z:
        np.testing.assert_array_equal(z["x"], np.arange(5))
    assert [p.name for p in path.parent.iterdir()] == ["a.npz"]


def test_a_failed_write_keeps_the_old_file_and_removes_the_temporary(tmp_path):
    path = tmp_path / "m.json"
    path.write_text("old")
    with pytest.raises(RuntimeError), written_atomically(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError("disk full")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]
