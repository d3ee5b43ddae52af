"""`tactbench eval --executor ray`: the same metrics and meshes as one local job."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from tactbench.cli import main
from tactbench.eval.regress import load_results


def test_a_lost_job_is_a_failed_result_counted_in_the_tables(tiny_dataset: Path, tmp_path: Path):
    from tactbench.eval.metrics import MetricConfig
    from tactbench.eval.runner import Job, lost_result

    job = Job(str(tiny_dataset), "box_000", "hull", "cpu-fast", 4, 0, "oracle", MetricConfig(),
              str(tmp_path))
    res = lost_result(job, "its Ray worker died twice (WorkerCrashedError)")
    assert res["status"] == "failed" and res["metrics"] is None
    assert res["failure"] == "task lost: its Ray worker died twice (WorkerCrashedError)"
    assert res["category"] == "box" and res["object_id"] == "box_000" and res["mesh"] is None


@pytest.mark.skipif(importlib.util.find_spec("ray") is None, reason="needs ray")
def test_eval_on_ray_gives_the_metrics_of_one_job(local_ray, tiny_dataset: Path, tmp_path: Path):
    def run(out: Path, *extra: str) -> dict:
        argv = ["eval", "--data", str(tiny_dataset), "--method", "hull,poisson", "--touches",
                "4", "--out", str(out), "--quiet", "--no-figure", *extra]
        assert main(argv) == 0
        return {k: r["metrics"] for k, r in load_results(out, "4", "cpu-fast").items()}

    one = run(tmp_path / "one")
    on_ray = run(tmp_path / "ray", "--executor", "ray", "--jobs", "2")
    assert len(one) == 6 and one == on_ray
    assert (tmp_path / "ray" / "hull" / "t4" / "box_000.ply").read_bytes() == \
        (tmp_path / "one" / "hull" / "t4" / "box_000.ply").read_bytes()
