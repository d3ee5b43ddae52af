"""Word-level text encoder of the embedded prior, trained together with the UNet.

Prompts are lower-cased and split into words (letters only); each word maps to its id in a
vocabulary built from the training captions, words outside it to ``<unk>``. The encoder embeds
the ids (plus positions), runs a small Transformer and mean-pools the tokens into one vector.
The empty prompt (no words) gives a learned null vector: the unconditional input of
classifier-free guidance.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass

import torch
from torch import Tensor, nn

PAD, UNK = "<pad>", "<unk>"
MAX_WORDS = 24


def words(prompt: str) -> list[str]:
    """Lower-case words of ``prompt`` (runs of letters; digits and punctuation dropped)."""
    return re.findall(r"[a-z]+", prompt.lower())


@dataclass(frozen=True)
class Vocabulary:
    """Word list; id 0 is padding, id 1 the unknown word."""

    tokens: tuple[str, ...]

    @classmethod
    def from_captions(cls, captions: Iterable[str]) -> Vocabulary:
        """Every word of ``captions``, sorted, after ``<pad>`` and ``<unk>``."""
        found = sorted({w for c in captions for w in words(c)})
        return cls((PAD, UNK, *found))

    def __len__(self) -> int:
        return len(self.tokens)

    def encode(self, prompts: list[str], max_words: int = MAX_WORDS) -> Tensor:
        """(B, max_words) long ids, 0-padded (extra words are cut)."""
        index = {w: i for i, w in enumerate(self.tokens)}
        out = torch.zeros(len(prompts), max_words, dtype=torch.long)
        for row, prompt in enumerate(prompts):
            ids = [index.get(w, 1) for w in words(prompt)][:max_words]
            out[row, : len(ids)] = torch.tensor(ids, dtype=torch.long)
        return out

    def unknown(self, prompt: str) -> list[str]:
        """Words of ``prompt`` that the vocabulary does not know."""
        known = set(self.tokens)
        return [w for w in words(prompt) if w not in known]


class TextEncoder(nn.Module):
    """ids (B, L) -> (B, dim) prompt vectors; all-padding rows give the learned null vector."""

    def __init__(self, vocab_size: int, dim: int = 128, layers: int = 2, heads: int = 4,
                 max_words: int = MAX_WORDS) -> None:
        super().__init__()
        self.embed = nn.Embedding(vocab_size, dim, padding_idx=0)
        self.position = nn.Parameter(torch.zeros(max_words, dim))
        block = nn.TransformerEncoderLayer(dim, heads, 2 * dim, dropout=0.0, batch_first=True,
                                           norm_first=True)
        self.encoder = nn.TransformerEncoder(block, layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(dim)
        self.null = nn.Parameter(torch.zeros(dim))
        nn.init.normal_(self.position, std=0.02)
        nn.init.normal_(self.null, std=0.02)

    def forward(self, ids: Tensor) -> Tensor:
        mask = ids != 0  # (B, L) True on words
        empty = ~mask.any(dim=1)
        x = self.embed(ids) + self.position[: ids.shape[1]]
        # rows without words attend to position 0 only (their output is replaced anyway)
        pad = ~mask
        pad[empty, 0] = False
        x = self.encoder(x, src_key_padding_mask=pad)
        m = (~pad).float()[..., None]
        pooled = self.norm((x * m).sum(1) / m.sum(1))
        return torch.where(empty[:, None], self.null.expand_as(pooled), pooled)
