"""The ViT backbone of OSTrack (``vit_base_patch16_224``, ``vit_large_patch16_224``, and ``vit_custom``).

Parameter names and shapes are those of the official OSTrack release: ``patch_embed.proj``, ``cls_token``,
``pos_embed`` (1, 1 + (PRETRAIN_IMG_SIZE/16)^2, C), ``pos_embed_z``, ``pos_embed_x``, ``blocks.<i>.*`` and ``norm``;
qkv with bias, LayerNorm eps 1e-6, no classifier head.
"""
from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from lib.config.core import ConfigNode
from lib.models.layers.attn_blocks import Block
from lib.models.layers.patch_embed import PatchEmbed
from lib.models.ostrack.base_backbone import BaseBackbone
from lib.utils.errors import ConfigError


@dataclass(frozen=True)
class VitSize:
    """Architecture of a ViT encoder."""

    embed_dim: int
    depth: int
    num_heads: int
    mlp_ratio: float
    patch_size: int


NAMED_SIZES = {
    "vit_base_patch16_224": VitSize(768, 12, 12, 4.0, 16),
    "vit_large_patch16_224": VitSize(1024, 24, 16, 4.0, 16),
}


class VisionTransformer(BaseBackbone):
    """ViT encoder used as a one-stream tracking backbone (see :class:`BaseBackbone` for the forward)."""

    def __init__(self, size: VitSize, img_size: int = 224, drop_rate: float = 0.0, attn_drop_rate: float = 0.0,
                 drop_path_rate: float = 0.0) -> None:
        super().__init__()
        self.embed_dim = self.num_features = size.embed_dim
        self.patch_embed = PatchEmbed(img_size=img_size, patch_size=size.patch_size, embed_dim=size.embed_dim)
        self.cls_token = nn.Parameter(torch.zeros(1, 1, size.embed_dim))
        self.pos_embed = nn.Parameter(torch.zeros(1, self.patch_embed.num_patches + 1, size.embed_dim))
        self.pos_drop = nn.Dropout(p=drop_rate)
        rates = torch.linspace(0, drop_path_rate, size.depth).tolist()
        self.blocks = nn.Sequential(*[
            Block(size.embed_dim, size.num_heads, mlp_ratio=size.mlp_ratio, qkv_bias=True, drop=drop_rate,
                  attn_drop=attn_drop_rate, drop_path=rate)
            for rate in rates
        ])
        self.norm = nn.LayerNorm(size.embed_dim, eps=1e-6)
        self._init_weights()

    def _init_weights(self) -> None:
        """Truncated-normal (std 0.02) tokens and linear weights, zero biases, unit LayerNorms (timm's ViT init)."""
        nn.init.trunc_normal_(self.pos_embed, std=0.02)
        nn.init.trunc_normal_(self.cls_token, std=0.02)
        for module in self.modules():
            if isinstance(module, nn.Linear):
                nn.init.trunc_normal_(module.weight, std=0.02)
                if module.bias is not None:
                    nn.init.zeros_(module.bias)
            elif isinstance(module, nn.LayerNorm):
                nn.init.ones_(module.weight)
                nn.init.zeros_(module.bias)


def backbone_size(cfg: ConfigNode) -> VitSize:
    """Architecture selected by ``MODEL.BACKBONE.TYPE`` (``vit_custom`` reads EMBED_DIM, DEPTH, NUM_HEADS,
    MLP_RATIO and STRIDE as the patch size)."""
    bb = cfg.MODEL.BACKBONE
    if bb.TYPE == "vit_custom":
        return VitSize(bb.EMBED_DIM, bb.DEPTH, bb.NUM_HEADS, bb.MLP_RATIO, bb.STRIDE)
    if bb.TYPE not in NAMED_SIZES:
        known = ", ".join([*NAMED_SIZES, "vit_custom"])
        raise ConfigError(f"MODEL.BACKBONE.TYPE {bb.TYPE!r} is not supported (known: {known})")
    size = NAMED_SIZES[bb.TYPE]
    if bb.STRIDE != size.patch_size:
        raise ConfigError(f"MODEL.BACKBONE.STRIDE {bb.STRIDE} differs from the patch size {size.patch_size} "
                          f"of {bb.TYPE}")
    return size


def _check_supported(cfg: ConfigNode) -> None:
    """Refuse OSTrack options this backbone does not implement, naming the key."""
    bb = cfg.MODEL.BACKBONE
    unsupported = {
        "MODEL.BACKBONE.CAT_MODE": bb.CAT_MODE != "direct",
        "MODEL.BACKBONE.SEP_SEG": bb.SEP_SEG,
        "MODEL.BACKBONE.ADD_CLS_TOKEN": bb.ADD_CLS_TOKEN,
        "MODEL.BACKBONE.CE_LOC": bool(bb.CE_LOC),
        "MODEL.RETURN_INTER": cfg.MODEL.RETURN_INTER,
        "MODEL.RETURN_STAGES": bool(cfg.MODEL.RETURN_STAGES),
        "MODEL.EXTRA_MERGER": cfg.MODEL.EXTRA_MERGER,
    }
    for key, refused in unsupported.items():
        if refused:
            raise ConfigError(f"{key}={cfg.get_path(key)!r} is not supported by the ostrack ViT backbone")
    size = backbone_size(cfg)
    if size.embed_dim % size.num_heads:
        raise ConfigError(f"MODEL.BACKBONE.EMBED_DIM {size.embed_dim} is not divisible by NUM_HEADS {size.num_heads}")
    for key in ("DATA.TEMPLATE.SIZE", "DATA.SEARCH.SIZE", "MODEL.BACKBONE.PRETRAIN_IMG_SIZE"):
        if cfg.get_path(key) % size.patch_size:
            raise ConfigError(f"{key} {cfg.get_path(key)} is not a multiple of the patch size {size.patch_size}")


def build_vit_backbone(cfg: ConfigNode, training: bool) -> VisionTransformer:
    """Backbone of ``cfg`` with ``pos_embed_z/x`` for DATA.TEMPLATE.SIZE / DATA.SEARCH.SIZE.

    TRAIN.DROP_PATH_RATE applies when ``training``; the network is built without it otherwise.
    """
    _check_supported(cfg)
    backbone = VisionTransformer(backbone_size(cfg), img_size=cfg.MODEL.BACKBONE.PRETRAIN_IMG_SIZE,
                                 drop_path_rate=cfg.TRAIN.DROP_PATH_RATE if training else 0.0)
    backbone.finetune_track(cfg.DATA.TEMPLATE.SIZE, cfg.DATA.SEARCH.SIZE)
    return backbone
