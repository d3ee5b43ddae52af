"""The per-run figure: ground truth beside each method's reconstruction.

Meshes are rendered in the ground truth's normalised frame from one fixed viewpoint with an
orthographic camera, Lambert-shaded by their face normals (two-sided) under a light near the
viewer, so every method and the ground truth are shown identically.
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from tactbench.outputs import atomic_write
from tactbench.render import GT_COLOUR, PRED_COLOUR, View, render

__all__ = ["Panel", "View", "figure", "render"]


@dataclass(frozen=True)
class Panel:
    """One cell of the figure: a normalised-frame mesh (or None with a reason) and a title."""

    title: str
    mesh: trimesh.Trimesh | None
    is_gt: bool = False
    note: str = ""


def figure(rows: list[tuple[str, list[Panel]]], path: Path, view: View | None = None) -> Path:
    """Write a grid PNG: one row per (label, panels), panels left to right."""
    view = view or View()
    ncols = max((len(p) for _, p in rows), default=1)
    fig = Figure(figsize=(2.2 * ncols, 2.3 * max(len(rows), 1)), dpi=100)
    FigureCanvasAgg(fig)
    for i, (label, panels) in enumerate(rows):
        for j, panel in enumerate(panels):
            ax = fig.add_subplot(len(rows), ncols, i * ncols + j + 1)
            ax.set_xticks([])
            ax.set_yticks([])
            if panel.mesh is not None and len(panel.mesh.faces):
                colour = GT_COLOUR if panel.is_gt else PRED_COLOUR
                ax.imshow(render(panel.mesh, view, colour), interpolation="nearest")
            else:
                ax.imshow(np.ones((view.size, view.size, 3)))
                ax.text(0.5, 0.5, panel.note or "no mesh", ha="center", va="center",
                        wrap=True, fontsize=7, transform=ax.transAxes, color="crimson")
            ax.set_title(panel.title, fontsize=8)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
    fig.tight_layout()
    image = io.BytesIO()
    fig.savefig(image, format="png")
    atomic_write(path, image.getvalue())
    return path
