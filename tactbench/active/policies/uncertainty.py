"""``uncertainty``: the next-best touch is where the cheap reconstruction is least supported.

Between touches the policy reconstructs the object cheaply, as the convex hull of the contact
patches seen so far, and predicts where each untried candidate's approach line would land on
it. A landing far from every point a touch has seen is unsupported: the hull bridges a cavity,
a handle's opening or a part no touch has reached there. The policy takes the candidate whose
predicted landing is farthest from the seen points, then (for a batch) counts that landing as
seen and repeats: farthest-point sampling over predicted landings. Before ``warmup`` valid
touches (no hull yet) it spreads the lines' entry points the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from scipy.spatial import cKDTree

from tactbench.active.policies.points import hull_landings, touched_points
from tactbench.active.policy import Step, untried


class UncertaintyPolicy:
    """Farthest-point sampling over the candidates' predicted landings on the touches' hull."""

    name = "uncertainty"
    needs_truth = False
    batch = 1
    warmup = 4

    def reset(self, info: dict[str, Any], rng: np.random.Generator) -> None:
        self.lines = np.asarray(info["candidates"], dtype=np.float64)
        self.sensor = dict(info["sensor"])
        self.scale = float(info["scale"])
        self.first = int(info["protocol_order"][0])

    def choose(self, history: Sequence[Step], n: int) -> list[int]:
        free = untried(history, len(self.lines))
        if not free.any():
            return []
        if not history:
            return [self.first][:n]
        n_valid = sum(s.rejected is None for s in history)
        if n_valid < self.warmup:
            landing = self.lines[:, :3]
            seen = landing[[s.candidate for s in history]]
        else:
            seen = touched_points(history, self.sensor, self.scale)
            landing = hull_landings(seen, self.lines)
        dist = cKDTree(seen).query(landing)[0]
        picks: list[int] = []
        for _ in range(min(n, int(free.sum()))):
            i = int(np.argmax(np.where(free, dist, -np.inf)))
            picks.append(i)
            free[i] = False
            dist = np.minimum(dist, np.linalg.norm(landing - landing[i], axis=1))
        return picks
