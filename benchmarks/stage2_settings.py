"""Stage-2 settings of ``touchanything`` compared on one stage-1 fit per object.

    python benchmarks/stage2_settings.py --data held.h5[,held2.h5] --out stage2_settings \
        --variant default --variant "largest=stage2.keep_parts=1" \
        --variant "grid128=stage2.resolution=128" [--touches 20] [--jobs 2]

Fits stage 1 (cpu-fast, oracle perception, the evaluation's object seed) once per object and
keeps it in ``<out>/fits/`` (reused by later runs: delete it after changing stage 1), then runs
stage 2 from it under each ``--variant NAME[=KEY=VALUE[;KEY=VALUE...]]`` (``--set`` keys of
touchanything; a bare NAME: no override) and scores every mesh with the evaluation's
``evaluate_mesh``. Rows are written to ``<out>/<object>.json`` as they finish (an interrupted
run resumes). Prints each variant's mean EMD, on how many objects it beats stage 1, and its
stage-2 seconds. Tune on train seeds (10500 and up), never on benchmark objects.
"""

from __future__ import annotations

import argparse
import copy
import json
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import numpy as np
import torch

from reconstruct.files import written_atomically
from reconstruct.stage1 import Guided, run_stage1
from reconstruct.stage2 import run_stage2
from tactbench.dataset import open_dataset
from tactbench.eval import registry
from tactbench.eval.metrics import MetricConfig, evaluate_mesh
from tactbench.outputs import atomic_write
from tactbench.seeding import object_seed

METHOD = "touchanything"


def parse_variant(text: str) -> tuple[str, tuple[tuple[str, str], ...]]:
    """``NAME=K=V;K=V`` -> (NAME, ((K, V), ...)); a bare NAME has no overrides."""
    name, _, rest = text.partition("=")
    pairs = tuple(tuple(p.split("=", 1)) for p in rest.split(";") if p)
    if not name or any(len(p) != 2 for p in pairs):
        raise SystemExit(f"bad --variant {text!r}: use NAME or NAME=KEY=VALUE[;KEY=VALUE]")
    return name, pairs  # type: ignore[return-value]


def stage1_fit(method: Any, config: Any, data: str, oid: str, touches: int, cache: Path
               ) -> tuple[Any, ...]:
    """(observations, guided, stage-1 mesh, fit, ground truth, seed) of one object."""
    with open_dataset(data) as ds:
        rec = ds.read(oid, touches)
        sensor = ds.sensor
    obs = method.observe(rec.touches, sensor, "oracle")
    seed = object_seed(0, oid)
    guided = Guided(method.guidance_for(config), rec.prompt, config.guidance)
    if cache.exists():
        mesh, fit = torch.load(cache, weights_only=False)
    else:
        mesh, fit = run_stage1(obs, config.stage1, seed, guided)
        with written_atomically(cache) as tmp:
            torch.save((mesh, fit), tmp)
    return obs, guided, mesh, fit, rec.mesh_world(), seed


def run_object(task: tuple[str, str, int, str, dict]) -> dict:
    """The row of one object: stage 1's EMD and each variant's EMD and stage-2 seconds."""
    data, oid, touches, out, variants = task
    method = registry.load_method(METHOD)
    base = registry.resolve_config(METHOD, method, "cpu-fast")
    obs, guided, s1, fit, gt, seed = stage1_fit(method, base, data, oid, touches,
                                               Path(out) / "fits" / f"{oid}.t{touches}.pt")
    metric = MetricConfig()
    row = {"object": oid, "emd": {"stage1": evaluate_mesh(s1, gt, metric).emd}, "seconds": {}}
    for name, overrides in variants.items():
        config = registry.apply_overrides(base, overrides)
        mesh = run_stage2(obs, fit, copy.deepcopy(s1), config.stage2, seed, config.stage1.threads,
                          config.stage1.bound_margin, guided)
        row["emd"][name] = evaluate_mesh(mesh, gt, metric).emd
        row["seconds"][name] = mesh.metadata.get("stage2", {}).get("seconds")
    return row


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", required=True, help="comma-separated dataset files")
    p.add_argument("--out", default="stage2_settings")
    p.add_argument("--variant", action="append", default=[], help="NAME[=KEY=VALUE[;...]]")
    p.add_argument("--touches", type=int, default=20)
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    variants = dict(parse_variant(v) for v in args.variant or ["default"])
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tasks, rows = [], []
    for data in args.data.split(","):
        with open_dataset(data) as ds:
            ids = list(ds.object_ids)
        for oid in ids:
            done = out / f"{oid}.json"
            row = json.loads(done.read_text()) if done.exists() else None
            if row and set(variants) <= set(row["emd"]):
                rows.append(row)
            else:
                tasks.append((data, oid, args.touches, str(out), variants))
    with get_context("spawn").Pool(max(1, args.jobs)) as pool:
        for row in pool.imap_unordered(run_object, tasks):
            atomic_write(out / f"{row['object']}.json", json.dumps(row).encode())
            print(row["object"], {k: round(v, 4) for k, v in row["emd"].items()}, flush=True)
            rows.append(row)
    print_tables(rows, ["stage1", *variants])


def print_tables(rows: list[dict], names: list[str]) -> None:
    """Each setting's mean EMD, wins over stage 1 and stage-2 seconds; then per category."""
    print(f"\n| setting | mean EMD ({len(rows)} objects) | better than stage 1 | stage-2 s |")
    print("|---|---|---|---|")
    for name in names:
        emd = [r["emd"][name] for r in rows]
        better = sum(r["emd"][name] < r["emd"]["stage1"] for r in rows)
        secs = [r["seconds"][name] for r in rows if r["seconds"].get(name) is not None]
        print(f"| {name} | {np.mean(emd):.4f} | {'' if name == 'stage1' else better} | "
              f"{f'{np.mean(secs):.1f}' if secs else ''} |")
    categories = sorted({r["object"].rsplit("-", 1)[0] for r in rows})
    print("\n| category | " + " | ".join(names) + " |")
    print("|---|" + "---|" * len(names))
    for cat in categories:
        sel = [r for r in rows if r["object"].rsplit("-", 1)[0] == cat]
        means = [np.mean([r["emd"][n] for r in sel]) for n in names]
        print(f"| {cat} ({len(sel)}) | " + " | ".join(f"{m:.4f}" for m in means) + " |")


if __name__ == "__main__":
    main()
