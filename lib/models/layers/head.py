"""OSTrack's center head (``CenterPredictor``): score, size and offset maps on the search feature grid.

Parameter names follow the official release: ``conv{1..4}_{ctr,offset,size}.{0: Conv2d, 1: BatchNorm2d}`` and
``conv5_{ctr,offset,size}`` (1x1 Conv2d).

Coordinates: a box is ``(cx, cy, w, h)`` normalised by the search crop size, so the crop spans [0, 1].
"""
from __future__ import annotations

import torch
from torch import nn

from lib.config.core import ConfigNode
from lib.utils.errors import ConfigError

_PROB_EPS = 1e-4
_BRANCHES = ("ctr", "offset", "size")
_OUT_CHANNELS = {"ctr": 1, "offset": 2, "size": 2}


def conv_bn_relu(in_planes: int, out_planes: int, bias: bool = True) -> nn.Sequential:
    """3x3 convolution (stride 1, padding 1, with a bias unless ``bias`` is False), BatchNorm2d, ReLU; keys
    ``0.*``, ``1.*`` in a state dict."""
    return nn.Sequential(
        nn.Conv2d(in_planes, out_planes, kernel_size=3, stride=1, padding=1, bias=bias),
        nn.BatchNorm2d(out_planes),
        nn.ReLU(inplace=True),
    )


def clamped_sigmoid(logits: torch.Tensor) -> torch.Tensor:
    """sigmoid(logits) clamped to [1e-4, 1 - 1e-4], as OSTrack (keeps the focal loss finite)."""
    return torch.clamp(logits.sigmoid(), min=_PROB_EPS, max=1.0 - _PROB_EPS)


class CenterPredictor(nn.Module):
    """Three convolution towers on the search feature map (B, C, H, W).

    Each tower halves the channels three times (``channel``, /2, /4, /8) before a 1x1 output convolution:
    ``ctr`` -> 1 channel (centre score), ``offset`` -> 2 (sub-cell centre offset in cells), ``size`` -> 2 (w, h
    normalised by the crop size).
    """

    def __init__(self, inplanes: int = 64, channel: int = 256, feat_sz: int = 20, stride: int = 16) -> None:
        super().__init__()
        if channel % 8:
            raise ConfigError(f"MODEL.HEAD.NUM_CHANNELS must be a multiple of 8, got {channel}")
        self.feat_sz = feat_sz
        self.stride = stride
        self.img_sz = feat_sz * stride
        widths = (inplanes, channel, channel // 2, channel // 4, channel // 8)
        for branch in _BRANCHES:
            for layer in range(4):
                self.add_module(f"conv{layer + 1}_{branch}", conv_bn_relu(widths[layer], widths[layer + 1]))
            self.add_module(f"conv5_{branch}", nn.Conv2d(widths[4], _OUT_CHANNELS[branch], kernel_size=1))
        for param in self.parameters():
            if param.dim() > 1:
                nn.init.xavier_uniform_(param)

    def _tower(self, branch: str, x: torch.Tensor) -> torch.Tensor:
        for layer in range(1, 6):
            x = getattr(self, f"conv{layer}_{branch}")(x)
        return x

    def get_score_map(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, C, H, W) -> score (B,1,H,W) and size (B,2,H,W), both clamped sigmoids; offset (B,2,H,W) raw."""
        score_map = clamped_sigmoid(self._tower("ctr", x))
        offset_map = self._tower("offset", x)
        size_map = clamped_sigmoid(self._tower("size", x))
        return score_map, size_map, offset_map

    @staticmethod
    def cal_bbox(score_map: torch.Tensor, size_map: torch.Tensor, offset_map: torch.Tensor) -> torch.Tensor:
        """Decode one box per sample at the peak of ``score_map`` (OSTrack's rule).

        Args:
            score_map: (B, 1, H, W), any score map (the head's, a windowed one, a fused one...).
            size_map: (B, 2, H, W), (w, h) normalised by the crop size.
            offset_map: (B, 2, H, W), (dx, dy) in feature cells.

        Returns:
            (B, 4) float32 ``(cx, cy, w, h)`` with ``cx = (col + dx) / W`` and ``cy = (row + dy) / H`` at the cell
            of the maximum score (first one on ties), ``(w, h)`` read from ``size_map`` at that cell.
        """
        height, width = score_map.shape[-2:]
        idx = score_map.flatten(1).argmax(dim=1, keepdim=True)
        row = torch.div(idx, width, rounding_mode="floor").float()
        col = (idx % width).float()
        gather = idx.unsqueeze(1).expand(idx.shape[0], 2, 1)
        size = size_map.flatten(2).gather(dim=2, index=gather).squeeze(-1).float()
        offset = offset_map.flatten(2).gather(dim=2, index=gather).squeeze(-1).float()
        return torch.cat([(col + offset[:, :1]) / width, (row + offset[:, 1:]) / height, size], dim=1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, C, H, W) -> (score_map, bbox (B, 4) cxcywh, size_map, offset_map), as OSTrack's head."""
        score_map, size_map, offset_map = self.get_score_map(x)
        return score_map, self.cal_bbox(score_map, size_map, offset_map), size_map, offset_map


def build_box_head(cfg: ConfigNode, hidden_dim: int) -> CenterPredictor:
    """The head of ``cfg.MODEL.HEAD`` for a backbone of width ``hidden_dim``; only ``CENTER`` exists."""
    if cfg.MODEL.HEAD.TYPE != "CENTER":
        raise ConfigError(f"MODEL.HEAD.TYPE {cfg.MODEL.HEAD.TYPE!r} is not supported (only 'CENTER')")
    stride = cfg.MODEL.BACKBONE.STRIDE
    return CenterPredictor(inplanes=hidden_dim, channel=cfg.MODEL.HEAD.NUM_CHANNELS,
                           feat_sz=cfg.DATA.SEARCH.SIZE // stride, stride=stride)
