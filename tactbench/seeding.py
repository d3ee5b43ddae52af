"""Per-object seeds: one definition for the simulation and the evaluation."""

from __future__ import annotations

import zlib

import numpy as np


def object_seed(seed: int, object_id: str) -> int:
    """A 32-bit seed for one object from a run's ``seed`` and the object id alone (so adding or
    reordering objects changes no other object's draws): NumPy's SeedSequence over
    ``(seed, crc32(object_id))``."""
    ids = [int(seed), zlib.crc32(object_id.encode())]
    return int(np.random.SeedSequence(ids).generate_state(1)[0])
