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


def test_unknown_key_names_the_valid_keys_near_it():
    with pytest.raises(TactbenchError, match="no setting 'steps'; valid keys near it: inner.steps"):
        apply_overrides(Outer(), (("steps", "3"),))
    with pytest.raises(TactbenchError, match="no setting 'depth'"):
        apply_overrides(Outer(), (("inner.depth", "3"),))
    with pytest.raises(TactbenchError, match="'inner' is a group of settings; set one of "
                                             "inner.steps"):
        apply_overrides(Outer(), (("inner", "3"),))


@dataclass(frozen=True)
class Typed:
    steps: int = 10
    lr: float = 1e-3
    on: bool = False
    name: str = "x"
    views: tuple[int, ...] = (1, 2)
    pair: tuple[float, float] | None = None


@pytest.mark.parametrize("key,text,match", [
    ("steps", "abc", "expected a whole number, got 'abc'"),
    ("steps", "1.5", "expected a whole number"),
    ("steps", "true", "expected a whole number"),
    ("lr", "fast", "expected a number"),
    ("on", "1", "expected true or false"),
    ("views", "3", "expected a list like"),
    ("views", "[1, \"a\"]", "expected a whole number, got 'a'"),
    ("pair", "[1, 2, 3]", "expected a list like .* or null"),
])
def test_a_value_of_the_wrong_type_is_one_clear_error(key, text, match):
    with pytest.raises(TactbenchError, match=match):
        apply_overrides(Typed(), ((key, text),))


def test_values_are_converted_to_the_fields_types():
    cfg = apply_overrides(Typed(), (("lr", "1"), ("name", "123"), ("views", "[3, 4, 5]"),
                                    ("pair", "[0.5, 2]"), ("on", "true")))
    assert cfg == Typed(lr=1.0, name="123", views=(3, 4, 5), pair=(0.5, 2.0), on=True)
    assert isinstance(cfg.lr, float) and isinstance(cfg.views, tuple)
    assert apply_overrides(Typed(pair=(1.0, 1.0)), (("pair", "null"),)).pair is None


def test_every_method_config_field_has_a_checkable_type():
    """Each installed method's settings can be type-checked (no unresolvable annotations)."""
    import dataclasses

    from tactbench.eval import registry

    for name in registry.installed():
        config = registry.resolve_config(name, registry.load_method(name), "cpu-fast")
        for key in registry.setting_keys(config):
            *parents, leaf = key.split(".")
            obj = config
            for p in parents:
                obj = getattr(obj, p)
            assert registry._field_type(type(obj), leaf) is not registry.Any, (name, key)
            assert dataclasses.is_dataclass(obj)


@pytest.mark.parametrize("key,text", [("max_points", "abc"), ("max_points", "-5"),
                                      ("max_points", "0")])
def test_poisson_and_hull_refuse_impossible_point_counts(key, text):
    from tactbench.eval import registry

    for name in ("hull", "poisson"):
        base = registry.resolve_config(name, registry.load_method(name), "cpu-fast")
        with pytest.raises(TactbenchError, match="max_points"):
            apply_overrides(base, ((key, text),))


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


def test_the_nested_method_configs_take_typed_dotted_keys():
    from reconstruct.methods.tactile_only import TactileOnlyConfig
    from reconstruct.methods.touchanything import TouchAnythingConfig

    ta = apply_overrides(TouchAnythingConfig(), (
        ("stage1.optimiser.steps", "30"), ("guidance.views.touch_mask", "[0.005, 0.015]"),
        ("guidance.sds.guidance_scale", "3"), ("guidance.prompt", "an airplane")))
    assert ta.stage1.optimiser.steps == 30 and ta.guidance.views.touch_mask == (0.005, 0.015)
    assert ta.guidance.sds.guidance_scale == 3.0 and ta.guidance.prompt == "an airplane"
    ta = apply_overrides(TouchAnythingConfig(), (("stage2.steps", "0"),
                                                 ("stage2.weights.consistency", "50")))
    assert ta.stage2.steps == 0 and ta.stage2.weights.consistency == 50.0
    with pytest.raises(TactbenchError, match="bad stage-2 settings"):
        apply_overrides(TouchAnythingConfig(), (("stage2.deform", "0.6"),))
    with pytest.raises(TactbenchError, match="valid keys near it: stage1.optimiser.steps"):
        apply_overrides(TactileOnlyConfig(), (("stage1.optimiser.step", "3"),))
    with pytest.raises(TactbenchError, match="stage1.sampler.rays=many: expected a whole number"):
        apply_overrides(TactileOnlyConfig(), (("stage1.sampler.rays", "many"),))
    with pytest.raises(TactbenchError, match="sampler settings: need rays >= 1"):
        apply_overrides(TactileOnlyConfig(), (("stage1.sampler.rays", "0"),))


def test_a_group_takes_a_named_preset_and_names_them_when_wrong():
    from reconstruct.guidance import SDSConfig
    from reconstruct.methods.touchanything import TouchAnythingConfig

    ta = apply_overrides(TouchAnythingConfig(), (("guidance.sds", "cpu-fast"),))
    assert ta.guidance.sds == SDSConfig.preset("cpu-fast")
    with pytest.raises(TactbenchError, match=r"a preset \(paper, paper-stage2, cpu-fast, "
                                             r"prior-cpu-fast\) or one of guidance.sds."):
        apply_overrides(TouchAnythingConfig(), (("guidance.sds", "fast"),))
