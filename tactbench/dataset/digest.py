"""Content digest of an object: its mesh and the touches a method can see, rounded.

Two files have the same digest for an object exactly when a reconstruction method would be
handed the same data: the normalised mesh (ground truth), of every touch the tactile image,
depth, normal and contact maps, pose, press depth and contact point, and the no-contact frame
and the approach starts where the file has them. Floating-point arrays are
rounded first (lengths to 2^-30 m, about 1 nm; unit normals to 2^-20) so that a last-bit
difference that no method could notice does not count; images and masks are compared exactly.
The digest of the first K touches is what ``tactbench eval`` records beside each result and
``tactbench regress`` compares with its reference ("different data").
"""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

from tactbench.dataset.records import ObjectRecord
from tactbench.vec import quantize

LENGTH_STEP = 2.0**-30  # metres
NORMAL_STEP = 2.0**-20
DIGEST_CHARS = 16


def _feed(h: Any, name: str, array: np.ndarray) -> None:
    a = np.ascontiguousarray(array)
    h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
    h.update(a.tobytes())


def object_digest(record: ObjectRecord, touches: int | None = None) -> str:
    """Hex digest (16 characters) of ``record``'s mesh and its first ``touches`` touches."""
    t = record.touches if touches is None else record.touches.head(touches)
    scale = float(record.scale)
    h = hashlib.sha256()
    _feed(h, "vertices", quantize(record.vertices * scale, LENGTH_STEP))
    _feed(h, "faces", np.asarray(record.faces, dtype=np.int64))
    _feed(h, "rgb", t.rgb)
    _feed(h, "mask", t.mask)
    _feed(h, "depth", quantize(t.depth, LENGTH_STEP))
    _feed(h, "normal", quantize(t.normal, NORMAL_STEP))
    _feed(h, "pose", np.concatenate([quantize(t.pose[:, :3, :3], NORMAL_STEP).ravel(),
                                     quantize(t.pose[:, :3, 3], LENGTH_STEP).ravel()]))
    _feed(h, "press_depth", quantize(t.press_depth, LENGTH_STEP))
    _feed(h, "contact_point", quantize(t.contact_point, LENGTH_STEP))
    if t.no_contact is not None:
        _feed(h, "no_contact", t.no_contact)
    if t.approach_start is not None:  # active touch's approach paths
        _feed(h, "approach_start", quantize(t.approach_start, LENGTH_STEP))
    return h.hexdigest()[:DIGEST_CHARS]
