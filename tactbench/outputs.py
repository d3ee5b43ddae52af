"""Output files: checks made before any work, and writes that never leave half a file."""

from __future__ import annotations

import os
import re
import tempfile
from pathlib import Path

from tactbench.errors import TactbenchError, short_reason

_TMP = re.compile(r"^\..+\.(\d+)\.tmp$")  # atomic_write's temporary: .<name>.<pid>.tmp


def atomic_write(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` via a temporary file in the same folder and ``os.replace``."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise TactbenchError(f"cannot write {path} ({short_reason(exc)}); free disk space or "
                             "choose a writable folder, then rerun: finished results are kept"
                             ) from None


def writable_folder(folder: Path, flag: str) -> Path:
    """``folder`` created if needed and proven writable; TactbenchError naming ``flag`` if not."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".write-test-"):
            pass
    except OSError as exc:
        raise TactbenchError(f"cannot write to {folder} ({short_reason(exc)}); pass a "
                             f"writable folder with {flag}") from None
    return folder


def image_path(path: Path, flag: str) -> Path:
    """A figure path whose format matplotlib writes, in a writable folder."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    path = Path(path)
    formats = FigureCanvasAgg(Figure()).get_supported_filetypes()
    if path.suffix.lower().lstrip(".") not in formats:
        raise TactbenchError(f"{flag} {path}: cannot write a {path.suffix or 'suffix-less'} "
                             f"image; end the name in one of .{', .'.join(sorted(formats))}")
    writable_folder(path.parent, flag)
    return path


def remove_stale_temporaries(folder: Path) -> int:
    """Delete temporaries left in ``folder`` (recursively) by killed processes; returns count.

    Only files named like ``atomic_write``'s temporaries whose process no longer runs.
    """
    removed = 0
    for path in Path(folder).rglob(".*.tmp"):
        match = _TMP.match(path.name)
        if match and not _alive(int(match.group(1))):
            path.unlink(missing_ok=True)
            removed += 1
    return removed


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
