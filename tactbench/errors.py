"""User-facing errors: one line that names the problem and the fix."""


class TactbenchError(Exception):
    """An error caused by the user's input or settings.

    The CLI prints ``error: <message>`` and exits with status 2, without a traceback.
    Raise it with a message that says what is wrong *and* what to do about it.
    """


def short_reason(exc: BaseException, limit: int = 120, with_type: bool = False) -> str:
    """One line of ``exc`` for an error message, at most ``limit`` characters.

    An HDF5 error carries the operating system's message (``error message = '...'``, e.g.
    'No space left on device'); that is taken instead of HDF5's first line.
    """
    import re

    text = str(exc).strip()
    found = re.search(r"error message = '([^']+)'", text)
    line = found.group(1) if found else (text.splitlines() or [type(exc).__name__])[0]
    if with_type:
        line = f"{type(exc).__name__}: {line}"
    return line if len(line) <= limit else line[:limit - 3] + "..."
