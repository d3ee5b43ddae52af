"""One-line TactbenchErrors for every bad dataset file a user can pass."""

from __future__ import annotations

import h5py
import numpy as np
import pytest

from tactbench.dataset import DatasetWriter, open_dataset
from tactbench.errors import TactbenchError


@pytest.fixture
def dataset_path(tmp_path, make_record, make_settings):
    path = tmp_path / "d.h5"
    with DatasetWriter(path, make_settings()) as w:
        for oid in ("a", "b", "c", "d", "e", "f"):
            w.write(make_record(oid, k=3))
    return path


def _error(path) -> str:
    with pytest.raises(TactbenchError) as info:
        open_dataset(path)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


def test_missing_file(tmp_path):
    msg = _error(tmp_path / "nope.h5")
    assert "nope.h5 not found" in msg and "tactbench generate --out" in msg


def test_random_bytes(tmp_path):
    path = tmp_path / "junk.h5"
    path.write_bytes(np.random.default_rng(0).bytes(4096))
    msg = _error(path)
    assert "is not a readable HDF5 file (not an HDF5 file" in msg


def test_truncated_dataset(dataset_path):
    data = dataset_path.read_bytes()
    dataset_path.write_bytes(data[: len(data) // 3])
    msg = _error(dataset_path)
    assert "is not a readable HDF5 file (corrupt or truncated" in msg


def test_folder(tmp_path):
    assert "is a folder, not a dataset file" in _error(tmp_path)


def test_other_hdf5_formats(tmp_path):
    plain = tmp_path / "plain.h5"
    with h5py.File(plain, "w") as f:
        f["x"] = np.arange(3)
    assert "is an HDF5 file but not a tactbench dataset (no 'format' attribute)" in _error(plain)
    other = tmp_path / "other.h5"
    with h5py.File(other, "w") as f:
        f.attrs["format"] = "something-else"
    assert "of format 'something-else', not a tactbench dataset" in _error(other)
    # the writer refuses to resume into a foreign file too
    with pytest.raises(TactbenchError, match="not a tactbench dataset.*use a new --out"):
        DatasetWriter(other, {"sensor": {}})


def test_newer_schema(dataset_path):
    with h5py.File(dataset_path, "r+") as f:
        f.attrs["schema_version"] = np.int64(3)
    msg = _error(dataset_path)
    assert msg == (f"{dataset_path} uses dataset schema v3 but this tactbench reads up to v2; "
                   f"upgrade tactbench")
    with h5py.File(dataset_path, "r+") as f:
        del f.attrs["schema_version"]
    assert "has no valid schema_version attribute" in _error(dataset_path)


def test_unknown_object_and_too_many_touches(dataset_path):
    with open_dataset(dataset_path) as ds:
        with pytest.raises(TactbenchError) as info:
            ds.read("zzz")
        msg = str(info.value)
        assert "object 'zzz' is not in" in msg and "it has 6 objects: a, b, c, d, e, ..." in msg
        with pytest.raises(TactbenchError, match="has only 3 touches stored but 4 were asked"):
            ds.read("a", touches=4)
        with pytest.raises(TactbenchError, match="touches must be >= 0"):
            ds.read("a", touches=-1)


def test_damaged_object_group(dataset_path):
    with h5py.File(dataset_path, "r+") as f:
        del f["objects/b/touches/rgb"]
    with open_dataset(dataset_path) as ds:
        assert ds.read("a").n_touches == 3
        with pytest.raises(TactbenchError, match="cannot read object 'b' .*damaged"):
            ds.read("b")
        with pytest.raises(TactbenchError, match="cannot read object 'b'"):
            ds.summary()


def test_writer_on_unwritable_location(tmp_path, make_settings):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(TactbenchError, match="cannot create .*pick a writable --out"):
        DatasetWriter(blocker / "d.h5", make_settings())
