"""Writing files so that a reader never sees half of one (weights, caches, checkpoints)."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def written_atomically(path: str | os.PathLike, suffix: str = "") -> Iterator[Path]:
    """A temporary path beside ``path`` to write to, renamed onto ``path`` when the block ends
    without error and removed when it raises; the parent folder is made first.

    suffix: the temporary name's ending, for writers that append their own (".npz" for
    ``np.savez``). Hidden and per process, so parallel writers of different files never meet.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.partial{suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
