"""How far back a touch's straight approach was free: the evidence of empty space an active
touch leaves beside its contact (``approach_start``, ``tactbench.dataset.schema``)."""

from __future__ import annotations

import numpy as np

from tactbench.contact.poses import frame_from_z
from tactbench.contact.raycast import Scene
from tactbench.dataset.schema import APPROACH_CLEARANCE


def approach_start(scene: Scene, entry: np.ndarray, move: np.ndarray, hit: np.ndarray,
                   radius: float, fallback: np.ndarray, ring: int = 8) -> np.ndarray:
    """Where a touch's free approach began, world metres (3,).

    The sensor came along the line from ``entry`` in the unit direction ``move`` to the
    contact at ``hit``. A bundle of rays (the line and ``ring`` rays ``radius`` off it, the
    sensor's footprint) is cast from ``entry``: when none meets the object more than
    ``APPROACH_CLEARANCE`` before the contact, the whole tube was free and ``entry`` is
    returned; otherwise only the last standoff is known free, ``fallback``.
    """
    entry, move = np.asarray(entry, np.float64), np.asarray(move, np.float64)
    frame = frame_from_z(move)
    angles = 2 * np.pi * np.arange(ring) / ring
    offsets = radius * (np.cos(angles)[:, None] * frame[:, 0] + np.sin(angles)[:, None]
                        * frame[:, 1])
    origins = entry + np.vstack([np.zeros(3), offsets])
    hits = scene.cast(origins, np.tile(move, (len(origins), 1)))
    reach = float((np.asarray(hit) - entry) @ move)
    first = np.where(np.isfinite(hits.t), hits.t, np.inf)
    clear = reach > 0 and bool(np.all(first >= reach - APPROACH_CLEARANCE))
    return entry.copy() if clear else np.asarray(fallback, np.float64).copy()
