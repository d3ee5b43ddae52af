"""In-memory records of one simulated object and its touches (validated on construction).

A wrong shape or dtype raises ValueError: records are built by code, not typed by users, so such
an error is a programming error and the message names the field, the expected and the got shape.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from tactbench.dataset.schema import (
    MESH_FIELDS,
    NO_CONTACT_FIELD,
    NO_SEED,
    OPTIONAL_TOUCH_FIELDS,
    TOUCH_FIELDS,
    FieldSpec,
)

if TYPE_CHECKING:  # pragma: no cover
    import trimesh

# Object ids are HDF5 group names and file names: keep them portable.
OBJECT_ID_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.+-]{0,199}$")


def _coerce(
    owner: str, spec: FieldSpec, value: Any, dims: dict[str, int], lead: str = "K"
) -> np.ndarray:
    """Check kind and shape of ``value`` against ``spec`` and return it in ``spec.dtype``.

    Floats of any precision are cast to the schema precision; uint8 images must already be uint8;
    masks may be bool or 0/1 integers; integer indices must fit int32. ``dims`` maps "H"/"W"
    (and the leading-axis label ``lead``) to sizes fixed by earlier fields; updated in place.
    """
    name = f"{owner}.{spec.name}"
    arr = np.asarray(value)
    kind, want = arr.dtype.kind, spec.dtype
    if want.kind == "u" and arr.dtype != want:
        raise ValueError(f"{name} must be {want} (got {arr.dtype})")
    if want.kind == "f" and kind != "f":
        raise ValueError(f"{name} must be floating point ({want}), got {arr.dtype}")
    if want.kind in "bi" and kind not in "biu":
        raise ValueError(f"{name} must be {'bool' if want.kind == 'b' else 'integer'}, "
                         f"got {arr.dtype}")
    expected = [lead, *spec.tail]
    if arr.ndim != len(expected) or any(
        isinstance(e, int) and s != e for s, e in zip(arr.shape, expected, strict=True)
    ):
        raise ValueError(f"{name} must have shape ({', '.join(map(str, expected))}), "
                         f"got {arr.shape}")
    for size, label in zip(arr.shape, expected, strict=True):
        if isinstance(label, str) and label in dims and dims[label] != size:
            raise ValueError(f"{name} has {label}={size} but earlier fields have "
                             f"{label}={dims[label]} (shape {arr.shape})")
        if isinstance(label, str):
            dims.setdefault(label, size)
    if want.kind == "b" and kind != "b":
        if arr.size and not np.isin(arr, (0, 1)).all():
            raise ValueError(f"{name} holds values other than 0/1")
        arr = arr != 0
    if want.kind == "i" and kind != "b" and arr.size:
        lo, hi = int(arr.min()), int(arr.max())
        if lo < 0 or hi > np.iinfo(np.int32).max:
            raise ValueError(f"{name} values must lie in [0, 2^31), got [{lo}, {hi}]")
    return np.ascontiguousarray(arr, dtype=want)


@dataclass(frozen=True, eq=False)
class TouchSet:
    """K touches of one object with images of H rows x W cols (see docs/dataset.md).

    Attributes:
        rgb: (K,H,W,3) uint8 simulated tactile images.
        height: (K,H,W) float32 metres, object indentation into the gel (>= 0).
        gel: (K,H,W) float32 metres, indentation of the deformed gel surface that was rendered.
        depth: (K,H,W) float32 metres, virtual-camera z-depth of the contact, 0 = no contact.
        normal: (K,H,W,3) float32 unit surface normals in the sensor frame (0 where no contact).
        mask: (K,H,W) bool contact mask.
        pose: (K,4,4) float64 world_T_sensor (metres).
        press_depth: (K,) float32 metres the sensor was pressed in.
        contact_area: (K,) float32 m^2 of contact.
        contact_point: (K,3) float64 world-frame point the sensor aimed at (metres).
        no_contact: (H,W,3) uint8 the sensor's image with nothing touching it (the reference
            frame learned perception compares each image with); None in schema-v1 files.
    """

    rgb: np.ndarray
    height: np.ndarray
    gel: np.ndarray
    depth: np.ndarray
    normal: np.ndarray
    mask: np.ndarray
    pose: np.ndarray
    press_depth: np.ndarray
    contact_area: np.ndarray
    contact_point: np.ndarray
    no_contact: np.ndarray | None = None
    approach_start: np.ndarray | None = None

    def __post_init__(self) -> None:
        dims: dict[str, int] = {}
        for spec in TOUCH_FIELDS + self.optional_fields():
            arr = _coerce("TouchSet", spec, getattr(self, spec.name), dims)
            object.__setattr__(self, spec.name, arr)
        if self.no_contact is not None:
            frame = _coerce("TouchSet", NO_CONTACT_FIELD, np.asarray(self.no_contact)[None], dims,
                            lead="1")
            object.__setattr__(self, "no_contact", frame[0])

    def __len__(self) -> int:
        return int(self.rgb.shape[0])

    def optional_fields(self) -> tuple[FieldSpec, ...]:
        """The optional per-touch fields this set carries (``OPTIONAL_TOUCH_FIELDS``)."""
        return tuple(s for s in OPTIONAL_TOUCH_FIELDS if getattr(self, s.name) is not None)

    @property
    def image_shape(self) -> tuple[int, int]:
        """(H, W): image rows and columns."""
        return int(self.rgb.shape[1]), int(self.rgb.shape[2])

    @classmethod
    def from_contacts(cls, contacts: Any, rgb: np.ndarray | None = None,
                      gel: np.ndarray | None = None,
                      no_contact: np.ndarray | None = None) -> TouchSet:
        """The touches of a :class:`~tactbench.contact.Contacts` with their images ``rgb``
        (K, H, W, 3) uint8, gel maps ``gel`` (K, H, W) metres and the no-contact frame
        (H, W, 3) uint8; None: black images and the object's height maps (geometry-only tests
        and tools), no frame."""
        c = contacts
        if rgb is None:
            rgb = np.zeros((*c.height.shape, 3), np.uint8)
        return cls(rgb=rgb, height=c.height, gel=c.height if gel is None else gel,
                   depth=c.depth, normal=c.normal, mask=c.mask, pose=c.pose,
                   press_depth=c.press_depth, contact_area=c.contact_area,
                   contact_point=c.contact_point, no_contact=no_contact)

    def head(self, k: int) -> TouchSet:
        """The first ``k`` touches (all of them when k >= len); k must be >= 0."""
        if k < 0:
            raise ValueError(f"head(k) needs k >= 0, got {k}")
        return replace(self, **{s.name: getattr(self, s.name)[:k]
                                for s in TOUCH_FIELDS + self.optional_fields()})

    @classmethod
    def empty(cls, rows: int, cols: int) -> TouchSet:
        """A TouchSet with zero touches of rows x cols images."""
        z = {s.name: np.zeros((0, *[{"H": rows, "W": cols}.get(t, t) for t in s.tail]),
                              dtype=s.dtype) for s in TOUCH_FIELDS}
        return cls(**z)


@dataclass(frozen=True, eq=False)
class ObjectRecord:
    """One simulated object: its ground-truth mesh and its touches.

    Attributes:
        object_id: unique id within a dataset; letters, digits and ``_ . + -`` (it becomes an
            HDF5 group name and a file name), at most 200 characters.
        category: category name (e.g. "mug").
        prompt: text prompt for reconstruction (e.g. "a mug").
        source: where the mesh came from (procedural generator name or file path).
        seed: seed of the object's random choices, or None (stored as -1).
        up: the source mesh's axis that was turned to +y ("y": none turned).
        scale: metres per normalised unit (world = normalised x scale).
        vertices: (V,3) float64 mesh vertices in the normalised frame.
        faces: (F,3) int32 vertex indices.
        touches: the object's TouchSet.
        warnings: one-line warnings raised while generating this object.
    """

    object_id: str
    category: str
    prompt: str
    source: str
    seed: int | None
    scale: float
    vertices: np.ndarray
    faces: np.ndarray
    touches: TouchSet
    warnings: tuple[str, ...] = field(default=())
    up: str = "y"

    def __post_init__(self) -> None:
        oid = self.object_id
        if not isinstance(oid, str) or not OBJECT_ID_RE.match(oid):
            raise ValueError(f"object_id {oid!r} must match {OBJECT_ID_RE.pattern}")
        for name in ("category", "prompt", "source", "up"):
            if not isinstance(getattr(self, name), str):
                raise ValueError(f"ObjectRecord.{name} must be str, got "
                                 f"{type(getattr(self, name)).__name__}")
        seed = self.seed
        if seed is not None:
            if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)):
                raise ValueError(f"ObjectRecord.seed must be int or None, got {seed!r}")
            if seed < NO_SEED:
                raise ValueError(f"ObjectRecord.seed must be >= 0 or None, got {seed}")
            object.__setattr__(self, "seed", None if seed == NO_SEED else int(seed))
        try:
            scale = float(self.scale)
        except (TypeError, ValueError):
            raise ValueError(f"ObjectRecord.scale must be a number, got {self.scale!r}") from None
        if not (math.isfinite(scale) and scale > 0):
            raise ValueError(f"ObjectRecord.scale must be finite and > 0, got {scale}")
        object.__setattr__(self, "scale", scale)
        v_spec, f_spec = MESH_FIELDS
        verts = _coerce("ObjectRecord", v_spec, self.vertices, {}, lead="V")
        faces = _coerce("ObjectRecord", f_spec, self.faces, {}, lead="F")
        if faces.size and int(faces.max()) >= len(verts):
            raise ValueError(f"ObjectRecord.faces index {int(faces.max())} out of range for "
                             f"{len(verts)} vertices")
        object.__setattr__(self, "vertices", verts)
        object.__setattr__(self, "faces", faces)
        if not isinstance(self.touches, TouchSet):
            raise ValueError(f"ObjectRecord.touches must be a TouchSet, got "
                             f"{type(self.touches).__name__}")
        warns = self.warnings
        if isinstance(warns, str) or not all(isinstance(w, str) for w in warns):
            raise ValueError("ObjectRecord.warnings must be a sequence of str")
        object.__setattr__(self, "warnings", tuple(warns))

    @property
    def n_touches(self) -> int:
        return len(self.touches)

    def mesh_world(self) -> trimesh.Trimesh:
        """The ground-truth mesh in the world frame (metres): vertices x scale, unprocessed."""
        import trimesh

        return trimesh.Trimesh(self.vertices * self.scale, self.faces, process=False)
