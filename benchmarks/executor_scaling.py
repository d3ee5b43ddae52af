"""Executors compared: overhead per task, and the wall time of the ``ci`` set with each.

    python benchmarks/executor_scaling.py [--jobs 2] [--methods hull,poisson,tactile-only]
        [--data ci.h5] [--address auto]

Runs, in this order and on the same machine: 200 empty tasks with ``--executor local`` and
``--executor ray`` (overhead per task = wall / 200), then ``tactbench eval`` of the ``ci`` set
(generated first unless ``--data`` is given) with each executor, and prints the wall times and
their ratio (the target: Ray within 10 % of local processes with the same number of CPUs).
"""

from __future__ import annotations

from tactbench.executor import pin_cpu_paths

pin_cpu_paths()  # before numpy and torch are imported, as the CLI does

import argparse
import tempfile
import time
from pathlib import Path

from tactbench.cli import main as tactbench
from tactbench.executor import ExecutorConfig, run_tasks


def _noop(x: int) -> int:
    return x


def _overhead(config: ExecutorConfig, n: int = 200) -> float:
    start = time.perf_counter()
    run_tasks(_noop, list(range(n)), config, lambda i, v: None)
    return (time.perf_counter() - start) / n * 1e3


def _eval_wall(data: Path, out: Path, methods: str, jobs: int, executor: str,
               address: str | None) -> float:
    argv = ["eval", "--data", str(data), "--method", methods, "--touches", "20", "--profile",
            "cpu-fast", "--jobs", str(jobs), "--out", str(out), "--quiet", "--no-figure",
            "--executor", executor] + (["--address", address] if address else [])
    start = time.perf_counter()
    if tactbench(argv) != 0:
        raise SystemExit(f"eval with --executor {executor} failed")
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--methods", default="hull,poisson,tactile-only")
    parser.add_argument("--data", type=Path, default=None)
    parser.add_argument("--address", default=None, help="Ray cluster to join (default: local)")
    args = parser.parse_args()
    ray_config = ExecutorConfig("ray", args.jobs, args.address)
    print(f"overhead per task, ms: local --jobs {args.jobs} "
          f"{_overhead(ExecutorConfig('local', args.jobs)):.2f}, ray {_overhead(ray_config):.2f}"
          " (ray includes starting its instance)")
    with tempfile.TemporaryDirectory() as tmp:
        data = args.data or Path(tmp) / "ci.h5"
        if args.data is None:
            tactbench(["generate", "--shapes", "ci", "--touches", "40", "--jobs", str(args.jobs),
                       "--quiet", "--out", str(data)])
        walls = {kind: _eval_wall(data, Path(tmp) / kind, args.methods, args.jobs, kind,
                                  args.address if kind == "ray" else None)
                 for kind in ("local", "ray")}
    print(f"ci set, {args.methods}, --jobs {args.jobs}: local {walls['local']:.1f} s, "
          f"ray {walls['ray']:.1f} s, ray / local = {walls['ray'] / walls['local']:.3f}")


if __name__ == "__main__":
    main()
