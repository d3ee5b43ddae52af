"""reconstruct.stage1.config: the nested config, its profiles and its checks."""

from __future__ import annotations

import pytest

from reconstruct.methods.tactile_only import TactileOnlyConfig
from reconstruct.methods.touchanything import TouchAnythingConfig
from reconstruct.stage1 import LossWeights, SamplerConfig, Stage1Config
from tactbench.errors import TactbenchError


def test_profiles_are_the_documented_values():
    fast, paper = Stage1Config.profile("cpu-fast"), Stage1Config.profile("paper")
    assert (paper.optimiser.steps, paper.sampler.rays, paper.losses.depth,
            paper.losses.sdf) == (7000, 16384, 20.0, 12000.0)
    assert paper.losses.normal == (0.1, 4.0) and paper.losses.normal_ramp_steps == 6000
    assert paper.field.grid.log2_table == 20 and paper.renderer.band_samples == 64
    assert (paper.init.kind, paper.meshing.resolution) == ("sphere", 256)
    assert fast.optimiser.steps < paper.optimiser.steps and fast.init.kind == "hull"
    assert fast == Stage1Config()


def test_guidance_belongs_to_touchanything_alone():
    assert set(TactileOnlyConfig.profiles()) == set(TouchAnythingConfig.profiles()) == {
        "cpu-fast", "paper"}
    assert not any("guidance" in k or "sds" in k for k in TactileOnlyConfig().to_dict()["stage1"])
    ta, paper = TouchAnythingConfig.profile("cpu-fast"), TouchAnythingConfig.profile("paper")
    assert ta.stage1.optimiser.steps == 700 and ta.guidance.start == 500
    assert (ta.guidance.grad_ratio, ta.guidance.views.count, ta.guidance.views.size,
            ta.guidance.views.trace_grid, ta.guidance.sds.guidance_scale) == (0.3, 2, 32, 64, 1.5)
    assert ta.stage1.renderer.band_samples == 8 and paper.guidance.views.trace_grid == 0
    assert (paper.guidance.start, paper.guidance.weight, paper.guidance.views.count,
            paper.guidance.views.size, paper.guidance.sds.guidance_scale) == (
        1000, 0.01, 8, 64, 35.0)


@pytest.mark.parametrize("build,match", [
    (lambda: SamplerConfig(normal_rays=10, rays=5), "sampler settings"),
    (lambda: LossWeights(kind="l3"), "loss settings"),
    (lambda: Stage1Config.profile("gpu"), "unknown stage-1 profile 'gpu'; use one of"),
    (lambda: TouchAnythingConfig.profile("fast"), "unknown TouchAnythingConfig profile"),
])
def test_impossible_settings_are_one_clear_error(build, match):
    with pytest.raises(TactbenchError, match=match):
        build()
