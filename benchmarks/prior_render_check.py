"""Does the prior see in stage 1 what it was trained on? (a cheap check before any SDS run)

    python benchmarks/prior_render_check.py --data bench3.h5 --objects bowl-0001,mug-0001

For each object: fit ``tactile-only`` (cpu-fast, seed 0) to its first 20 touches, draw 24 orbit
views as the guidance does, and print the embedded prior's noise-prediction error (class
prompt, fixed noise, t = 50 / 150 / 300 of 1000) on five renders of the same views:

* ``stage1``: the stage-1 renderer on the fitted field, as SDS sees it by default;
* ``stage1 px=P``: the same with ``guidance.views.normal_px = P`` (normals over ~P pixels);
* ``fitted mesh ss2`` / ``ss1``: the field's marching-cubes mesh rendered like the prior's
  training data (2x2 supersampled) and without supersampling;
* ``ground truth ss2``: the object itself, like the training data.

The gap between ``stage1`` and ``fitted mesh ss2`` is what the renderer adds (aliasing, the hash
grid's cell-scale normal ripples); the gap between the fitted mesh and the ground truth is what
SDS is there to remove (lumps, missing parts).
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse

import torch

from reconstruct.geometry import extract_mesh
from reconstruct.guidance.prior import load_prior
from reconstruct.guidance.prior.data import render_normal_views
from reconstruct.guidance.prior.diffusion import noise_errors
from reconstruct.methods.tactile_only import TactileOnlyConfig, TactileOnlyMethod
from reconstruct.render import object_fov, orbit_cameras, render_normal_maps
from reconstruct.stage1 import fit_stage1
from reconstruct.stage1.guided_views import guidance_view
from tactbench.dataset import open_dataset

TIMESTEPS = (50, 150, 300)


def noise_error(model, images: torch.Tensor, prompt: str) -> list[float]:
    """Noise MSE of ``model`` on (B, C, H, W) [0, 1] images at each of TIMESTEPS."""
    x0 = images.float() * 2 - 1
    cond = model.embed([prompt] * len(x0))
    return noise_errors(model, x0, cond, model.alphas_cumprod, TIMESTEPS,
                        torch.Generator().manual_seed(0))


def object_renders(rec, sensor, px: float, views: int, size: int = 32, nearness: bool = False
                   ) -> dict[str, torch.Tensor]:
    """The five renders of the module docstring, (views, 3, size, size) each (``nearness``:
    with the fourth channel, for a prior that has it)."""
    cfg = TactileOnlyConfig.profile("cpu-fast").stage1
    obs = TactileOnlyMethod().observe(rec.touches, sensor, "oracle")
    field, bound, hist = fit_stage1(obs, cfg, 0)
    fitted = extract_mesh(field.sdf, bound, cfg.meshing.resolution, largest_only=True)
    fov = object_fov(cfg.bound_margin)
    cams, k = orbit_cameras(bound, views, torch.Generator().manual_seed(1), size=size,
                            fov_deg=fov)
    neus, inv_s = cfg.renderer, torch.tensor(hist[-1]["inv_s"])
    out = {}
    for name, p in (("stage1", 0.0), (f"stage1 px={px:g}", px)):
        with torch.no_grad():
            out[name] = render_normal_maps(guidance_view(field, fov, size, p), cams, k, size,
                                           inv_s, neus, bound, nearness=nearness)
    for name, m, ss in (("fitted mesh ss2", fitted, 2), ("fitted mesh ss1", fitted, 1),
                        ("ground truth ss2", rec.mesh_world(), 2)):
        imgs = render_normal_views(m, cams.numpy(), k.numpy(), size, ss,
                                   [bound] * views if nearness else None)
        out[name] = torch.from_numpy(imgs).permute(0, 3, 1, 2)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True)
    p.add_argument("--objects", default="bowl-0001,mug-0001")
    p.add_argument("--px", type=float, default=2.3)
    p.add_argument("--views", type=int, default=24)
    args = p.parse_args()
    torch.set_num_threads(1)
    model = load_prior()
    print("| object | render | " + " | ".join(f"t={t}" for t in TIMESTEPS) + " |")
    print("|---|---|" + "---|" * len(TIMESTEPS))
    for obj in args.objects.split(","):
        with open_dataset(args.data) as ds:
            rec, sensor = ds.read(obj, 20), ds.sensor
        for name, imgs in object_renders(rec, sensor, args.px, args.views,
                                         nearness=model.config.nearness).items():
            errs = noise_error(model, imgs, rec.prompt)
            print(f"| {obj} | {name} | " + " | ".join(f"{e:.4f}" for e in errs) + " |",
                  flush=True)


if __name__ == "__main__":
    main()
