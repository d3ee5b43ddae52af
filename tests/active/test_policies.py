"""The built-in policies and ``tactbench eval --policy``: the protocol's own touches, seeded
reproducibility, the results keyed and labelled by the policy, offline re-evaluation."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tactbench.active import ActiveTouchEnv, installed_policies, load_policy, run_episode
from tactbench.cli import main
from tactbench.contact import ContactConfig, simulate_contacts
from tactbench.dataset import open_dataset
from tactbench.errors import TactbenchError
from tactbench.pipeline import GenerateConfig
from tactbench.seeding import object_seed
from tactbench.sensor.presets import get_sensor
from tactbench.shapes import load_object_mesh, resolve_shapes

CONFIG = GenerateConfig(contact=ContactConfig(touches=6))


@pytest.fixture(scope="module")
def env() -> ActiveTouchEnv:
    return ActiveTouchEnv(shapes="bowl,mug", touches=6, config=CONFIG)


def test_the_four_policies_are_installed() -> None:
    assert {"farthest", "random", "uncertainty", "oracle"} <= set(installed_policies())
    with pytest.raises(TactbenchError, match="ceiling"):
        load_policy("oracle")
    with pytest.raises(TactbenchError, match="unknown policy"):
        load_policy("psychic")


def test_farthest_touches_what_generate_touches(env: ActiveTouchEnv) -> None:
    spec = next(s for s in resolve_shapes("bowl") if s.object_id == "bowl-0000")
    mesh, _ = load_object_mesh(spec)
    mesh.apply_scale(CONFIG.scale)
    contacts = simulate_contacts(mesh, np.zeros(3), get_sensor(CONFIG.sensor), CONFIG.contact,
                                 object_seed(CONFIG.seed, spec.object_id))
    episode = run_episode(env, load_policy("farthest"), "bowl-0000")
    assert sorted(episode.candidates) == sorted(int(c) for c in contacts.candidate)


def test_uncertainty_reaches_into_the_bowl_where_farthest_does_not() -> None:
    """Touches whose contact lies inside the bowl's cavity (under the rim, near the axis)."""
    env = ActiveTouchEnv(shapes="bowl", touches=20)
    counts = {}
    for name in ("farthest", "uncertainty"):
        pts = run_episode(env, load_policy(name), "bowl-0000").touches.contact_point / 0.2
        inside = (np.hypot(pts[:, 0], pts[:, 2]) < 0.25) & (pts[:, 1] > -0.1)
        counts[name] = int(inside.sum())
    assert counts["uncertainty"] >= counts["farthest"] + 3, counts


def test_same_seed_same_touches(env: ActiveTouchEnv) -> None:
    for name in ("random", "uncertainty"):
        a = run_episode(env, load_policy(name), "mug-0000", seed=3)
        b = run_episode(env, load_policy(name), "mug-0000", seed=3)
        assert a.requests == b.requests and np.array_equal(a.touches.rgb, b.touches.rgb)
    other = run_episode(env, load_policy("random"), "mug-0000", seed=4)
    assert other.requests != a.requests or name != "random"


@pytest.fixture(scope="module")
def small(tmp_path_factory) -> str:
    path = tmp_path_factory.mktemp("active") / "small.h5"
    assert main(["generate", "--shapes", "bowl,mug", "--per-category", "1", "--touches", "8",
                 "--quiet", "--out", str(path)]) == 0
    return str(path)


def test_eval_policy_writes_touches_keys_results_and_reevaluates(small, tmp_path) -> None:
    out = tmp_path / "res"
    argv = ["eval", "--data", small, "--method", "hull", "--touches", "6", "--quiet",
            "--no-figure", "--out", str(out)]
    assert main([*argv, "--policy", "uncertainty"]) == 0
    touches = out / "touches" / "uncertainty-t6.h5"
    result = json.loads((out / "hull+uncertainty" / "t6" / "bowl-0000.json").read_text())
    assert result["policy"] == "uncertainty" and result["key"]["policy"] == "uncertainty"
    with open_dataset(touches) as ds:
        assert ds.attrs["active"]["policy"] == "uncertainty" and ds.n_touches("mug-0000") == 6
        digests = {i: ds.stored_digest(i) for i in ds.object_ids}
    facts = json.loads((out / "touches" / "uncertainty-t6.episodes.json").read_text())
    assert facts["bowl-0000"]["touches"] == 6 and facts["bowl-0000"]["policy_s"] >= 0
    # the same command and seed give the same touches, into another file
    again = tmp_path / "again.h5"
    assert main([*argv, "--policy", "uncertainty", "--touches-out", str(again),
                 "--out", str(tmp_path / "res2")]) == 0
    with open_dataset(again) as ds:
        assert {i: ds.stored_digest(i) for i in ds.object_ids} == digests
    # offline re-evaluation of the written touches gives the same EMD
    assert main(["eval", "--data", str(touches), "--method", "hull", "--touches", "6",
                 "--quiet", "--no-figure", "--out", str(tmp_path / "offline")]) == 0
    offline = json.loads((tmp_path / "offline" / "hull" / "t6" / "bowl-0000.json").read_text())
    assert offline["metrics"]["emd"] == result["metrics"]["emd"]
    # the fixed protocol is a column of its own
    assert main([*argv, "--policy", "farthest"]) == 0
    assert (out / "hull+farthest" / "t6" / "bowl-0000.json").exists()


def test_eval_policy_bad_input_is_one_line(small, tmp_path, capsys) -> None:
    base = ["eval", "--data", small, "--method", "hull", "--quiet", "--out", str(tmp_path)]
    assert main([*base, "--policy", "psychic"]) == 2
    assert "unknown policy" in capsys.readouterr().err
    assert main([*base, "--policy", "random", "--touches", "all"]) == 2
    assert "needs a number of touches" in capsys.readouterr().err
    assert main([*base, "--touches-out", str(tmp_path / "x.h5")]) == 2
    assert "--touches-out is for --policy" in capsys.readouterr().err


def test_hull_landings_meet_the_hull_or_fall_back_to_the_nearest_approach() -> None:
    from tactbench.active.policies.points import hull_landings

    cube = np.array([[x, y, z] for x in (-0.2, 0.2) for y in (-0.2, 0.2) for z in (-0.2, 0.2)])
    lines = np.array([[0.6, 0.0, 0.0, -1.0, 0.0, 0.0],    # hits the face x = 0.2
                      [0.6, 0.5, 0.0, -1.0, 0.0, 0.0]])   # passes above the hull
    landing = hull_landings(cube, lines)
    assert np.allclose(landing[0], [0.2, 0.0, 0.0], atol=1e-6)
    assert np.allclose(landing[1], [0.0, 0.5, 0.0], atol=1e-6)  # closest to the centroid
    assert np.allclose(hull_landings(cube[:3], lines)[0], [-0.2, 0.0, 0.0], atol=1e-6)  # no hull
