"""Extra prior-only shapes (airplane, can, cup, lamp, tin, vase): invariants and key parts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import shapely
from shape_checks import assert_normalised_solid, first_hit_down, section, section_width, shape

from tactbench.errors import TactbenchError
from tactbench.shapes import (
    ALL_CATEGORIES,
    CATEGORIES,
    EXTRA_CATEGORIES,
    PRIOR_CATEGORIES,
    PRIOR_PROMPTS,
    PROMPTS,
    aircraft,
    containers,
    cups,
    describe,
    hollowware,
    lamp,
    make_shape,
    rng_for,
    sample_params,
)
from tactbench.shapes import procedural as proc
from tactbench.shapes.loft import airfoil_ring, loft, rounded_rect_ring

SEEDS = (0, 1, 2, 3, 10000)
STYLES = {
    "airplane": set(aircraft.STYLES),
    "can": set(containers.CAN_STYLES),
    "cup": set(cups.CUP_STYLES),
    "lamp": set(lamp.STYLES),
    "tin": set(containers.TIN_STYLES),
    "vase": set(hollowware.VASE_STYLES),
}


def test_category_lists_and_prompts():
    assert EXTRA_CATEGORIES == ("airplane", "can", "cup", "lamp", "tin", "vase")
    assert PRIOR_CATEGORIES == CATEGORIES + EXTRA_CATEGORIES
    assert not set(CATEGORIES) & set(EXTRA_CATEGORIES)
    assert PROMPTS == {c: f"a {c}" for c in CATEGORIES}  # the benchmark prompts are unchanged
    assert set(PRIOR_PROMPTS) == set(PRIOR_CATEGORIES)
    assert all(PRIOR_PROMPTS[c] == PROMPTS[c] for c in CATEGORIES)
    assert PRIOR_PROMPTS["airplane"] == "an airplane"
    assert [PRIOR_PROMPTS[c] for c in EXTRA_CATEGORIES[1:]] == [
        "a can",
        "a cup",
        "a lamp",
        "a tin",
        "a vase",
    ]


def test_loft_helpers():
    ring = rounded_rect_ring(3.0, 2.0, 0.5, 16)
    poly = shapely.Polygon(ring)
    assert poly.is_valid and abs(poly.area - (24.0 - (4 - np.pi) * 0.25)) < 0.02
    rings = [np.column_stack([ring[:, 0], np.full(len(ring), y), ring[:, 1]]) for y in (0, 1, 3)]
    solid = loft(np.asarray(rings))
    assert solid.is_watertight and solid.is_winding_consistent
    assert abs(solid.volume - 3.0 * poly.area) < 1e-9
    af = airfoil_ring(0.12)
    assert shapely.Polygon(af).is_valid
    assert abs(2 * af[:, 1].max() - 0.12) < 0.003  # the maximum thickness is 12 % of the chord


@pytest.mark.parametrize("category", EXTRA_CATEGORIES)
@pytest.mark.parametrize("seed", SEEDS)
def test_mesh_invariants(category, seed):
    assert_normalised_solid(shape(category, seed), max_faces=30_000)


@pytest.mark.parametrize("category", EXTRA_CATEGORIES)
def test_deterministic_and_varied(category):
    a, b = make_shape(category, 3), make_shape(category, 3)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert sample_params(category, 3) == sample_params(category, 3)
    assert np.array_equal(rng_for(category, 3).random(4), rng_for(category, 3).random(4))
    feats = [np.r_[shape(category, s).extents, shape(category, s).volume] for s in SEEDS]
    for i in range(len(feats)):
        for j in range(i + 1, len(feats)):
            assert np.abs(feats[i] - feats[j]).max() > 1e-3, (SEEDS[i], SEEDS[j])
    assert len({sample_params(category, s) for s in range(8)}) == 8
    n = len(STYLES[category])
    assert {sample_params(category, s).style for s in range(n)} == STYLES[category]


@pytest.mark.parametrize("category", EXTRA_CATEGORIES)
def test_params_frozen_and_captions(category):
    p = sample_params(category, 5)
    assert dataclasses.is_dataclass(p)
    with pytest.raises(dataclasses.FrozenInstanceError):
        setattr(p, dataclasses.fields(p)[0].name, 1.0)
    captions = [describe(category, s) for s in range(12)]
    assert len(set(captions)) >= 4
    for text in captions:
        assert category in text.lower() and text.startswith(("a ", "an "))
        assert 20 < len(text) < 200
        assert "  " not in text and not text.endswith((",", " "))


@pytest.mark.parametrize("seed", range(8))
def test_airplane_has_fuselage_wings_and_tail(seed):
    m = shape("airplane", seed)
    span, length = m.extents[0], m.extents[2]  # wings along x, nose along +z
    assert 0.5 < span / length < 3.0
    z0 = m.bounds[0, 2]
    fuselage_w = section_width(m, 2, z0 + 0.9 * length, along=0)
    assert 0.0 < fuselage_w < 0.25 * span
    fuselage_h = section_width(m, 2, z0 + 0.9 * length, along=1)
    tail_h = section_width(m, 2, z0 + 0.1 * length, along=1)  # through the fin
    assert tail_h > 1.4 * fuselage_h
    # a main wing on each side: some section across the middle reaches far out to both sides
    reach = []
    for f in np.linspace(0.2, 0.8, 13):
        xs = np.asarray(section(m, 2, z0 + f * length).vertices)[:, 0]
        reach.append(min(-xs.min(), xs.max()))
    assert max(reach) > 0.35 * span


@pytest.mark.parametrize("category", ["cup", "vase"])
@pytest.mark.parametrize("seed", range(8))
def test_open_cavity(category, seed):
    m = shape(category, seed)
    top, height = m.bounds[1, 1], m.extents[1]
    assert first_hit_down(m, 0.004, 0.003) < top - 0.2 * height


@pytest.mark.parametrize("category", ["can", "tin"])
@pytest.mark.parametrize("seed", range(4))
def test_closed_tops(category, seed):
    m = shape(category, seed)
    assert first_hit_down(m, 0.013, 0.007) > m.bounds[1, 1] - 0.1 * m.extents[1]


@pytest.mark.parametrize("seed", [2, 5, 8, 11])
def test_teacup_handle_has_a_hole(seed):
    p = sample_params("cup", seed)
    assert p.style == "teacup"
    m = shape("cup", seed)
    if p.handle:
        assert m.euler_number <= 0  # genus >= 1
        assert m.extents[0] > m.extents[2] + 0.05
    else:
        assert abs(m.extents[0] - m.extents[2]) < 0.01


@pytest.mark.parametrize("seed", range(6))
def test_can_is_round_and_ribs_show(seed):
    m = shape("can", seed)
    assert abs(m.extents[0] - m.extents[2]) < 0.02 * m.extents[0]
    p = sample_params("can", seed)
    raw = proc.build_raw("can", p)
    r = p.height / (2 * p.aspect)
    levels = np.linspace(0.3, 0.7, 41) * p.height
    widths = np.array([section_width(raw, 1, y) for y in levels])
    if p.style == "food" and p.ribs:
        assert widths.max() - widths.min() > 0.5 * p.rib_depth * 2 * r
    elif p.style != "food":
        assert widths.max() - widths.min() < 0.01 * r


@pytest.mark.parametrize("seed", range(8))
def test_tin_is_a_lidded_rounded_box(seed):
    p = sample_params("tin", seed)
    raw = proc.build_raw("tin", p)
    h = p.height_ratio * p.width
    sec = section(raw, 1, 0.3 * h)
    planar, _ = sec.to_2D()
    w, d = p.width, p.depth_ratio * p.width
    ratio = planar.area / (w * d)
    assert 0.75 < ratio <= 1.0 + 1e-6  # a rounded rectangle (or stadium) footprint
    body_w = section_width(raw, 1, 0.3 * h)
    lid_w = section_width(raw, 1, h * (1 - 0.5 * p.lid_fraction))
    assert abs(body_w - w) < 0.01 * w and lid_w > body_w  # the lid stands out


@pytest.mark.parametrize("seed", range(8))
def test_lamp_shade_wider_than_stem(seed):
    p = sample_params("lamp", seed)
    raw = proc.build_raw("lamp", p)
    h = p.height
    rm, rs = p.shade_radius * h, p.stem_radius * h
    if p.style == "desk":
        loops = section(raw, 1, raw.bounds[0, 1] + 0.15 * h).discrete
        sizes = [np.ptp(loop[:, [0, 2]], axis=0).max() for loop in loops]
        assert min(sizes) < 2.5 * rs  # the thin lower arm
        assert raw.bounds[1, 0] > p.base_radius * h + rm  # the head reaches out along +x
        return
    y1 = h - (0.05 * h if p.finial else 0.0)
    y0 = y1 - p.shade_height * h
    shade_w = section_width(raw, 1, y0 + 0.02 * h)
    stem_w = section_width(raw, 1, y0 - 0.03 * h)
    assert shade_w > 1.9 * rm and stem_w < 2.6 * rs and shade_w > 5 * stem_w


@pytest.mark.parametrize("seed", range(8))
def test_revolved_profiles_are_simple(seed):
    for fn, cat in [
        (containers.can_profile, "can"),
        (cups.cup_profile, "cup"),
        (hollowware.vase_profile, "vase"),
    ]:
        prof = fn(sample_params(cat, seed))
        assert shapely.Polygon(prof).is_valid, (cat, seed)
        assert prof[:, 0].min() >= 0.0


def test_bad_category_lists_all():
    with pytest.raises(TactbenchError, match=", ".join(ALL_CATEGORIES)):
        make_shape("kettle", 0)
    with pytest.raises(TactbenchError, match="non-negative integer"):
        make_shape("airplane", -1)
