"""Result files of ``tactbench eval``: where each job's JSON and meshes go, and how they are
written (atomically, JSON last) and read back (only when their own content digest matches, so a
hand-edited or half-copied result is computed again rather than trusted)."""

from __future__ import annotations

import hashlib
import json
import os
import platform
from importlib import metadata
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tactbench.executor import CPU_PATHS
from tactbench.outputs import atomic_write

if TYPE_CHECKING:  # pragma: no cover
    from tactbench.eval.runner import Job

DIGEST_KEY = "content_digest"


def content_digest(result: dict[str, Any]) -> str:
    """sha256 (16 hex characters) of ``result`` without its own digest, canonical JSON."""
    body = {k: v for k, v in result.items() if k != DIGEST_KEY}
    text = json.dumps(body, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def column_label(method: str, perception: str, policy: str | None = None) -> str:
    """``method`` with the oracle perception, ``method@kind`` with a learned one
    (``method@kind-<hash>`` for a user's weights file ``kind:PATH``), then ``+policy`` when an
    active-touch policy chose the touches (``tactbench eval --policy``)."""
    label = method
    if perception != "oracle":
        kind, _, path = perception.partition(":")
        label += f"@{kind}" + (f"-{hashlib.sha256(path.encode()).hexdigest()[:6]}"
                               if path else "")
    return label + (f"+{policy}" if policy else "")


def result_column(result: dict[str, Any]) -> str:
    """The column a stored result belongs to (results before perception: its method)."""
    return str(result.get("column", result["method"]))


def touches_label(touches: int | None) -> str:
    return "all" if touches is None else str(int(touches))


def result_paths(out: str | Path, column: str, touches: int | None, object_id: str
                 ) -> tuple[Path, Path]:
    """(json, ply) paths of one job's result (``column``: see :func:`column_label`); the
    mesh of an earlier stage ``s`` goes beside the ply as ``<object_id>.<s>.ply``."""
    d = Path(out) / column / f"t{touches_label(touches)}"
    return d / f"{object_id}.json", d / f"{object_id}.ply"


def read_result(path: Path) -> dict[str, Any] | None:
    """A result JSON, or None when absent, unreadable or edited since it was written (its
    ``content_digest`` does not match): then the job simply runs again."""
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(value, dict) or value.get(DIGEST_KEY) != content_digest(value):
        return None
    return value


def store_result(job: Job, result: dict[str, Any], meshes: dict[str, bytes]) -> None:
    """Write the meshes (``""``: the result's, else ``<object_id>.<stage>.ply``), then the
    JSON (the commit marker), all atomically (the driver only)."""
    jpath, ppath = result_paths(job.out, job.label, job.touches, job.object_id)
    jpath.unlink(missing_ok=True)  # never pair an old JSON with a new mesh,
    for old in [ppath, *ppath.parent.glob(f"{job.object_id}.*.ply")]:
        old.unlink(missing_ok=True)  # nor leave an old mesh beside a new result
    for stage, ply in meshes.items():
        atomic_write(ppath.with_suffix(f".{stage}.ply") if stage else ppath, ply)
    result = {**result, DIGEST_KEY: content_digest(result)}
    atomic_write(jpath, (json.dumps(result, indent=1, sort_keys=True) + "\n").encode())


def software_versions(method_target: str | None = None) -> dict[str, str]:
    """Versions of Python and the libraries that affect results (not imported to find them)."""
    out = {"python": platform.python_version()}
    for dist in ("tactbench", "numpy", "scipy", "trimesh", "manifold3d", "open3d-cpu", "open3d",
                 "opencv-python-headless", "scikit-image", "shapely", "numba", "torch"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    out.update({var: os.environ[var] for var in CPU_PATHS if var in os.environ})
    if method_target:
        out["method_entry_point"] = method_target
    return out
