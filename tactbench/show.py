"""The ``tactbench show`` figure: tactile images, height maps and where the touches sit."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import trimesh

from tactbench.dataset import ObjectRecord
from tactbench.outputs import atomic_write
from tactbench.render import GT_COLOUR, View, project, render


def touch_figure(record: ObjectRecord, out: Path, n_touches: int = 6, dpi: int = 110,
                 perceived: tuple[str, np.ndarray, np.ndarray] | None = None,
                 camera_offset: float = 0.02) -> Path:
    """Write a PNG with, per touch, the tactile image, the gel height map and the normal map,
    beside a shaded render of the object with the touch locations (first ``n_touches`` numbered).

    ``perceived`` = (perception name, camera-view depth (K, H, W) m, mask (K, H, W)) adds two
    rows: the true and the perceived contact indentation (``camera_offset - depth``, mm), with
    the true mask outlined in white and the perceived one in red, and the mask IoU.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    touches = record.touches
    k = max(1, min(n_touches, len(touches)))
    n_rows = 3 if perceived is None else 5
    fig = plt.figure(figsize=(3.2 + 2.1 * k, 1.8 * n_rows), constrained_layout=True)
    grid = fig.add_gridspec(n_rows, k + 2)
    view = View(size=400)
    ax = fig.add_subplot(grid[:, :2])
    ax.imshow(render(trimesh.Trimesh(record.vertices, record.faces, process=False), view,
                     GT_COLOUR))
    uv = project(np.asarray(touches.contact_point) / record.scale, view)  # normalised frame
    ax.scatter(uv[k:, 0], uv[k:, 1], s=6, c="tab:orange", alpha=0.7)
    ax.scatter(uv[:k, 0], uv[:k, 1], s=40, c="tab:red", edgecolors="white")
    for i, (u, v) in enumerate(uv[:k]):
        ax.annotate(str(i), (u, v), xytext=(4, 4), textcoords="offset points", color="darkred")
    ax.set_title(f"{record.object_id} ({record.category}), {len(touches)} touches")
    ax.axis("off")
    vmax = float(np.max(touches.gel[:k])) * 1e3 or 1.0
    for i in range(k):
        rows = [
            (touches.rgb[i], {}, f"touch {i}"),
            (touches.gel[i] * 1e3, {"cmap": "viridis", "vmin": 0, "vmax": vmax},
             f"gel {touches.press_depth[i] * 1e3:.2f} mm"),
            (np.where(touches.mask[i][..., None], (touches.normal[i] + 1) / 2, 1.0), {},
             f"normal, {touches.contact_area[i] * 1e6:.0f} mm²"),
        ]
        if perceived is not None:
            rows += _depth_rows(touches.depth[i], perceived, i, camera_offset, vmax)
        for r, (img, kw, title) in enumerate(rows):
            a = fig.add_subplot(grid[r, i + 2])
            im = a.imshow(img, **{k: v for k, v in kw.items() if k != "outlines"})
            for mask, colour in kw.get("outlines", ()):
                a.contour(mask.astype(float), levels=[0.5], colors=colour, linewidths=0.6)
            a.set_title(title, fontsize=8)
            a.axis("off")
            if r == 1 and i == k - 1:
                fig.colorbar(im, ax=a, shrink=0.8, label="mm")
    return save_figure(fig, Path(out), dpi)


def _depth_rows(true_depth: np.ndarray, perceived: tuple[str, np.ndarray, np.ndarray], i: int,
                offset: float, vmax: float) -> list[tuple]:
    """The true and the perceived contact indentation of touch ``i`` (figure rows)."""
    name, depth, mask = perceived
    truth = true_depth > 0
    union = (truth | mask[i]).sum()
    iou = (truth & mask[i]).sum() / union if union else 1.0
    kw = {"cmap": "viridis", "vmin": 0, "vmax": vmax}
    return [
        (np.where(truth, offset - true_depth, np.nan) * 1e3,
         {**kw, "outlines": [(truth, "white")]}, "true contact"),
        (np.where(mask[i], offset - depth[i], np.nan) * 1e3,
         {**kw, "outlines": [(truth, "white"), (mask[i], "red")]}, f"{name}, IoU {iou:.2f}"),
    ]


def save_figure(fig, out: Path, dpi: int) -> Path:  # noqa: ANN001 - a matplotlib Figure
    """Write ``fig`` to ``out`` atomically in the format its suffix names, and close it."""
    import matplotlib.pyplot as plt

    image = io.BytesIO()
    fig.savefig(image, dpi=dpi, format=out.suffix.lstrip(".").lower() or "png")
    plt.close(fig)
    atomic_write(out, image.getvalue())
    return out


def image_grid_figure(rows: list[tuple[str, list[tuple[np.ndarray, str]]]], out: Path,
                      dpi: int = 110) -> Path:
    """Write a PNG grid: one row per (label, [(image, title), ...]); uint8 RGB images are shown
    as they are, float (H, W) maps with a colour scale (vmin 0)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n_cols = max(len(r[1]) for r in rows)
    fig, axes = plt.subplots(len(rows), n_cols, figsize=(2.6 * n_cols, 2.1 * len(rows)),
                             squeeze=False, constrained_layout=True)
    for ax_row, (label, panels) in zip(axes, rows, strict=True):
        for j, ax in enumerate(ax_row):
            ax.axis("off")
            if j >= len(panels):
                continue
            img, title = panels[j]
            if img.ndim == 2:
                im = ax.imshow(img, cmap="magma", vmin=0)
                fig.colorbar(im, ax=ax, shrink=0.75)
            else:
                ax.imshow(img)
            ax.set_title(f"{label}: {title}" if j == 0 else title, fontsize=8)
    return save_figure(fig, Path(out), dpi)
