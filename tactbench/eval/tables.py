"""Result tables in the layout of the paper's Table 1 (and its supplementary ablation grid).

Input is a pandas DataFrame with one row per (object, method, setting) and at least the columns
``category``, ``status`` ("ok" or "failed") and the metric columns; the column keys (``method``,
and for ablations e.g. ``touches``) choose the table's columns. A cell is the mean +- std
(population std, ddof=0) over the objects that were scored; failed objects are left out of the
numbers but counted in the cell, e.g. ``0.041 ± 0.003 (1 failed)``. The best cell of each row is
marked (bold): lowest for EMD and Chamfer, highest for F-score, compared at display precision so
that equal-looking numbers are marked alike.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

ALL_ROW = "all"


@dataclass(frozen=True)
class MetricSpec:
    """How a metric is displayed: label, direction, display factor and decimals."""

    label: str
    lower_is_better: bool
    factor: float = 1.0
    decimals: int = 3


METRICS: dict[str, MetricSpec] = {
    "emd": MetricSpec("EMD", True),
    "chamfer_l2": MetricSpec("Chamfer-L2 (squared, x1e3)", True, factor=1e3),
    "chamfer_l1": MetricSpec("Chamfer-L1", True),
    "fscore": MetricSpec("F-score@0.01", False),
}


@dataclass(frozen=True)
class Table:
    """A summarised grid: rows x columns of mean/std/count cells for one metric."""

    metric: str
    row_name: str
    rows: tuple[str, ...]
    columns: tuple[str, ...]
    mean: np.ndarray  # (R, C) float, NaN where no object was scored
    std: np.ndarray  # (R, C)
    n_ok: np.ndarray  # (R, C) int
    n_failed: np.ndarray  # (R, C) int
    best: np.ndarray  # (R, C) bool

    @property
    def spec(self) -> MetricSpec:
        return METRICS[self.metric]


def _ordered(values: Sequence, order: Sequence | None) -> list:
    present = list(dict.fromkeys(values))
    if order is None:
        return sorted(present, key=_sort_key)
    extra = [v for v in present if v not in order]
    return [v for v in order if v in present] + sorted(extra, key=_sort_key)


def _sort_key(v: object) -> tuple:
    return (0, float(v), "") if isinstance(v, (int, float, np.integer)) else (1, 0.0, str(v))


def _label(keys: tuple[str, ...], values: tuple) -> str:
    if len(keys) == 1:
        return str(values[0])
    head = str(values[0])
    rest = ", ".join(f"{k}={v}" for k, v in zip(keys[1:], values[1:], strict=True))
    return f"{head} ({rest})"


def build_table(
    df: pd.DataFrame,
    metric: str = "emd",
    columns: Sequence[str] = ("method",),
    row: str = "category",
    column_order: dict[str, Sequence] | None = None,
    include_all: bool = True,
) -> Table:
    """Summarise ``df`` into a :class:`Table` for ``metric``.

    ``columns`` are the keys whose value combinations become columns (in the order of
    ``column_order[key]`` when given, sorted otherwise); ``row`` is the row key. With
    ``include_all`` a last row ``all`` pools every object.
    """
    if metric not in METRICS:
        raise ValueError(f"unknown metric {metric!r}; choose one of {sorted(METRICS)}")
    keys = tuple(columns)
    column_order = column_order or {}
    levels = [_ordered(df[k].tolist(), column_order.get(k)) for k in keys]
    combos = [()]
    for lev in levels:
        combos = [c + (v,) for c in combos for v in lev]
    present = set(map(tuple, df[list(keys)].itertuples(index=False, name=None)))
    combos = [c for c in combos if c in present]
    row_values = _ordered(df[row].tolist(), None)
    row_labels = [str(r) for r in row_values] + ([ALL_ROW] if include_all else [])
    shape = (len(row_labels), len(combos))
    mean = np.full(shape, np.nan)
    std = np.full(shape, np.nan)
    n_ok = np.zeros(shape, dtype=int)
    n_failed = np.zeros(shape, dtype=int)
    for j, combo in enumerate(combos):
        sel = np.ones(len(df), dtype=bool)
        for k, v in zip(keys, combo, strict=True):
            sel &= (df[k] == v).to_numpy()
        sub = df[sel]
        for i, label in enumerate(row_labels):
            part = sub if label == ALL_ROW else sub[sub[row].astype(str) == label]
            ok = part["status"] == "ok"
            vals = part.loc[ok, metric].to_numpy(dtype=float)
            n_ok[i, j] = len(vals)
            n_failed[i, j] = int((~ok).sum())
            if len(vals):
                mean[i, j] = vals.mean()
                std[i, j] = vals.std(ddof=0)
    spec = METRICS[metric]
    shown = np.round(mean * spec.factor, spec.decimals)
    best = np.zeros(shape, dtype=bool)
    for i in range(shape[0]):
        finite = np.isfinite(shown[i])
        if finite.any():
            target = shown[i][finite].min() if spec.lower_is_better else shown[i][finite].max()
            best[i] = finite & (shown[i] == target)
    return Table(
        metric, row, tuple(row_labels), tuple(_label(keys, c) for c in combos),
        mean, std, n_ok, n_failed, best,
    )


def format_cell(table: Table, i: int, j: int, pm: str = "±") -> str:
    """Text of cell (i, j): ``mean ± std`` at display precision, ``(k failed)`` appended."""
    spec = table.spec
    if table.n_ok[i, j] == 0:
        text = "n/a" if table.n_failed[i, j] == 0 else "—"
    else:
        m = table.mean[i, j] * spec.factor
        s = table.std[i, j] * spec.factor
        text = f"{m:.{spec.decimals}f} {pm} {s:.{spec.decimals}f}"
    if table.n_failed[i, j]:
        text += f" ({table.n_failed[i, j]} failed)"
    return text


def caption(table: Table) -> str:
    spec = table.spec
    direction = "lower is better" if spec.lower_is_better else "higher is better"
    learned = sorted({c.split("@", 1)[1] for c in table.columns if "@" in c})
    seen = ("perception: oracle (the simulator's exact depth and normals)" if not learned else
            "a plain method name uses the oracle perception (the simulator's exact depth and "
            f"normals); method@{'/'.join(learned)} perceives them from the tactile images")
    return (
        f"{spec.label} ({direction}); mean ± std over objects, best per row in bold; "
        f"failed objects are excluded from the numbers and counted; {seen}."
    )


def to_markdown(table: Table) -> str:
    """GitHub Markdown: header row, one row per category, the caption below."""
    header = [table.row_name] + list(table.columns)
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(["---"] * len(header)) + "|"]
    for i, r in enumerate(table.rows):
        cells = []
        for j in range(len(table.columns)):
            c = format_cell(table, i, j)
            cells.append(f"**{c}**" if table.best[i, j] else c)
        lines.append("| " + " | ".join([r] + cells) + " |")
    lines.append("")
    lines.append(caption(table))
    return "\n".join(lines) + "\n"


def to_csv(table: Table) -> str:
    """Machine-readable CSV: per column its raw mean, std, n and failed count, plus the best."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    head = [table.row_name]
    for c in table.columns:
        head += [f"{c} mean", f"{c} std", f"{c} n", f"{c} failed"]
    w.writerow(head + ["best"])
    for i, r in enumerate(table.rows):
        out: list = [r]
        for j in range(len(table.columns)):
            ok = table.n_ok[i, j] > 0
            out += [
                repr(float(table.mean[i, j])) if ok else "",
                repr(float(table.std[i, j])) if ok else "",
                int(table.n_ok[i, j]),
                int(table.n_failed[i, j]),
            ]
        best = [c for j, c in enumerate(table.columns) if table.best[i, j]]
        w.writerow(out + [";".join(best)])
    return buf.getvalue()


def _tex(text: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("_", r"\_"), ("%", r"\%"), ("&", r"\&"),
                 ("#", r"\#")):
        text = text.replace(a, b)
    return text


def to_latex(table: Table) -> str:
    """A booktabs ``tabular`` (needs ``\\usepackage{booktabs}``), best per row in ``\\textbf``."""
    n = len(table.columns)
    lines = [
        r"\begin{tabular}{l" + "c" * n + "}",
        r"\toprule",
        " & ".join([_tex(table.row_name)] + [_tex(c) for c in table.columns]) + r" \\",
        r"\midrule",
    ]
    for i, r in enumerate(table.rows):
        if r == ALL_ROW and i > 0:
            lines.append(r"\midrule")
        cells = []
        for j in range(n):
            c = format_cell(table, i, j, pm=r"$\pm$").replace("—", "--")
            cells.append(r"\textbf{" + c + "}" if table.best[i, j] else c)
        lines.append(" & ".join([_tex(r)] + cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", f"% {caption(table)}"]
    return "\n".join(lines) + "\n"
