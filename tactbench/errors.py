"""User-facing errors: one line that names the problem and the fix."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TypeVar

T = TypeVar("T")


class TactbenchError(Exception):
    """An error caused by the user's input or settings.

    The CLI prints ``error: <message>`` and exits with status 2, without a traceback.
    Raise it with a message that says what is wrong *and* what to do about it.
    """


def short_reason(exc: BaseException, limit: int = 120, with_type: bool = False) -> str:
    """One line of ``exc`` for an error message, at most ``limit`` characters.

    The operating system's own message is taken where there is one: an OSError's
    ``strerror`` (e.g. 'No space left on device', without errno and file name), or the
    ``error message = '...'`` inside an HDF5 error; else the first line of the message.
    """
    import re

    text = str(exc).strip()
    found = re.search(r"error message = '([^']+)'", text)
    if isinstance(exc, OSError) and exc.strerror:
        line = exc.strerror
    elif found:
        line = found.group(1)
    else:
        line = (text.splitlines() or [type(exc).__name__])[0]
    if with_type:
        line = f"{type(exc).__name__}: {line}"
    return line if len(line) <= limit else line[:limit - 3] + "..."


def named(found: Mapping[str, T], name: str, what: str) -> T:
    """``found[name]``, or a TactbenchError naming the known ``what`` (e.g. "stage-1 profile")."""
    if name not in found:
        raise TactbenchError(f"unknown {what} {name!r}; use one of: {', '.join(found) or 'none'}")
    return found[name]
