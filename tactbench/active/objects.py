"""Where an active-touch episode's object comes from: a shape set or a dataset's meshes.

Both give the object's description and its mesh in the normalised frame; the env scales it by
the run's ``scale`` and keeps it to itself (``tactbench.active.truth``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from tactbench.dataset import ObjectRecord
from tactbench.errors import TactbenchError


@dataclass(frozen=True)
class ActiveObject:
    """One object an episode can touch.

    Attributes:
        object_id, category, prompt, source, seed, up: as in the dataset (``ObjectRecord``).
        vertices: (V, 3) float64 normalised-frame vertices; faces: (F, 3) int32.
        warnings: one-line warnings from loading the mesh.
    """

    object_id: str
    category: str
    prompt: str
    source: str
    seed: int | None
    up: str
    vertices: np.ndarray
    faces: np.ndarray
    warnings: tuple[str, ...] = ()

    @classmethod
    def from_record(cls, r: ObjectRecord) -> ActiveObject:
        """The object of a dataset record (its mesh and description; not its touches)."""
        return cls(r.object_id, r.category, r.prompt, r.source, r.seed, r.up, r.vertices,
                   r.faces, tuple(r.warnings))

    def mesh(self, scale: float) -> trimesh.Trimesh:
        """The mesh in the world frame (metres): normalised vertices x ``scale``."""
        return trimesh.Trimesh(self.vertices * scale, self.faces, process=False)


class ObjectSource:
    """The objects of one env: ``ids`` in order, ``get(id)`` loads (and caches) one.

    Args:
        shapes: a ``--shapes`` argument (``"ci"``, ``"bowl,mug"``, a mesh folder, ...).
        data: a dataset file instead; its stored meshes are touched.
        objects: the objects themselves instead.
    """

    def __init__(self, shapes: str | None = None, data: str | Path | None = None,
                 objects: Sequence[ActiveObject] | None = None) -> None:
        if sum(x is not None for x in (shapes, data, objects)) != 1:
            raise TactbenchError("give the env one of shapes= (e.g. 'ci'), data= (a dataset) "
                                 "or objects=")
        self._cache: dict[str, ActiveObject] = {o.object_id: o for o in objects or ()}
        self.data = None if data is None else str(data)
        self.attrs: dict = {}
        self._specs: dict = {}
        if objects is not None:
            self.ids = list(self._cache)
        elif data is not None:
            from tactbench.dataset import open_dataset

            with open_dataset(data) as ds:
                self.ids = list(ds.object_ids)
                self.attrs = dict(ds.attrs)
        else:
            from tactbench.shapes import resolve_shapes

            specs = resolve_shapes(str(shapes))
            self._specs = {s.object_id: s for s in specs}
            self.ids = list(self._specs)
        if not self.ids:
            raise TactbenchError(f"no objects in {data or shapes}")

    def get(self, object_id: str) -> ActiveObject:
        """The object ``object_id``; one clear error when it is not in this source."""
        if object_id not in self._cache:
            if object_id not in self.ids:
                shown = ", ".join(self.ids[:6]) + (" ..." if len(self.ids) > 6 else "")
                raise TactbenchError(f"object {object_id!r} is not in this env's objects "
                                     f"({shown})")
            self._cache[object_id] = (self._from_data(object_id) if self.data is not None
                                      else self._from_spec(object_id))
        return self._cache[object_id]

    def _from_data(self, object_id: str) -> ActiveObject:
        from tactbench.dataset import open_dataset

        with open_dataset(self.data) as ds:
            return ActiveObject.from_record(ds.read(object_id, 0))

    def _from_spec(self, object_id: str) -> ActiveObject:
        from tactbench.shapes import load_object_mesh

        spec = self._specs[object_id]
        mesh, warnings = load_object_mesh(spec)
        return ActiveObject(spec.object_id, spec.category, spec.prompt, spec.source, spec.seed,
                            spec.up, np.asarray(mesh.vertices, np.float64),
                            np.asarray(mesh.faces, np.int32), tuple(warnings))
