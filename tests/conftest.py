"""Fixtures shared by the whole suite."""

from __future__ import annotations

import pytest

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # the CLI's torch / MKL / oneDNN code paths, before any test imports torch


@pytest.fixture(scope="session")
def local_ray():
    """One local Ray instance (2 CPUs) for the session; ``--executor ray`` joins it."""
    ray = pytest.importorskip("ray")
    from tactbench.executor import THREAD_VARS

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {v: "1" for v in THREAD_VARS}})
    yield
    ray.shutdown()
