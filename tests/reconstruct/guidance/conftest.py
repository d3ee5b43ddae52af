"""The SD backend tests' tiny random components (reconstruct.guidance.tiny_sd; no download)."""

from __future__ import annotations

from collections.abc import Callable

import pytest

RESOLUTION = 16


@pytest.fixture(scope="session")
def make_tiny_sd() -> Callable[..., object]:
    """``make(seed=0, prediction_type="epsilon") -> SDComponents`` (fresh modules each call),
    16x16 images (8x8 latents)."""
    pytest.importorskip("diffusers")
    pytest.importorskip("transformers")
    from reconstruct.guidance.tiny_sd import tiny_sd_components

    def make(seed: int = 0, prediction_type: str = "epsilon"):
        return tiny_sd_components(RESOLUTION, seed, prediction_type)

    return make
