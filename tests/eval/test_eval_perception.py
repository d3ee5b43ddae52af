"""Results of a learned perception get their own column, folder and caption."""

from __future__ import annotations

import numpy as np

from tactbench.eval import tables
from tactbench.eval.result_files import column_label, result_column, result_paths
from tactbench.eval.runner import Job


def test_column_labels():
    assert column_label("hull", "oracle") == "hull"
    assert column_label("hull", "unet") == "hull@unet"
    custom = column_label("hull", "unet:/my/weights.pt")
    assert custom.startswith("hull@unet-") and len(custom) == len("hull@unet-") + 6
    assert custom != column_label("hull", "unet:/other/weights.pt")
    job = Job("d.h5", "mug-0000", "tactile-only", "cpu-fast", 20, perception="mlp-poisson")
    assert job.label == "tactile-only@mlp-poisson"
    assert result_paths("out", job.label, 20, "mug-0000")[0].parts[-3] == job.label
    assert result_column({"method": "hull"}) == "hull"  # results written before perception
    assert result_column({"method": "hull", "column": "hull@unet"}) == "hull@unet"


def _table(columns: tuple[str, ...]) -> tables.Table:
    shape = (1, len(columns))
    return tables.Table("emd", "category", ("mug",), columns, np.ones(shape), np.zeros(shape),
                        np.ones(shape, int), np.zeros(shape, int), np.zeros(shape, bool))


def test_caption_names_the_perception():
    assert "perception: oracle" in tables.caption(_table(("hull", "tactile-only")))
    text = tables.caption(_table(("tactile-only", "tactile-only@unet")))
    assert "plain method name uses the oracle perception" in text and "method@unet" in text
