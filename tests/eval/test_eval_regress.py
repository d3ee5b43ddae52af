"""`tactbench regress`: the tolerance rule and its exit codes (a worsened number must fail)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tactbench.cli import main
from tactbench.eval.regress import compare, load_reference
from tactbench.eval.result_files import DIGEST_KEY, content_digest

BASE = {("hull", "bottle-0000"): 0.0400, ("hull", "mug-0000"): 0.0600,
        ("poisson", "bottle-0000"): 0.0800, ("poisson", "mug-0000"): 0.1000}


def write_results(root: Path, values: dict, status: dict | None = None, profile="cpu-fast",
                  digests: dict | None = None):
    for (method, oid), v in values.items():
        st = (status or {}).get((method, oid), "ok")
        res = {"method": method, "object_id": oid, "profile": profile, "touches": "20",
               "status": st, "failure": None if st == "ok" else "method raised ValueError: x",
               "metrics": None if st != "ok" else {"emd": v, "fscore": 0.5},
               "data": {"fingerprint": "abc", "digest": (digests or {}).get(oid, f"d-{oid}")}}
        p = root / method / "t20" / f"{oid}.json"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps({**res, DIGEST_KEY: content_digest(res)}))
    return root


@pytest.fixture
def reference(tmp_path: Path) -> Path:
    res = write_results(tmp_path / "base", BASE)
    ref = tmp_path / "ref.json"
    assert main(["regress", "--reference", str(ref), "--results", str(res), "--update"]) == 0
    return ref


def run(ref: Path, results: Path) -> int:
    return main(["regress", "--reference", str(ref), "--results", str(results)])


def test_update_writes_the_reference_with_its_rule(reference: Path):
    ref = load_reference(reference)
    assert ref["metric"] == "emd" and ref["touches"] == "20" and ref["profile"] == "cpu-fast"
    assert ref["entries"]["hull"] == {"bottle-0000": 0.04, "mug-0000": 0.06}
    assert ref["tolerance"] == {"relative": 0.05, "absolute": 0.002}
    assert "max(relative * |ref|, absolute)" in ref["rule"]
    assert ref["data_fingerprint"] == "abc"


def test_same_numbers_pass(reference: Path, tmp_path: Path, capsys):
    assert run(reference, write_results(tmp_path / "r", BASE)) == 0
    out = capsys.readouterr().out
    assert "4 within tolerance, 0 regressed" in out


def test_a_worsened_number_fails(reference: Path, tmp_path: Path, capsys):
    worse = dict(BASE)
    worse[("poisson", "mug-0000")] = 0.1000 * 1.06  # +6 % > max(5 %, 0.002 abs)
    assert run(reference, write_results(tmp_path / "r", worse)) == 1
    out = capsys.readouterr().out
    assert "REGRESSED" in out and "+6.0%" in out


def test_changes_within_tolerance_pass_and_improvements_are_reported(reference, tmp_path, capsys):
    vals = dict(BASE)
    vals[("hull", "bottle-0000")] = 0.0400 + 0.0019  # abs 0.002 rules for small numbers
    vals[("poisson", "mug-0000")] = 0.1000 * 1.049
    vals[("hull", "mug-0000")] = 0.0500  # clearly better
    assert run(reference, write_results(tmp_path / "r", vals)) == 0
    rows = {(r.method, r.object_id): r.status
            for r in compare(load_reference(reference), _load(tmp_path / "r"))}
    assert rows[("hull", "bottle-0000")] == "ok" and rows[("poisson", "mug-0000")] == "ok"
    assert rows[("hull", "mug-0000")] == "improved"
    capsys.readouterr()
    vals[("hull", "bottle-0000")] = 0.0400 + 0.0021
    assert run(reference, write_results(tmp_path / "r2", vals)) == 1


def _load(root: Path) -> dict:
    from tactbench.eval.regress import load_results

    return load_results(root, "20", "cpu-fast")


def test_missing_failed_and_new_objects_fail(reference: Path, tmp_path: Path, capsys):
    missing = {k: v for k, v in BASE.items() if k != ("hull", "mug-0000")}
    assert run(reference, write_results(tmp_path / "a", missing)) == 1
    assert "MISSING" in capsys.readouterr().out
    failed = write_results(tmp_path / "b", BASE, status={("hull", "mug-0000"): "failed"})
    assert run(reference, failed) == 1
    assert "FAILED: method raised ValueError" in capsys.readouterr().out
    new = write_results(tmp_path / "c", {**BASE, ("tactile-only", "mug-0000"): 0.05})
    assert run(reference, new) == 1
    assert "NEW" in capsys.readouterr().out


def test_results_of_another_profile_do_not_count(reference: Path, tmp_path: Path, capsys):
    res = write_results(tmp_path / "r", BASE, profile="paper")
    assert run(reference, res) == 1
    assert capsys.readouterr().out.count("MISSING") == 4


def test_compare_uses_the_references_settings(reference: Path, tmp_path: Path, capsys):
    res = write_results(tmp_path / "r", BASE)
    code = main(["regress", "--reference", str(reference), "--results", str(res),
                 "--touches", "40"])
    assert code == 2 and "holds touches '20', not '40'" in capsys.readouterr().err


def test_user_errors_are_one_line(tmp_path: Path, capsys):
    assert run(tmp_path / "nope.json", tmp_path) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: reference") and "--update" in err and err.count("\n") == 1
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    assert run(bad, tmp_path) == 2
    res = write_results(tmp_path / "f", BASE, status={("hull", "mug-0000"): "failed"})
    code = main(["regress", "--reference", str(tmp_path / "x.json"), "--results", str(res),
                 "--update"])
    assert code == 2 and "failed objects (hull/mug-0000)" in capsys.readouterr().err


def test_the_committed_ci_reference_covers_the_ci_sets():
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "reference" / "ci.json"
    if not path.exists():
        pytest.skip("benchmarks/reference/ci.json not generated yet")
    from tactbench.eval.registry import installed
    from tactbench.shapes.sets import resolve_shapes

    ref = load_reference(path)
    assert (ref["metric"], ref["touches"], ref["profile"]) == ("emd", "20", "cpu-fast")
    ids = {s.object_id for s in resolve_shapes("ci") + resolve_shapes("ci-open")}
    for method in ("hull", "poisson", "tactile-only", "touchsdf", "touchanything"):
        assert method in installed() and set(ref["entries"][method]) == ids
        assert all(0 < v < 1 for v in ref["entries"][method].values())
    ci = {s.object_id for s in resolve_shapes("ci")}
    assert set(ref["entries"]["tactile-only+uncertainty"]) == ci  # the active row (issue 30)
    assert set(ref["digests"]) == ids | {f"{i}+uncertainty" for i in ci}


def test_update_records_the_data_digests(reference: Path):
    assert load_reference(reference)["digests"] == {"bottle-0000": "d-bottle-0000",
                                                     "mug-0000": "d-mug-0000"}


def test_other_data_is_its_own_failure(reference: Path, tmp_path: Path, capsys):
    """Same numbers on other touches: not "ok", not "REGRESSED", but DIFFERENT-DATA by object."""
    res = write_results(tmp_path / "r", BASE, digests={"mug-0000": "changed"})
    assert run(reference, res) == 1
    out = capsys.readouterr().out
    rows = {(r.method, r.object_id): r.status
            for r in compare(load_reference(reference), _load(tmp_path / "r"))}
    assert rows[("hull", "mug-0000")] == rows[("poisson", "mug-0000")] == "DIFFERENT-DATA"
    assert rows[("hull", "bottle-0000")] == "ok"
    assert "REGRESSED" not in out
    assert "different data for mug-0000" in out and "constraints.txt" in out


def test_touches_a_policy_chose_keep_their_own_digest(tmp_path: Path, capsys):
    """An active row's touches differ from the stored ones of the same object: the reference
    keeps both digests, and each result is compared with its own."""
    res = write_results(tmp_path / "r", {("hull", "mug-0000"): 0.06})
    active = {"method": "hull", "column": "hull+random", "policy": "random",
              "object_id": "mug-0000", "profile": "cpu-fast", "touches": "20", "status": "ok",
              "failure": None, "metrics": {"emd": 0.05}, "data": {"fingerprint": "xyz",
                                                                  "digest": "chosen"}}
    path = res / "hull+random" / "t20" / "mug-0000.json"
    path.parent.mkdir(parents=True)
    path.write_text(json.dumps({**active, DIGEST_KEY: content_digest(active)}))
    ref = tmp_path / "ref.json"
    assert main(["regress", "--reference", str(ref), "--results", str(res), "--update"]) == 0
    assert load_reference(ref)["digests"] == {"mug-0000": "d-mug-0000",
                                              "mug-0000+random": "chosen"}
    assert run(ref, res) == 0
    other = {**active, "data": {"digest": "other"}}
    path.write_text(json.dumps({**other, DIGEST_KEY: content_digest(other)}))
    assert run(ref, res) == 1 and "DIFFERENT-DATA" in capsys.readouterr().out


def test_results_of_two_datasets_cannot_make_a_reference(tmp_path: Path, capsys):
    res = write_results(tmp_path / "r", {("hull", "mug-0000"): 0.06})
    write_results(tmp_path / "r", {("poisson", "mug-0000"): 0.1}, digests={"mug-0000": "other"})
    code = main(["regress", "--reference", str(tmp_path / "x.json"), "--results", str(res),
                 "--update"])
    assert code == 2 and "come from different data" in capsys.readouterr().err


@pytest.mark.parametrize("entry", ['"abc"', "null", "NaN", "true", "[0.1]"])
def test_a_reference_entry_that_is_no_number_is_one_clear_error(reference: Path, tmp_path: Path,
                                                                 capsys, entry: str):
    text = reference.read_text().replace("0.04,", f"{entry},", 1)
    assert text != reference.read_text()
    bad = tmp_path / "bad.json"
    bad.write_text(text)
    assert run(bad, write_results(tmp_path / "r", BASE)) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "hull/bottle-0000" in err and "not a finite number" in err


def test_method_restricts_the_comparison(reference: Path, tmp_path: Path, capsys):
    """A reader who ran only hull: --method hull compares hull alone; poisson is not MISSING."""
    only_hull = {k: v for k, v in BASE.items() if k[0] == "hull"}
    res = write_results(tmp_path / "r", only_hull)
    assert run(reference, res) == 1
    capsys.readouterr()
    code = main(["regress", "--reference", str(reference), "--results", str(res),
                 "--method", "hull"])
    out = capsys.readouterr().out
    assert code == 0 and "2 within tolerance" in out and "poisson" not in out
    code = main(["regress", "--reference", str(reference), "--results", str(res),
                 "--method", "hull,touchsdf"])
    assert code == 2 and "no entries for it" in capsys.readouterr().err


def test_results_of_other_touches_are_named(reference: Path, tmp_path: Path, capsys):
    res = write_results(tmp_path / "r", BASE)
    for p in list(res.rglob("t20/*.json")):  # a run made with --touches 8 (was only "MISSING")
        p.parent.with_name("t8").mkdir(exist_ok=True)
        p.rename(p.parent.with_name("t8") / p.name)
    assert run(reference, res) == 1
    out = capsys.readouterr().out
    assert out.count("MISSING") == 4
    assert "no result at t20; results at t8 only: run eval with --touches 20" in out
