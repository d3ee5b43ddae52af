"""Bad-input corpus: every case gives one clear error line (exit 2) before any work.

The inputs are made here by code (damaged copies of a tiny dataset, odd manifests, a file size
limit standing in for a full disk); nothing binary is committed.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from tactbench.cli import main

REPO = Path(__file__).resolve().parents[2]


def one_line_error(capsys, argv: list[str], fragment: str) -> None:
    code = main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2, err
    assert len(err) == 1 and err[0].startswith("error: "), err
    assert fragment in err[0], err[0]


@pytest.fixture
def copy(tiny_dataset: Path, tmp_path: Path) -> Path:
    path = tmp_path / "copy.h5"
    shutil.copy(tiny_dataset, path)
    return path


def eval_argv(data: Path, out: Path, *extra: str) -> list[str]:
    return ["eval", "--data", str(data), "--method", "hull,poisson", "--touches", "4",
            "--out", str(out), "--quiet", *extra]


def test_info_on_a_sensor_attribute_that_is_not_json(copy, capsys):
    with h5py.File(copy, "r+") as f:
        f.attrs["sensor"] = "not json"
    one_line_error(capsys, ["info", str(copy)], "root attribute 'sensor'")


def test_info_on_n_touches_larger_than_stored(copy, capsys):
    with h5py.File(copy, "r+") as f:
        f["objects/box_000"].attrs["n_touches"] = np.int64(50)
    one_line_error(capsys, ["info", str(copy)], "n_touches says 50 but")


@pytest.mark.parametrize("field,data,fragment", [
    ("rgb", lambda a: a.astype(np.float32), "rgb is float32, expected uint8"),
    ("depth", lambda a: a[..., :5], "depth has W=5, other arrays W="),
    ("pose", lambda a: a[:, :3], "pose has shape"),
])
def test_info_checks_the_arrays_as_eval_does(copy, tmp_path, capsys, field, data, fragment):
    with h5py.File(copy, "r+") as f:  # info called this healthy while eval called it damaged
        group = f["objects/box_000/touches"]
        changed = data(group[field][()])
        del group[field]
        group[field] = changed
    one_line_error(capsys, ["info", str(copy)], fragment)
    one_line_error(capsys, eval_argv(copy, tmp_path / "res"), fragment)


@pytest.mark.parametrize("what,fragment", [("vertices", "mesh vertices hold NaN"),
                                           ("pose", "touch pose holds NaN")])
def test_eval_on_nan_data_stops_before_any_job(copy, tmp_path, capsys, what, fragment):
    with h5py.File(copy, "r+") as f:
        ds = f[f"objects/sphere_000/{'mesh' if what == 'vertices' else 'touches'}/{what}"]
        value = ds[()]
        value.flat[5] = np.nan
        ds[...] = value
    one_line_error(capsys, eval_argv(copy, tmp_path / "res"), fragment)
    assert not list((tmp_path / "res").rglob("*.json"))


@pytest.mark.parametrize("setting,fragment", [
    ("max_points=abc", "expected a whole number, got 'abc'"),
    ("max_points=-5", "max_points=-5 is impossible"),
    ("stage1.optimiser.steps=abc", "none of the methods"),
    ("max_pionts=5", "none of the methods"),
])
def test_bad_settings_stop_before_any_job(tiny_dataset, tmp_path, capsys, setting, fragment):
    one_line_error(capsys, eval_argv(tiny_dataset, tmp_path / "res", "--set", setting), fragment)
    assert not list((tmp_path / "res").rglob("*.json"))


def test_an_empty_method_list_is_refused(tiny_dataset, tmp_path, capsys):
    argv = eval_argv(tiny_dataset, tmp_path / "res")
    argv[argv.index("--method") + 1] = " , "  # was: every installed method
    one_line_error(capsys, argv, "names no method")
    assert not (tmp_path / "res").exists()


def test_too_few_stored_touches_are_said_even_when_quiet(tiny_dataset, tmp_path, capsys):
    argv = eval_argv(tiny_dataset, tmp_path / "res")
    argv[argv.index("--touches") + 1] = "50"
    argv[argv.index("--method") + 1] = "hull"
    assert main(argv) == 0
    assert "fewer than 50 touches stored" in capsys.readouterr().err
    assert (tmp_path / "res" / "hull" / "t8").is_dir()  # filed under the touches used
    assert not (tmp_path / "res" / "hull" / "t50").exists()


def test_stage1_steps_of_the_wrong_type(tiny_dataset, tmp_path, capsys):
    argv = ["eval", "--data", str(tiny_dataset), "--method", "tactile-only", "--touches", "4",
            "--out", str(tmp_path / "res"), "--quiet", "--set", "stage1.optimiser.steps=abc"]
    one_line_error(capsys, argv, "stage1.optimiser.steps=abc: expected a whole number")


def test_eval_out_that_cannot_be_written(tiny_dataset, tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    one_line_error(capsys, eval_argv(tiny_dataset, blocker / "res"), "pass a writable folder")


def test_a_killed_evals_temporaries_are_removed(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "res"
    stale = out / "tables" / ".table1_t4_emd.md.999999999.tmp"
    stale.parent.mkdir(parents=True)
    stale.write_text("half")
    assert main(eval_argv(tiny_dataset, out)) == 0
    assert not stale.exists() and (out / "tables" / "table1_t4_emd.md").exists()
    assert not list(out.rglob(".*.tmp"))


@pytest.mark.parametrize("argv_tail,fragment", [
    (["--touches", "0"], "show at least 1 touch"),
    (["--touches", "-2"], "show at least 1 touch"),
    (["--out", "fig.xyz"], "cannot write a .xyz image"),
    (["--out", "a-file/fig.png"], "pass a writable folder"),
])
def test_show_refuses_bad_outputs(tiny_dataset, tmp_path, capsys, argv_tail, fragment):
    (tmp_path / "a-file").write_text("x")
    tail = [str(tmp_path / a) if a.startswith(("fig", "a-file")) else a for a in argv_tail]
    one_line_error(capsys, ["show", str(tiny_dataset), *tail], fragment)


def _mesh(tmp_path: Path) -> Path:
    import trimesh

    path = tmp_path / "ball.obj"
    trimesh.creation.icosphere(2).export(path)
    return path


@pytest.mark.parametrize("row,fragment", [
    ("ball.obj,ball,a ball," + "x" * 201, "has 201 characters"),
    ("ball.obj,ball," + "p" * 140_000 + ",b", "field larger than field limit"),
    ("ball.obj,ball,a\0ball,b", "without control characters"),
])
def test_manifest_rows_that_cannot_be_stored(tmp_path, capsys, row, fragment):
    _mesh(tmp_path)
    manifest = tmp_path / "m.csv"
    manifest.write_text("path,category,prompt,object_id\n" + row + "\n")
    out = tmp_path / "o.h5"
    one_line_error(capsys, ["generate", "--shapes", str(manifest), "--touches", "2", "--out",
                            str(out), "--quiet"], fragment)
    assert not out.exists() and not list(tmp_path.glob("*.partial"))


def test_a_long_prompt_in_a_json_manifest(tmp_path, capsys):
    _mesh(tmp_path)
    manifest = tmp_path / "m.json"
    manifest.write_text(json.dumps([{"path": "ball.obj", "prompt": "a " * 5000}]))
    one_line_error(capsys, ["generate", "--shapes", str(manifest), "--out",
                            str(tmp_path / "o.h5"), "--quiet"], "at most 2000 characters")


def test_manifest_header_typo(tmp_path, capsys):
    _mesh(tmp_path)
    manifest = tmp_path / "m.csv"
    manifest.write_text("path,catgory\nball.obj,ball\n")
    one_line_error(capsys, ["generate", "--shapes", str(manifest), "--out",
                            str(tmp_path / "o.h5"), "--quiet"], "unknown column 'catgory'")


def test_a_calibration_of_another_image_shape(tmp_path, capsys):
    digit = REPO / "assets" / "calibration" / "digit.npz"
    one_line_error(capsys, ["generate", "--shapes", "bottle", "--per-category", "1",
                            "--calibration", str(digit), "--out", str(tmp_path / "o.h5"),
                            "--quiet"], "would be stretched")


def _generate_limited(tmp_path: Path, limit_mb: float | None) -> subprocess.CompletedProcess:
    """``tactbench generate`` of two bottles with a file-size limit (a full disk stand-in)."""
    code = ("import resource, signal, sys; from tactbench.cli import main; "
            "signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
            f"lim = {None if limit_mb is None else int(limit_mb * 2**20)}; "
            "lim and resource.setrlimit(resource.RLIMIT_FSIZE, (lim, lim)); "
            "sys.exit(main(sys.argv[1:]))")
    argv = ["generate", "--shapes", "bottle", "--per-category", "2", "--touches", "2",
            "--out", str(tmp_path / "o.h5"), "--quiet"]
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          env=env, timeout=600)


def test_a_full_disk_during_generate_keeps_the_finished_objects(tmp_path):
    small = _generate_limited(tmp_path, 0.5)  # not even one object fits
    assert small.returncode == 2, small.stderr
    assert "cannot write object" in small.stderr and "Traceback" not in small.stderr
    merge = _generate_limited(tmp_path, 2.0)  # each object (1.3 MB) fits, both (2.7 MB) do not
    assert merge.returncode == 2, merge.stderr
    assert "the 2 objects done are kept" in merge.stderr and "Traceback" not in merge.stderr
    assert len(list((tmp_path / "o.h5.partial").glob("*.h5"))) == 2
    again = _generate_limited(tmp_path, None)
    assert again.returncode == 0, again.stderr
    assert "0 simulated now" in again.stdout


def test_a_full_disk_during_eval_keeps_the_finished_results(tiny_dataset, tmp_path):
    """The .ply of the first result does not fit: one error line, the rerun completes."""
    code = ("import resource, signal, sys; from tactbench.cli import main; "
            "signal.signal(signal.SIGXFSZ, signal.SIG_IGN); "
            "resource.setrlimit(resource.RLIMIT_FSIZE, (30000, 30000)); "
            "sys.exit(main(sys.argv[1:]))")
    argv = eval_argv(tiny_dataset, tmp_path / "res")
    full = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True,
                          timeout=600)
    assert full.returncode == 2, full.stderr
    lines = full.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write" in lines[0] and "File too large" in lines[0]
    kept = len(list((tmp_path / "res").rglob("*.json")))
    assert main(argv) == 0
    assert len(list((tmp_path / "res").rglob("*.json"))) == 6 >= kept
    assert not list((tmp_path / "res").rglob(".*.tmp"))


@pytest.mark.parametrize("perception, fragment", [
    ("orcale", "unknown perception 'orcale'; choose one of: oracle, unet, mlp-poisson"),
    ("unet", "no unet weights for sensor tiny-mini at"),
    ("unet:/nonexistent/w.pt", "no unet weights for sensor tiny-mini at /nonexistent/w.pt"),
    ("oracle:/w.pt", "the oracle perception takes no weights"),
])
def test_a_perception_that_cannot_run_stops_before_any_job(tiny_dataset, tmp_path, capsys,
                                                          perception, fragment):
    argv = eval_argv(tiny_dataset, tmp_path / "res", "--perception", perception)
    one_line_error(capsys, argv, fragment)
    assert not list((tmp_path / "res").rglob("*.json"))


def test_a_hand_edited_result_is_computed_again(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "res"
    argv = eval_argv(tiny_dataset, out)
    argv[argv.index("--method") + 1] = "hull"
    assert main(argv) == 0
    path = next(out.glob("hull/t4/*.json"))
    result = json.loads(path.read_text())
    true_emd = result["metrics"]["emd"]
    result["metrics"]["emd"] = 0.0001  # was trusted on resume
    path.write_text(json.dumps(result))
    assert main(argv) == 0
    assert json.loads(path.read_text())["metrics"]["emd"] == true_emd
