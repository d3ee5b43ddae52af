"""The command line: one-line errors for bad input, info/show outputs."""

import numpy as np
import pytest

from tactbench.cli import main


def _run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["generate", "--shapes", "kettle"], "unknown shape category"),
        (["generate", "--shapes", "open-v1", "--up-axis", "z"], "--up-axis is for mesh files"),
        (["generate", "--press-depth", "1"], "has no unit"),
        (["generate", "--press-depth", "9mm"], "outside (0, 5mm]"),
        (["generate", "--touches", "0"], "--touches 0"),
        (["generate", "--sensor", "gelsight-max"], "unknown sensor"),
        (["generate", "--scale", "nan"], "scale"),
        (["generate", "--jobs", "0"], "--jobs 0"),
        (["info", "/nonexistent/file.h5"], "not found"),
    ],
)
def test_bad_input_gives_one_line(capsys, tmp_path, argv, fragment):
    if argv[0] == "generate":
        argv = [*argv, "--out", str(tmp_path / "x.h5"), "--quiet"]
    code, _, err = _run(capsys, *argv)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert fragment in lines[0]
    assert not (tmp_path / "x.h5").exists()


def test_broken_mesh_file_is_reported_and_left_out(capsys, tmp_path):
    folder = tmp_path / "meshes"
    folder.mkdir()
    (folder / "broken.obj").write_text("this is not a mesh\n")
    out = tmp_path / "user.h5"
    code, _, err = _run(capsys, "generate", "--shapes", str(folder), "--touches", "3",
                        "--out", str(out), "--quiet")
    assert code in (1, 2)
    assert "broken" in err and "Traceback" not in err


def test_up_axis_of_a_mesh_file_is_applied_and_recorded(capsys, tmp_path):
    import trimesh

    from tactbench.dataset import open_dataset

    mesh = tmp_path / "tall.stl"
    trimesh.creation.box(extents=(0.5, 0.5, 2.0)).export(mesh)
    code, _, err = _run(capsys, "generate", "--shapes", str(mesh), "--up-axis", "w",
                        "--out", str(tmp_path / "bad.h5"), "--quiet")
    assert code == 2 and "up axis 'w'" in err and not (tmp_path / "bad.h5").exists()
    out = tmp_path / "tall.h5"
    code, _, _ = _run(capsys, "generate", "--shapes", str(mesh), "--up-axis=-z", "--touches", "3",
                      "--out", str(out), "--quiet")
    assert code == 0
    with open_dataset(out) as ds:
        (row,) = ds.summary()
        rec = ds.read("tall")
    assert row["up"] == "-z" and rec.up == "-z"
    assert np.argmax(np.ptp(rec.vertices, axis=0)) == 1  # its long z axis stands along y


def test_generate_info_show(capsys, tmp_path):
    out = tmp_path / "mug.h5"
    code, stdout, _ = _run(capsys, "generate", "--shapes", "mug", "--per-category", "1",
                           "--touches", "5", "--press-depth", "0.5mm:1.5mm", "--out", str(out),
                           "--quiet")
    assert code == 0 and "1 of 1 objects" in stdout
    from tactbench.dataset import open_dataset

    with open_dataset(out) as ds:
        t = ds.read("mug-0000").touches
    assert np.all((t.press_depth >= 0.5e-3 - 1e-9) & (t.press_depth <= 1.5e-3 + 1e-9))
    assert len(np.unique(t.press_depth)) > 1
    code, stdout, _ = _run(capsys, "info", str(out))
    assert code == 0 and "mug-0000" in stdout and "1 objects" in stdout
    png = tmp_path / "mug.png"
    code, _, _ = _run(capsys, "show", str(out), "--object", "mug-0000", "--touches", "3",
                      "--out", str(png))
    assert code == 0
    import matplotlib.image as mpimg

    image = mpimg.imread(png)
    assert image.shape[0] > 300 and image.shape[1] > 800
    assert image[..., :3].std() > 0.05  # not a blank canvas


def test_a_reader_that_stops_early_gets_no_traceback(capsys, monkeypatch, tmp_path):
    import tactbench.cli as cli

    def closed(args):
        raise BrokenPipeError(32, "Broken pipe")  # what `tactbench info FILE | head` meets

    monkeypatch.setattr(cli, "_cmd_info", closed)
    assert main(["info", str(tmp_path / "any.h5")]) == 1
    assert "Traceback" not in capsys.readouterr().err


def test_a_generate_that_makes_nothing_leaves_no_file(tmp_path, capsys):
    import trimesh

    trimesh.creation.box([1, 1, 1]).export(tmp_path / "cube.obj")
    out = tmp_path / "tiny.h5"  # 1 mm across: no touch has enough contact (was an empty .h5)
    assert main(["generate", "--shapes", str(tmp_path / "cube.obj"), "--scale", "0.001",
                 "--touches", "2", "--quiet", "--out", str(out)]) == 1
    assert "nothing was written" in capsys.readouterr().err
    assert not out.exists() and not list(tmp_path.glob("tiny.h5*"))


def test_generate_says_when_it_adds_to_other_objects(tmp_path, capsys):
    out = tmp_path / "mixed.h5"
    base = ["generate", "--per-category", "1", "--touches", "2", "--quiet", "--out", str(out)]
    assert main([*base, "--shapes", "bottle"]) == 0
    assert "other object" not in capsys.readouterr().err
    assert main([*base, "--shapes", "bowl"]) == 0  # was appended quietly
    assert "already holds 1 other object(s) (bottle-0000)" in capsys.readouterr().err
