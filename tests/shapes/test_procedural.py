"""Procedural shapes: mesh invariants, determinism, variation and category-specific parts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from shape_checks import assert_normalised_solid, first_hit_down, section_width, shape

from tactbench.errors import TactbenchError
from tactbench.shapes import CATEGORIES, PROMPTS, describe, make_shape, sample_params
from tactbench.shapes import procedural as proc
from tactbench.shapes.guitar import body_outline

SEEDS = (0, 1, 2, 10000)


def test_categories_and_prompts():
    assert CATEGORIES == ("bottle", "bowl", "camera", "guitar", "jar", "mug")
    assert PROMPTS == {c: f"a {c}" for c in CATEGORIES}


@pytest.mark.parametrize("category", CATEGORIES)
@pytest.mark.parametrize("seed", SEEDS)
def test_mesh_invariants(category, seed):
    assert_normalised_solid(shape(category, seed), max_faces=50_000)


@pytest.mark.parametrize("category", CATEGORIES)
def test_deterministic(category):
    a, b = make_shape(category, 3), make_shape(category, 3)
    assert np.array_equal(a.vertices, b.vertices)
    assert np.array_equal(a.faces, b.faces)
    assert sample_params(category, 3) == sample_params(category, 3)
    assert describe(category, 3) == describe(category, 3)


@pytest.mark.parametrize("category", CATEGORIES)
def test_seeds_vary(category):
    ext = [shape(category, s).extents for s in SEEDS]
    for i in range(len(ext)):
        for j in range(i + 1, len(ext)):
            assert np.abs(ext[i] - ext[j]).max() > 1e-3, (SEEDS[i], SEEDS[j])
    params = {sample_params(category, s) for s in range(6)}
    assert len(params) == 6


@pytest.mark.parametrize("category", CATEGORIES)
def test_params_frozen_and_describe(category):
    p = sample_params(category, 5)
    assert dataclasses.is_dataclass(p)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(p, dataclasses.fields(p)[0].name, 1.0)
    captions = {describe(category, s) for s in range(6)}
    assert len(captions) >= 2
    for text in captions:
        assert category in text.lower() and text.startswith(("a ", "an "))
        assert 20 < len(text) < 200


def test_styles_cycle_with_seed():
    styles = {sample_params("camera", s).style for s in range(4)}
    assert styles == {"dslr", "mirrorless", "compact", "rangefinder"}
    assert {sample_params("guitar", s).style for s in range(3)} == {
        "acoustic",
        "classical",
        "electric",
    }
    assert {sample_params("jar", s).lid for s in range(3)} == {"screw", "dome", "stopper"}
    assert {sample_params("mug", s).handle_shape for s in range(4)} == {
        "round",
        "D",
        "ear",
        "square",
    }


@pytest.mark.parametrize("category", ["bowl", "mug"])
@pytest.mark.parametrize("seed", SEEDS)
def test_open_cavity(category, seed):
    m = shape(category, seed)
    top, height = m.bounds[1, 1], m.extents[1]
    # first hit from above the centre is the inner floor, well below the rim
    assert first_hit_down(m, 0.013, 0.007) < top - 0.2 * height


def test_cavity_probe_sees_closed_tops():
    m = shape("jar", 0)  # a closed, lidded solid: the probe must stop at the lid
    assert first_hit_down(m, 0.013, 0.007) > m.bounds[1, 1] - 0.1 * m.extents[1]


@pytest.mark.parametrize("seed", SEEDS)
def test_mug_handle_has_a_hole(seed):
    m = shape("mug", seed)
    assert m.euler_number <= 0  # genus >= 1
    # the section through the handle plane shows the hole between handle and wall
    sec = m.section(plane_origin=[0, 0, 0], plane_normal=[0, 0, 1])
    planar, _ = sec.to_2D()
    holes = sum(len(p.interiors) for p in planar.polygons_full)
    assert holes >= 1
    # the handle sticks out along x beyond the round body (whose x and z extents are equal)
    assert m.extents[0] > m.extents[2] + 0.05


@pytest.mark.parametrize("seed", [0, 1, 2, 5, 10000])
def test_guitar_neck_is_thin(seed):
    m = shape("guitar", seed)
    lo, hi = m.bounds[0, 1], m.bounds[1, 1]
    levels = np.linspace(lo + 0.02, hi - 0.02, 40)
    body_width = max(section_width(m, 1, y) for y in levels)
    assert body_width > 0.2
    for frac in (0.6, 0.7):
        w = section_width(m, 1, lo + frac * (hi - lo))
        assert 0.0 < w < 0.25 * body_width
    # also at the middle of the neck, located from the parameters in centimetres
    p = sample_params("guitar", seed)
    raw = proc.build_raw("guitar", p)
    marks = body_outline(p)[1]
    neck_w = section_width(raw, 1, marks["length"] + 0.5 * p.neck_length)
    assert 0.0 < neck_w < 0.2 * p.lower_width


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 10000])
def test_camera_lens_protrudes(seed):
    m = shape("camera", seed)
    zlo, zhi = m.bounds[:, 2]
    zr = zhi - zlo
    width = m.extents[0]
    lens = section_width(m, 2, zhi - 0.1 * zr)
    body = section_width(m, 2, zlo + 0.25 * zr)
    assert 0.0 < lens < 0.6 * width
    assert body > 0.9 * width
    p = sample_params("camera", seed)
    depth = p.depth_ratio * p.width
    assert p.lens_length * p.width > 0.3 * depth  # lens longer than a third of the body depth


def test_bad_category_and_seed():
    with pytest.raises(TactbenchError, match="bottle, bowl, camera, guitar, jar, mug"):
        make_shape("kettle", 0)
    with pytest.raises(TactbenchError, match="non-negative integer"):
        make_shape("mug", -1)
    with pytest.raises(TactbenchError, match="non-negative integer"):
        sample_params("mug", 1.5)
    with pytest.raises(TactbenchError, match="unknown shape category"):
        describe("kettle", 0)
