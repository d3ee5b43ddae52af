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
