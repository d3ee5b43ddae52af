"""The paper's prompt ablation for ``touchanything``: incorrect / empty / class-level / detailed
prompts x 20 / 40 / all touches, in the supplementary-table layout (mean EMD over objects).

    python benchmarks/prompt_ablation.py --data bench3.h5 --out ablation --jobs 2 \
        [--touches 20,40,all] [--prompts incorrect,empty,class,detailed] [--objects a,b]

Prompts: ``incorrect`` "an airplane" (a category the prior knows but the objects are not),
``empty`` "" (the prior's unconditional model), ``class`` the object's prompt ("a mug"),
``detailed`` the procedural generator's own caption of that object
(``tactbench.shapes.describe(category, seed)``). Every run goes through ``tactbench eval``
(``--set guidance.prompt=...``), so it is resumable and its results sit in ``<out>/<prompt>/``.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from tactbench.cli import main as tactbench
from tactbench.dataset import open_dataset
from tactbench.eval.report import finished_emd
from tactbench.shapes import describe

PROMPTS = ("incorrect", "empty", "class", "detailed")
INCORRECT = "an airplane"


def run_variant(args: argparse.Namespace, variant: str, objects: list[dict]) -> None:
    out = Path(args.out) / variant
    touches = args.touches.split(",")
    base = ["eval", "--data", args.data, "--method", "touchanything", "--touches", touches[0],
            "--ablate", f"touches={args.touches}", "--profile", args.profile,
            "--out", str(out), "--no-figure", "--quiet"]
    if variant == "detailed":  # one caption, so one eval call, per object: --jobs of them at once
        calls = [[*base, "--jobs", "1", "--objects", obj["id"], "--set",
                  f"guidance.prompt={describe(obj['category'], obj['seed'])}"] for obj in objects]
        spawn = multiprocessing.get_context("spawn")  # forking after torch's threads can hang
        with ProcessPoolExecutor(max(1, args.jobs), mp_context=spawn) as pool:
            codes = list(pool.map(tactbench, calls))
        if any(codes):
            raise SystemExit(max(codes))
        return
    ids = ",".join(o["id"] for o in objects)
    extra = {"incorrect": ["--set", f"guidance.prompt={INCORRECT}"],
             "empty": ["--set", "guidance.prompt="], "class": []}[variant]
    code = tactbench([*base, "--jobs", str(args.jobs), "--objects", ids, *extra])
    if code:
        raise SystemExit(code)


def collect(out: Path, variants: list[str], touches: list[str]) -> dict:
    table = {}
    for v in variants:
        for t in touches:
            emds = [e for _, e in finished_emd(out / v, "touchanything", t).values()]
            table[(v, t)] = (float(np.mean(emds)), float(np.std(emds)), len(emds))
    return table


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True)
    p.add_argument("--out", default="prompt_ablation")
    p.add_argument("--touches", default="20,40,all")
    p.add_argument("--prompts", default=",".join(PROMPTS))
    p.add_argument("--objects", default=None, help="comma-separated ids (default: all)")
    p.add_argument("--profile", default="cpu-fast")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    with open_dataset(args.data) as ds:
        wanted = set(args.objects.split(",")) if args.objects else None
        objects = [{"id": r["object_id"], "category": r["category"], "seed": r["seed"],
                    "source": r["source"]}
                   for r in ds.summary() if wanted is None or r["object_id"] in wanted]
    if any(o["seed"] is None or o["source"] != "procedural" for o in objects):
        raise SystemExit("the detailed prompt needs procedural objects (tactbench generate "
                         "--shapes bench-v1 or categories)")
    variants = args.prompts.split(",")
    for v in variants:
        if v not in PROMPTS:
            raise SystemExit(f"unknown prompt variant {v!r}; use {', '.join(PROMPTS)}")
        run_variant(args, v, objects)
    touches = args.touches.split(",")
    table = collect(Path(args.out), variants, touches)
    print(f"\nEMD of touchanything ({args.profile}) on {len(objects)} objects, mean ± std\n")
    print("| prompt | " + " | ".join(f"{t} touches" for t in touches) + " |")
    print("|---|" + "---|" * len(touches))
    for v in variants:
        cells = [f"{table[(v, t)][0]:.4f} ± {table[(v, t)][1]:.4f}" for t in touches]
        label = {"incorrect": f'incorrect ("{INCORRECT}")', "empty": 'empty ("")',
                 "class": 'class ("a mug")', "detailed": "detailed (caption)"}[v]
        print(f"| {label} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
