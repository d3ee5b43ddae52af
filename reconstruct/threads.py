"""The torch-thread count of a reconstruction: the one place ``TACTBENCH_TORCH_THREADS`` is read."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager

import torch

TORCH_THREADS_ENV = "TACTBENCH_TORCH_THREADS"


@contextmanager
def torch_threads(n: int) -> Iterator[int]:
    """Run the block with ``$TACTBENCH_TORCH_THREADS`` (if set to a count) or ``n`` torch
    threads; restores the previous count afterwards. Yields the count used. Methods fix it
    (default 1) so that ``--jobs N`` reproduces ``--jobs 1``."""
    env = os.environ.get(TORCH_THREADS_ENV, "").strip()
    count = int(env) if env.isdigit() and int(env) > 0 else max(1, int(n))
    old = torch.get_num_threads()
    torch.set_num_threads(count)
    try:
        yield count
    finally:
        torch.set_num_threads(old)
