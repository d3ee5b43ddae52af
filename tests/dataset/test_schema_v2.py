"""Schema v2: the no-contact frame is stored, digested and validated; v1 files stay readable."""

from __future__ import annotations

from dataclasses import replace

import h5py
import numpy as np
import pytest

from tactbench.dataset import DatasetWriter, open_dataset
from tactbench.dataset.digest import object_digest
from tactbench.errors import TactbenchError


def _write(path, records, attrs):
    with DatasetWriter(path, attrs) as w:
        for rec in records:
            w.write(rec)
    return path


def test_no_contact_frame_round_trip(tmp_path, make_record, make_settings):
    rec = make_record("a", k=3)
    path = _write(tmp_path / "d.h5", [rec], make_settings())
    with open_dataset(path) as ds:
        assert ds.schema_version == 2
        got = ds.read("a")
        head = ds.read("a", 1)
    assert np.array_equal(got.touches.no_contact, rec.touches.no_contact)
    assert got.touches.no_contact.dtype == np.uint8
    assert np.array_equal(head.touches.no_contact, rec.touches.no_contact)  # head keeps it
    assert np.array_equal(rec.touches.head(2).no_contact, rec.touches.no_contact)


def test_a_version_1_file_reads_without_frame(tmp_path, make_record, make_settings):
    path = _write(tmp_path / "d.h5", [make_record("a", k=2)], make_settings())
    with h5py.File(path, "r+") as f:  # what the previous tactbench wrote
        del f["objects/a/no_contact"]
        f.attrs["schema_version"] = np.int64(1)
    with open_dataset(path) as ds:
        assert ds.schema_version == 1
        rec = ds.read("a")
    assert rec.touches.no_contact is None and len(rec.touches) == 2
    with pytest.raises(TactbenchError, match="schema v1, this tactbench writes v2"):
        DatasetWriter(path, make_settings())  # never resumed into: a new --out


def test_the_frame_is_part_of_the_digest(make_record):
    rec = make_record("a", k=2)
    frame = rec.touches.no_contact.copy()
    frame[0, 0, 0] ^= 1
    other = replace(rec, touches=replace(rec.touches, no_contact=frame))
    none = replace(rec, touches=replace(rec.touches, no_contact=None))
    assert len({object_digest(rec), object_digest(other), object_digest(none)}) == 3


def test_a_wrong_frame_is_refused(make_record):
    t = make_record("a", k=2).touches
    with pytest.raises(ValueError, match="no_contact"):
        replace(t, no_contact=t.no_contact[:-1])
    with pytest.raises(ValueError, match="no_contact must be uint8"):
        replace(t, no_contact=t.no_contact.astype(np.float32))
