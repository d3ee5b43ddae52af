"""`tactbench prior render | train` take their defaults from the configs, not from argparse."""

from reconstruct.cli import given
from reconstruct.guidance.prior.data import PriorDataConfig
from reconstruct.guidance.prior.train import PriorTrainConfig
from tactbench.cli import build_parser


def test_unset_options_keep_the_config_defaults() -> None:
    args = build_parser().parse_args(["prior", "train"])
    assert given(args, "steps", "batch", "lr", "threads", "seed") == {}
    args = build_parser().parse_args(["prior", "render"])
    assert PriorDataConfig(**given(args, "shapes", "views", "resolution", "seed")) \
        == PriorDataConfig()


def test_given_options_replace_the_config_defaults() -> None:
    args = build_parser().parse_args(["prior", "train", "--steps", "7", "--lr", "0.001"])
    cfg = PriorTrainConfig(**given(args, "steps", "batch", "lr", "threads", "seed"))
    assert (cfg.steps, cfg.lr, cfg.batch) == (7, 0.001, PriorTrainConfig().batch)


def test_prior_train_takes_the_image_side_and_channels_from_the_data(tmp_path) -> None:
    """A 16-px, 4-channel training set gives a prior that says so (guidance resizes renders to
    the prior's side: a wrong one would silently blur them)."""
    import numpy as np

    from reconstruct.guidance.prior import load_prior
    from tactbench.cli import main

    rng = np.random.default_rng(0)
    np.savez(tmp_path / "d.npz", images=rng.integers(0, 255, (1, 5, 1, 16, 16, 4), np.uint8),
             captions=np.array([["a mug"] * 5]), categories=np.array(["mug"]))
    assert main(["prior", "train", "--data", str(tmp_path / "d.npz"), "--out",
                 str(tmp_path / "p.pt"), "--steps", "1", "--batch", "2", "--quiet"]) == 0
    config = load_prior(tmp_path / "p.pt").config
    assert (config.resolution, config.unet.image_channels) == (16, 4)
