"""Configs of the TouchSDF-style baseline: SDF sampling, auto-decoder training, test-time fit.

All lengths are in the normalised frame of the training shapes (bounding-box centre 0,
bounding-box diagonal 1) unless a field says metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from reconstruct.methods.base import MethodConfig

CODE_VERSION = "touchsdf-1"
"""Bumped whenever sampling, the network or training change in a way that alters the weights."""
ALL_MODEL = "all"
"""Name of the decoder trained on all twelve training categories together (``all.npz``)."""


@dataclass(frozen=True)
class SampleConfig:
    """SDF training samples of one shape (DeepSDF style, exact signed distances).

    n_samples: samples per shape.
    sigma_small, sigma_large: std of the isotropic Gaussian jitter of surface points (normalised
        units); half of the near-surface samples use each.
    uniform_fraction: fraction of samples drawn uniformly in the cube [-extent, extent]^3.
    extent: half side of the sampling cube (every normalised shape lies inside [-0.5, 0.5]^3).
    """

    n_samples: int = 20_000
    sigma_small: float = 0.005
    sigma_large: float = 0.025
    uniform_fraction: float = 0.1
    extent: float = 0.55

    def key(self) -> str:
        """Short stable text that names these settings in cache file names."""
        return (f"n{self.n_samples}_s{self.sigma_small:g}_{self.sigma_large:g}"
                f"_u{self.uniform_fraction:g}_e{self.extent:g}")


@dataclass(frozen=True)
class DecoderConfig:
    """DeepSDF decoder, scaled for 2 CPU cores.

    latent_dim: size of the shape code.
    hidden: width of every hidden layer.
    n_layers: fully connected layers including the output layer.
    skip_layer: index of the layer whose input is re-concatenated with [code, xyz].
    """

    latent_dim: int = 64
    hidden: int = 128
    n_layers: int = 8
    skip_layer: int = 4


@dataclass(frozen=True)
class TrainConfig:
    """Auto-decoder training of one category (DeepSDF recipe, CPU-sized).

    n_shapes: training shapes, the first ``n_shapes`` of ``tactbench.shapes.train_seeds()``.
    steps: optimiser steps (each sees ``shapes_per_batch`` x ``points_per_shape`` samples).
    shapes_per_batch, points_per_shape: batch layout.
    clamp: DeepSDF clamp delta of the L1 loss (normalised units).
    code_reg: weight of the code regulariser mean ||z||^2 (DeepSDF 1e-4), ramped in over the
        first ``code_reg_ramp`` of the steps.
    lr_decoder, lr_codes: Adam learning rates (halved at 50 %, 75 % and 90 % of the steps).
    code_init_std: std of the initial codes.
    max_minutes: stop early (and record it) after this many minutes of wall time (0 = no limit).
    threads: torch threads used while training (restored afterwards).
    sample: per-shape SDF samples; decoder: network.
    """

    n_shapes: int = 100
    steps: int = 3000
    shapes_per_batch: int = 16
    points_per_shape: int = 512
    clamp: float = 0.05
    code_reg: float = 1e-4
    code_reg_ramp: float = 0.1
    lr_decoder: float = 1e-3
    lr_codes: float = 5e-3
    code_init_std: float = 0.01
    max_minutes: float = 0.0
    threads: int = 1
    sample: SampleConfig = SampleConfig()
    decoder: DecoderConfig = DecoderConfig()

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TrainConfig:
        d = dict(d)
        sample = SampleConfig(**d.pop("sample", {}))
        decoder = DecoderConfig(**d.pop("decoder", {}))
        return cls(sample=sample, decoder=decoder, **d)


@dataclass(frozen=True)
class TouchSDFConfig(MethodConfig):
    """Test-time settings of ``touchsdf``: latent (and similarity) optimisation, then meshing.

    iterations: Adam steps of the latent fit.
    points_per_step: contact points drawn (seeded) per step from a pool of ``pool_points``.
    pool_points: contact points kept from the observations (uniform seeded subsample).
    offsets: signed offsets along the measured normals, in normalised units, whose points must
        take that SDF value (positive outside); the contact points themselves take 0.
    lr_code: Adam learning rate of the code.
    lr_pose: Adam learning rate of log-scale and of the translation (in units of the scale).
    fit_pose: also optimise the isotropic scale and translation (rotation stays identity).
    pose_warmup: steps at the start during which only the code moves.
    code_reg: weight of mean ||z||^2 (keeps the code near the training codes).
    scale_margin: initial scale = ``scale_margin`` x the contact points' bbox diagonal.
    clamp: clamp of the L1 residuals (normalised units), as in training.
    resolution: marching-cubes grid points per side over [-0.55, 0.55]^3 (normalised).
    min_component: connected pieces with fewer faces than this fraction of the largest piece's
        are dropped (decoder floaters; a mug's handle, ~10 %, must survive).
    weights: ``"category"`` picks the decoder of the category named in the prompt ("a mug"),
        or the ``all`` decoder when the prompt names none (or several); a category name or
        ``"all"`` forces that decoder.
    threads: torch threads during the fit (restored afterwards) so --jobs N == --jobs 1.
    fallback: "hull" (convex hull, noted) or "fail" when the decoded surface is empty.
    """

    iterations: int = 300
    points_per_step: int = 1024
    pool_points: int = 8192
    offsets: tuple[float, ...] = (-0.01, 0.01, 0.03)
    lr_code: float = 1e-2
    lr_pose: float = 2e-3
    fit_pose: bool = True
    pose_warmup: int = 50
    code_reg: float = 1e-4
    scale_margin: float = 1.0
    clamp: float = 0.05
    resolution: int = 96
    min_component: float = 0.05
    weights: str = "category"
    threads: int = 1
    fallback: str = "hull"

    @classmethod
    def profiles(cls) -> dict[str, TouchSDFConfig]:
        return {
            "cpu-fast": cls(),
            "paper": cls(iterations=2000, points_per_step=4096, pool_points=30_000,
                         resolution=192),
        }
