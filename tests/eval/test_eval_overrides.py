"""--set KEY=VALUE overrides of a method's config."""

from dataclasses import dataclass, field

import pytest

from tactbench.errors import TactbenchError
from tactbench.eval.registry import apply_overrides


@dataclass(frozen=True)
class Inner:
    steps: int = 10


@dataclass(frozen=True)
class Outer:
    guidance: str = "prior"
    weight: float = 1.0
    inner: Inner = field(default_factory=Inner)


def test_overrides_parse_json_and_dotted_paths():
    cfg = apply_overrides(Outer(), (("guidance", "sd"), ("weight", "0.25"), ("inner.steps", "3")))
    assert cfg == Outer(guidance="sd", weight=0.25, inner=Inner(steps=3))
    assert Outer() == Outer(guidance="prior")  # the original is untouched


def test_unknown_field_names_the_fields():
    with pytest.raises(TactbenchError, match="no field 'steps'.*guidance, inner, weight"):
        apply_overrides(Outer(), (("steps", "3"),))
    with pytest.raises(TactbenchError, match="no field 'depth'"):
        apply_overrides(Outer(), (("inner.depth", "3"),))


def test_overrides_reach_only_the_methods_that_have_the_field():
    from tactbench.eval.registry import applicable_overrides

    pairs = (("guidance", "sd"), ("inner.steps", "3"), ("max_points", "5"))
    assert applicable_overrides(Outer(), pairs) == pairs[:2]
    assert applicable_overrides(Inner(), pairs) == ()


def test_plan_refuses_an_override_no_method_has(tmp_path):
    import numpy as np
    import trimesh

    from tactbench.dataset import DatasetWriter, ObjectRecord, TouchSet
    from tactbench.eval.metrics import MetricConfig
    from tactbench.eval.runner import plan

    ball = trimesh.creation.icosphere(2)
    touches = TouchSet(rgb=np.zeros((1, 2, 2, 3), np.uint8), height=np.zeros((1, 2, 2), np.float32),
                       gel=np.zeros((1, 2, 2), np.float32), depth=np.zeros((1, 2, 2), np.float32),
                       normal=np.zeros((1, 2, 2, 3), np.float32), mask=np.ones((1, 2, 2), bool),
                       pose=np.eye(4)[None], press_depth=np.ones(1, np.float32) * 1e-3,
                       contact_area=np.ones(1, np.float32), contact_point=np.zeros((1, 3)))
    rec = ObjectRecord(object_id="b", category="ball", prompt="a ball", source="test", seed=0,
                       scale=0.1, vertices=ball.vertices, faces=ball.faces, touches=touches)
    path = tmp_path / "b.h5"
    with DatasetWriter(path, {"sensor": {}, "config": {}, "calibration": {}}) as w:
        w.write(rec)
    jobs, _, _ = plan(str(path), ["hull", "poisson"], [None], "cpu-fast", 0, str(tmp_path),
                      MetricConfig(), overrides=(("depth", "5"),))
    assert [j.overrides for j in jobs] == [(), (("depth", "5"),)]
    with pytest.raises(TactbenchError, match="none of the methods hull, poisson has"):
        plan(str(path), ["hull", "poisson"], [None], "cpu-fast", 0, str(tmp_path),
             MetricConfig(), overrides=(("guidance", "sd"),))
