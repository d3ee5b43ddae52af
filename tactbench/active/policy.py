"""Active-touch policies: a small protocol, found through the ``tactbench.policies`` entry
points (as methods are), and the loop that plays one episode.

A policy is a class (instantiated with no arguments, or ``truth=`` for a ceiling that reads the
ground truth) with:

- ``name``; ``needs_truth`` (True only for ceilings such as ``oracle``); ``batch``, how many
  touches it asks for between two looks at the results (default 1);
- ``reset(info, rng)``: a new episode; ``info`` is what ``ActiveTouchEnv.reset`` returned;
- ``choose(history, n) -> list[int]``: the next ``n`` (at most) candidate indices, given the
  steps so far (:class:`Step`: what ``step`` returned for each request); ``[]`` ends early.

A distribution registers one in its pyproject.toml::

    [project.entry-points."tactbench.policies"]
    mypolicy = "mypackage.module:MyPolicy"
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Protocol

import numpy as np

from tactbench.dataset import TouchSet
from tactbench.errors import TactbenchError, short_reason
from tactbench.seeding import object_seed

GROUP = "tactbench.policies"


@dataclass(frozen=True)
class Step:
    """One request and what the env returned: the candidate index, the observation and the
    rejection reason (None: a valid touch)."""

    candidate: int
    observation: dict[str, np.ndarray]
    rejected: str | None


class Policy(Protocol):
    name: str
    needs_truth: bool
    batch: int

    def reset(self, info: dict[str, Any], rng: np.random.Generator) -> None: ...

    def choose(self, history: Sequence[Step], n: int) -> list[int]: ...


def installed_policies() -> dict[str, EntryPoint]:
    """Entry points of the installed policies, by name (sorted)."""
    return {ep.name: ep for ep in sorted(entry_points(group=GROUP), key=lambda e: e.name)}


def policy_class(name: str) -> type:
    """The class registered as policy ``name``; one clear line when it is unknown or broken."""
    eps = installed_policies()
    if name not in eps:
        raise TactbenchError(f"unknown policy {name!r}; installed: {', '.join(eps) or 'none'} "
                             "(entry-point group tactbench.policies)")
    try:
        return eps[name].load()
    except Exception as exc:  # a broken plugin is the user's environment problem
        raise TactbenchError(f"policy {name} cannot be loaded: {short_reason(exc)}") from None


def load_policy(name: str, truth: Any = None) -> Policy:
    """A fresh instance of policy ``name``; ``truth`` (the world-frame mesh) goes only to a
    policy that declares ``needs_truth`` (a ceiling)."""
    cls = policy_class(name)
    if getattr(cls, "needs_truth", False):
        if truth is None:
            raise TactbenchError(f"policy {name} is a ceiling that reads the ground truth; the "
                                 "harness must pass it (tactbench eval does)")
        return cls(truth=truth)
    return cls()


def untried(history: Sequence[Step], n_candidates: int) -> np.ndarray:
    """(N,) bool: candidates not requested yet in this episode."""
    free = np.ones(n_candidates, dtype=bool)
    free[[s.candidate for s in history if s.candidate >= 0]] = False
    return free


@dataclass(frozen=True)
class Episode:
    """What one episode produced: the valid touches (dataset form), each touch's candidate,
    every request in order, the rejections by reason, and the seconds spent choosing (the
    policy) and simulating (the env)."""

    object_id: str
    touches: TouchSet
    candidates: tuple[int, ...]
    requests: tuple[int, ...]
    rejected: dict[str, int]
    policy_s: float
    simulate_s: float

    def summary(self) -> dict[str, Any]:
        """JSON-ready facts of the episode (no arrays)."""
        return {"object_id": self.object_id, "touches": len(self.touches),
                "candidates": list(self.candidates), "requests": len(self.requests),
                "rejected": dict(self.rejected), "policy_s": round(self.policy_s, 4),
                "simulate_s": round(self.simulate_s, 4)}


def run_episode(env: Any, policy: Policy, object_id: str, seed: int = 0) -> Episode:
    """Play one episode of ``env`` on ``object_id`` with ``policy`` (its generator seeded
    from ``seed`` and the object id). The policy sees only what reset and step return."""
    t0 = time.perf_counter()
    _, info = env.reset(seed=seed, options={"object": object_id})
    simulate = time.perf_counter() - t0
    t1 = time.perf_counter()
    policy.reset(info, np.random.default_rng(object_seed(seed, object_id)))
    choosing = time.perf_counter() - t1
    history: list[Step] = []
    touches, done = info["touches"], False
    rejected: dict[str, int] = {}
    while not done:
        t1 = time.perf_counter()
        picks = [int(c) for c in policy.choose(history, max(1, int(policy.batch)))]
        choosing += time.perf_counter() - t1
        if not picks:
            break
        for c in picks:
            t1 = time.perf_counter()
            obs, _, terminated, truncated, step_info = env.step(c)
            simulate += time.perf_counter() - t1
            history.append(Step(c, obs, step_info["rejected"]))
            touches = step_info["touches"]
            if step_info["rejected"]:
                rejected[step_info["rejected"]] = rejected.get(step_info["rejected"], 0) + 1
            if terminated or truncated:
                done = True
                break
    valid = tuple(s.candidate for s in history if s.rejected is None)
    requests = tuple(s.candidate for s in history)
    return Episode(str(info["object_id"]), TouchSet(**touches), valid, requests, rejected,
                   choosing, simulate)
