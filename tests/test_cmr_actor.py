"""The cmrtrack actor: each loss term against a hand computation, gradients, weights, the baseline untouched."""
from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from conftest import write_tiny_dataset
from lib.registry import REPO_ROOT, get_script
from lib.train.train_script import TrainRequest, run
from lib.train.trainers.base_trainer import read_loss_log
from lib.utils.checkpoint import safe_load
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


def graded_outputs(batch: int = 2) -> dict[str, torch.Tensor]:
    """Maps whose hinges are active: on the one-hot G of :func:`batch_data` (cell (8, 8)) s_f = 0.5,
    s_b = (252 * 0.2 + 3 * 0.5) / 255, s~_f = 0.42 and s~_b = 0.46 (sample 1: s~_f = 0)."""
    out = fake_outputs(batch)
    out["motion_map"] = maps(batch, 16, 0.2)
    out["motion_map"][:, :, 7:9, 7:9] = 0.5
    out["motion_map_cf"] = maps(batch, 16, 0.46)
    out["motion_map_cf"][:, :, 8, 8] = 0.42
    out["motion_map_cf"][1:, :, 8, 8] = 0.0
    return out


S_B = (252 * 0.2 + 3 * 0.5) / 255


def bce(r: float, y: float) -> float:
    return -(y * math.log(r) + (1 - y) * math.log(1 - r))


def sigmoid(x: float) -> float:
    return 1 / (1 + math.exp(-x))


def test_plugin_loss_terms_by_hand() -> None:
    actor = CMRTrackActor(torch.nn.Identity(), small_cfg())
    out, data = graded_outputs(), batch_data()
    heatmap = actor.gt_heatmap(data)
    assert float(heatmap[0, 0, 8, 8]) == 1.0 and float(heatmap[0].sum()) == 1.0  # the numbers below assume it
    terms, stats = actor.loss_terms(out, data, heatmap)
    assert float(terms["cf"][1]) == pytest.approx(0.12 - 0.5 + 0.42, abs=1e-6)  # 0.04
    assert float(terms["cf_bg"][1]) == pytest.approx(0.12 - 0.5 + 0.46, abs=1e-6)  # s~_b is the larger background
    y = sigmoid((0.5 - 0.42) / 0.05)  # s~_f beats s_b as the competitor: sigmoid(1.6) = 0.832
    assert float(terms["rel"][1]) == pytest.approx(bce(0.7, y), rel=1e-6)
    torch.testing.assert_close(terms["fusion"][1], focal_loss(out["score_map"], heatmap))
    torch.testing.assert_close(terms["location"][1], focal_loss(out["score_map_app"], heatmap))
    torch.testing.assert_close(terms["motion"][1], focal_loss(out["motion_map"][0:1], heatmap[0:1]))
    assert stats["Resp/s_f"] == pytest.approx(0.5) and stats["Resp/s_b"] == pytest.approx(S_B)
    assert stats["Resp/s_f_cf"] == pytest.approx(0.42)


def test_samples_without_a_history_box_get_no_counterfactual_terms() -> None:
    actor = CMRTrackActor(torch.nn.Identity(), small_cfg())
    out = graded_outputs()
    data = {**batch_data(), "positive": torch.tensor([True, True]), "history_valid": torch.tensor([True, False])}
    terms, _ = actor.loss_terms(out, data, actor.gt_heatmap(data))
    assert float(terms["cf"][1]) == pytest.approx(0.04, abs=1e-6)  # sample 0 only (sample 1 would add a 0)
    assert float(terms["cf_bg"][1]) == pytest.approx((0.08 + 0.0) / 2, abs=1e-6)  # sample 1 against s_b only
    y0, y1 = sigmoid((0.5 - 0.42) / 0.05), sigmoid((0.5 - S_B) / 0.05)
    assert float(terms["rel"][1]) == pytest.approx((bce(0.7, y0) + bce(0.4, y1)) / 2, rel=1e-6)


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


BASELINE_REFERENCE = """
import sys

import torch

sys.path.insert(0, {root!r})
from lib.registry import get_script

spec = get_script("ostrack")
cfg = spec.load_config("vit_tiny_synth")
torch.manual_seed(0)
actor = spec.actor_class()(spec.build_model(cfg, training=True), cfg)
actor.train()
data = torch.load(sys.argv[1], weights_only=True)
loss, stats = actor(data)
actor.net.eval()
with torch.no_grad():
    out = actor.net(data["template_images"], data["search_images"])
assert not any(name.startswith("lib.models.cmr") or name.endswith("cmrtrack") for name in sys.modules)
torch.save({{"loss": loss.detach(), "stats": stats, "score_map": out["score_map"], "pred_boxes": out["pred_boxes"]}},
           sys.argv[2])
"""


def test_baseline_is_unchanged_by_the_plugin(tmp_path: Path) -> None:
    """ostrack's losses and outputs in this process, where the plugin is imported and built, equal those of a
    process that never imported it."""
    data = tiny_batch()
    torch.save(data, tmp_path / "batch.pt")
    script = tmp_path / "reference.py"
    script.write_text(BASELINE_REFERENCE.format(root=str(REPO_ROOT)))
    done = subprocess.run([sys.executable, str(script), str(tmp_path / "batch.pt"), str(tmp_path / "ref.pt")],
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    reference = torch.load(tmp_path / "ref.pt", weights_only=True)
    CMR.build_model(small_cfg(), training=True)
    cfg = OST.load_config("vit_tiny_synth")
    torch.manual_seed(0)
    actor = OST.actor_class()(OST.build_model(cfg, training=True), cfg)
    actor.train()
    loss, stats = actor(data)
    actor.net.eval()
    with torch.no_grad():
        out = actor.net(data["template_images"], data["search_images"])
    assert torch.equal(loss.detach(), reference["loss"]) and stats == reference["stats"]
    assert torch.equal(out["score_map"], reference["score_map"])
    assert torch.equal(out["pred_boxes"], reference["pred_boxes"])


def test_tiny_config_trains_through_the_trainer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A few optimiser steps of cmrtrack on real crops with history frames: every term logged and finite, the
    motion encoder and fusion learn, and the checkpoint holds them under their own names."""
    write_tiny_dataset(tmp_path / "data" / "Anti-UAV410", {"train": 2, "val": 1})
    monkeypatch.setenv("CMRTRACK_DATA_DIR", str(tmp_path / "data"))
    options = ("DATA.TRAIN.DATASETS_NAME=[ANTIUAV410_train]", "DATA.VAL.DATASETS_NAME=[ANTIUAV410_val]",
               "DATA.TRAIN.SAMPLE_PER_EPOCH=16", "DATA.VAL.SAMPLE_PER_EPOCH=4", "TRAIN.BATCH_SIZE=4",
               "TRAIN.NUM_WORKER=0", "TRAIN.EPOCH=2")
    run(TrainRequest(script="cmrtrack", config="vit_tiny_synth", save_dir=tmp_path / "out", seed=0,
                     cfg_options=options))
    records = read_loss_log(tmp_path / "out" / "logs" / "cmrtrack-vit_tiny_synth.losses.jsonl")
    assert [(r["epoch"], r["iter"]) for r in records] == [(e, i) for e in (1, 2) for i in (1, 2, 3, 4)]
    terms = ("Loss/total", "Loss/location", "Loss/giou", "Loss/l1", "Loss/motion", "Loss/cf", "Loss/cf_bg",
             "Loss/rel", "Loss/fusion")
    assert all(math.isfinite(r[term]) for r in records for term in terms)
    state = safe_load(tmp_path / "out" / "checkpoints" / "train" / "cmrtrack" / "vit_tiny_synth"
                      / "CMRTrack_ep0002.pth.tar")
    torch.manual_seed(0)
    initial = CMR.build_model(CMR.load_config("vit_tiny_synth", list(options)), training=True).state_dict()
    assert set(state["net"]) == set(initial)
    for prefix in ("motion_encoder.", "score_fusion.", "backbone.", "box_head."):
        changed = [k for k in initial if k.startswith(prefix) and initial[k].is_floating_point()
                   and not torch.equal(initial[k], state["net"][k])]
        assert changed, prefix


def test_a_term_of_weight_zero_is_not_even_multiplied_in() -> None:
    """A weight-0 term is left out of the sum, so a NaN in it (say a reliability head that diverged while switched
    off) cannot reach the total; with weight 1 it does."""
    for weight, finite in ((0, True), (1, False)):
        actor = CMRTrackActor(torch.nn.Identity(), small_cfg(f"TRAIN.REL_WEIGHT={weight}"))
        original = actor.motion_terms

        def nan_rel(*args: object, original=original) -> tuple[dict, dict]:
            terms, stats = original(*args)
            return {**terms, "rel": (terms["rel"][0], torch.tensor(float("nan")))}, stats

        actor.motion_terms = nan_rel
        total, stats = actor.compute_losses(graded_outputs(), batch_data())
        assert math.isfinite(float(total)) is finite and math.isnan(stats["Loss/rel"])


def test_the_reliability_loss_trains_r_t_and_not_the_motion_maps() -> None:
    """``y_r`` is a target: L_rel moves ``r_t`` only, not the maps that ``y_r`` is computed from."""
    actor = CMRTrackActor(torch.nn.Identity(), small_cfg())
    out, data = graded_outputs(), batch_data()
    for key in ("motion_map", "motion_map_cf", "reliability"):
        out[key] = out[key].clone().requires_grad_()
    terms, _ = actor.loss_terms(out, data, actor.gt_heatmap(data))
    *maps_grads, r_grad = torch.autograd.grad(
        terms["rel"][1], [out["motion_map"], out["motion_map_cf"], out["reliability"]], allow_unused=True)
    assert all(g is None or float(g.abs().sum()) == 0.0 for g in maps_grads)
    assert float(r_grad.abs().sum()) > 0
