"""The object record shared by procedural objects and user meshes."""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

from tactbench.errors import TactbenchError
from tactbench.shapes.normalize import UP_ROTATIONS
from tactbench.shapes.procedural import OPEN_PROMPTS, PROMPTS

PROCEDURAL = "procedural"
# Axis names ``--up-axis`` and the manifests' ``up`` column take: the mesh file's axis that
# points up (the benchmark's frame has +y up, as ShapeNet).
UP_AXES = tuple(UP_ROTATIONS)
_NAMED_PROMPTS = {**PROMPTS, **OPEN_PROMPTS}


class ShapeWarning(UserWarning):
    """A non-fatal problem found while collecting objects (e.g. a skipped ShapeNet synset)."""


MAX_ID_CHARS = 200
MAX_PROMPT_CHARS = 2000


@dataclass(frozen=True)
class ObjectSpec:
    """One benchmark object.

    ``source`` is ``"procedural"`` (then ``seed`` is set and ``path`` is None) or the mesh
    file path (then ``path`` is the same absolute path and ``seed`` is None). ``object_id`` is
    unique within a set and safe as a file name and HDF5 group name. ``up`` is the mesh's own
    axis that points up (one of ``UP_AXES``); loading turns it to +y.
    """

    object_id: str
    category: str
    prompt: str
    source: str
    seed: int | None
    path: str | None
    up: str = "y"

    def __post_init__(self) -> None:
        if not 1 <= len(self.object_id) <= MAX_ID_CHARS:
            raise TactbenchError(
                f"object id {self.object_id[:40]!r}... has {len(self.object_id)} characters; "
                f"give ids of 1-{MAX_ID_CHARS} characters (they become file and group names)")
        if len(self.prompt) > MAX_PROMPT_CHARS or any(ord(ch) < 32 for ch in self.prompt):
            raise TactbenchError(
                f"object {self.object_id}: the prompt must be one line of at most "
                f"{MAX_PROMPT_CHARS} characters without control characters (it has "
                f"{len(self.prompt)}); shorten it or remove the control characters")
        if self.up not in UP_AXES:
            raise TactbenchError(
                f"object {self.object_id}: up axis {self.up!r} is not one of "
                f"{', '.join(UP_AXES)}; name the mesh axis that points up (z for most "
                "robotics meshes)")


def procedural_spec(category: str, seed: int) -> ObjectSpec:
    """Spec of ``make_shape(category, seed)``, with id ``<category>-<seed:04d>``."""
    return ObjectSpec(f"{category}-{seed:04d}", category, prompt_for(category), PROCEDURAL, seed,
                      None)


def prompt_for(category: str) -> str:
    """Text prompt of a category: the benchmark prompt, "a/an <category>" or "an object"."""
    if category in _NAMED_PROMPTS:
        return _NAMED_PROMPTS[category]
    if not category or category == "unknown":
        return "an object"
    article = "an" if category[0].lower() in "aeiou" else "a"
    return f"{article} {category}"


def safe_id(text: str) -> str:
    """Reduce ``text`` to letters, digits, '_' and '-' (a file- and HDF5-safe name)."""
    out = re.sub(r"[^A-Za-z0-9_-]+", "_", text).strip("_-")
    return out or "object"


def dedupe_ids(ids: Iterable[str]) -> list[str]:
    """Make ids unique by appending ``-2``, ``-3``, ... to repeats (first one unchanged)."""
    seen: set[str] = set()
    out = []
    for base in ids:
        name, k = base, 1
        while name in seen:
            k += 1
            name = f"{base}-{k}"
        seen.add(name)
        out.append(name)
    return out
