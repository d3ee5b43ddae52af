"""How long an evaluation has left, from the runtimes of the jobs finished so far."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any


def seconds_left(finished: Iterable[tuple[str, float]], waiting: Iterable[str],
                 workers: int) -> float | None:
    """Estimated wall seconds until the waiting jobs are done; None before any has finished.

    Args:
        finished: (method, seconds) of each job done so far.
        waiting: the method of each job not finished yet (running ones included).
        workers: jobs run at once.

    A waiting job costs the mean of its method's finished jobs, or of all finished jobs while
    its method has none; the sum is shared by ``min(workers, waiting jobs)`` workers.
    """
    by_method: dict[str, list[float]] = {}
    for method, seconds in finished:
        by_method.setdefault(method, []).append(float(seconds))
    if not by_method:
        return None
    every = [s for times in by_method.values() for s in times]
    overall = sum(every) / len(every)
    cost = [sum(by_method[m]) / len(by_method[m]) if m in by_method else overall
            for m in waiting]
    return sum(cost) / max(1, min(int(workers), len(cost)))


def format_duration(seconds: float) -> str:
    """'40 s', '3 min', '1 h 05 min' (rounded to what a person reads)."""
    if seconds < 60:
        return f"{max(0, round(seconds))} s"
    minutes = round(seconds / 60)
    if minutes < 60:
        return f"{minutes} min"
    return f"{minutes // 60} h {minutes % 60:02d} min"


def interleaved(jobs: list, method: Callable[[Any], str]) -> list:
    """``jobs`` reordered by round: the first job of every method, then the second of every
    method, ... (the given order within a round), so that after one round each method's cost
    is known to :func:`seconds_left`."""
    rounds: dict[str, int] = {}
    keyed = []
    for i, job in enumerate(jobs):
        m = method(job)
        keyed.append((rounds.get(m, 0), i, job))
        rounds[m] = rounds.get(m, 0) + 1
    return [job for _, _, job in sorted(keyed, key=lambda k: k[:2])]
