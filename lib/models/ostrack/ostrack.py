"""The OSTrack one-stream tracker: ViT backbone on joint template/search tokens, then the center head."""
from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from lib.config.core import ConfigNode
from lib.models.layers.head import CenterPredictor, build_box_head
from lib.models.load_pretrained import load_pretrained
from lib.models.ostrack.vit import VisionTransformer, build_vit_backbone
from lib.train.admin.environment import env_settings
from lib.utils.errors import CheckpointError


class OSTrack(nn.Module):
    """``backbone`` (module names as the official release) followed by ``box_head``.

    The pieces are exposed separately (:meth:`forward_backbone`, :meth:`search_feature_map`, :meth:`forward_head`)
    so that extensions can run the same computation around their own modules.
    """

    def __init__(self, backbone: VisionTransformer, box_head: CenterPredictor) -> None:
        super().__init__()
        self.backbone = backbone
        self.box_head = box_head
        self.feat_sz_s = box_head.feat_sz
        self.feat_len_s = box_head.feat_sz ** 2

    def forward_backbone(self, template: torch.Tensor, search: torch.Tensor) -> torch.Tensor:
        """(B,3,Hz,Wz) template and (B,3,Hx,Wx) search images -> tokens (B, Nz+Nx, C), template tokens first."""
        return self.backbone(template, search)

    def search_feature_map(self, feat: torch.Tensor) -> torch.Tensor:
        """Joint tokens (B, Nz+Nx, C) -> the last Nx (search) tokens as a map (B, C, Hs, Ws), row-major."""
        search_tokens = feat[:, -self.feat_len_s:]
        return search_tokens.transpose(1, 2).reshape(feat.shape[0], feat.shape[2], self.feat_sz_s, self.feat_sz_s)

    def forward_head(self, feat_map: torch.Tensor) -> dict[str, torch.Tensor]:
        """(B, C, Hs, Ws) -> ``score_map`` (B,1,Hs,Ws), ``size_map`` (B,2,Hs,Ws), ``offset_map`` (B,2,Hs,Ws) and
        ``pred_boxes`` (B, 1, 4) normalised (cx, cy, w, h) of the search crop, decoded at the score peak."""
        score_map, boxes, size_map, offset_map = self.box_head(feat_map)
        return {"pred_boxes": boxes.view(-1, 1, 4), "score_map": score_map, "size_map": size_map,
                "offset_map": offset_map}

    def forward(self, template: torch.Tensor, search: torch.Tensor) -> dict[str, torch.Tensor]:
        """``template`` (B,3,Hz,Wz) and ``search`` (B,3,Hx,Wx), normalised with DATA.MEAN / DATA.STD -> head
        outputs (see :meth:`forward_head`) plus ``backbone_feat`` (B, Nz+Nx, C)."""
        feat = self.forward_backbone(template, search)
        out = self.forward_head(self.search_feature_map(feat))
        out["backbone_feat"] = feat
        return out


def resolve_pretrained(name: str) -> Path:
    """MODEL.PRETRAIN_FILE as a path: absolute as given, relative to ``env_settings().pretrained_dir`` otherwise.

    Raises:
        CheckpointError: the file does not exist.
    """
    path = Path(name)
    if not path.is_absolute():
        path = env_settings().pretrained_dir / path
    if not path.is_file():
        raise CheckpointError(f"{path}: MODEL.PRETRAIN_FILE not found")
    return path


def build_ostrack(cfg: ConfigNode, training: bool = True) -> OSTrack:
    """Build the baseline of ``cfg``; when ``training``, use TRAIN.DROP_PATH_RATE and load MODEL.PRETRAIN_FILE
    (an MAE/DropMAE encoder, key ``model``, or an OSTrack checkpoint, key ``net``)."""
    backbone = build_vit_backbone(cfg, training)
    model = OSTrack(backbone, build_box_head(cfg, backbone.embed_dim))
    if training and cfg.MODEL.PRETRAIN_FILE:
        load_pretrained(model, resolve_pretrained(cfg.MODEL.PRETRAIN_FILE))
    return model
