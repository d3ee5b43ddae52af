"""The train / held-out split of a press dataset (``tactbench calibrate --presses-out``).

A press dataset holds one object per split, ``presses-train`` and ``presses-heldout``, and its
root attribute ``presses`` maps each object id to its ``split``, press names and circles.
"""

from __future__ import annotations

from typing import Any

from tactbench.dataset.reader import Dataset

SPLITS = ("train", "heldout")


def press_object_id(split: str) -> str:
    """The object id of ``split`` in a press dataset."""
    return f"presses-{split}"


def press_objects(ds: Dataset, split: str) -> list[str]:
    """The object ids of ``split`` in a press dataset; every object of any other dataset
    counts as training data and none as held out."""
    info: Any = ds.attrs.get("presses")
    objects = info.get("objects") if isinstance(info, dict) else None
    if not isinstance(objects, dict):
        return list(ds.object_ids) if split == "train" else []
    return [oid for oid in ds.object_ids if objects.get(oid, {}).get("split") == split]
