"""The fixed protocol and the random policy."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from tactbench.active.policy import Step, untried


class FarthestPolicy:
    """Today's fixed order: the candidates in ``generate``'s farthest-point order, skipping
    the ones already requested (a rejected one is replaced by the next, as in ``generate``)."""

    name = "farthest"
    needs_truth = False
    batch = 1

    def reset(self, info: dict[str, Any], rng: np.random.Generator) -> None:
        self.order = np.asarray(info["protocol_order"], dtype=np.int64)

    def choose(self, history: Sequence[Step], n: int) -> list[int]:
        free = untried(history, len(self.order))
        return [int(i) for i in self.order[free[self.order]][:n]]


class RandomPolicy(FarthestPolicy):
    """Untried candidates in a seeded random order."""

    name = "random"

    def reset(self, info: dict[str, Any], rng: np.random.Generator) -> None:
        self.order = rng.permutation(len(info["candidates"]))
