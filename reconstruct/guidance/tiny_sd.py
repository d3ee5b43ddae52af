"""Tiny randomly initialised Stable Diffusion components: no download, no trained weights.

For the SD backend's tests and speed benchmarks only (their outputs mean nothing): a UNet and a
VAE with two blocks of 8/16 channels (the VAE downsamples by 2, so ``resolution`` 16 gives 8x8
latents), a 2-layer CLIP text encoder of width 32 and a CLIP BPE tokenizer over a 54-token
character vocabulary (a-z, a-z + "</w>", start/end tokens) with no merges.
"""

from __future__ import annotations

import string

import torch

from reconstruct.guidance.stable_diffusion import SDComponents, require_diffusers

MAX_TOKENS = 16


def char_vocab() -> dict[str, int]:
    """The tokenizer's vocabulary: a-z, a-z + "</w>", then the start and end tokens."""
    tokens = [c + s for s in ("", "</w>") for c in string.ascii_lowercase]
    return {k: i for i, k in enumerate([*tokens, "<|startoftext|>", "<|endoftext|>"])}


def tiny_sd_components(resolution: int = 16, seed: int = 0,
                       prediction_type: str = "epsilon") -> SDComponents:
    """Fresh random components for ``resolution`` x ``resolution`` images (seeded)."""
    require_diffusers()
    from diffusers import AutoencoderKL, DDPMScheduler, UNet2DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

    vocab = char_vocab()
    torch.manual_seed(seed)
    unet = UNet2DConditionModel(
        sample_size=resolution // 2, in_channels=4, out_channels=4, block_out_channels=(8, 16),
        layers_per_block=1, down_block_types=("DownBlock2D", "CrossAttnDownBlock2D"),
        up_block_types=("CrossAttnUpBlock2D", "UpBlock2D"), cross_attention_dim=32,
        norm_num_groups=4, attention_head_dim=4)
    vae = AutoencoderKL(
        in_channels=3, out_channels=3, down_block_types=("DownEncoderBlock2D",) * 2,
        up_block_types=("UpDecoderBlock2D",) * 2, block_out_channels=(8, 16), latent_channels=4,
        norm_num_groups=4, sample_size=resolution, layers_per_block=1)
    text = CLIPTextModel(CLIPTextConfig(
        vocab_size=len(vocab), hidden_size=32, intermediate_size=37, num_hidden_layers=2,
        num_attention_heads=4, max_position_embeddings=MAX_TOKENS,
        bos_token_id=vocab["<|startoftext|>"], eos_token_id=vocab["<|endoftext|>"],
        pad_token_id=vocab["<|endoftext|>"]))
    tokenizer = CLIPTokenizer(vocab=dict(vocab), merges=[], model_max_length=MAX_TOKENS)
    scheduler = DDPMScheduler(num_train_timesteps=1000, beta_start=0.00085, beta_end=0.012,
                              beta_schedule="scaled_linear", prediction_type=prediction_type)
    return SDComponents(unet, vae, text, tokenizer, scheduler)
