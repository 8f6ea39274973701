"""One-stream backbone logic shared by ViT variants: template/search position embeddings and the joint forward.

As OSTrack's ``BaseBackbone``: the pretrained ``pos_embed`` (1, 1 + G*G, C), a class-token slot followed by a
G x G patch grid, is kept, and the template and search grids get their own position embeddings ``pos_embed_z``
(1, Nz, C) and ``pos_embed_x`` (1, Nx, C), bicubic interpolations of that grid (``finetune_track``). The template
tokens come first in the joint sequence (``CAT_MODE`` ``direct``).
"""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from lib.models.layers.patch_embed import PatchEmbed


def interpolate_pos_grid(patch_pos: torch.Tensor, new_grid: tuple[int, int]) -> torch.Tensor:
    """Bicubically resample square-grid position embeddings.

    Args:
        patch_pos: (1, G*G, C) embeddings of a G x G grid in row-major order (no class token).
        new_grid: (rows, cols) of the target grid.

    Returns:
        (1, rows*cols, C), row-major.
    """
    side = math.isqrt(patch_pos.shape[1])
    if side * side != patch_pos.shape[1]:
        raise ValueError(f"position grid of {patch_pos.shape[1]} tokens is not square")
    grid = patch_pos.transpose(1, 2).reshape(1, patch_pos.shape[2], side, side)
    resized = F.interpolate(grid, size=new_grid, mode="bicubic", align_corners=False)
    return resized.flatten(2).transpose(1, 2)


class BaseBackbone(nn.Module):
    """Holds ``patch_embed``, ``cls_token``, ``pos_embed``, ``pos_drop``, ``blocks`` and ``norm`` (set by subclasses).

    ``patch_start_index`` is the number of non-grid tokens at the start of ``pos_embed`` (1: the class token).
    """

    patch_embed: PatchEmbed
    pos_embed: nn.Parameter
    blocks: nn.Sequential
    norm: nn.Module
    pos_drop: nn.Module

    def __init__(self) -> None:
        super().__init__()
        self.patch_start_index = 1
        self.template_grid = (0, 0)
        self.search_grid = (0, 0)

    def finetune_track(self, template_size: int, search_size: int) -> None:
        """Create ``pos_embed_z`` / ``pos_embed_x`` for square template and search images of these sizes (pixels)."""
        patch = self.patch_embed.patch_size[0]
        self.template_grid = (template_size // patch, template_size // patch)
        self.search_grid = (search_size // patch, search_size // patch)
        pos_z, pos_x = self.track_pos_embeds(self.pos_embed.detach())
        self.pos_embed_z = nn.Parameter(pos_z)
        self.pos_embed_x = nn.Parameter(pos_x)

    def track_pos_embeds(self, pos_embed: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(1, start + G*G, C) pretrained embeddings -> ((1, Nz, C), (1, Nx, C)) for the template / search grids."""
        patch_pos = pos_embed[:, self.patch_start_index:, :].float()
        return interpolate_pos_grid(patch_pos, self.template_grid), interpolate_pos_grid(patch_pos, self.search_grid)

    @torch.no_grad()
    def load_pos_embed(self, pos_embed: torch.Tensor,
                       frame_embeds: tuple[torch.Tensor, torch.Tensor] | None = None) -> None:
        """Set ``pos_embed`` from a pretrained (1, start + G*G, C) tensor (any G) and re-derive ``pos_embed_z/x``.

        ``frame_embeds``: optional (1, 1, C) template and search embeddings (DropMAE's frame identity), added to
        every position of ``pos_embed_z`` and ``pos_embed_x`` respectively.
        """
        start = self.patch_start_index
        own_grid = self.patch_embed.grid_size
        patch_pos = interpolate_pos_grid(pos_embed[:, start:, :].float(), own_grid)
        self.pos_embed.copy_(torch.cat([pos_embed[:, :start, :].float(), patch_pos], dim=1))
        pos_z, pos_x = self.track_pos_embeds(pos_embed)
        if frame_embeds is not None:
            pos_z, pos_x = pos_z + frame_embeds[0].float(), pos_x + frame_embeds[1].float()
        self.pos_embed_z.copy_(pos_z)
        self.pos_embed_x.copy_(pos_x)

    def embed_tokens(self, template: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        """Images (B,3,Hz,Wz), (B,3,Hx,Wx) -> joint tokens (B, Nz+Nx, C) with position embeddings, template first."""
        z = self.patch_embed(template) + self.pos_embed_z
        x = self.patch_embed(search) + self.pos_embed_x
        return self.pos_drop(torch.cat([z, x], dim=1))

    def forward(self, template: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        """Joint feature extraction and relation modelling: -> normalised tokens (B, Nz+Nx, C)."""
        return self.norm(self.blocks(self.embed_tokens(template, search)))
