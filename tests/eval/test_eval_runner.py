"""`tactbench eval` end to end on a tiny simulated dataset: outputs, resume, --jobs, failures."""

from __future__ import annotations

import json
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest
import trimesh

from tactbench.cli import main
from tactbench.eval import registry

FAST = ["--points", "256", "--no-figure", "--quiet"]


def evaluate(data: Path, out: Path, *extra: str) -> int:
    return main(["eval", "--data", str(data), "--out", str(out), "--touches", "8", *extra])


def load(out: Path, method: str, oid: str, touches: str = "8") -> dict:
    return json.loads((out / method / f"t{touches}" / f"{oid}.json").read_text())


@pytest.fixture
def fakes(monkeypatch):
    real = registry.installed

    def installed():
        eps = dict(real())
        for name, cls in (("empty", "EmptyMethod"), ("boom", "BoomMethod"),
                          ("interrupt", "InterruptMethod"), ("spy", "SpyMethod"),
                          ("two-stage", "TwoStageMethod")):
            eps[name] = EntryPoint(name, f"eval_fake_methods:{cls}", registry.GROUP)
        return eps

    monkeypatch.setattr(registry, "installed", installed)


def test_eval_writes_results_tables_and_a_figure(tiny_dataset: Path, tmp_path: Path, capsys):
    out = tmp_path / "res"
    assert evaluate(tiny_dataset, out, "--method", "hull,poisson", "--points", "512") == 0
    captured = capsys.readouterr()
    stdout = captured.out
    assert stdout.startswith("| category | hull | poisson |")
    # each progress line but the last says how long is left
    done = [line for line in captured.err.splitlines() if line.startswith("[")]
    assert len(done) == 6 and all(" left" in line for line in done[:-1])
    assert done[-1].startswith("[6/6]") and " left" not in done[-1]
    assert [line.split(" | ")[0] for line in stdout.splitlines()[2:5]] == ["| box", "| sphere",
                                                                            "| all"]
    for method in ("hull", "poisson"):
        for oid in ("box_000", "sphere_000", "sphere_001"):
            r = load(out, method, oid)
            assert r["status"] == "ok" and r["n_touches"] == 8 and r["touches"] == "8"
            assert r["profile"] == "cpu-fast" and r["method_config"] == r["key"]["method_config"]
            assert 0 < r["metrics"]["emd"] < 0.3 and 0 <= r["metrics"]["fscore"] <= 1
            assert {"python", "numpy", "scipy", "trimesh"} <= set(r["versions"])
            mesh = trimesh.load(out / method / "t8" / r["mesh"], process=False)
            assert len(mesh.faces) == r["n_faces"] > 0
            # the reconstruction is in the world frame: near the object (radius ~0.06 m)
            assert np.abs(mesh.vertices).max() < 0.15
        # the hull of touches of a sphere lies inside it: all vertices within its radius
    hull = trimesh.load(out / "hull" / "t8" / "sphere_000.ply", process=False)
    assert np.linalg.norm(hull.vertices, axis=1).max() <= 0.2 * 0.5 / np.sqrt(3) * 1.0001
    for stem in ("table1_t8_emd", "table1_t8_fscore", "table1_t8_chamfer_l2"):
        for ext in (".md", ".csv", ".tex"):
            assert (out / "tables" / f"{stem}{ext}").stat().st_size > 50
    png = out / "figures" / "t8.png"
    import matplotlib.image as mpimg

    img = mpimg.imread(png)
    assert img.shape[0] > 300 and img.shape[1] > 500  # 2 category rows x 3 columns
    assert (img[..., :3].std(axis=(0, 1)) > 0.05).all()  # not blank


def test_rerun_skips_finished_objects_and_resumes(tiny_dataset: Path, tmp_path: Path, capsys):
    out = tmp_path / "res"
    assert evaluate(tiny_dataset, out, "--method", "hull", *FAST[:-1]) == 0
    assert "3 to run" in capsys.readouterr().err
    stamp = {p: p.stat().st_mtime_ns for p in out.glob("hull/t8/*")}
    assert evaluate(tiny_dataset, out, "--method", "hull", *FAST[:-1]) == 0
    assert "3 already done, 0 to run" in capsys.readouterr().err
    assert stamp == {p: p.stat().st_mtime_ns for p in out.glob("hull/t8/*")}
    (out / "hull" / "t8" / "sphere_001.json").unlink()
    assert evaluate(tiny_dataset, out, "--method", "hull", *FAST[:-1]) == 0
    assert "2 already done, 1 to run" in capsys.readouterr().err
    assert evaluate(tiny_dataset, out, "--method", "hull", "--seed", "1", *FAST[:-1]) == 0
    assert "0 already done, 3 to run" in capsys.readouterr().err  # another key


def test_jobs_2_gives_the_same_results_as_jobs_1(tiny_dataset: Path, tmp_path: Path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert evaluate(tiny_dataset, a, "--method", "hull,poisson", *FAST) == 0
    assert evaluate(tiny_dataset, b, "--method", "hull,poisson", "--jobs", "2", *FAST) == 0
    for method in ("hull", "poisson"):
        for oid in ("box_000", "sphere_000", "sphere_001"):
            ra, rb = load(a, method, oid), load(b, method, oid)
            assert ra["metrics"] == rb["metrics"] and ra["key"] == rb["key"]
            pa = (a / method / "t8" / f"{oid}.ply").read_bytes()
            assert pa == (b / method / "t8" / f"{oid}.ply").read_bytes()
    assert (a / "tables" / "table1_t8_emd.md").read_text() == \
        (b / "tables" / "table1_t8_emd.md").read_text()


def test_failures_are_recorded_and_counted(tiny_dataset: Path, tmp_path: Path, fakes, capsys):
    out = tmp_path / "res"
    assert evaluate(tiny_dataset, out, "--method", "hull,empty,boom", *FAST) == 0
    table = capsys.readouterr().out.splitlines()
    assert table[0] == "| category | hull | empty | boom |"
    assert table[2].endswith("| — (1 failed) | — (1 failed) |")  # box row: 1 object
    assert table[3].endswith("| — (2 failed) | — (2 failed) |")  # sphere row: 2 objects
    e = load(out, "empty", "box_000")
    assert e["status"] == "failed" and "mesh is empty" in e["failure"] and e["mesh"] is None
    b = load(out, "boom", "sphere_000")
    assert b["failure"] == "method raised RuntimeError: cannot handle a sphere"
    assert "Traceback" in b["traceback"] and b["metrics"] is None


def test_earlier_stages_are_scored_and_written_on_request(tiny_dataset, tmp_path, fakes):
    out = tmp_path / "res"
    assert evaluate(tiny_dataset, out, "--method", "two-stage", *FAST) == 0
    res = load(out, "two-stage", "box_000")
    assert res["stages"] == {"stage1": {"seconds_fit": 1.5}, "stage2": {"seconds": 0.5}}
    first = res["stage_metrics"]["stage1"]
    assert first["emd"] > res["metrics"]["emd"]  # the shrunken hull is worse
    folder = out / "two-stage" / "t8"
    assert not list(folder.glob("*.stage1.ply"))  # not written unless asked
    assert evaluate(tiny_dataset, tmp_path / "res2", "--method", "two-stage", "--stage-meshes",
                    *FAST) == 0
    mesh = trimesh.load(tmp_path / "res2" / "two-stage" / "t8" / "box_000.stage1.ply")
    final = trimesh.load(tmp_path / "res2" / "two-stage" / "t8" / "box_000.ply")
    assert mesh.area == pytest.approx(0.25 * final.area, rel=1e-6)
    hull = load(out, "two-stage", "sphere_000")
    assert hull["stage_metrics"]["stage1"]["emd"] > 0


def test_an_interrupted_run_loses_only_the_object_in_progress(tiny_dataset, tmp_path, fakes,
                                                              monkeypatch, capsys):
    out = tmp_path / "res"
    monkeypatch.setenv("TB_INTERRUPT_ON", "a sphere")  # objects run box_000, sphere_000, ...
    assert evaluate(tiny_dataset, out, "--method", "interrupt", *FAST) == 130
    assert sorted(p.name for p in (out / "interrupt" / "t8").iterdir()) == ["box_000.json",
                                                                            "box_000.ply"]
    monkeypatch.delenv("TB_INTERRUPT_ON")
    capsys.readouterr()
    assert evaluate(tiny_dataset, out, "--method", "interrupt", *FAST[:-1]) == 0
    assert "1 already done, 2 to run" in capsys.readouterr().err


def test_the_method_gets_touches_sensor_and_prompt_only(tiny_dataset, tmp_path, fakes):
    out = tmp_path / "res"
    assert evaluate(tiny_dataset, out, "--method", "spy", "--touches", "12", *FAST) == 0
    r = load(out, "spy", "box_000", "8")  # filed under the touches used
    assert r["n_touches"] == 8 and r["touches"] == "8" and not (out / "spy" / "t12").exists()
    assert r["notes"][0] == "only 8 touches stored; used all of them instead of 12"
    assert r["notes"][1] == ("saw ('TouchSet', ['camera_offset', 'cols', 'dome_height', 'gel', "
                             "'name', 'pixel_size', "
                             "'rows'], 'oracle') prompt='a box'")
    assert r["last_progress"] == "50% half way"


def test_touch_ablation_writes_the_grid(tiny_dataset: Path, tmp_path: Path, capsys):
    out = tmp_path / "res"
    code = evaluate(tiny_dataset, out, "--method", "hull", "--ablate", "touches=4,all", *FAST)
    assert code == 0
    assert load(out, "hull", "box_000", "4")["n_touches"] == 4
    assert load(out, "hull", "box_000", "all")["n_touches"] == 8
    md = (out / "tables" / "ablation_touches_emd.md").read_text().splitlines()
    assert md[0] == "| category | hull (touches=8) | hull (touches=4) | hull (touches=all) |"
    assert "ablation" not in capsys.readouterr().err


@pytest.mark.parametrize(("args", "message"), [
    (["--method", "nope"], "unknown method 'nope'; installed methods: hull, poisson"),
    (["--method", "hull", "--profile", "gpu"], "has no profile 'gpu'; choose one of: cpu-fast"),
    (["--method", "hull", "--touches", "0"], "touches must be a positive whole number"),
    (["--method", "hull", "--ablate", "prompts=a"], "--ablate 'prompts' is not supported yet"),
    (["--method", "hull", "--objects", "cup_9"], "object(s) cup_9 are not in"),
])
def test_user_errors_are_one_line(tiny_dataset, tmp_path, capsys, args, message):
    code = main(["eval", "--data", str(tiny_dataset), "--out", str(tmp_path), *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and err.count("\n") == 1


def test_missing_dataset_is_a_user_error(tmp_path: Path, capsys):
    assert main(["eval", "--data", str(tmp_path / "x.h5"), "--method", "hull"]) == 2
    assert "not found" in capsys.readouterr().err


def test_methods_lists_the_installed_methods(capsys):
    assert main(["methods"]) == 0
    lines = capsys.readouterr().out.splitlines()
    names = [line.split()[0] for line in lines]
    assert "hull" in names and "poisson" in names
    hull = lines[names.index("hull")]
    assert "cpu-fast, paper" in hull and "reconstruct.methods.hull:HullMethod" in hull
