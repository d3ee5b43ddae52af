"""The env's ground truth, sealed: readable only inside the simulator's own calls.

A policy sees what ``reset`` and ``step`` return. The object's mesh, its ray-casting scene and
its candidates' surface points live in a :class:`Sealed` holder; reading any of them outside
``with holder.unsealed():`` (which only the env's ``reset`` and ``step`` enter) raises
:class:`GroundTruthAccess`, so a policy that peeks fails loudly instead of scoring well.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


class GroundTruthAccess(RuntimeError):
    """Something outside the simulator read the env's ground truth."""


class Sealed:
    """Named values that can be read only while :meth:`unsealed` is active."""

    def __init__(self, **values: Any) -> None:
        object.__setattr__(self, "_sealed_values", dict(values))
        object.__setattr__(self, "_sealed_depth", 0)

    @contextmanager
    def unsealed(self) -> Iterator[Sealed]:
        """Open the holder for the simulator's own calls."""
        object.__setattr__(self, "_sealed_depth", self._sealed_depth + 1)
        try:
            yield self
        finally:
            object.__setattr__(self, "_sealed_depth", self._sealed_depth - 1)

    def __getattr__(self, name: str) -> Any:
        values = object.__getattribute__(self, "_sealed_values")
        if name not in values:
            raise AttributeError(name)
        if object.__getattribute__(self, "_sealed_depth") <= 0:
            raise GroundTruthAccess(
                f"the env's ground truth ({name}) was read outside the simulator; a policy may "
                "use only what reset() and step() return")
        return values[name]

    def __setattr__(self, name: str, value: Any) -> None:
        if self._sealed_depth <= 0:
            raise GroundTruthAccess(f"the env's ground truth ({name}) was written outside the "
                                    "simulator")
        self._sealed_values[name] = value
