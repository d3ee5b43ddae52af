"""`tactbench eval --executor ray`: the same metrics and meshes as one local job."""

from __future__ import annotations

from pathlib import Path

import pytest

from tactbench.cli import main
from tactbench.eval.regress import load_results

pytest.importorskip("ray")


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
