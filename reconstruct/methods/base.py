"""The Method protocol, config/profile helpers and the progress callback type.

A method (docs/methods.md) is a class with

* ``name``: the registry name,
* ``config_cls``: a frozen dataclass of documented settings whose classmethod ``profiles()``
  returns the named configurations (at least ``"cpu-fast"`` and ``"paper"``),
* ``observe(touches, sensor, perception)``: builds its input from the touches alone,
* ``reconstruct(obs, prompt, seed, config, progress)``: returns a ``trimesh.Trimesh`` in the world
  frame (metres). Notes for the result file (e.g. a fallback taken) go in
  ``mesh.metadata["notes"]`` as a list of one-line strings.

It never receives the ground-truth mesh, its centre or its scale.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, ClassVar, Protocol, TypeVar, runtime_checkable

import trimesh

from reconstruct.observations import TactileObservations
from tactbench.dataset import TouchSet
from tactbench.errors import named

ProgressCallback = Callable[[float, str], None]
"""``progress(fraction in [0, 1], one-line message)``; may be called any number of times."""

C = TypeVar("C", bound="MethodConfig")
PROFILE_NAMES = ("cpu-fast", "paper")
"""The profiles every method has."""


def report(progress: ProgressCallback | None, fraction: float, message: str) -> None:
    """Call ``progress`` (if any) with ``fraction`` clipped to [0, 1]."""
    if progress is not None:
        progress(float(min(max(fraction, 0.0), 1.0)), message)


@dataclasses.dataclass(frozen=True)
class MethodConfig:
    """Base of method configs: frozen, documented defaults, named profiles."""

    @classmethod
    def profiles(cls: type[C]) -> dict[str, C]:
        """Named configurations; the default maps both profiles to the defaults."""
        return {name: cls() for name in PROFILE_NAMES}

    @classmethod
    def profile(cls: type[C], name: str) -> C:
        """The configuration called ``name`` (TactbenchError names the known ones)."""
        return named(cls.profiles(), name, f"{cls.__name__} profile")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@runtime_checkable
class Method(Protocol):
    """What ``tactbench eval`` calls (see the module docstring)."""

    name: str
    config_cls: type

    def observe(
        self, touches: TouchSet, sensor: dict[str, Any], perception: str = "oracle"
    ) -> TactileObservations: ...

    def reconstruct(
        self,
        obs: TactileObservations,
        prompt: str,
        seed: int,
        config: Any,
        progress: ProgressCallback | None = None,
    ) -> trimesh.Trimesh: ...


class BaseMethod:
    """Convenience base: the standard ``observe`` and a no-op-safe progress helper."""

    name: ClassVar[str] = ""
    config_cls: ClassVar[type[MethodConfig]] = MethodConfig

    def observe(
        self, touches: TouchSet, sensor: dict[str, Any], perception: str = "oracle"
    ) -> TactileObservations:
        return TactileObservations.from_touches(touches, sensor, perception)

    report = staticmethod(report)


def add_note(mesh: trimesh.Trimesh, note: str) -> trimesh.Trimesh:
    """Append a one-line note to ``mesh.metadata["notes"]`` (the harness records it)."""
    mesh.metadata.setdefault("notes", []).append(note)
    return mesh
