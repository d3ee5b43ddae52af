"""A tiny untrained prior for the tests of this folder (16 px, 100 timesteps)."""

from __future__ import annotations

import torch

from reconstruct.guidance.prior import PriorConfig, PriorModel, UNetConfig, Vocabulary

TINY = PriorConfig(resolution=16, unet=UNetConfig(channels=(8, 16), groups=4), text_dim=16,
                   text_layers=1, timesteps=100)
VOCAB = Vocabulary.from_captions(["a mug", "a tall bottle with a cap", "an airplane"])


def tiny_model(seed: int = 0, vocab: Vocabulary = VOCAB) -> PriorModel:
    torch.manual_seed(seed)
    return PriorModel(TINY, vocab)
