"""Does the prior tell a shape from its convex hull? (what SDS needs to open a bowl or a mug)

    python benchmarks/prior_hull_check.py [--weights PRIOR.pt] [--seeds 10500,10501]

Stage 1 starts from the convex hull of the touches, so an untouched opening (a bowl's, a
mug's) starts closed by a lid. SDS can only open it if the prior finds the real shape likelier
than its hull. For each benchmark category and seed (train seeds no prior here was trained on)
this renders 24 views of the shape and of its convex hull exactly as the prior's training data
(the same cameras for both), and prints the prior's noise-prediction error (fixed noise, the
same for both, mean over t = 100, 200, 300, 400, 600 of 1000) under the class prompt, and the
hull's excess ``hull / shape - 1``: above 0 the prior prefers the real shape. Hulls are simpler
images and easier to denoise, so that error is a weak test; the ``cos`` columns are what SDS
follows: the cosine between its mean descent direction on the hull's renders (CFG 1.5, t = 100
to 400, 8 noise draws each) and the step from the hull's renders to the shape's, for the normal
channels (``cos n``) and, for a prior that has it, the nearness channel (``cos q``). With
``--negative`` (e.g. "a convex hull of {prompt}", for a prior trained on hulls) it also prints
the excess under that prompt, and the CFG direction's preference: how much more the class
prompt lowers the error of the shape than that of the hull, relative to the negative prompt.

With ``--edit`` it also asks what the prior would make of the hull given more than one
step: each hull render is noised to t in [0.5, 0.7] and denoised in 10 DDIM steps (SDEdit,
class prompt, CFG 1.5), three draws. ``edit err`` is their mean absolute error to the shape's
renders over the hull's (below 1: the edit moves towards the shape). For a prior with the
nearness channel, ``hollow P`` / ``hollow R`` are the precision and recall of the hull pixels
that every draw puts deeper (by more than 5 % of the bound's diameter, or background)
against those that really are: what carving free space by the prior's word would get right.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse

import numpy as np
import torch

from reconstruct.guidance.config import negative_prompt
from reconstruct.guidance.prior import PriorGuidance, load_prior
from reconstruct.guidance.prior.data import PriorDataConfig, render_shape_views
from reconstruct.guidance.prior.diffusion import noise_errors
from reconstruct.guidance.prior.train import to_model_space
from reconstruct.guidance.sds import cfg
from tactbench.shapes import CATEGORIES, PRIOR_PROMPTS

TIMESTEPS = (100, 200, 300, 400, 600)
DIRECTION_T = (100, 200, 300, 400)
EDIT_T, EDIT_STEPS, EDIT_DRAWS, HOLLOW = (0.5, 0.7), 10, 3, 0.05


def noise_error(model, x0: torch.Tensor, prompt: str) -> float:
    """Mean noise MSE over TIMESTEPS of (B, C, R, R) [-1, 1] images, fixed noise per t."""
    cond = model.embed([prompt] * len(x0))
    return float(np.mean(noise_errors(model, x0, cond, model.alphas_cumprod, TIMESTEPS,
                                      torch.Generator().manual_seed(0))))


@torch.no_grad()
def sds_direction_cos(model, hull: torch.Tensor, shape: torch.Tensor, prompt: str,
                      scale: float = 1.5, draws: int = 8) -> list[float]:
    """Cosine between the mean SDS descent direction on the hull's renders (``x0hat - x0`` at
    CFG ``scale``, over ``draws`` noise draws at each of DIRECTION_T) and ``shape - hull``: for
    the normal channels, then (a prior with four) the nearness channel."""
    cond, uncond = model.embed([prompt] * len(hull)), model.embed([""] * len(hull))
    g, d = torch.Generator().manual_seed(0), torch.zeros_like(hull)
    for t in DIRECTION_T:
        a = model.alphas_cumprod[t]
        tt = torch.full((len(hull),), t)
        for _ in range(draws):
            n = torch.randn(hull.shape, generator=g)
            x_t = a.sqrt() * hull + (1 - a).sqrt() * n
            e_u, e_c = model(x_t, tt, uncond), model(x_t, tt, cond)
            d += (n - cfg(e_u, e_c, scale, "standard")) * ((1 - a) / a).sqrt()
    out = []
    for ch in (slice(0, 3), slice(3, None))[: 2 if hull.shape[1] == 4 else 1]:
        a, b = d[:, ch].reshape(-1), (shape - hull)[:, ch].reshape(-1)
        out.append(float(a @ b / (a.norm() * b.norm())))
    return out


def hollow(near: torch.Tensor, q: torch.Tensor) -> torch.Tensor:
    """Pixels where nearness ``q`` is background or more than HOLLOW behind ``near``."""
    return (q <= 0.05) | (near - q > HOLLOW)


@torch.no_grad()
def edit_check(guide: PriorGuidance, hull: torch.Tensor, shape: torch.Tensor, prompt: str
               ) -> list[float]:
    """``edit err`` and, with nearness, ``hollow P`` / ``hollow R`` (module docstring) of the
    hull's renders (B, C, R, R) in [-1, 1] against the shape's."""
    x, s = (hull + 1) / 2, (shape + 1) / 2
    ed = guide.edit(x.repeat(EDIT_DRAWS, 1, 1, 1), prompt, EDIT_T, EDIT_STEPS,
                    torch.Generator().manual_seed(0)).reshape(EDIT_DRAWS, *x.shape)
    out = [float((ed - s).abs().mean() / (x - s).abs().mean())]
    if x.shape[1] == 4:
        surface = x[:, 3] > 0.05
        truth = surface & hollow(x[:, 3], s[:, 3])
        said = surface & hollow(x[:, 3], ed[:, :, 3]).all(0)
        hits = float((said & truth).sum())
        out += [hits / max(float(said.sum()), 1.0), hits / max(float(truth.sum()), 1.0)]
    return out


def edit_columns(m: np.ndarray, first: int, edit: bool) -> str:
    """The printed ``--edit`` columns of a row whose edit values start at ``first``."""
    if not edit:
        return ""
    return f" {m[first]:8.3f}" + "".join(f" {v:8.1%}" for v in m[first + 1:])


def renders(category: str, seed: int, hull: bool, model) -> torch.Tensor:
    """24 training-like views of the shape (or its hull) as ``model`` sees them (its image side;
    with the nearness channel for a prior that sees depth); the same cameras either way."""
    config = PriorDataConfig(nearness=model.config.nearness, resolution=model.config.resolution)
    img, _ = render_shape_views(category, seed, config, np.random.default_rng(seed), hull=hull)
    return to_model_space(img)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--weights", default=None, help="prior.pt (default: the shipped one)")
    p.add_argument("--seeds", default="10500,10501")
    p.add_argument("--categories", default=",".join(CATEGORIES))
    p.add_argument("--negative", default="", help='e.g. "a convex hull of {prompt}"')
    p.add_argument("--edit", action="store_true", help="also the SDEdit columns")
    args = p.parse_args()
    torch.set_num_threads(1)
    model = load_prior(args.weights)
    nearness = model.config.nearness
    head = f"{'category':10s} {'shape':>8s} {'hull':>8s} {'excess':>8s} {'cos n':>6s}"
    head += f" {'cos q':>6s}" if nearness else ""
    if args.negative:
        head += f" {'neg: shape':>11s} {'hull':>8s} {'excess':>8s} {'cfg pref':>9s}"
    if args.edit:
        head += f" {'edit err':>8s}" + (f" {'hollow P':>8s} {'hollow R':>8s}" if nearness else "")
    print(head)
    guide = PriorGuidance(model=model)
    rows = []
    for cat in args.categories.split(","):
        prompt, vals = PRIOR_PROMPTS[cat], []
        for seed in (int(s) for s in args.seeds.split(",")):
            shape, hull = renders(cat, seed, False, model), renders(cat, seed, True, model)
            v = [noise_error(model, shape, prompt), noise_error(model, hull, prompt),
                 *sds_direction_cos(model, hull, shape, prompt)]
            if args.negative:
                neg = negative_prompt(args.negative, prompt)
                v += [noise_error(model, shape, neg), noise_error(model, hull, neg)]
            if args.edit:
                v += edit_check(guide, hull, shape, prompt)
            vals.append(v)
        m = np.mean(vals, axis=0)
        rows.append(m)
        k = 4 if nearness else 3  # the negative prompt's columns follow the cosines
        line = f"{cat:10s} {m[0]:8.5f} {m[1]:8.5f} {m[1] / m[0] - 1:+8.1%} " + " ".join(
            f"{c:+6.3f}" for c in m[2:k])
        if args.negative:  # CFG moves along eps_text - eps_neg: does it favour the shape?
            pref = (m[k] - m[0]) / m[k] - (m[k + 1] - m[1]) / m[k + 1]
            line += f" {m[k]:11.5f} {m[k + 1]:8.5f} {m[k + 1] / m[k] - 1:+8.1%} {pref:+9.1%}"
        print(line + edit_columns(m, k + 2 * bool(args.negative), args.edit), flush=True)
    m = np.mean(rows, axis=0)
    print(f"{'mean':10s} {m[0]:8.5f} {m[1]:8.5f} {m[1] / m[0] - 1:+8.1%} " + " ".join(
        f"{c:+6.3f}" for c in m[2:4 if nearness else 3])
        + edit_columns(m, (4 if nearness else 3) + 2 * bool(args.negative), args.edit))


if __name__ == "__main__":
    main()
