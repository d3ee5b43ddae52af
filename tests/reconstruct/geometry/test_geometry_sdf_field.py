"""SDFField: sphere bias at init, world scaling, normals (differences vs autograd), fitting."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from reconstruct.geometry import (
    SceneBound,
    SDFField,
    SDFFieldConfig,
    SmoothedNormals,
    get_sdf_profile,
)
from reconstruct.geometry.hash_grid import HashGridConfig
from tactbench.errors import TactbenchError

BOUND = SceneBound(np.array([0.1, -0.2, 0.05]), 0.1)
TARGET_C = torch.tensor([0.11, -0.2, 0.045])
TARGET_R = 0.04


def target_sdf(x: torch.Tensor) -> torch.Tensor:
    return (x - TARGET_C).norm(dim=1) - TARGET_R


def points(n: int, seed: int) -> torch.Tensor:
    g = torch.Generator().manual_seed(seed)
    return BOUND.from_unit(torch.rand(n, 3, generator=g) * 2 - 1).float()


def angles_deg(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    return torch.rad2deg(torch.acos((a * b).sum(1).clamp(-1, 1)))


def with_config(field: SDFField, **changes) -> SDFField:
    other = SDFField(dataclasses.replace(field.config, **changes), field.bound)
    other.load_state_dict(field.state_dict())
    other.set_step(field._step)
    return other


@pytest.fixture(scope="module")
def fitted() -> tuple[SDFField, float, float]:
    """cpu-fast field fitted to the target sphere for 200 steps (AdamW, paper learning rates).

    Runs on one torch thread: on this shared 2-core machine two threads stall when another
    process holds a core (measured 2.4 s quiet vs 54 s under load with 2 threads).
    """
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        return _fit()
    finally:
        torch.set_num_threads(threads)


def _fit() -> tuple[SDFField, float, float]:
    field = SDFField(get_sdf_profile("cpu-fast"), BOUND, seed=0)
    opt = torch.optim.AdamW(field.param_groups(1e-2, 1e-3), betas=(0.9, 0.99), eps=1e-15,
                            weight_decay=0.0)
    test = points(4000, 99)
    with torch.no_grad():
        before = (field.sdf(test) - target_sdf(test)).abs().mean().item()
    for step in range(200):
        field.set_step(step)
        x = points(1024, step)
        loss = (field.sdf(x) - target_sdf(x)).abs().mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        after = (field.sdf(test) - target_sdf(test)).abs().mean().item()
    return field, before, after


def test_init_is_the_bias_sphere_in_world_metres():
    field = SDFField(get_sdf_profile("cpu-fast"), BOUND)
    x = points(2000, 0)
    sphere = (x.double() - torch.tensor(BOUND.centre)).norm(dim=1) - 0.5 * BOUND.radius
    s = field.sdf(x)
    assert s.shape == (2000,) and s.dtype == torch.float32
    assert (s.double() - sphere).abs().max().item() < 1e-3 * BOUND.radius
    paper = SDFField(get_sdf_profile("paper"), BOUND)
    assert (paper.sdf(x[:200]).double() - sphere[:200]).abs().max().item() < 1e-3 * BOUND.radius


@pytest.mark.parametrize(
    "normals, fd_points, max_deg, grad_tol",
    # central differences are second-order, the tetrahedral stencil first-order in eps
    [("finite-difference", 6, 0.5, 1e-2), ("finite-difference", 4, 5.0, 0.1),
     ("autograd", 6, 0.05, 2e-3)],
)
def test_init_normals_are_radial(normals, fd_points, max_deg, grad_tol):
    cfg = dataclasses.replace(get_sdf_profile("cpu-fast"), normals=normals, fd_points=fd_points)
    field = SDFField(cfg, BOUND)
    g = torch.Generator().manual_seed(1)  # a shell around the bias sphere, |u| in [0.3, 0.8]
    u = torch.randn(1000, 3, generator=g)
    u = u / u.norm(dim=1, keepdim=True) * (0.3 + 0.5 * torch.rand(1000, 1, generator=g))
    x = BOUND.from_unit(u)
    s, n = field.sdf_and_normal(x)
    radial = torch.nn.functional.normalize(u, dim=1)
    assert angles_deg(n, radial).max().item() < max_deg
    torch.testing.assert_close(n.norm(dim=1), torch.ones(1000), atol=1e-5, rtol=0)
    torch.testing.assert_close(s, field.sdf(x), atol=1e-7, rtol=0)
    g = field.gradient(x)
    torch.testing.assert_close(g.norm(dim=1), torch.ones(1000), atol=grad_tol, rtol=0)


def test_fitting_reduces_the_error(fitted):
    _, before, after = fitted
    assert before > 5e-3  # initial sphere 0.05 m vs the 0.04 m target, shifted
    assert after < 1e-3 and after < 0.1 * before


def test_finite_difference_normals_agree_with_autograd(fitted):
    field, _, _ = fitted
    x = points(4000, 7)
    x = x[target_sdf(x).abs() < 0.01]
    fd = with_config(field, fd_schedule="anneal", fd_eps_start=1e-4, fd_eps_end=1e-4)
    ag = with_config(field, normals="autograd")
    s1, n1 = fd.sdf_and_normal(x)
    s2, n2 = ag.sdf_and_normal(x)
    torch.testing.assert_close(s1, s2)
    ang = angles_deg(n1, n2)
    assert ang.mean().item() < 1.0 and ang.quantile(0.9).item() < 1.0
    # both are close to the target's normals (a coarse 4-level field after 200 steps)
    true_n = torch.nn.functional.normalize(x - TARGET_C, dim=1)
    assert angles_deg(n2, true_n).mean().item() < 10.0
    assert angles_deg(field.sdf_and_normal(x)[1], true_n).mean().item() < 10.0


@pytest.mark.parametrize("normals", ["finite-difference", "autograd"])
def test_eikonal_and_normal_losses_backpropagate(normals):
    cfg = dataclasses.replace(get_sdf_profile("cpu-fast"), normals=normals)
    field = SDFField(cfg, BOUND)
    with torch.no_grad():
        field.encoding.table.uniform_(-0.1, 0.1)
    x = points(256, 3)
    _, n = field.sdf_and_normal(x)
    loss = ((field.gradient(x).norm(dim=1) - 1) ** 2).mean() + (1 - n[:, 2]).mean()
    loss.backward()
    assert field.encoding.table.grad.abs().sum() > 0
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in field.mlp.parameters())
    with torch.no_grad():  # evaluation without a graph still works in both modes
        s, n = field.sdf_and_normal(x)
    assert not s.requires_grad and not n.requires_grad and torch.all(torch.isfinite(n))


def test_finite_difference_step_schedules():
    cfg = get_sdf_profile("cpu-fast")
    field = SDFField(cfg, BOUND)
    res = field.encoding.resolutions
    assert field.fd_eps == pytest.approx(2.0 / res[cfg.grid.start_level - 1])
    field.set_step(10**6)
    assert field.fd_eps == pytest.approx(2.0 / res[-1])
    assert field.fd_eps_world == pytest.approx(field.fd_eps * BOUND.radius)
    ann = SDFField(dataclasses.replace(cfg, fd_schedule="anneal", fd_eps_start=0.1,
                                       fd_eps_end=0.001, fd_anneal_steps=100), BOUND)
    seen = []
    for step in (0, 50, 100, 500):
        ann.set_step(step)
        seen.append(ann.fd_eps)
    assert seen == pytest.approx([0.1, 0.01, 0.001, 0.001])


def test_same_seed_same_field():
    a = SDFField(get_sdf_profile("cpu-fast"), BOUND, seed=3)
    b = SDFField(get_sdf_profile("cpu-fast"), BOUND, seed=3)
    c = SDFField(get_sdf_profile("cpu-fast"), BOUND, seed=4)
    for (name, p), q, r in zip(a.state_dict().items(), b.state_dict().values(),
                               c.state_dict().values(), strict=True):
        assert torch.equal(p, q), name
        assert name == "centre" or not torch.equal(p, r), name


def test_param_groups_cover_all_parameters_once():
    field = SDFField(get_sdf_profile("cpu-fast"), BOUND)
    groups = field.param_groups(1e-2, 1e-3)
    assert [g["name"] for g in groups] == ["grid", "net"]
    assert [g["lr"] for g in groups] == [1e-2, 1e-3]
    ids = [id(p) for g in groups for p in g["params"]]
    assert sorted(ids) == sorted(id(p) for p in field.parameters()) and len(set(ids)) == len(ids)


def test_float64_module_and_bad_inputs():
    cfg = SDFFieldConfig(grid=HashGridConfig(levels=4, log2_table=10, start_level=4))
    field = SDFField(cfg, BOUND).double()
    x = points(10, 5).double()
    assert field.sdf(x).dtype == torch.float64
    with pytest.raises(TactbenchError):
        field.sdf(torch.zeros(5, 2))
    with pytest.raises(TactbenchError):
        SDFField(cfg, None)
    with pytest.raises(TactbenchError):
        SDFFieldConfig(normals="analytic")
    with pytest.raises(TactbenchError):
        get_sdf_profile("gpu-slow")


def test_smoothed_normals_average_out_the_grids_fine_noise(fitted):
    """Wide finite differences (``SmoothedNormals``, what the guidance renders use) see past the
    hash grid's cell-scale ripples: on a sphere they are closer to the true normals than fine
    ones, in both normal modes; the sdf is the field's own."""
    field, _, _ = fitted
    x = points(4000, 8)
    x = x[target_sdf(x).abs() < 0.01]
    true_n = torch.nn.functional.normalize(x - TARGET_C, dim=1)
    fine = angles_deg(field.sdf_and_normal(x, 1e-4)[1], true_n).mean().item()
    for base in (field, with_config(field, normals="autograd")):
        view = SmoothedNormals(base, 0.1)
        s, n = view.sdf_and_normal(x)
        torch.testing.assert_close(s, field.sdf(x))
        torch.testing.assert_close(n, base.sdf_and_normal(x, 0.1)[1])
        assert angles_deg(n, true_n).mean().item() < 0.5 * fine
