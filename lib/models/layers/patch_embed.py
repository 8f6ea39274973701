"""Image to patch tokens, as OSTrack's ``lib/models/layers/patch_embed.py`` (parameter names ``proj.*``)."""
from __future__ import annotations

import torch
from torch import nn


class PatchEmbed(nn.Module):
    """Split an image into non-overlapping ``patch_size`` patches and project each to ``embed_dim``.

    ``img_size`` only sets ``grid_size`` / ``num_patches`` (the pretrained position grid); ``forward`` accepts any
    image whose sides are multiples of ``patch_size``.
    """

    def __init__(self, img_size: int = 224, patch_size: int = 16, in_chans: int = 3, embed_dim: int = 768) -> None:
        super().__init__()
        self.img_size = (img_size, img_size)
        self.patch_size = (patch_size, patch_size)
        self.grid_size = (img_size // patch_size, img_size // patch_size)
        self.num_patches = self.grid_size[0] * self.grid_size[1]
        self.proj = nn.Conv2d(in_chans, embed_dim, kernel_size=patch_size, stride=patch_size)
        self.norm = nn.Identity()

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        """(B, 3, H, W) -> (B, (H/p)*(W/p), C) tokens in row-major patch order."""
        return self.norm(self.proj(image).flatten(2).transpose(1, 2))
