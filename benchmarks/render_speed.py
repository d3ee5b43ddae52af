"""Time rendering on the CPU: the sensor's optics, and NeuS (guidance normal maps and tactile
rays, forward + backward).

    python benchmarks/render_speed.py [--cases optics,neus] [--repeats 5] [--threads 2]
                                      [--profile cpu-fast] [--normals profile|composite|surface]
                                      [--fields mlp-relu,mlp-softplus,SDFField-cpu-fast]

optics: ``render_tactile`` (default generate settings, camera noise on and off) on the gel
maps of the first 5 touches of each ``ci`` object (30 frames of 240x320), one thread: mean
and max milliseconds per frame (best of --repeats), and the sha256 of the 30 noisy frames
(generator ``default_rng(i)`` for frame i), to compare across versions. Target (issue 31):
at most 1 ms per frame with unchanged images.

NeuS cases (median seconds over repeats, after one warm-up):
  normal-maps  render_normal_maps, 4 orbit views at 64x64, loss = mean image, backward
  tactile      render_rays, 4096 random pixels of 20 virtual-camera touches (GelSight Mini
               240x320 intrinsics, camera 2 cm behind the gel), loss = depth + normal terms,
               backward
for each field: a 3-64-64-1 MLP with sphere bias (ReLU and Softplus(beta=100), autograd
normals) and, when reconstruct.geometry is present, its SDFField ("cpu-fast" hash grid,
finite-difference normals). Two sharpness values: "soft" (NeuS's initial variance 0.3, so
s = 20 / radius: a wide band) and "sharp" (s = 2e4 / m, late training).
Target (issue 4): normal maps of 4 views at 64x64 well under 1 s.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import statistics
import time
from dataclasses import replace

import numpy as np
import torch
from torch import nn

from reconstruct.render import (
    get_profile,
    inv_s_from_variance,
    orbit_cameras,
    pinhole_rays,
    ray_sphere_interval,
    render_normal_maps,
    render_rays,
)


class Bound:
    def __init__(self, centre: np.ndarray, radius: float) -> None:
        self.centre, self.radius = centre, radius


class MLPField(nn.Module):
    """sdf(x) = R * (mlp(u) + |u| - 0.5), u = (x - c) / R; autograd normals."""

    def __init__(self, bound: Bound, act: nn.Module, seed: int = 0) -> None:
        super().__init__()
        torch.manual_seed(seed)
        self.c = torch.tensor(bound.centre, dtype=torch.float32)
        self.r = float(bound.radius)
        self.mlp = nn.Sequential(nn.Linear(3, 64), act, nn.Linear(64, 64), act, nn.Linear(64, 1))
        with torch.no_grad():
            self.mlp[-1].weight.mul_(0.05)
            self.mlp[-1].bias.zero_()

    def sdf(self, x: torch.Tensor) -> torch.Tensor:
        u = (x - self.c) / self.r
        return self.r * (self.mlp(u)[:, 0] + u.norm(dim=-1) - 0.5)

    def sdf_and_normal(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        outer = torch.is_grad_enabled()
        with torch.enable_grad():
            xg = x.detach().requires_grad_(True)
            f = self.sdf(xg)
            (g,) = torch.autograd.grad(f.sum(), xg, create_graph=outer)
        return f, torch.nn.functional.normalize(g, dim=-1)


def tactile_rays(bound: Bound, n_rays: int, gen: torch.Generator):
    """4096 random pixels from 20 virtual cameras 2 cm behind gels touching the 0.5 R sphere."""
    k = torch.tensor([[320.0, 0, 160], [0, 320.0, 120], [0, 0, 1]])
    normals = torch.nn.functional.normalize(torch.randn(20, 3, generator=gen), dim=1)
    c = torch.tensor(bound.centre, dtype=torch.float32)
    eye = c + normals * (0.5 * bound.radius + 0.02)
    from reconstruct.render import look_at

    poses = look_at(eye, c, up=(0.3, 0.9, 0.1))
    per = n_rays // 20
    pix = torch.stack([torch.randint(0, 240, (20, per), generator=gen),
                       torch.randint(0, 320, (20, per), generator=gen)], dim=-1)
    rays = pinhole_rays(k, poses, 240, 320, pixels=pix)
    return ray_sphere_interval(rays, bound.centre, bound.radius)


def median_time(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def optics_case(repeats: int) -> None:
    """Print the optics' ms per frame on 30 ci gel maps and the digest of the frames."""
    import hashlib

    from tactbench.contact import simulate_contacts
    from tactbench.pipeline import GenerateConfig
    from tactbench.sensor.calibration import load_calibration
    from tactbench.sensor.deformation import deform_gel
    from tactbench.sensor.optics import render_tactile
    from tactbench.sensor.presets import get_sensor
    from tactbench.shapes import load_object_mesh, resolve_shapes

    config = GenerateConfig()
    sensor = get_sensor(config.sensor)
    calib = load_calibration(config.calibration, sensor)
    gels = []
    for spec in resolve_shapes("ci"):
        mesh, _ = load_object_mesh(spec)
        mesh.apply_scale(config.scale)
        touches = simulate_contacts(mesh, np.zeros(3), sensor,
                                    replace(config.contact, touches=5), seed=0)
        gels += [deform_gel(h, float(d), config.deformation)
                 for h, d in zip(touches.height, touches.press_depth, strict=True)]
    frames = [render_tactile(g, calib, sensor, config.optics, np.random.default_rng(i))
              for i, g in enumerate(gels)]
    digest = hashlib.sha256(b"".join(f.tobytes() for f in frames)).hexdigest()[:16]
    rng = np.random.default_rng(0)
    for label, noise in (("with noise", rng), ("noise-free", None)):
        per = []
        for g in gels:
            render_tactile(g, calib, sensor, config.optics, noise)
            best = []
            for _ in range(repeats):
                t0 = time.perf_counter()
                for _ in range(10):
                    render_tactile(g, calib, sensor, config.optics, noise)
                best.append((time.perf_counter() - t0) / 10)
            per.append(min(best))
        print(f"optics {label:10s}  {np.mean(per) * 1e3:.2f} ms per frame (max "
              f"{np.max(per) * 1e3:.2f}) over {len(gels)} ci frames 240x320")
    print(f"optics frames sha256 {digest}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="optics,neus", help="optics, neus or both")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--profile", default="cpu-fast")
    ap.add_argument("--normals", choices=("profile", "composite", "surface"), default="profile",
                    help="NeuSConfig.normals (default: the profile's)")
    ap.add_argument("--fields", default="mlp-relu,mlp-softplus,SDFField-cpu-fast",
                    help="comma-separated subset of the fields to time")
    args = ap.parse_args()
    cases = set(args.cases.split(","))
    if "optics" in cases:
        optics_case(args.repeats)
    if "neus" not in cases:
        return
    torch.set_num_threads(args.threads)
    cfg = get_profile(args.profile)
    if args.normals != "profile":
        cfg = replace(cfg, normals=args.normals)
    bound = Bound(np.array([0.01, 0.02, -0.03]), 0.15)
    fields: dict[str, nn.Module] = {
        "mlp-relu": MLPField(bound, nn.ReLU()),
        "mlp-softplus": MLPField(bound, nn.Softplus(beta=100)),
    }
    try:
        from reconstruct.geometry import SceneBound, SDFField, get_sdf_profile

        sb = SceneBound(centre=bound.centre, radius=bound.radius)
        fields["SDFField-cpu-fast"] = SDFField(get_sdf_profile("cpu-fast"), sb)
    except ImportError as exc:
        print(f"(reconstruct.geometry not available: {exc})")
    wanted = args.fields.split(",")
    fields = {k: v for k, v in fields.items() if k in wanted}
    sharp = {"soft": None, "sharp": torch.tensor(2e4)}
    print(f"torch threads {torch.get_num_threads()}, NeuS profile {args.profile!r} "
          f"(trace {cfg.trace_iters}, band {cfg.band_samples}, normals {cfg.normals})")
    for name, field in fields.items():
        for label, s_fixed in sharp.items():
            variance = torch.tensor(cfg.variance_init, requires_grad=True)

            def inv_s(s_fixed=s_fixed, variance=variance):
                return inv_s_from_variance(variance, bound.radius) if s_fixed is None else s_fixed

            def maps(field=field, inv_s=inv_s):
                gen = torch.Generator().manual_seed(0)
                poses, k = orbit_cameras(bound, 4, gen, size=64)
                img = render_normal_maps(field, poses, k, 64, inv_s(), cfg, bound, generator=gen)
                img.mean().backward()

            gen = torch.Generator().manual_seed(1)
            rays = tactile_rays(bound, 4096, gen)

            def tactile(field=field, inv_s=inv_s, rays=rays):
                out = render_rays(field, rays, inv_s(), cfg, bound.radius,
                                  generator=torch.Generator().manual_seed(2))
                loss = out["z_depth"].abs().mean() + (1 - out["normal"][:, 2]).mean()
                loss.backward()

            t_maps = median_time(maps, args.repeats)
            t_tac = median_time(tactile, args.repeats)
            print(f"{name:18s} {label:5s}  normal maps 4x64x64 fwd+bwd {t_maps * 1e3:7.1f} ms   "
                  f"tactile 4096 rays fwd+bwd {t_tac * 1e3:7.1f} ms")


if __name__ == "__main__":
    main()
