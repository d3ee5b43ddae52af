"""``tactbench eval``: one job per (object, method, touches), resumable, optionally parallel.

Each job writes ``<out>/<method>/t<K>/<object_id>.ply`` (the reconstruction, world frame) and then
``<object_id>.json`` (the result), both atomically (temporary file + ``os.replace``), so an
interrupted run loses at most the jobs in progress. A job whose JSON exists with the same key
(method, profile, method config, touches, seed, perception, metric config, dataset fingerprint)
is skipped on rerun. Jobs are deterministic: the seed of an object depends only on the base seed
and the object id, so ``--jobs N`` writes the same metrics and meshes as ``--jobs 1``.
"""

from __future__ import annotations

import hashlib
import json
import os
import platform
import sys
import time
import traceback
import zlib
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from importlib import metadata
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from tactbench.dataset import open_dataset
from tactbench.dataset.digest import object_digest
from tactbench.errors import TactbenchError, short_reason
from tactbench.eval import registry
from tactbench.eval.metrics import MetricConfig, evaluate_mesh
from tactbench.outputs import atomic_write

RESULT_SCHEMA = 1
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "NUMEXPR_NUM_THREADS")


@dataclass(frozen=True)
class Job:
    """One reconstruction + scoring of one object by one method with the first K touches."""

    data: str
    object_id: str
    method: str
    profile: str
    touches: int | None  # None = all stored touches
    seed: int = 0
    perception: str = "oracle"
    metric: MetricConfig = field(default_factory=MetricConfig)
    out: str = "results"
    overrides: tuple[tuple[str, str], ...] = ()  # --set KEY=VALUE on the method config


def touches_label(touches: int | None) -> str:
    return "all" if touches is None else str(int(touches))


def parse_touches(text: str) -> int | None:
    """'20' -> 20, 'all' -> None; TactbenchError otherwise."""
    t = str(text).strip().lower()
    if t == "all":
        return None
    if t.isdigit() and int(t) > 0:
        return int(t)
    raise TactbenchError(f"touches must be a positive whole number or 'all', got {text!r}")


def result_paths(out: str | Path, method: str, touches: int | None, object_id: str
                 ) -> tuple[Path, Path]:
    """(json, ply) paths of one job's result."""
    d = Path(out) / method / f"t{touches_label(touches)}"
    return d / f"{object_id}.json", d / f"{object_id}.ply"


def object_seed(base_seed: int, object_id: str) -> int:
    """Seed handed to a method for one object: depends only on the base seed and the id."""
    return zlib.crc32(f"{int(base_seed)}/{object_id}".encode())


def dataset_fingerprint(attrs: dict[str, Any]) -> str:
    """Short hash of a dataset's settings (creation time and writer version left out)."""
    keep = {k: v for k, v in attrs.items() if k not in ("created", "tactbench_version")}
    text = json.dumps(keep, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=str))


def job_key(job: Job, method_config: dict[str, Any], fingerprint: str, digest: str
            ) -> dict[str, Any]:
    """Everything that determines a job's result; equal keys mean the result can be reused.

    ``fingerprint`` is the dataset's settings hash and ``digest`` the object's stored content
    digest, so a regenerated file with other touches is evaluated again.
    """
    return _jsonable({
        "schema": RESULT_SCHEMA,
        "object_id": job.object_id,
        "method": job.method,
        "profile": job.profile,
        "method_config": method_config,
        "touches": touches_label(job.touches),
        "seed": job.seed,
        "perception": job.perception,
        "metric": job.metric.to_dict(),
        "data_fingerprint": fingerprint,
        "data_digest": digest,
    })


def software_versions(method_target: str | None = None) -> dict[str, str]:
    """Versions of Python and the libraries that affect results (not imported to find them)."""
    out = {"python": platform.python_version()}
    for dist in ("tactbench", "numpy", "scipy", "trimesh", "manifold3d", "open3d-cpu", "open3d",
                 "opencv-python-headless", "scikit-image", "shapely", "numba", "torch"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    if method_target:
        out["method_entry_point"] = method_target
    return out


def read_result(path: Path) -> dict[str, Any] | None:
    """A result JSON, or None when absent or unreadable (then the job simply runs again)."""
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return value if isinstance(value, dict) else None


def is_done(job: Job, key: dict[str, Any]) -> bool:
    """True when the job's JSON exists with this key (and its mesh, when it has one)."""
    jpath, ppath = result_paths(job.out, job.method, job.touches, job.object_id)
    res = read_result(jpath)
    if res is None or res.get("key") != key:
        return False
    return res.get("mesh") is None or ppath.exists()


def _finite_or_none(x: float) -> float | None:
    return float(x) if np.isfinite(x) else None


def run_job(job: Job) -> dict[str, Any]:
    """Reconstruct, score and write one job's result; returns the result dict.

    A method that raises, or returns something unscorable, gives a result with status "failed"
    and the reason: it is recorded, never dropped. Dataset problems raise TactbenchError.
    """
    t0 = time.perf_counter()
    method = registry.load_method(job.method)
    config = registry.resolve_config(job.method, method, job.profile)
    config = registry.apply_overrides(config, job.overrides)
    cfg_dict = registry.config_dict(config)
    with open_dataset(job.data) as ds:
        fingerprint = dataset_fingerprint(ds.attrs)
        stored_digest = ds.stored_digest(job.object_id)
        stored = ds.n_touches(job.object_id)
        k = stored if job.touches is None else min(job.touches, stored)
        record = ds.read(job.object_id, k)
        sensor = ds.sensor
    notes: list[str] = []
    if job.touches is not None and stored < job.touches:
        notes.append(f"only {stored} touches stored; used all of them instead of {job.touches}")
    seed = object_seed(job.seed, job.object_id)
    last_progress: list[str] = []

    def progress(fraction: float, message: str) -> None:
        last_progress[:] = [f"{100 * fraction:.0f}% {message}"]

    mesh: Any = None
    failure = tb = None
    t1 = time.perf_counter()
    try:
        obs = method.observe(record.touches, sensor, job.perception)
        mesh = method.reconstruct(obs, record.prompt, seed, config, progress)
    except Exception as exc:  # the method's failure is a result, not a crash of the harness
        failure = f"method raised {short_reason(exc, 300, with_type=True)}"
        tb = traceback.format_exc(limit=20)
    t2 = time.perf_counter()
    if failure is None:
        metrics = evaluate_mesh(mesh, record.mesh_world(), job.metric)
        failure = metrics.failure
        notes += [str(n) for n in getattr(mesh, "metadata", {}).get("notes", [])]
    t3 = time.perf_counter()
    jpath, ppath = result_paths(job.out, job.method, job.touches, job.object_id)
    mesh_name = None
    jpath.unlink(missing_ok=True)  # the JSON is the commit marker: never pair an old one with a
    ppath.unlink(missing_ok=True)  # new mesh, nor leave an old mesh beside a new result
    if isinstance(mesh, trimesh.Trimesh) and len(mesh.faces):
        plain = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=False)
        if not np.isfinite(plain.vertices).all():
            plain.remove_unreferenced_vertices()
        if np.isfinite(plain.vertices).all():
            atomic_write(ppath, plain.export(file_type="ply"))
            mesh_name = ppath.name
    result = {
        "schema": RESULT_SCHEMA,
        "key": job_key(job, cfg_dict, fingerprint, stored_digest),
        "object_id": record.object_id,
        "category": record.category,
        "prompt": record.prompt,
        "method": job.method,
        "profile": job.profile,
        "method_config": _jsonable(cfg_dict),
        "seed": seed,
        "touches": touches_label(job.touches),
        "n_touches": int(len(record.touches)),
        "perception": job.perception,
        "status": "ok" if failure is None else "failed",
        "failure": failure,
        "traceback": tb,
        "metrics": None if failure else {
            name: _finite_or_none(getattr(metrics, name))
            for name in ("emd", "chamfer_l2", "chamfer_l1", "fscore", "precision", "recall")
        },
        "metric_config": job.metric.to_dict(),
        "runtime_s": {"reconstruct": t2 - t1, "metrics": t3 - t2, "total": t3 - t0},
        "mesh": mesh_name,
        "n_faces": int(len(mesh.faces)) if mesh_name else None,
        "notes": notes,
        "last_progress": last_progress[0] if last_progress else None,
        "data": {"path": str(job.data), "fingerprint": fingerprint,
                 "digest": object_digest(record)},
        "versions": software_versions(registry.installed()[job.method].value),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    atomic_write(jpath, (json.dumps(result, indent=1, sort_keys=True) + "\n").encode())
    return result


@contextmanager
def single_threaded_env() -> Iterator[None]:
    """Set the BLAS/OpenMP thread variables to 1 while worker processes are started."""
    saved = {v: os.environ.get(v) for v in THREAD_VARS}
    os.environ.update({v: "1" for v in THREAD_VARS})
    try:
        yield
    finally:
        for v, old in saved.items():
            if old is None:
                os.environ.pop(v, None)
            else:
                os.environ[v] = old


def _worker_init() -> None:
    if "torch" in sys.modules:  # pragma: no cover - only when a method imported torch early
        sys.modules["torch"].set_num_threads(1)


def execute(jobs: list[Job], n_workers: int,
            on_done: Callable[[Job, dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Run ``jobs`` (in this process when ``n_workers`` is 1, else in spawned workers)."""
    results: list[dict[str, Any]] = []

    def done(job: Job, res: dict[str, Any]) -> None:
        results.append(res)
        if on_done is not None:
            on_done(job, res)

    if n_workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            done(job, run_job(job))
        return results
    with single_threaded_env():
        pool = ProcessPoolExecutor(max_workers=n_workers, mp_context=get_context("spawn"),
                                   initializer=_worker_init)
        try:
            futures = {pool.submit(run_job, job): job for job in jobs}
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    done(futures[fut], fut.result())
        except BrokenProcessPool:
            raise TactbenchError(
                "a worker process died (out of memory or a crash in a native library); finished "
                "objects are kept, rerun the same command to resume or use --jobs 1 to see which"
            ) from None
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
    return results


def plan(data: str, methods: list[str], touches: list[int | None], profile: str, seed: int,
         out: str, metric: MetricConfig, perception: str = "oracle",
         objects: list[str] | None = None, overrides: tuple[tuple[str, str], ...] = ()
         ) -> tuple[list[Job], list[Job], dict[str, Any]]:
    """All jobs of a run and those still to do; also returns dataset info for the caller.

    Checks everything a user can get wrong (file, methods, profile, object ids) up front.
    """
    with open_dataset(data) as ds:
        ids = list(ds.object_ids)
        fingerprint = dataset_fingerprint(ds.attrs)
        for oid in objects or ids:
            if oid in ds:
                ds.check(oid)
        stored = {oid: ds.n_touches(oid) for oid in ids}
        digests = {oid: ds.stored_digest(oid) for oid in ids}
        path = str(ds.path)
    if objects:
        missing = [o for o in objects if o not in stored]
        if missing:
            raise TactbenchError(f"object(s) {', '.join(missing)} are not in {data}; "
                                 f"see `tactbench info {data}`")
        ids = [o for o in ids if o in set(objects)]
    if not ids:
        raise TactbenchError(f"{data} holds no objects; generate some with `tactbench generate`")
    cfgs, own = {}, {}
    for name in methods:
        m = registry.load_method(name)
        base = registry.resolve_config(name, m, profile)
        own[name] = registry.applicable_overrides(base, overrides)
        config = registry.apply_overrides(base, own[name])
        registry.check_ready(name, m, config)  # a method that cannot run at all stops here
        cfgs[name] = registry.config_dict(config)
    unused = [k for k, v in overrides if not any((k, v) in own[n] for n in methods)]
    if unused:
        raise TactbenchError(f"--set {unused[0]}: none of the methods {', '.join(methods)} has "
                             "that setting; see docs/methods.md for each method's fields")
    all_jobs, todo = [], []
    for t in touches:
        for name in methods:
            for oid in ids:
                job = Job(path, oid, name, profile, t, seed, perception, metric, str(out),
                          own[name])
                all_jobs.append(job)
                if not is_done(job, job_key(job, cfgs[name], fingerprint, digests[oid])):
                    todo.append(job)
    short = sorted({t for t in touches if t is not None and any(s < t for s in stored.values())})
    info = {"fingerprint": fingerprint, "n_objects": len(ids), "short_touches": short,
            "stored_touches": stored}
    return all_jobs, todo, info


def collect(jobs: list[Job]) -> list[dict[str, Any]]:
    """The result dicts of ``jobs`` that exist on disk (in job order)."""
    out = []
    for job in jobs:
        res = read_result(result_paths(job.out, job.method, job.touches, job.object_id)[0])
        if res is not None:
            out.append(res)
    return out
