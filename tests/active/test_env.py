"""The active-touch env: Gymnasium's checker, generate's own touches, rejections, the sealed
ground truth."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from tactbench.active import ENV_ID, ActiveTouchEnv, GroundTruthAccess, load_policy, run_episode
from tactbench.contact import ContactConfig, simulate_contacts
from tactbench.errors import TactbenchError
from tactbench.pipeline import GenerateConfig, simulate_object
from tactbench.seeding import object_seed
from tactbench.sensor.calibration import load_calibration
from tactbench.sensor.presets import get_sensor
from tactbench.shapes import load_object_mesh, resolve_shapes

CONFIG = GenerateConfig(contact=ContactConfig(touches=6))


@pytest.fixture(scope="module")
def env() -> ActiveTouchEnv:
    return ActiveTouchEnv(shapes="bowl,mug", touches=6, config=CONFIG)


def test_check_env_passes() -> None:
    env = ActiveTouchEnv(shapes="mug", touches=3, config=CONFIG)
    check_env(env, skip_render_check=True)
    cont = ActiveTouchEnv(shapes="mug", touches=3, config=CONFIG, action="continuous",
                          perception="image")
    check_env(cont, skip_render_check=True)


def test_registered_id_makes_the_env() -> None:
    env = gymnasium.make(ENV_ID, shapes="ci", touches=2)
    obs, info = env.reset(seed=0, options={"object": "jar-0000"})
    assert info["object_id"] == "jar-0000" and info["candidates"].shape == (10, 6)
    assert env.observation_space.contains(obs)
    env.close()


def test_requesting_generates_candidates_gives_generates_touches(env: ActiveTouchEnv) -> None:
    """Requested in generate's stored order, every array equals the dataset's, image noise
    included."""
    spec = next(s for s in resolve_shapes("mug") if s.object_id == "mug-0000")
    sensor = get_sensor(CONFIG.sensor)
    record = simulate_object(spec, CONFIG, load_calibration("default", sensor))
    mesh, _ = load_object_mesh(spec)
    mesh.apply_scale(CONFIG.scale)
    contacts = simulate_contacts(mesh, np.zeros(3), sensor, CONFIG.contact,
                                 object_seed(CONFIG.seed, spec.object_id))
    _, info = env.reset(options={"object": "mug-0000"})
    assert np.array_equal(info["no_contact"], record.touches.no_contact)
    for i in contacts.candidate:
        obs, reward, terminated, truncated, step_info = env.step(int(i))
        assert obs["valid"] == 1 and reward == 0.0 and not truncated
    assert terminated
    got, want = step_info["touches"], record.touches
    for name in ("rgb", "height", "gel", "depth", "normal", "mask", "pose", "press_depth",
                 "contact_area", "contact_point"):
        assert np.array_equal(got[name], getattr(want, name)), name
    assert np.array_equal(obs["depth"], want.depth[-1])


def test_rejected_requests_are_flagged_without_an_image(env: ActiveTouchEnv) -> None:
    cont = ActiveTouchEnv(shapes="bowl", touches=2, config=CONFIG, action="continuous")
    cont.reset(options={"object": "bowl-0000"})
    away = np.array([0.0, 0.9, 0.0, 0.0, 1.0, 0.0])  # moving away from the object
    obs, _, terminated, truncated, info = cont.step(away)
    assert obs["valid"] == 0 and not obs["image"].any() and info["rejected"] == "occluded"
    assert len(info["touches"]["rgb"]) == 0 and not terminated and not truncated
    down = np.array([0.0, 0.9, 0.0, 0.0, -1.0, 0.0])  # straight down into the bowl
    obs, _, _, _, info = cont.step(down)
    assert obs["valid"] == 1 and info["rejected"] is None and obs["image"].any()
    point = info["touches"]["contact_point"][0] / CONFIG.scale
    assert np.abs(point[[0, 2]]).max() < 0.01 and point[1] < 0.0  # the floor, inside the bowl
    with pytest.raises(TactbenchError, match="direction is zero"):
        cont.step(np.zeros(6))


def test_a_continuous_request_on_a_candidates_line_touches_near_it(env: ActiveTouchEnv) -> None:
    _, info = env.reset(options={"object": "bowl-0000"})
    first = int(info["protocol_order"][0])
    obs_d, *_ = env.step(first)
    cont = ActiveTouchEnv(shapes="bowl", touches=6, config=CONFIG, action="continuous")
    _, info_c = cont.reset(options={"object": "bowl-0000"})
    obs_c, *_ = cont.step(info_c["candidates"][first])
    assert obs_d["valid"] == obs_c["valid"] == 1
    assert np.allclose(obs_d["pose"][:3, 3], obs_c["pose"][:3, 3], atol=1e-3)


def test_ground_truth_is_sealed_from_policies(env: ActiveTouchEnv) -> None:
    for name in ("farthest", "random", "uncertainty"):
        episode = run_episode(env, load_policy(name), "bowl-0000", seed=0)
        assert len(episode.touches) == 6, name
    with pytest.raises(GroundTruthAccess):
        env._truth.scene  # noqa: B018 - reading it outside the simulator must raise

    class Peeking:
        name, needs_truth, batch = "peek", False, 1

        def reset(self, info, rng):
            pass

        def choose(self, history, n):
            return [int(np.argmax(env._truth.candidates.points[:, 1]))]

    with pytest.raises(GroundTruthAccess):
        run_episode(env, Peeking(), "bowl-0000")


def test_bad_settings_get_one_line() -> None:
    with pytest.raises(TactbenchError, match="perception"):
        ActiveTouchEnv(shapes="mug", perception="xray")
    with pytest.raises(TactbenchError, match="not in this env"):
        ActiveTouchEnv(shapes="mug", touches=2).reset(options={"object": "vase-0000"})
    env = ActiveTouchEnv(shapes="mug", touches=2, config=CONFIG)
    with pytest.raises(TactbenchError, match="reset"):
        env.step(0)
    env.reset()
    with pytest.raises(TactbenchError, match="candidate index"):
        env.step(10**6)
