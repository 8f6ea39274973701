"""The cmrtrack actor: each loss term against a hand computation, gradients, weights, the baseline untouched."""
from __future__ import annotations

import math

import pytest
import torch

from lib.registry import get_script
from lib.train.actors.cmrtrack import CMRTrackActor, weighted_response
from lib.utils.focal_loss import focal_loss

CMR = get_script("cmrtrack")
OST = get_script("ostrack")


def small_cfg(*options: str):
    return CMR.load_config("vit_tiny_synth", list(options))


def maps(batch: int, grid: int, value: float) -> torch.Tensor:
    return torch.full((batch, 1, grid, grid), value)


def fake_outputs(batch: int = 2, grid: int = 16) -> dict[str, torch.Tensor]:
    motion = maps(batch, grid, 0.2)
    motion[:, :, 7:9, 7:9] = 0.9
    motion_cf = maps(batch, grid, 0.25)
    return {
        "pred_boxes": torch.tensor([[[0.5, 0.5, 0.1, 0.1]]] * batch),
        "score_map": maps(batch, grid, 0.1),
        "score_map_app": maps(batch, grid, 0.2),
        "motion_map": motion,
        "motion_map_cf": motion_cf,
        "reliability": torch.tensor([[0.7], [0.4]])[:batch],
    }


def batch_data(batch: int = 2) -> dict[str, torch.Tensor]:
    return {"search_anno": torch.tensor([[0.45, 0.45, 0.1, 0.1]] * batch),
            "positive": torch.tensor([True, False])[:batch],
            "history_valid": torch.tensor([True, True])[:batch]}


def test_weighted_response_by_hand() -> None:
    motion = torch.tensor([[[[1.0, 0.0], [0.5, 0.5]]]])
    weight = torch.tensor([[[[1.0, 0.0], [1.0, 0.0]]]])
    assert float(weighted_response(motion, weight)) == pytest.approx(0.75)


def test_plugin_loss_terms_by_hand() -> None:
    cfg = small_cfg()
    actor = CMRTrackActor(torch.nn.Identity(), cfg)
    out, data = fake_outputs(), batch_data()
    heatmap = actor.gt_heatmap(data)
    terms, stats = actor.loss_terms(out, data, heatmap)
    g = heatmap[0:1]
    s_f = float((out["motion_map"][0:1] * g).sum() / g.sum())
    s_b = float((out["motion_map"][0:1] * (1 - g)).sum() / (1 - g).sum())
    s_f_cf = s_b_cf = 0.25
    m, tau = 0.12, cfg.MODEL.CMR.TAU
    assert float(terms["cf"][1]) == pytest.approx(max(0.0, m - s_f + s_f_cf), abs=1e-6)
    assert float(terms["cf_bg"][1]) == pytest.approx(max(0.0, m - s_f + max(s_b, s_b_cf)), abs=1e-6)
    y = 1 / (1 + math.exp(-(s_f - max(s_f_cf, s_b)) / tau))
    r = 0.7
    assert float(terms["rel"][1]) == pytest.approx(-(y * math.log(r) + (1 - y) * math.log(1 - r)), rel=1e-5)
    torch.testing.assert_close(terms["fusion"][1], focal_loss(out["score_map"], heatmap))
    torch.testing.assert_close(terms["location"][1], focal_loss(out["score_map_app"], heatmap))
    torch.testing.assert_close(terms["motion"][1], focal_loss(out["motion_map"][0:1], heatmap[0:1]))
    assert stats["Resp/s_f"] == pytest.approx(s_f, abs=1e-6)


def test_margin_loss_vanishes_when_the_gap_exceeds_the_margin() -> None:
    actor = CMRTrackActor(torch.nn.Identity(), small_cfg())
    out, data = fake_outputs(), batch_data()
    out["motion_map_cf"] = maps(2, 16, 0.0)
    out["motion_map"] = actor.gt_heatmap({**data, "positive": torch.tensor([True, True])})
    terms, _ = actor.loss_terms(out, data, actor.gt_heatmap(data))
    assert float(terms["cf"][1]) == 0.0 and float(terms["cf_bg"][1]) == 0.0


def test_without_counterfactual_the_reliability_target_uses_the_background() -> None:
    cfg = small_cfg("MODEL.CMR.COUNTERFACTUAL=False")
    actor = CMRTrackActor(torch.nn.Identity(), cfg)
    assert actor.eraser is None
    out, data = fake_outputs(), batch_data()
    del out["motion_map_cf"]
    heatmap = actor.gt_heatmap(data)
    terms, _ = actor.loss_terms(out, data, heatmap)
    g = heatmap[0:1]
    s_f = float((out["motion_map"][0:1] * g).sum() / g.sum())
    s_b = float((out["motion_map"][0:1] * (1 - g)).sum() / (1 - g).sum())
    y = 1 / (1 + math.exp(-(s_f - s_b) / cfg.MODEL.CMR.TAU))
    assert float(terms["cf"][1]) == 0.0
    assert float(terms["rel"][1]) == pytest.approx(-(y * math.log(0.7) + (1 - y) * math.log(0.3)), rel=1e-5)


def test_negatives_only_get_the_score_map_terms() -> None:
    actor = CMRTrackActor(torch.nn.Identity(), small_cfg())
    out, data = fake_outputs(), batch_data()
    data["positive"] = torch.tensor([False, False])
    data["search_anno"] = torch.zeros(2, 4)
    terms, _ = actor.loss_terms(out, data, actor.gt_heatmap(data))
    for name in ("giou", "l1", "motion", "cf", "cf_bg", "rel"):
        assert float(terms[name][1]) == 0.0, name
    assert float(terms["fusion"][1]) > 0 and float(terms["location"][1]) > 0


def tiny_batch(batch: int = 2) -> dict[str, torch.Tensor]:
    gen = torch.Generator().manual_seed(0)
    history = torch.randn(batch, 3, 128, 128, generator=gen)
    return {"template_images": torch.randn(batch, 3, 64, 64, generator=gen),
            "search_images": history.roll(2, dims=-1), "history_images": history,
            "search_anno": torch.tensor([[0.4, 0.4, 0.15, 0.15]] * batch),
            "history_anno": torch.tensor([[0.39, 0.4, 0.15, 0.15]] * batch),
            "history_valid": torch.ones(batch, dtype=torch.bool), "positive": torch.ones(batch, dtype=torch.bool)}


def test_counterfactual_loss_gradient_reaches_phi() -> None:
    torch.manual_seed(0)
    cfg = small_cfg("MODEL.CMR.MARGIN=2.0")  # keeps the hinge active
    net = CMR.build_model(cfg, training=True)
    actor = CMRTrackActor(net, cfg)
    actor.train()
    out = actor.forward_pass(tiny_batch())
    assert "motion_map_cf" in out
    terms, _ = actor.loss_terms(out, tiny_batch(), actor.gt_heatmap(tiny_batch()))
    terms["cf"][1].backward()
    grad = net.motion_encoder.block1[0].weight.grad
    assert grad is not None and float(grad.abs().sum()) > 0
    assert all(p.grad is None or float(p.grad.abs().sum()) == 0 for p in net.backbone.parameters())


def test_no_counterfactual_pass_in_eval_mode() -> None:
    cfg = small_cfg()
    actor = CMRTrackActor(CMR.build_model(cfg, training=False), cfg)
    actor.eval()
    assert "motion_map_cf" not in actor.forward_pass(tiny_batch())


def test_zero_weight_removes_a_term() -> None:
    torch.manual_seed(0)
    cfg = small_cfg("TRAIN.REL_WEIGHT=0", "TRAIN.CF_WEIGHT=0")
    net = CMR.build_model(cfg, training=True)
    actor = CMRTrackActor(net, cfg)
    actor.train()
    loss, stats = actor(tiny_batch())
    expected = sum(getattr(cfg.TRAIN, key) * stats[f"Loss/{name}"] for name, key in [
        ("giou", "GIOU_WEIGHT"), ("l1", "L1_WEIGHT"), ("location", "FOCAL_WEIGHT"), ("fusion", "FUSION_WEIGHT"),
        ("motion", "MOTION_WEIGHT"), ("cf_bg", "CF_BG_WEIGHT")])
    assert float(loss.detach()) == pytest.approx(expected, rel=1e-5)
    assert "Loss/rel" in stats and "Loss/cf" in stats


def test_baseline_actor_is_unchanged_by_the_plugin() -> None:
    """ostrack gives the same outputs and losses whether or not the plugin's modules were imported and built."""
    cfg = OST.load_config("vit_tiny_synth")
    data = tiny_batch()

    def run() -> tuple[torch.Tensor, dict]:
        torch.manual_seed(0)
        net = OST.build_model(cfg, training=True)
        actor = OST.actor_class()(net, cfg)
        actor.train()
        return actor(data)

    before = run()
    CMR.build_model(small_cfg(), training=True)
    after = run()
    assert torch.equal(before[0], after[0]) and before[1] == after[1]
