"""Table writers: a golden Markdown table from fixed numbers, CSV/LaTeX content, ablation grid."""

from __future__ import annotations

import csv
import io

import numpy as np
import pandas as pd
import pytest

from tactbench.eval.tables import build_table, to_csv, to_latex, to_markdown

NAN = float("nan")


def frame() -> pd.DataFrame:
    rows = [
        # object, category, method, status, emd, fscore
        ("b1", "bottle", "hull", "ok", 0.04, 0.50),
        ("b2", "bottle", "hull", "ok", 0.06, 0.30),
        ("b1", "bottle", "poisson", "ok", 0.03, 0.60),
        ("b2", "bottle", "poisson", "failed", NAN, NAN),
        ("m1", "mug", "hull", "ok", 0.10, 0.20),
        ("m1", "mug", "poisson", "ok", 0.08, 0.10),
        ("m2", "mug", "poisson", "ok", 0.12, 0.30),
    ]
    df = pd.DataFrame(rows, columns=["object_id", "category", "method", "status", "emd", "fscore"])
    df["chamfer_l2"] = df["emd"] ** 2
    df["chamfer_l1"] = df["emd"] / 2
    df["touches"] = "20"
    return df


GOLDEN = """\
| category | hull | poisson |
|---|---|---|
| bottle | 0.050 ± 0.010 | **0.030 ± 0.000 (1 failed)** |
| mug | **0.100 ± 0.000** | **0.100 ± 0.020** |
| all | **0.067 ± 0.025** | 0.077 ± 0.037 (1 failed) |

EMD (lower is better); mean ± std over objects, best per row in bold; failed objects are \
excluded from the numbers and counted; perception: oracle (the simulator's exact depth and \
normals).
"""


def test_markdown_table_is_golden():
    table = build_table(frame(), "emd", column_order={"method": ["hull", "poisson"]})
    assert to_markdown(table) == GOLDEN


def test_higher_is_better_for_fscore_and_column_order_is_respected():
    table = build_table(frame(), "fscore", column_order={"method": ["poisson", "hull"]})
    assert table.columns == ("poisson", "hull")
    md = to_markdown(table).splitlines()
    assert md[2] == "| bottle | **0.600 ± 0.000 (1 failed)** | 0.400 ± 0.100 |"
    assert md[3] == "| mug | **0.200 ± 0.100** | **0.200 ± 0.000** |"  # equal at display
    assert "higher is better" in md[-1]


def test_a_cell_with_only_failures_is_marked_not_dropped():
    df = frame()
    df.loc[(df.method == "poisson") & (df.category == "mug"), ["status", "emd"]] = ["failed", NAN]
    table = build_table(df, "emd", column_order={"method": ["hull", "poisson"]})
    line = to_markdown(table).splitlines()[3]
    assert line == "| mug | **0.100 ± 0.000** | — (2 failed) |"
    assert table.n_failed[1, 1] == 2 and table.n_ok[1, 1] == 0


def test_csv_holds_raw_numbers_counts_and_best():
    table = build_table(frame(), "emd", column_order={"method": ["hull", "poisson"]})
    rows = list(csv.DictReader(io.StringIO(to_csv(table))))
    assert [r["category"] for r in rows] == ["bottle", "mug", "all"]
    assert float(rows[0]["hull mean"]) == pytest.approx(0.05, abs=1e-15)
    assert float(rows[0]["hull std"]) == pytest.approx(0.01, abs=1e-15)
    assert rows[0]["poisson n"] == "1" and rows[0]["poisson failed"] == "1"
    assert rows[0]["best"] == "poisson" and rows[1]["best"] == "hull;poisson"
    assert float(rows[2]["poisson mean"]) == pytest.approx(np.mean([0.03, 0.08, 0.12]))


def test_latex_uses_booktabs_bold_and_pm():
    tex = to_latex(build_table(frame(), "emd", column_order={"method": ["hull", "poisson"]}))
    lines = tex.splitlines()
    assert lines[0] == r"\begin{tabular}{lcc}"
    assert lines[2] == r"category & hull & poisson \\"
    assert lines[4] == r"bottle & 0.050 $\pm$ 0.010 & \textbf{0.030 $\pm$ 0.000 (1 failed)} \\"
    assert r"\midrule" in lines[6] and lines[7].startswith(r"all & \textbf{0.067 $\pm$ 0.025}")
    assert lines[-2] == r"\end{tabular}"


def test_chamfer_is_shown_scaled():
    table = build_table(frame(), "chamfer_l2", column_order={"method": ["hull", "poisson"]})
    md = to_markdown(table)
    # hull bottle: mean of 0.04^2 and 0.06^2 = 0.0026 -> 2.600 (x1e3)
    assert "| bottle | 2.600 ± 1.000 |" in md and "x1e3" in md


def test_ablation_layout_has_method_and_setting_columns():
    df = frame()
    df2 = df.copy()
    df2["touches"] = "all"
    df2["emd"] = df2["emd"] / 2
    both = pd.concat([df, df2], ignore_index=True)
    table = build_table(both, "emd", ("method", "touches"),
                        column_order={"method": ["hull", "poisson"], "touches": ["20", "all"]})
    assert table.columns == ("hull (touches=20)", "hull (touches=all)",
                             "poisson (touches=20)", "poisson (touches=all)")
    md = to_markdown(table).splitlines()
    assert md[2] == ("| bottle | 0.050 ± 0.010 | 0.025 ± 0.005 | 0.030 ± 0.000 (1 failed) | "
                     "**0.015 ± 0.000 (1 failed)** |")
