"""Hash encoding: gradients, dense/hashed indexing, trilinear exactness, progressive unlocking."""

from __future__ import annotations

import itertools

import pytest
import torch
from torch.func import functional_call

from reconstruct.geometry.hash_grid import PRIMES, PROFILES, HashEncoding, HashGridConfig
from tactbench.errors import TactbenchError

# res 2, 4, 8, 16: 27 and 125 vertices fit the 256-entry table (dense), 729 and 4913 do not
SMALL = HashGridConfig(levels=4, features=2, log2_table=8, base_resolution=2,
                       per_level_scale=2.0, start_level=4)


def small_encoding(seed: int = 0) -> HashEncoding:
    torch.manual_seed(seed)
    enc = HashEncoding(SMALL).double()
    with torch.no_grad():
        enc.table.uniform_(-1.0, 1.0)  # O(1) values so the checks are not vacuous
    return enc


def reference(enc: HashEncoding, x: torch.Tensor) -> torch.Tensor:
    """Loop-per-corner trilinear interpolation written independently of the module."""
    out = []
    for lvl, r in enumerate(enc.resolutions):
        feats = torch.zeros(len(x), enc.config.features, dtype=x.dtype)
        for p, pt in enumerate(x.tolist()):
            cell = [min(int(c * r), r - 1) for c in pt]
            for bits in itertools.product((0, 1), repeat=3):
                v = [cell[d] + bits[d] for d in range(3)]
                w = 1.0
                for d in range(3):
                    t = pt[d] * r - cell[d]
                    w *= t if bits[d] else 1.0 - t
                if enc.dense[lvl]:
                    row = v[0] + (r + 1) * v[1] + (r + 1) ** 2 * v[2]
                else:
                    row = (v[0] * PRIMES[0]) ^ (v[1] * PRIMES[1]) ^ (v[2] * PRIMES[2])
                    row %= enc.sizes[lvl]
                feats[p] += w * enc.table[enc.offsets[lvl] + row]
        out.append(feats)
    return torch.cat(out, 1)


def test_dense_and_hashed_levels_match_reference():
    enc = small_encoding()
    assert enc.resolutions == [2, 4, 8, 16]
    assert enc.dense == [True, True, False, False]
    assert enc.sizes == [27, 125, 256, 256]
    x = torch.rand(20, 3, generator=torch.Generator().manual_seed(1), dtype=torch.float64)
    y = enc(x)
    assert y.shape == (20, 8)
    torch.testing.assert_close(y, reference(enc, x), rtol=0, atol=1e-12)


def test_paper_profile_layout():
    enc = HashEncoding(PROFILES["paper"])
    assert enc.resolutions[0] == 16 and enc.resolutions[-1] == 4084
    assert enc.dense == [True] * 5 + [False] * 11  # (70+1)^3 <= 2^19 < (101+1)^3
    big = HashEncoding(PROFILES["paper-2^20"])
    assert big.dense == [True] * 5 + [False] * 11  # (101+1)^3 = 1,061,208 > 2^20
    assert big.sizes[-1] == 2**20 and enc.sizes[-1] == 2**19
    assert abs(enc.table).max() <= 1e-4 and enc.out_dim == 32


def test_gradients_match_finite_differences():
    enc = small_encoding()
    x = torch.rand(6, 3, generator=torch.Generator().manual_seed(2), dtype=torch.float64)
    table = enc.table.detach().clone().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda t: functional_call(enc, {"table": t}, (x,)), (table,))
    xs = x.clone().requires_grad_(True)
    assert torch.autograd.gradcheck(enc, (xs,))
    # second order (eikonal with autograd normals backpropagates through d enc / dx)
    assert torch.autograd.gradgradcheck(enc, (xs,))


def test_trilinear_reproduces_a_linear_function_on_dense_levels():
    enc = small_encoding()
    a = torch.tensor([[0.3, -1.2, 2.0], [1.5, 0.25, -0.7]], dtype=torch.float64)  # (F, 3)
    b = torch.tensor([0.1, -0.4], dtype=torch.float64)
    with torch.no_grad():
        for lvl, r in enumerate(enc.resolutions):
            if not enc.dense[lvl]:
                continue
            ijk = torch.stack(torch.meshgrid(*[torch.arange(r + 1)] * 3, indexing="ij"), -1)
            # row = i + (r+1) j + (r+1)^2 k  -> order the vertices by (k, j, i)
            verts = ijk.permute(2, 1, 0, 3).reshape(-1, 3).double() / r
            enc.table[enc.offsets[lvl] : enc.offsets[lvl] + enc.sizes[lvl]] = verts @ a.T + b
    x = torch.rand(500, 3, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    x[:4] = torch.tensor([[0, 0, 0], [1, 1, 1], [1, 0, 0.5], [0.5, 0.5, 0.5]])
    y = enc(x).reshape(-1, 4, 2)
    for lvl in (0, 1):
        torch.testing.assert_close(y[:, lvl], x @ a.T + b, rtol=0, atol=1e-12)


def test_progressive_unlocking_zeroes_locked_levels():
    cfg = HashGridConfig(levels=4, features=2, log2_table=8, base_resolution=2,
                         per_level_scale=2.0, start_level=2, update_every=5, update_start=10)
    assert [cfg.active_levels(s) for s in (0, 10, 14, 15, 19, 20, 25, 10**6)] == [
        2, 2, 2, 3, 3, 4, 4, 4]
    enc = HashEncoding(cfg)
    assert enc.active == 2  # a new encoding is at step 0
    with torch.no_grad():
        enc.table.uniform_(-1, 1)
    x = torch.rand(64, 3, generator=torch.Generator().manual_seed(4))
    assert enc.set_step(0) == 2
    y = enc(x)
    assert torch.all(y[:, 4:] == 0) and torch.all(y[:, :4] != 0)
    y.sum().backward()
    locked = enc.offsets[2]
    assert torch.all(enc.table.grad[locked:] == 0) and enc.table.grad[:locked].abs().sum() > 0
    enc.set_step(15)
    assert torch.all(enc(x)[:, 6:] == 0) and torch.all(enc(x)[:, :6] != 0)
    enc.set_step(20)
    full = enc(x)
    torch.testing.assert_close(full[:, :4], y.detach()[:, :4])  # coarse levels unchanged
    assert torch.all(full != 0)


def test_inputs_are_clamped_and_checked():
    enc = small_encoding()
    x = torch.tensor([[-0.5, 0.5, 1.7]], dtype=torch.float64)
    torch.testing.assert_close(enc(x), enc(torch.tensor([[0.0, 0.5, 1.0]], dtype=torch.float64)))
    with pytest.raises(TactbenchError):
        enc(torch.zeros(4, 2, dtype=torch.float64))
    with pytest.raises(TactbenchError):
        HashGridConfig(start_level=17)
    with pytest.raises(TactbenchError):
        enc.set_active(0)


@pytest.mark.parametrize("active", [1, 3, 4])
def test_compiled_float32_path_gives_the_torch_paths_bits(active):
    """Points that need no gradient take the compiled kernels: the same features and table
    gradient, bit for bit, as the torch path (taken when the points need a gradient)."""
    torch.manual_seed(2)
    enc = HashEncoding(SMALL)
    with torch.no_grad():
        enc.table.uniform_(-1.0, 1.0)
    enc.set_active(active)
    x = torch.rand(5000, 3)
    x[:4] = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0, 0.0, 0.5], [0.5, 1.0, 1e-9]])
    grad = torch.randn(5000, SMALL.out_dim)
    outs, grads = [], []
    for points in (x, x.clone().requires_grad_(True)):
        enc.table.grad = None
        out = enc(points)
        (out * grad).sum().backward()
        outs.append(out.detach())
        grads.append(enc.table.grad.clone())
    assert type(enc(x).grad_fn).__name__ == "_CompiledLookupBackward"
    assert torch.equal(outs[0], outs[1]) and torch.equal(grads[0], grads[1])
    assert (outs[0][:, active * SMALL.features:] == 0).all() and grads[0].abs().sum() > 0


@pytest.mark.parametrize("active", [2, 4])
def test_compiled_backward_gives_the_differentiable_backwards_bits(active):
    """Points that need an x-gradient: the compiled backward (no double backward) gives the
    table gradient and x-gradient of the torch ops (taken under create_graph), bit for bit,
    with many points sharing table rows."""
    torch.manual_seed(3)
    enc = HashEncoding(SMALL)
    with torch.no_grad():
        enc.table.uniform_(-1.0, 1.0)
    enc.set_active(active)
    x = torch.rand(4000, 3) * 0.3  # crowded: rows shared by many points
    x[:3] = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0, 0.0, 0.5]])
    grad = torch.randn(4000, SMALL.out_dim)
    results = []
    for create_graph in (False, True):
        points = x.clone().requires_grad_(True)
        g_x, g_table = torch.autograd.grad((enc(points) * grad).sum(), (points, enc.table),
                                           create_graph=create_graph)
        results.append((g_x.detach(), g_table.detach()))
    (gx0, gt0), (gx1, gt1) = results
    assert torch.equal(gt0, gt1) and torch.equal(gx0, gx1)
    assert gx0.abs().sum() > 0 and gt0.abs().sum() > 0
