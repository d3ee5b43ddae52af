"""Reading finished results back for the benchmark scripts (tactbench.eval.report)."""

from __future__ import annotations

import json

from tactbench.eval.report import finished_emd
from tactbench.eval.result_files import DIGEST_KEY, content_digest


def test_finished_emd_reads_ok_results_only(tmp_path):
    col = tmp_path / "touchanything" / "t20"
    col.mkdir(parents=True)
    ok = {"object_id": "mug-0000", "category": "mug", "status": "ok", "metrics": {"emd": 0.031}}
    failed = {"object_id": "jar-0000", "category": "jar", "status": "failed",
              "metrics": {"emd": None}}
    for name, res in (("mug-0000", ok), ("jar-0000", failed)):
        (col / f"{name}.json").write_text(json.dumps({**res, DIGEST_KEY: content_digest(res)}))
    (col / "bowl-0000.json").write_text('{"object_id": "bowl-0000", "sta')  # cut off
    (tmp_path / "touchanything" / "t40").mkdir()
    assert finished_emd(tmp_path, "touchanything", "20") == {"mug-0000": ("mug", 0.031)}
    assert finished_emd(tmp_path, "touchanything", "40") == {}
    assert finished_emd(tmp_path, "hull", "20") == {}
