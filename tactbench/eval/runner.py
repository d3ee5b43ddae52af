"""``tactbench eval``: one job per (object, method, touches), resumable, optionally parallel.

Jobs run as tasks of an executor (``tactbench.executor``: local processes or Ray) and return
their result and mesh; the driver alone writes them (``tactbench.eval.result_files``), so an
interrupted run loses at most the jobs in progress. A job whose JSON exists with the same key
(method, profile, method config, touches, seed, perception, metric config, dataset fingerprint,
object digest) is skipped on rerun. Jobs are deterministic: the seed of an object depends only
on the base seed and the object id, so ``--jobs N`` and ``--executor ray`` write the same
metrics and meshes as ``--jobs 1``.
"""

from __future__ import annotations

import hashlib
import json
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from tactbench.dataset import ObjectRecord, open_dataset
from tactbench.dataset.digest import object_digest
from tactbench.errors import TactbenchError, short_reason
from tactbench.eval import registry
from tactbench.eval.metrics import MetricConfig, evaluate_mesh
from tactbench.eval.result_files import (
    column_label,
    read_result,
    result_paths,
    software_versions,
    store_result,
    touches_label,
)
from tactbench.executor import ExecutorConfig, TaskLost, run_tasks
from tactbench.seeding import object_seed

RESULT_SCHEMA = 1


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
    perception_id: str = "oracle"  # registry.perception_fingerprint: kind, weights, version
    stage_meshes: bool = False  # also write the meshes of a method's earlier stages
    policy: str | None = None  # the active-touch policy that chose the touches (``data``)
    asked: int | None = None  # the touches asked for, when fewer were stored (then used)

    @property
    def label(self) -> str:
        """The results column (and folder) of this job: see :func:`column_label`."""
        return column_label(self.method, self.perception, self.policy)


def parse_touches(text: str) -> int | None:
    """'20' -> 20, 'all' -> None; TactbenchError otherwise."""
    t = str(text).strip().lower()
    if t == "all":
        return None
    if t.isdigit() and int(t) > 0:
        return int(t)
    raise TactbenchError(f"touches must be a positive whole number or 'all', got {text!r}")


def stage_info(mesh: Any) -> tuple[dict[str, Any], dict[str, Any]]:
    """A method's per-stage records (``mesh.metadata["stage1"]``, ``["stage2"]``: timings,
    last losses) and its earlier stages' meshes (``metadata["stage_meshes"]``)."""
    meta = getattr(mesh, "metadata", None) or {}
    records = {k: _jsonable(v) for k, v in meta.items() if k in ("stage1", "stage2")}
    return records, dict(meta.get("stage_meshes", {}))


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
    learned = {} if job.perception == "oracle" else {"perception_id": job.perception_id}
    active = {} if job.policy is None else {"policy": job.policy}
    return _jsonable({
        **learned,
        **active,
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


def is_done(job: Job, key: dict[str, Any]) -> bool:
    """True when the job's JSON exists with this key (and its mesh, when it has one)."""
    jpath, ppath = result_paths(job.out, job.label, job.touches, job.object_id)
    res = read_result(jpath)
    if res is None or res.get("key") != key:
        return False
    return res.get("mesh") is None or ppath.exists()


@dataclass(frozen=True)
class JobInput:
    """What a job reads from the dataset: the object's first K touches and the file's facts."""

    record: ObjectRecord
    sensor: dict[str, Any]
    fingerprint: str
    stored_digest: str
    stored: int


def read_input(job: Job) -> JobInput:
    """The input of ``job`` from its dataset (run where the file is: a local worker, the
    driver of a Ray run)."""
    with open_dataset(job.data) as ds:
        stored = ds.n_touches(job.object_id)
        k = stored if job.touches is None else min(job.touches, stored)
        return JobInput(ds.read(job.object_id, k), ds.sensor, dataset_fingerprint(ds.attrs),
                        ds.stored_digest(job.object_id), stored)


def run_job(job: Job) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Read, reconstruct and score one job (a local task); see :func:`compute_job`."""
    return compute_job((job, read_input(job)))


def compute_job(task: tuple[Job, JobInput]) -> tuple[dict[str, Any], dict[str, bytes]]:
    """Reconstruct and score one job; returns the result dict and the meshes as PLY bytes
    (key "": the result; with ``job.stage_meshes`` also the earlier stages' by name).

    Earlier stages' meshes are scored too (``result["stage_metrics"]``). Writes nothing (the
    driver stores all with :func:`store_result`). A method that raises,
    or returns something unscorable, gives a result with status "failed" and the reason: it is
    recorded, never dropped.
    """
    job, data = task
    t0 = time.perf_counter()
    method = registry.load_method(job.method)
    config = registry.apply_overrides(registry.resolve_config(job.method, method, job.profile),
                                      job.overrides)
    record = data.record
    notes: list[str] = []
    if job.asked is not None:
        notes.append(f"only {data.stored} touches stored; used all of them instead of "
                     f"{job.asked}")
    last_progress: list[str] = []

    def progress(fraction: float, message: str) -> None:
        last_progress[:] = [f"{100 * fraction:.0f}% {message}"]

    mesh: Any = None
    metrics: Any = None
    failure = tb = None
    t1 = time.perf_counter()
    try:
        obs = method.observe(record.touches, data.sensor, job.perception)
        mesh = method.reconstruct(obs, record.prompt, object_seed(job.seed, job.object_id),
                                  config, progress)
    except Exception as exc:  # the method's failure is a result, not a crash of the harness
        failure = f"method raised {short_reason(exc, 300, with_type=True)}"
        tb = traceback.format_exc(limit=20)
    t2 = time.perf_counter()
    records, earlier = stage_info(mesh)
    stage_metrics: dict[str, Any] = {}
    if failure is None:
        gt = record.mesh_world()
        metrics = evaluate_mesh(mesh, gt, job.metric)
        failure = metrics.failure
        notes += [str(n) for n in getattr(mesh, "metadata", {}).get("notes", [])]
        stage_metrics = {name: _metric_values(evaluate_mesh(m, gt, job.metric))
                         for name, m in earlier.items()}
    ply = _ply_bytes(mesh)
    result = _result_dict(job, data, registry.config_dict(config), failure, tb, metrics,
                          n_faces=len(mesh.faces) if ply else None, notes=notes,
                          last_progress=last_progress[0] if last_progress else None,
                          runtime={"reconstruct": t2 - t1, "metrics": time.perf_counter() - t2,
                                   "total": time.perf_counter() - t0})
    result.update(stages=records, stage_metrics=stage_metrics)
    meshes = {"": ply} if ply is not None else {}
    if job.stage_meshes:
        meshes.update({name: b for name, m in earlier.items() if (b := _ply_bytes(m))})
    return result, meshes


def _metric_values(metrics: Any) -> dict[str, float | None] | None:
    """The metric numbers of a result (None when it failed)."""
    if metrics is None or metrics.failure:
        return None
    values = {n: float(getattr(metrics, n))
              for n in ("emd", "chamfer_l2", "chamfer_l1", "fscore", "precision", "recall")}
    return {n: v if np.isfinite(v) else None for n, v in values.items()}


def _ply_bytes(mesh: Any) -> bytes | None:
    """The reconstruction as PLY (finite vertices only), or None when there is none."""
    if not (isinstance(mesh, trimesh.Trimesh) and len(mesh.faces)):
        return None
    plain = trimesh.Trimesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), process=False)
    if not np.isfinite(plain.vertices).all():
        plain.remove_unreferenced_vertices()
    return plain.export(file_type="ply") if np.isfinite(plain.vertices).all() else None


def _result_dict(job: Job, data: JobInput, cfg_dict: dict[str, Any], failure: str | None,
                 tb: str | None, metrics: Any, n_faces: int | None, notes: list[str],
                 last_progress: str | None, runtime: dict[str, float]) -> dict[str, Any]:
    record = data.record
    return {
        "schema": RESULT_SCHEMA,
        "key": job_key(job, cfg_dict, data.fingerprint, data.stored_digest),
        "object_id": record.object_id,
        "category": record.category,
        "prompt": record.prompt,
        "method": job.method,
        "column": job.label,
        "profile": job.profile,
        "method_config": _jsonable(cfg_dict),
        "seed": object_seed(job.seed, job.object_id),
        "touches": touches_label(job.touches),
        "n_touches": int(len(record.touches)),
        "perception": job.perception,
        "perception_id": job.perception_id,
        "policy": job.policy,
        "status": "ok" if failure is None else "failed",
        "failure": failure,
        "traceback": tb,
        "metrics": None if failure else _metric_values(metrics),
        "metric_config": job.metric.to_dict(),
        "runtime_s": runtime,
        "mesh": result_paths(job.out, job.label, job.touches, job.object_id)[1].name
        if n_faces else None,
        "n_faces": None if n_faces is None else int(n_faces),
        "notes": notes,
        "last_progress": last_progress,
        "data": {"path": str(job.data), "fingerprint": data.fingerprint,
                 "digest": object_digest(record)},
        "versions": software_versions(registry.installed()[job.method].value),
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }


def lost_result(job: Job, reason: str) -> dict[str, Any]:
    """The failed result of a job whose worker died twice (Ray): recorded, never dropped."""
    with open_dataset(job.data) as ds:
        data = JobInput(ds.read(job.object_id, 0), ds.sensor, dataset_fingerprint(ds.attrs),
                        ds.stored_digest(job.object_id), ds.n_touches(job.object_id))
    config = registry.apply_overrides(registry.resolve_config(
        job.method, registry.load_method(job.method), job.profile), job.overrides)
    return _result_dict(job, data, registry.config_dict(config), f"task lost: {reason}", None,
                        None, None, [], None, {"reconstruct": float("nan")})


class _Inputs:
    """The Ray tasks' items, read from the dataset in the driver when each is submitted."""

    def __init__(self, jobs: list[Job]) -> None:
        self.jobs = jobs

    def __len__(self) -> int:
        return len(self.jobs)

    def __getitem__(self, i: int) -> tuple[Job, JobInput]:
        return self.jobs[i], read_input(self.jobs[i])


def execute(jobs: list[Job], executor: ExecutorConfig,
            on_done: Callable[[Job, dict[str, Any]], None] | None = None) -> list[dict[str, Any]]:
    """Run ``jobs`` with ``executor`` and store each result as it arrives (in the driver).

    Local workers read the dataset themselves; Ray tasks get each object's touches through
    the object store, so no shared file system is needed.
    """
    results: list[dict[str, Any]] = []

    def on_result(i: int, value: Any) -> None:
        job = jobs[i]
        result, meshes = (lost_result(job, value.reason), {}) \
            if isinstance(value, TaskLost) else value
        store_result(job, result, meshes)
        results.append(result)
        if on_done is not None:
            on_done(job, result)

    if executor.kind == "ray":
        run_tasks(compute_job, _Inputs(jobs), executor, on_result)
    else:
        run_tasks(run_job, jobs, executor, on_result)
    return results


def plan(data: str, methods: list[str], touches: list[int | None], profile: str, seed: int,
         out: str, metric: MetricConfig, perception: str = "oracle",
         objects: list[str] | None = None, overrides: tuple[tuple[str, str], ...] = (),
         stage_meshes: bool = False, policy: str | None = None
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
        if ids:  # an unknown perception, missing weights or frames stop here, before any job
            first = ds.read(ids[0], min(1, ds.n_touches(ids[0])))
            registry.perceive(perception, first.touches, ds.sensor)
        perception_id = registry.perception_fingerprint(perception, ds.sensor)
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
    all_jobs, todo, planned = [], [], set()
    for t in touches:
        for name in methods:
            for oid in ids:
                short = t is not None and stored[oid] < t  # filed under the touches used
                job = Job(path, oid, name, profile, stored[oid] if short else t, seed,
                          perception, metric, str(out), own[name], perception_id, stage_meshes,
                          policy, t if short else None)
                if (name, oid, job.touches) in planned:
                    continue
                planned.add((name, oid, job.touches))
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
        res = read_result(result_paths(job.out, job.label, job.touches, job.object_id)[0])
        if res is not None:
            out.append(res)
    return out
