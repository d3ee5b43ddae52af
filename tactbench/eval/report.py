"""Turn result dicts into the tables (Markdown / CSV / LaTeX) and the figure of a run."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import pandas as pd
import trimesh

from tactbench.eval import tables
from tactbench.eval.metrics import METRIC_NAMES, normalisation, to_normalised
from tactbench.eval.result_files import read_result, result_column
from tactbench.outputs import atomic_write

if TYPE_CHECKING:  # pragma: no cover
    from tactbench.eval.figures import View


FRAME_COLUMNS = ("object_id", "category", "method", "touches", "profile", "status", "failure",
                 *METRIC_NAMES, "runtime_s")


def finished_emd(results: Path, column: str, touches: str) -> dict[str, tuple[str, float]]:
    """object id -> (category, EMD) of the finished results of one column
    (``<results>/<column>/t<touches>/*.json`` with status ok; unreadable files are unfinished,
    as for :func:`~tactbench.eval.runner.read_result`)."""
    out = {}
    for f in sorted((Path(results) / column / f"t{touches}").glob("*.json")):
        r = read_result(f)
        if r is not None and r.get("status") == "ok":
            out[r["object_id"]] = (r["category"], float(r["metrics"]["emd"]))
    return out


def results_frame(results: list[dict[str, Any]]) -> pd.DataFrame:
    """One row per result dict (see runner.run_job); metrics NaN for failed objects."""
    rows = []
    for r in results:
        m = r.get("metrics") or {}
        rows.append({
            "object_id": r["object_id"], "category": r["category"], "method": result_column(r),
            "touches": str(r["touches"]), "profile": r["profile"], "status": r["status"],
            "failure": r.get("failure"),
            **{k: (float("nan") if m.get(k) is None else float(m[k])) for k in METRIC_NAMES},
            "runtime_s": float(r.get("runtime_s", {}).get("reconstruct", float("nan"))),
        })
    return pd.DataFrame(rows, columns=list(FRAME_COLUMNS))


def write_table_files(table: tables.Table, stem: Path) -> list[Path]:
    """``stem``.md / .csv / .tex of one table."""
    out = []
    writers = ((".md", tables.to_markdown), (".csv", tables.to_csv), (".tex", tables.to_latex))
    for ext, fn in writers:
        p = stem.with_suffix(ext)
        atomic_write(p, fn(table).encode("utf-8"))
        out.append(p)
    return out


def write_tables(df: pd.DataFrame, out: Path, methods: list[str], touches: list[str]
                 ) -> dict[str, tables.Table]:
    """Table 1 per touches setting and, with several settings, the ablation grid; all metrics.

    Files: ``<out>/tables/table1_t<K>_<metric>.{md,csv,tex}`` and
    ``<out>/tables/ablation_touches_<metric>.{md,csv,tex}``. Returns the tables by stem name.
    """
    made: dict[str, tables.Table] = {}
    order = {"method": methods, "touches": touches}
    for metric in METRIC_NAMES:
        for t in touches:
            sub = df[df["touches"] == t]
            if len(sub):
                tab = tables.build_table(sub, metric, ("method",), column_order=order)
                name = f"table1_t{t}_{metric}"
                write_table_files(tab, out / "tables" / name)
                made[name] = tab
        if len(touches) > 1:
            tab = tables.build_table(df, metric, ("method", "touches"), column_order=order)
            name = f"ablation_touches_{metric}"
            write_table_files(tab, out / "tables" / name)
            made[name] = tab
    return made


def write_figure(results: list[dict[str, Any]], gt_meshes: dict[str, trimesh.Trimesh],
                 out_png: Path, methods: list[str], results_root: Path,
                 view: View | None = None) -> Path:
    """Per category (first object by id): ground truth beside each method's reconstruction.

    ``gt_meshes`` maps object id -> ground-truth mesh in the world frame; reconstructions are
    read from their .ply files and shown in the ground truth's normalised frame.
    """
    from tactbench.eval.figures import Panel, figure  # Open3D only when drawing

    by_obj: dict[str, dict[str, dict[str, Any]]] = {}
    cats: dict[str, str] = {}
    for r in results:
        by_obj.setdefault(r["object_id"], {})[result_column(r)] = r
        cats.setdefault(r["category"], r["object_id"])
        cats[r["category"]] = min(cats[r["category"]], r["object_id"])
    rows = []
    for cat in sorted(cats):
        oid = cats[cat]
        gt = gt_meshes[oid]
        centre, scale = normalisation(gt)
        panels = [Panel("ground truth", to_normalised(gt, centre, scale), is_gt=True)]
        for name in methods:
            r = by_obj[oid].get(name)
            if r is None:
                panels.append(Panel(name, None, note="not run"))
                continue
            mesh = None
            if r.get("mesh"):
                ply = results_root / name / f"t{r['touches']}" / r["mesh"]
                if ply.exists():
                    loaded = trimesh.load(ply, force="mesh", process=False)
                    mesh = to_normalised(loaded, centre, scale)
            if r["status"] == "ok":
                title = f"{name}  EMD {r['metrics']['emd']:.3f}"
            else:
                title = f"{name}  failed"
            panels.append(Panel(title, mesh if r["status"] == "ok" else None,
                                note=(r.get("failure") or "")[:60]))
        rows.append((f"{cat}\n{oid}", panels))
    return figure(rows, out_png, view)
