"""The ``ostrack`` training actor: focal loss on the score map, GIoU and L1 box losses on positive samples."""
from __future__ import annotations

import torch

from lib.train.actors.base_actor import BaseActor
from lib.utils.box_ops import box_cxcywh_to_xyxy, box_xywh_to_xyxy, giou_loss
from lib.utils.focal_loss import focal_loss
from lib.utils.heatmap import generate_heatmap

LossTerms = dict[str, tuple[float, torch.Tensor]]


class OSTrackActor(BaseActor):
    """OSTrack's actor, split into small methods that subclasses (the ``cmrtrack`` actor) extend.

    Batch keys used: ``template_images`` (B,3,Hz,Wz), ``search_images`` (B,3,Hx,Wx), ``search_anno`` (B,4)
    normalised ``xywh`` in the search crop (zeros for negatives) and ``positive`` (B,) bool.
    Network outputs used: ``pred_boxes`` (B,1,4) normalised ``cxcywh`` and ``score_map`` (B,1,H,W) in (0,1).

    The loss is ``FOCAL_WEIGHT * location + GIOU_WEIGHT * giou + L1_WEIGHT * l1`` (TRAIN.* weights); the box
    losses are computed on positive samples only (0 when the batch has none), the focal loss on all samples, with
    an all-zero target map for negatives. Stats: ``Loss/total``, ``Loss/<term>`` for each term, and ``IoU``.

    ``location_key`` names the output that the ``location`` focal loss supervises (a subclass whose final score
    map is a fusion can point it at the appearance map and add its own terms in :meth:`loss_terms`).
    """

    location_key = "score_map"

    def forward_pass(self, data: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Network outputs on the batch's template and search crops."""
        return self.net(data["template_images"], data["search_images"])

    def compute_losses(self, out: dict[str, torch.Tensor],
                       data: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Weighted sum of :meth:`loss_terms` and the stats; terms of weight 0 are left out of the sum."""
        terms, stats = self.loss_terms(out, data, self.gt_heatmap(data))
        total = sum((weight * value for weight, value in terms.values() if weight != 0),
                    start=out["score_map"].sum() * 0.0)
        stats = {"Loss/total": float(total.detach()),
                 **{f"Loss/{name}": float(value.detach()) for name, (_, value) in terms.items()}, **stats}
        return total, stats

    def loss_terms(self, out: dict[str, torch.Tensor], data: dict[str, torch.Tensor],
                   heatmap: torch.Tensor) -> tuple[LossTerms, dict[str, float]]:
        """``{name: (weight, value)}`` of the loss terms, and extra stats (``IoU``).

        ``heatmap`` is :meth:`gt_heatmap` of ``data``, computed once for all terms.
        """
        train = self.cfg.TRAIN
        giou, l1, iou = self.box_losses(out["pred_boxes"], data)
        terms = {
            "giou": (train.GIOU_WEIGHT, giou),
            "l1": (train.L1_WEIGHT, l1),
            "location": (train.FOCAL_WEIGHT, focal_loss(out[self.location_key], heatmap)),
        }
        return terms, {"IoU": float(iou)}

    def gt_heatmap(self, data: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B,1,H,W) Gaussian targets on the score-map grid (SEARCH.SIZE // STRIDE); zero maps for negatives."""
        size = self.cfg.DATA.SEARCH.SIZE // self.cfg.MODEL.BACKBONE.STRIDE
        return generate_heatmap(data["search_anno"], size, data["positive"]).unsqueeze(1)

    def box_losses(self, pred_boxes: torch.Tensor,
                   data: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """GIoU loss, L1 loss and mean IoU over the positive samples (all 0 when there is none).

        As OSTrack, both boxes are compared as normalised ``xyxy`` corners, the ground truth clamped to [0, 1];
        L1 is the mean absolute corner difference.
        """
        positive = data["positive"].to(device=pred_boxes.device, dtype=torch.bool)
        pred = box_cxcywh_to_xyxy(pred_boxes[:, 0][positive])
        gt = box_xywh_to_xyxy(data["search_anno"].to(pred_boxes)[positive]).clamp(0.0, 1.0)
        giou, iou = giou_loss(pred, gt)
        l1 = (pred - gt).abs().mean() if pred.shape[0] > 0 else pred_boxes.sum() * 0.0
        return giou, l1, iou
