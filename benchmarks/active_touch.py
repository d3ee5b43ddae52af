"""Does choosing where to touch pay? Each policy's mean EMD against the fixed protocol.

    python benchmarks/active_touch.py --out active --jobs 2 [--sets bench-v1:3,open-v1]
        [--methods tactile-only,touchanything] [--policies farthest,uncertainty,random,oracle]
        [--touches 20] [--report-only] [--figure docs/figures/active_touches.png]

For each object set (``NAME:N``: the first N seeds of each category; ``NAME``: all of it) it
generates the objects (40 touches stored, for the offline row), then runs ``tactbench eval
--policy P`` for every method and policy (resumable). It prints, per set and method, the mean
EMD of each policy, that of bowls and mugs, and the change against ``farthest``; and per policy
the seconds it spent choosing per object (from the episode files), against the method's own
reconstruction seconds. Issue 30's bar: ``uncertainty`` at least 15 % below ``farthest`` on
mean EMD and 25 % on bowls and mugs; ``oracle`` is a ceiling that reads the ground truth.
``--figure`` draws where each policy touched one bowl and one mug, and (``*_sections.png``) the
section of the first method's reconstruction from each. Writes ``summary.json``.
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import json
from pathlib import Path

import numpy as np

from tactbench.cli import main as tactbench
from tactbench.dataset import open_dataset

CAVITIES = ("bowl", "mug")


def run(out: Path, name: str, n: int | None, methods: list[str], policies: list[str],
        touches: int, jobs: int) -> Path:
    """Generate one set and evaluate every method with every policy; the set's results."""
    data = out / f"{name}.h5"
    res = out / name
    gen = ["generate", "--shapes", name, "--touches", "40", "--jobs", str(jobs), "--quiet",
           "--out", str(data)]
    if n:
        gen += ["--per-category", str(n)]
    tactbench(gen)
    for policy in policies:
        tactbench(["eval", "--data", str(data), "--method", ",".join(methods), "--touches",
                   str(touches), "--policy", policy, "--jobs", str(jobs), "--quiet",
                   "--no-figure", "--out", str(res)])
    return res


def results(res: Path, column: str, touches: int) -> list[dict]:
    """The ok results of one column."""
    rows = [json.loads(p.read_text()) for p in sorted((res / column / f"t{touches}").glob(
        "*.json"))]
    return [r for r in rows if r["status"] == "ok"]


def summarise(res: Path, methods: list[str], policies: list[str], touches: int) -> dict:
    """{method: {policy: {mean, cavities, n, reconstruct_s}}} and {policy: choose seconds}."""
    table: dict = {}
    for m in methods:
        for p in policies:
            rows = results(res, f"{m}+{p}", touches)
            if not rows:
                continue
            emd = [r["metrics"]["emd"] for r in rows]
            cav = [r["metrics"]["emd"] for r in rows if r["category"] in CAVITIES]
            table.setdefault(m, {})[p] = {
                "mean": float(np.mean(emd)), "cavities": float(np.mean(cav)) if cav else None,
                "n": len(rows), "reconstruct_s": float(np.mean(
                    [r["runtime_s"]["reconstruct"] for r in rows]))}
    choose = {}
    for p in policies:
        path = res / "touches" / f"{p}-t{touches}.episodes.json"
        if path.exists():
            facts = json.loads(path.read_text())
            choose[p] = float(np.mean([f["policy_s"] for f in facts.values()]))
    return {"emd": table, "policy_s": choose}


def cavity_counts(data: Path, res: Path, policies: list[str], touches: int) -> dict:
    """{policy: mean number of cavity touches (``cavity_touches``) per bowl and mug}."""
    out = {}
    with open_dataset(data) as ds:
        ids = [i for i in ds.object_ids if ds.read(i, 0).category in CAVITIES]
        recs = {i: ds.read(i, 0) for i in ids}
    for p in policies:
        path = res / "touches" / f"{p}-t{touches}.h5"
        if path.exists() and ids:
            with open_dataset(path) as ds:
                out[p] = float(np.mean([cavity_touches(recs[i], ds.read(i).touches).sum()
                                        for i in ids if i in ds]))
    return out


def print_summary(name: str, summary: dict) -> None:
    print(f"\n## {name}")
    print("| method | policy | objects | mean EMD | vs farthest | bowls+mugs | vs farthest |"
          " reconstruct s |")
    print("|---|---|---|---|---|---|---|---|")
    for m, by_policy in summary["emd"].items():
        base = by_policy.get("farthest")
        for p, v in by_policy.items():
            rel = f"{100 * (v['mean'] / base['mean'] - 1):+.1f} %" if base else "-"
            cav = f"{v['cavities']:.4f}" if v["cavities"] is not None else "-"
            crel = (f"{100 * (v['cavities'] / base['cavities'] - 1):+.1f} %"
                    if base and base["cavities"] and v["cavities"] else "-")
            mark = " (ceiling)" if p == "oracle" else ""
            print(f"| {m} | {p}{mark} | {v['n']} | {v['mean']:.4f} | {rel} | {cav} | {crel} | "
                  f"{v['reconstruct_s']:.1f} |")
    for p, s in summary["policy_s"].items():
        cav = summary.get("cavity_touches", {}).get(p)
        print(f"policy {p}: {s:.2f} s choosing per object"
              + (f", {cav:.1f} touches in a cavity per bowl or mug" if cav is not None else ""))


def cavity_touches(rec, touches, depth: float = 0.02) -> np.ndarray:
    """(K,) bool: the touch is in a cavity: more than ``depth`` (normalised) inside the
    object's convex hull (a bowl's or a mug's inside), or on a surface that faces the object
    again (the ray out along its normal meets it: the inner side of a handle)."""
    import trimesh

    from tactbench.contact.raycast import Scene

    mesh = trimesh.Trimesh(rec.vertices, rec.faces, process=False)
    points = touches.contact_point / rec.scale
    inside_hull = trimesh.proximity.signed_distance(mesh.convex_hull, points) > depth
    normal = -touches.pose[:, :3, 2]  # the sensor's +z points into the surface
    hits = Scene(mesh).cast(points + 2e-3 * normal, normal)
    return inside_hull | np.isfinite(hits.t)


def _panels(data: Path, columns: int) -> tuple:
    """A figure of one row per cavity category (its first object) and ``columns`` columns,
    and those objects' records by id."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with open_dataset(data) as ds:
        ids = [next(i for i in ds.object_ids if i.startswith(c)) for c in CAVITIES]
        truth = {i: ds.read(i, 0) for i in ids}
    fig, axes = plt.subplots(len(ids), columns, figsize=(3 * columns, 3 * len(ids)),
                             squeeze=False)
    return fig, axes, truth


def touch_figure(data: Path, res: Path, policies: list[str], touches: int, png: Path) -> None:
    """Where each policy touched the first bowl and the first mug, front view over the
    object's section: touches inside a cavity red, outside blue, with their count."""
    import trimesh

    fig, axes, truth = _panels(data, len(policies))
    for row, (oid, rec) in enumerate(truth.items()):
        section = trimesh.Trimesh(rec.vertices, rec.faces).section(
            plane_origin=[0, 0, 0], plane_normal=[0, 0, 1])
        for col, p in enumerate(policies):
            ax = axes[row][col]
            for loop in (section.discrete if section is not None else []):
                ax.plot(loop[:, 0], loop[:, 1], c="0.6", lw=0.8)
            path = res / "touches" / f"{p}-t{touches}.h5"
            title = f"{oid}: {p}" + (" (ceiling)" if p == "oracle" else "")
            if path.exists():
                with open_dataset(path) as ds:
                    ts = ds.read(oid).touches
                pts, inside = ts.contact_point / rec.scale, cavity_touches(rec, ts)
                ax.scatter(pts[:, 0], pts[:, 1], s=16, c=np.where(inside, "tab:red", "tab:blue"))
                title += f"\n{int(inside.sum())} of {len(pts)} in a cavity"
            ax.set_title(title, fontsize=9)
            ax.set_aspect("equal")
            ax.axis("off")
    fig.suptitle(f"{touches} touches per policy, front view over the section z = 0 "
                 "(red: inside a cavity)", fontsize=10)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110, bbox_inches="tight")
    print(f"figure: {png}")


def section_figure(data: Path, res: Path, method: str, policies: list[str], touches: int,
                   png: Path) -> None:
    """The section z = 0 of the true surface (grey) and of ``method``'s reconstruction (red)
    from each policy's touches, for the first bowl and the first mug."""
    import trimesh

    fig, axes, truth = _panels(data, len(policies))
    for row, (oid, rec) in enumerate(truth.items()):
        for col, p in enumerate(policies):
            ax, title = axes[row][col], f"{oid}: {method}+{p}"
            meshes = [(trimesh.Trimesh(rec.vertices, rec.faces), "0.6")]
            ply = res / f"{method}+{p}" / f"t{touches}" / f"{oid}.ply"
            if ply.exists():
                got = trimesh.load(ply, process=False)
                got.apply_scale(1 / rec.scale)
                meshes.append((got, "tab:red"))
                emd = json.loads(ply.with_suffix(".json").read_text())["metrics"]["emd"]
                title += f"\nEMD {emd:.4f}"
            for mesh, colour in meshes:
                cut = mesh.section(plane_origin=[0, 0, 0], plane_normal=[0, 0, 1])
                for loop in (cut.discrete if cut is not None else []):
                    ax.plot(loop[:, 0], loop[:, 1], c=colour, lw=0.9)
            ax.set_title(title, fontsize=9)
            ax.set_aspect("equal")
            ax.axis("off")
    fig.suptitle(f"section z = 0: truth (grey) and {method} (red)", fontsize=10)
    fig.savefig(png, dpi=110, bbox_inches="tight")
    print(f"figure: {png}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path("active"))
    ap.add_argument("--sets", default="bench-v1:3,open-v1")
    ap.add_argument("--methods", default="tactile-only,touchanything")
    ap.add_argument("--policies", default="farthest,uncertainty,random,oracle")
    ap.add_argument("--touches", type=int, default=20)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--figure", type=Path, default=None)
    args = ap.parse_args()
    methods, policies = args.methods.split(","), args.policies.split(",")
    summary = {}
    for spec in args.sets.split(","):
        name, _, n = spec.partition(":")
        res = args.out / name
        if not args.report_only:
            res = run(args.out, name, int(n) if n else None, methods, policies, args.touches,
                      args.jobs)
        summary[name] = summarise(res, methods, policies, args.touches)
        summary[name]["cavity_touches"] = cavity_counts(args.out / f"{name}.h5", res, policies,
                                                        args.touches)
        print_summary(spec, summary[name])
        if args.figure and name == "bench-v1":
            touch_figure(args.out / f"{name}.h5", res, policies, args.touches, args.figure)
            section_figure(args.out / f"{name}.h5", res, methods[0], policies, args.touches,
                           args.figure.with_name(args.figure.stem + "_sections.png"))
    (args.out / "summary.json").write_text(json.dumps(summary, indent=1))


if __name__ == "__main__":
    main()
