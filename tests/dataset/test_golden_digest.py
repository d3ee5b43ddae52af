"""Golden digests: the `ci` and `ci-open` sets generated as CI generates them have the committed
reference's data.

benchmarks/reference/ci.json records the content digest (tactbench.dataset.digest) of the first
20 touches of every `ci` and `ci-open` object generated with ``tactbench generate --shapes ci
--touches 40`` (and ``--shapes ci-open``).
On any machine where the data would differ (a library version outside constraints.txt, a CPU
code path that changes a touch), this test fails before `tactbench regress` would.
"""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

from tactbench.dataset import open_dataset
from tactbench.dataset.digest import object_digest
from tactbench.pipeline import GenerateConfig, generate
from tactbench.shapes import resolve_shapes

REFERENCE = Path(__file__).resolve().parents[2] / "benchmarks" / "reference" / "ci.json"


def test_ci_sets_match_the_committed_digests(tmp_path: Path):
    digests = {k: v for k, v in json.loads(REFERENCE.read_text())["digests"].items()
               if "+" not in k}  # "id+policy": touches an active-touch policy chose
    touches = int(json.loads(REFERENCE.read_text())["touches"])
    config = GenerateConfig()
    config = replace(config, contact=replace(config.contact, touches=40))
    out = tmp_path / "ci.h5"
    generate(resolve_shapes("ci") + resolve_shapes("ci-open"), config, out, jobs=2,
             show_progress=False)
    with open_dataset(out) as ds:
        got = {oid: object_digest(ds.read(oid, touches)) for oid in ds.object_ids}
        stored = {oid: ds.stored_digest(oid) for oid in ds.object_ids}
    assert got == digests and len(got) == 10
    assert all(len(d) == 16 for d in stored.values())


def test_one_changed_touch_changes_the_digest(make_record):
    record = make_record("a", k=3)
    before = object_digest(record)
    pose = record.touches.pose.copy()
    pose[0, 0, 3] += 1e-6  # one touch moved by a micrometre
    moved = replace(record, touches=replace(record.touches, pose=pose))
    assert object_digest(moved) != before
    pose[0, 0, 3] = record.touches.pose[0, 0, 3] + 1e-12  # far below what a method could see
    assert object_digest(replace(record, touches=replace(record.touches, pose=pose))) == before
    assert object_digest(record, 1) != before
