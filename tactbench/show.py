"""The ``tactbench show`` figure: tactile images, height maps and where the touches sit."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import trimesh

from tactbench.dataset import ObjectRecord
from tactbench.outputs import atomic_write
from tactbench.render import GT_COLOUR, View, project, render


def touch_figure(record: ObjectRecord, out: Path, n_touches: int = 6, dpi: int = 110) -> Path:
    """Write a PNG with, per touch, the tactile image, the gel height map and the normal map,
    beside a shaded render of the object with the touch locations (first ``n_touches`` numbered).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    touches = record.touches
    k = max(1, min(n_touches, len(touches)))
    fig = plt.figure(figsize=(3.2 + 2.1 * k, 5.4), constrained_layout=True)
    grid = fig.add_gridspec(3, k + 2)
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
        for r, (img, kw, title) in enumerate(rows):
            a = fig.add_subplot(grid[r, i + 2])
            im = a.imshow(img, **kw)
            a.set_title(title, fontsize=8)
            a.axis("off")
            if r == 1 and i == k - 1:
                fig.colorbar(im, ax=a, shrink=0.8, label="mm")
    out = Path(out)
    image = io.BytesIO()
    fig.savefig(image, dpi=dpi, format=out.suffix.lstrip(".").lower() or "png")
    plt.close(fig)
    atomic_write(out, image.getvalue())
    return out
