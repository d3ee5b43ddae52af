"""The convex-hull pseudo-category of the prior's training set and the negative prompt."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tiny_prior import tiny_model

from reconstruct.guidance import GuidanceConfig, SDSConfig, build_guidance
from reconstruct.guidance.config import negative_prompt
from reconstruct.guidance.prior import (
    PriorGuidance,
    Vocabulary,
    to_prior_input,
)
from reconstruct.guidance.prior.data import (
    HULL,
    PriorDataConfig,
    class_prompt,
    hull_caption,
    parse_categories,
    render_shape_views,
)
from reconstruct.guidance.sds import score_distillation
from tactbench.errors import TactbenchError
from tactbench.shapes import PRIOR_CATEGORIES


def test_hull_prompts_and_categories() -> None:
    assert class_prompt(HULL) == "a convex hull" and class_prompt("mug") == "a mug"
    assert hull_caption("airplane") == "a convex hull of an airplane"
    assert parse_categories("all,hull") == (*PRIOR_CATEGORIES, HULL)
    assert parse_categories("mug, hull") == ("mug", HULL)
    assert PriorDataConfig(categories=("mug", HULL)).categories[-1] == HULL
    with pytest.raises(TactbenchError, match="unknown prior categories teapot"):
        PriorDataConfig(categories=("teapot",))
    assert negative_prompt("a convex hull of {prompt}", "a mug") == "a convex hull of a mug"
    assert negative_prompt("", "a mug") == ""


def test_hull_renders_fill_the_hollow_of_a_bowl() -> None:
    """The hull of a bowl covers its opening: from every view at least as many pixels are
    object, and the views differ where the bowl is open."""
    cfg = PriorDataConfig(views=6, resolution=24)
    shape, cap = render_shape_views("bowl", 10000, cfg, np.random.default_rng(0))
    hull, hcap = render_shape_views("bowl", 10000, cfg, np.random.default_rng(0), hull=True)
    assert hcap == "a convex hull of a bowl" and cap != hcap
    covered = lambda im: (im < 250).any(-1).sum((1, 2))  # noqa: E731 - a one-line helper
    assert (covered(hull) >= covered(shape) - 3).all()
    assert np.abs(hull.astype(int) - shape.astype(int)).mean() > 2


def test_the_negative_prompt_is_cfgs_unconditional_branch() -> None:
    m = tiny_model(0, Vocabulary.from_captions(["a mug", "a convex hull of a mug"]))
    with torch.no_grad():  # zero-initialised layers (output, prompt modulation) made live
        for p in m.parameters():
            if not p.any():
                p.normal_(0, 0.1)
    cfg = SDSConfig.preset("cpu-fast")
    images = torch.rand(2, 3, 16, 16)
    guid = PriorGuidance(model=m, config=cfg, negative="a convex hull of {prompt}")
    out = guid(images, "a mug", 0, torch.Generator().manual_seed(3))
    want = score_distillation(to_prior_input(images, 16), m, m.alphas_cumprod,
                              m.embed(["a mug"]), m.embed(["a convex hull of a mug"]), cfg, 0,
                              torch.Generator().manual_seed(3))
    plain = PriorGuidance(model=m, config=cfg)(images, "a mug", 0,
                                               torch.Generator().manual_seed(3))
    assert float(out.loss) == pytest.approx(float(want.loss), rel=1e-6)
    assert abs(float(plain.loss) - float(out.loss)) > 1e-6
    assert out.info["unknown_words"] == []
    built = build_guidance(GuidanceConfig(negative="a convex hull of {prompt}"))
    assert built.negative == "a convex hull of {prompt}"
