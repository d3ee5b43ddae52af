"""Executors: local processes and Ray give the same files and numbers; lost Ray tasks retry."""

from __future__ import annotations

import os
from pathlib import Path

import h5py
import numpy as np
import pytest

from tactbench.errors import TactbenchError
from tactbench.executor import ExecutorConfig, TaskLost, run_tasks

pytest.importorskip("ray")


def _collect(fn, items, config) -> dict:
    out: dict = {}
    run_tasks(fn, items, config, out.__setitem__)
    return out


def test_a_ray_address_nothing_answers_at_fails_at_once():
    """127.0.0.1:1 (a refused port) made ray.init retry for ever."""
    import time

    import ray

    from tactbench.executor import _probe_head

    start = time.perf_counter()
    with pytest.raises(TactbenchError, match="no Ray head answers at 127.0.0.1:1"):
        _probe_head("127.0.0.1:1")
    if not ray.is_initialized():  # through the executor too (a running Ray instance is reused)
        with pytest.raises(TactbenchError, match="no Ray head answers at 127.0.0.1:1"):
            run_tasks(abs, [1], ExecutorConfig("ray", 1, "127.0.0.1:1"), lambda i, v: None)
    assert time.perf_counter() - start < 10


def test_bad_executor_settings_are_one_clear_error():
    with pytest.raises(TactbenchError, match="choose one of local, ray"):
        ExecutorConfig("dask")
    with pytest.raises(TactbenchError, match="--address is for --executor ray"):
        ExecutorConfig("local", 1, "auto")
    with pytest.raises(TactbenchError, match="--jobs 0"):
        ExecutorConfig("ray", 0)


def test_a_killed_worker_is_retried_once_then_reported(local_ray, tmp_path: Path):
    marker = tmp_path / "killed-once"

    def dies_once(x: int) -> int:  # a closure: Ray ships it by value
        if x == 3 and not marker.exists():
            marker.write_text("")
            os._exit(1)
        return x * x

    out = _collect(dies_once, list(range(6)), ExecutorConfig("ray", 2))
    assert out == {i: i * i for i in range(6)} and marker.exists()

    def always_dies(x: int) -> int:
        if x == 1:
            os._exit(1)
        return x

    out = _collect(always_dies, [0, 1, 2], ExecutorConfig("ray", 2))
    assert out[0] == 0 and out[2] == 2 and isinstance(out[1], TaskLost)


def test_a_user_error_in_a_task_stops_the_run_with_its_line(local_ray):
    def bad(x: int) -> int:
        raise TactbenchError(f"object {x} is broken; fix it")

    with pytest.raises(TactbenchError, match="object 0 is broken; fix it"):
        _collect(bad, [0], ExecutorConfig("ray", 2))


def test_generate_on_ray_writes_the_arrays_of_one_job(local_ray, tmp_path: Path):
    from dataclasses import replace

    from tactbench.pipeline import GenerateConfig, generate
    from tactbench.shapes import resolve_shapes

    config = GenerateConfig()
    config = replace(config, contact=replace(config.contact, touches=3))
    specs = resolve_shapes("bottle,mug", 1)
    generate(specs, config, tmp_path / "one.h5", jobs=1, show_progress=False)
    generate(specs, config, tmp_path / "ray.h5", jobs=2, show_progress=False, executor="ray")
    with h5py.File(tmp_path / "one.h5") as a, h5py.File(tmp_path / "ray.h5") as b:
        assert list(a["objects"]) == list(b["objects"]) == ["bottle-0000", "mug-0000"]
        for oid in a["objects"]:
            for name in ("touches/rgb", "touches/pose", "touches/depth", "mesh/vertices"):
                np.testing.assert_array_equal(a[f"objects/{oid}/{name}"][()],
                                              b[f"objects/{oid}/{name}"][()])
            assert a[f"objects/{oid}"].attrs["digest"] == b[f"objects/{oid}"].attrs["digest"]


def _thread_settings(_: int) -> dict[str, str | None]:
    from tactbench.executor import THREAD_VARS

    return {v: os.environ.get(v) for v in THREAD_VARS}


def test_local_workers_start_with_one_thread_before_numpy(monkeypatch):
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        monkeypatch.delenv(var, raising=False)
    got = _collect(_thread_settings, [0, 1, 2], ExecutorConfig("local", 2))
    for value in got.values():  # set in the environment the spawned interpreter starts with
        assert value == {
            "OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
            "NUMEXPR_NUM_THREADS": "1"}
    assert os.environ.get("OMP_NUM_THREADS") is None  # the driver's own settings are restored
