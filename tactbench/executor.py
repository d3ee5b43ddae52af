"""Executors: where the tasks of ``tactbench generate`` and ``tactbench eval`` run.

``run_tasks(fn, items, config, on_result)`` calls ``fn(item)`` for every item and hands each
value to ``on_result(index, value)`` in the driver, in completion order; the driver alone writes
files. Executors:

- ``local`` (default; never imports Ray): in this process with one job, else in ``jobs``
  spawned processes with one BLAS / OpenMP / torch thread each (set before numpy is imported).
- ``ray``: one Ray task per item with one CPU, on a local Ray instance of ``jobs`` CPUs
  (``address`` None) or on a running cluster (``address`` "auto" or "host:port"). No shared
  file system is assumed: ``fn`` and the items travel through Ray's object store, and so do the
  values. A task whose worker dies is retried once; if it dies again, ``on_result`` receives a
  :class:`TaskLost` for it, which the caller reports as that item's failure.

A :class:`~tactbench.errors.TactbenchError` raised by ``fn`` (a problem of the user's input)
stops the run with that error, whatever the executor.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

from tactbench.errors import TactbenchError, short_reason

EXECUTORS = ("local", "ray")
THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
               "NUMEXPR_NUM_THREADS")
CPU_PATHS = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "AVX2", "ONEDNN_MAX_CPU_ISA": "AVX2",
             "FBGEMM_ENABLE_INSTRUCTIONS": "AVX2",
             "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
"""The code paths torch's kernels, MKL, oneDNN, FBGEMM (torch's ``embedding_bag``, the hash
grid's lookup) and numpy's SIMD loops (numpy >= 2.4's names of its AVX-512 targets) take on a
CPU with AVX2: the same on an AVX2 and an AVX-512 machine (measured, docs/reproducibility.md:
switching one library's path on one machine moved an object's tactile-only or touchsdf EMD by
up to 8 %)."""
NUMPY_NAMES = (2, 4)
"""The first numpy whose dispatch targets have the names above (older ones keep their own)."""


@dataclass(frozen=True)
class ExecutorConfig:
    """``--executor``, ``--jobs`` and ``--address``."""

    kind: str = "local"
    jobs: int = 1
    address: str | None = None

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise TactbenchError(f"--executor {self.kind!r}; choose one of {', '.join(EXECUTORS)}")
        if self.jobs < 1:
            raise TactbenchError(f"--jobs {self.jobs} is impossible; use 1 or more")
        if self.address is not None and self.kind != "ray":
            raise TactbenchError("--address is for --executor ray; drop it or add --executor ray")


@dataclass(frozen=True)
class TaskLost:
    """The value of a task whose worker died twice (killed, out of memory, a native crash)."""

    reason: str


def add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """``--executor`` and ``--address`` of ``tactbench generate`` and ``tactbench eval``."""
    parser.add_argument("--executor", choices=EXECUTORS, default="local",
                        help="local processes (default) or Ray tasks (pip install -e '.[ray]')")
    parser.add_argument("--address", default=None,
                        help="Ray cluster to join: auto or HOST:PORT (default: a local instance)")


def run_tasks(fn: Callable[[Any], Any], items: Sequence[Any], config: ExecutorConfig,
              on_result: Callable[[int, Any], None]) -> None:
    """Run ``fn`` on every item with ``config``'s executor (see the module docstring)."""
    if not items:
        return
    if config.kind == "ray":
        _run_ray(fn, items, config, on_result)
    elif config.jobs == 1 or len(items) == 1:
        for i, item in enumerate(items):
            on_result(i, fn(item))
    else:
        _run_processes(fn, items, config.jobs, on_result)


def pin_cpu_paths() -> dict[str, str]:
    """Set :data:`CPU_PATHS` in this process's environment (a value the user set is kept) when
    the CPU has AVX2; call it before torch is imported (worker processes inherit it). Returns
    what is in effect."""
    if not _has_avx2():
        return {}
    paths = dict(CPU_PATHS)
    if _numpy_version() < NUMPY_NAMES:
        del paths["NPY_DISABLE_CPU_FEATURES"]
    for var, value in paths.items():
        os.environ.setdefault(var, value)
    return {var: os.environ[var] for var in paths}


def _numpy_version() -> tuple[int, int]:
    """(major, minor) of the installed numpy, read without importing it (importing would fix
    its code paths before they are pinned)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return tuple(int(p) for p in version("numpy").split(".")[:2])  # type: ignore[return-value]
    except (PackageNotFoundError, ValueError):
        return (0, 0)


def _has_avx2() -> bool:
    try:
        with open("/proc/cpuinfo") as f:
            return any(line.startswith("flags") and " avx2" in line for line in f)
    except OSError:  # not Linux: leave the libraries' own choice
        return False


def limit_threads() -> None:
    """One thread for BLAS, OpenMP, OpenCV and torch in this (worker) process."""
    for var in THREAD_VARS:
        os.environ.setdefault(var, "1")
    if "cv2" in sys.modules:
        sys.modules["cv2"].setNumThreads(1)
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


@contextmanager
def single_threaded_env() -> Iterator[None]:
    """Set the thread variables to 1 while worker processes start (they inherit them)."""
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


def _run_processes(fn: Callable[[Any], Any], items: Sequence[Any], jobs: int,
                   on_result: Callable[[int, Any], None]) -> None:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool
    from multiprocessing import get_context

    with single_threaded_env():
        pool = ProcessPoolExecutor(max_workers=jobs, mp_context=get_context("spawn"),
                                   initializer=limit_threads)
        try:
            futures = {pool.submit(fn, item): i for i, item in enumerate(items)}
            pending = set(futures)
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    on_result(futures[fut], fut.result())
        except BrokenProcessPool:
            raise TactbenchError(
                "a worker process died (out of memory or a crash in a native library); finished "
                "objects are kept, rerun the same command to resume or use --jobs 1 to see which"
            ) from None
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


def _ray_task(fn: Callable[[Any], Any], item: Any) -> Any:
    limit_threads()
    return fn(item)


def _probe_head(address: str, timeout_s: float = 5.0) -> None:
    """One TCP connection to a Ray head's ``host:port`` before ``ray.init``, which retries a
    refused port for ever; TactbenchError when nothing answers."""
    import socket

    host, _, port = address.rpartition(":")
    host = host.removeprefix("ray://") or "127.0.0.1"
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except (OSError, ValueError) as exc:
        raise TactbenchError(f"no Ray head answers at {address} ({short_reason(exc)}); start "
                             "one with `ray start --head` and pass the address it prints, or "
                             "drop --address") from None


def _run_ray(fn: Callable[[Any], Any], items: Sequence[Any], config: ExecutorConfig,
             on_result: Callable[[int, Any], None]) -> None:
    try:
        import ray
    except ImportError:
        raise TactbenchError("--executor ray needs Ray: pip install -e '.[ray]'") from None
    if config.address not in (None, "auto") and not ray.is_initialized():
        _probe_head(config.address)
    started = not ray.is_initialized()
    if started:
        try:
            ray.init(address=config.address, num_cpus=None if config.address else config.jobs,
                     include_dashboard=False, log_to_driver=False, configure_logging=False,
                     runtime_env={"env_vars": {**{v: "1" for v in THREAD_VARS},
                                               **pin_cpu_paths()}})
        except (ConnectionError, ValueError, RuntimeError) as exc:
            raise TactbenchError(f"cannot start or join Ray at {config.address or 'local'} "
                                 f"({str(exc).splitlines()[0][:150]}); start a cluster with "
                                 "`ray start --head` or drop --address") from None
    try:
        _ray_loop(ray, fn, items, on_result)
    finally:
        if started:
            ray.shutdown()


def _ray_loop(ray: Any, fn: Callable[[Any], Any], items: Sequence[Any],
              on_result: Callable[[int, Any], None]) -> None:
    task = ray.remote(num_cpus=1, max_retries=1, retry_exceptions=False)(_ray_task)
    fn_ref = ray.put(fn)
    # One task in flight per cluster CPU: greedy list scheduling like the local pool, and the
    # driver holds at most that many objects' touches at a time.
    window = max(1, int(ray.cluster_resources().get("CPU", 1)))
    pending: dict[Any, int] = {}
    nxt = 0
    while nxt < len(items) or pending:
        while nxt < len(items) and len(pending) < window:
            pending[task.remote(fn_ref, items[nxt])] = nxt
            nxt += 1
        done, _ = ray.wait(list(pending), num_returns=1)
        index = pending.pop(done[0])
        try:
            value = ray.get(done[0])
        except ray.exceptions.RayTaskError as exc:
            if isinstance(exc.cause, TactbenchError):
                raise TactbenchError(str(exc.cause)) from None
            raise
        except (ray.exceptions.WorkerCrashedError, ray.exceptions.NodeDiedError,
                ray.exceptions.ObjectLostError) as exc:
            value = TaskLost(f"its Ray worker died twice ({type(exc).__name__})")
        on_result(index, value)
