"""Reconstruction methods, found only through the ``tactbench.methods`` entry-point group.

A distribution registers a method with, in its pyproject.toml::

    [project.entry-points."tactbench.methods"]
    mymethod = "mypackage.module:MyMethod"

The object it names is a class (instantiated with no arguments) or an instance following the
Method protocol of docs/methods.md: ``name``, ``config_cls`` (a frozen dataclass with a
``profiles`` dict), ``observe(touches, sensor, perception)`` and
``reconstruct(obs, prompt, seed, config, progress)``. Optionally ``check(config)``: raise a
TactbenchError when the method cannot run at all with that config (e.g. a missing model);
``tactbench eval`` calls it once per method before any job (:func:`check_ready`).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from tactbench.errors import TactbenchError

GROUP = "tactbench.methods"
PERCEPTION_GROUP = "tactbench.perception"


def installed() -> dict[str, EntryPoint]:
    """Entry points of the installed methods, by name (sorted)."""
    eps = entry_points(group=GROUP)
    return {ep.name: ep for ep in sorted(eps, key=lambda e: e.name)}


def _perception_entry(entry: str) -> Any:
    eps = {e.name: e for e in entry_points(group=PERCEPTION_GROUP)}
    if entry not in eps:
        raise TactbenchError(f"no perception is installed (entry-point group {PERCEPTION_GROUP})"
                             "; `pip install -e .` registers the built-in ones")
    return eps[entry].load()


def perceive(name: str, touches: Any, sensor: dict[str, Any]) -> tuple[Any, Any, Any]:
    """Camera-view (depth, normal, mask) of a TouchSet by the installed perception ``name``."""
    return _perception_entry("perceive")(name, touches, sensor)


def perception_fingerprint(name: str, sensor: dict[str, Any]) -> str:
    """The installed perception's id of ``name`` (kind, weights digest, code version)."""
    return str(_perception_entry("fingerprint")(name, sensor))


def _fix() -> str:
    names = ", ".join(installed()) or "none"
    return f"installed methods: {names} (see `tactbench methods`)"


def load_method(name: str) -> Any:
    """Load the method registered as ``name``; TactbenchError when unknown or broken."""
    eps = installed()
    if name not in eps:
        raise TactbenchError(f"unknown method {name!r}; {_fix()}")
    try:
        obj = eps[name].load()
    except Exception as exc:  # a broken plugin must not take the harness down with a traceback
        raise TactbenchError(
            f"method {name!r} ({eps[name].value}) failed to load: {type(exc).__name__}: {exc}; "
            f"reinstall the package that provides it"
        ) from None
    method = obj() if isinstance(obj, type) else obj
    for attr in ("config_cls", "observe", "reconstruct"):
        if not hasattr(method, attr):
            raise TactbenchError(
                f"method {name!r} ({eps[name].value}) has no {attr!r}; it does not follow the "
                f"Method protocol of docs/methods.md"
            )
    return method


def profiles(method: Any) -> dict[str, Any]:
    """The named configurations (profile name -> config instance) of a loaded method."""
    found = getattr(method.config_cls, "profiles", None)
    found = found() if callable(found) else found
    return dict(found or {})


def resolve_config(name: str, method: Any, profile: str) -> Any:
    """The method's config for ``profile``; TactbenchError naming the known profiles."""
    known = profiles(method)
    if profile not in known:
        raise TactbenchError(
            f"method {name!r} has no profile {profile!r}; choose one of: "
            f"{', '.join(known) or 'none'}"
        )
    return known[profile]


def check_ready(name: str, method: Any, config: Any) -> None:
    """Call the method's optional ``check(config)``; its TactbenchError (one line naming the
    fix) stops the run before any job. Any other exception is reported as a broken method."""
    check = getattr(method, "check", None)
    if not callable(check):
        return
    try:
        check(config)
    except TactbenchError:
        raise
    except Exception as exc:  # a broken check must not take the harness down with a traceback
        raise TactbenchError(
            f"method {name!r} failed its readiness check: {type(exc).__name__}: {exc}; "
            "reinstall the package that provides it"
        ) from None


def split_ready(names: list[str], profile: str) -> tuple[list[str], list[str]]:
    """(names whose ``check`` passes for ``profile``, one-line reasons for the others), for
    ``--method all``: a method that cannot run (e.g. no prior installed) is skipped, not fatal.
    Methods without that profile are kept (``plan`` reports them)."""
    ready, skipped = [], []
    for name in names:
        try:
            method = load_method(name)
            known = profiles(method)
            if profile in known:
                check_ready(name, method, known[profile])
        except TactbenchError as exc:
            skipped.append(f"{name}: {exc}")
            continue
        ready.append(name)
    return ready, skipped


def config_dict(config: Any) -> dict[str, Any]:
    """A JSON-ready dict of a config dataclass (tuples become lists)."""
    if dataclasses.is_dataclass(config) and not isinstance(config, type):
        return dataclasses.asdict(config)
    raise TypeError(f"method config must be a dataclass instance, got {type(config).__name__}")


@dataclass(frozen=True)
class MethodInfo:
    """One line of ``tactbench methods``."""

    name: str
    target: str
    summary: str
    profiles: tuple[str, ...]
    error: str | None = None


def describe_all() -> list[MethodInfo]:
    """A MethodInfo per installed method; a method that fails to load says why."""
    out = []
    for name, ep in installed().items():
        try:
            m = load_method(name)
        except TactbenchError as exc:
            out.append(MethodInfo(name, ep.value, "", (), str(exc)))
            continue
        doc = (getattr(m, "summary", None) or type(m).__doc__ or "").strip()
        out.append(MethodInfo(name, ep.value, doc.splitlines()[0] if doc else "",
                              tuple(profiles(m))))
    return out


def applicable_overrides(config: Any, overrides: tuple[tuple[str, str], ...]
                         ) -> tuple[tuple[str, str], ...]:
    """The overrides whose top-level key is a field of ``config`` (so that ``--set guidance=sd``
    reaches ``touchanything`` and leaves ``hull`` alone)."""
    names = {f.name for f in dataclasses.fields(config)} if dataclasses.is_dataclass(config) \
        else set()
    return tuple((k, v) for k, v in overrides if k.split(".")[0] in names)


def apply_overrides(config: Any, overrides: tuple[tuple[str, str], ...]) -> Any:
    """``config`` with ``--set`` overrides applied; keys may be dotted (``stage1.steps``).

    Each value is read as JSON when it parses (numbers, true/false, null, lists), else kept as
    text, then checked against the field's type: an unknown key or a value of the wrong type is
    a TactbenchError naming the valid keys near it. Lists become tuples for tuple fields.
    """
    for key, text in overrides:
        try:
            value = json.loads(text)
        except ValueError:
            value = text
        config = _replace_path(config, key.split("."), value, text, key)
    return config


def setting_keys(config: Any, prefix: str = "") -> list[str]:
    """Every dotted key ``--set`` accepts for ``config`` (nested dataclasses expanded)."""
    out = []
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out += setting_keys(value, f"{prefix}{f.name}.")
        else:
            out.append(prefix + f.name)
    return out


def _replace_path(obj: Any, path: list[str], value: Any, text: str, key: str,
                  prefix: str = "") -> Any:
    import difflib

    names = {f.name: f for f in dataclasses.fields(obj)} if dataclasses.is_dataclass(obj) \
        else {}
    if path[0] not in names:
        keys = setting_keys(obj) if names else []
        near = difflib.get_close_matches(path[-1], [k.split(".")[-1] for k in keys], n=5)
        hint = [prefix + k for k in keys if k.split(".")[-1] in near] or \
            [prefix + k for k in keys[:12]]
        raise TactbenchError(
            f"--set {key}: {type(obj).__name__} has no setting {path[0]!r}; valid keys near it: "
            f"{', '.join(hint) or 'none'}"
        )
    current = getattr(obj, path[0])
    if len(path) > 1:
        value = _replace_path(current, path[1:], value, text, key, f"{prefix}{path[0]}.")
    elif dataclasses.is_dataclass(current):
        value = _preset(current, value, text, key)
    else:
        value = _coerce(value, text, _field_type(type(obj), path[0]), key)
    try:
        return dataclasses.replace(obj, **{path[0]: value})
    except TactbenchError:
        raise
    except (TypeError, ValueError) as exc:
        raise TactbenchError(f"--set {key}={text}: {exc}") from None


def _preset(group: Any, value: Any, text: str, key: str) -> Any:
    """The named preset ``text`` of a group of settings whose class has ``presets()``."""
    presets = getattr(type(group), "presets", None)
    found = presets() if callable(presets) else {}
    if isinstance(value, str) and value in found:
        return found[value]
    names = f"a preset ({', '.join(found)}) or " if found else ""
    raise TactbenchError(f"--set {key}={text}: {key!r} is a group of settings; set {names}one "
                         f"of {', '.join(f'{key}.{k}' for k in setting_keys(group)[:8])}")


def _field_type(cls: type, name: str) -> Any:
    import typing

    try:
        return typing.get_type_hints(cls)[name]
    except Exception:  # unresolvable annotation: accept the JSON value as it is
        return Any


def _coerce(value: Any, text: str, hint: Any, key: str) -> Any:
    """``value`` checked against (and converted to) the type ``hint``; TactbenchError if not."""
    import types
    import typing

    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if hint is Any:
        return value
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        for option in (a for a in args if a is not type(None)):
            try:
                return _coerce(value, text, option, key)
            except TactbenchError:
                pass
    elif hint is bool and isinstance(value, bool):
        return value
    elif hint is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    elif hint is float and isinstance(value, int | float) and not isinstance(value, bool):
        return float(value)
    elif hint is str:
        return text  # the text as given: --set prompt=123 is the prompt "123"
    elif origin is tuple and isinstance(value, list):
        items = args[:1] * len(value) if len(args) == 2 and args[1] is Ellipsis else args
        if len(items) == len(value):
            return tuple(_coerce(v, json.dumps(v) if not isinstance(v, str) else v, t, key)
                         for v, t in zip(value, items, strict=True))
    raise TactbenchError(f"--set {key}={text}: expected {_type_name(hint)}, got {text!r}")


def _type_name(hint: Any) -> str:
    import typing

    names = {bool: "true or false", int: "a whole number", float: "a number", str: "text"}
    if hint in names:
        return names[hint]
    args = [a for a in typing.get_args(hint) if a is not type(None)]
    if typing.get_origin(hint) is tuple:
        return f"a list like [{', '.join(_type_name(a) for a in args if a is not Ellipsis)}]"
    none = " or null" if type(None) in typing.get_args(hint) else ""
    return " or ".join(_type_name(a) for a in args) + none if args else str(hint)
