"""Multi-head self-attention with OSTrack's parameter names (``qkv``, ``proj``)."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


class Attention(nn.Module):
    """Multi-head self-attention over tokens (B, N, C).

    By default the attention is computed with :func:`torch.nn.functional.scaled_dot_product_attention`. Setting
    ``explicit = True`` (see :func:`set_explicit_attention`) computes ``softmax(q k^T * scale) v`` step by step, as
    OSTrack's code does; it exists only to compare speed and outputs against the fused kernel.
    """

    def __init__(self, dim: int, num_heads: int = 8, qkv_bias: bool = False, attn_drop: float = 0.0,
                 proj_drop: float = 0.0) -> None:
        super().__init__()
        if dim % num_heads:
            raise ValueError(f"embedding dim {dim} is not divisible by {num_heads} heads")
        self.num_heads = num_heads
        self.scale = (dim // num_heads) ** -0.5
        self.attn_drop_rate = attn_drop
        self.explicit = False
        self.qkv = nn.Linear(dim, dim * 3, bias=qkv_bias)
        self.attn_drop = nn.Dropout(attn_drop)
        self.proj = nn.Linear(dim, dim)
        self.proj_drop = nn.Dropout(proj_drop)

    def _explicit_attention(self, q: torch.Tensor, k: torch.Tensor, v: torch.Tensor) -> torch.Tensor:
        """(B, h, N, d) each -> (B, h, N, d) with the attention matrix materialised."""
        attn = ((q @ k.transpose(-2, -1)) * self.scale).softmax(dim=-1)
        return self.attn_drop(attn) @ v

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, N, C) -> (B, N, C)."""
        batch, tokens, channels = x.shape
        qkv = self.qkv(x).reshape(batch, tokens, 3, self.num_heads, channels // self.num_heads).permute(2, 0, 3, 1, 4)
        q, k, v = qkv.unbind(0)
        if self.explicit:
            out = self._explicit_attention(q, k, v)
        else:
            dropout = self.attn_drop_rate if self.training else 0.0
            out = F.scaled_dot_product_attention(q, k, v, dropout_p=dropout, scale=self.scale)
        return self.proj_drop(self.proj(out.transpose(1, 2).reshape(batch, tokens, channels)))


def set_explicit_attention(model: nn.Module, explicit: bool) -> int:
    """Switch every :class:`Attention` in ``model`` to explicit math (True) or SDPA (False); return how many."""
    modules = [m for m in model.modules() if isinstance(m, Attention)]
    for module in modules:
        module.explicit = explicit
    return len(modules)
