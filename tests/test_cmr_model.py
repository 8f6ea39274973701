"""The CMR plugin's modules: shapes, value ranges, the eraser, equivalence with the baseline, ablation switches."""
from __future__ import annotations

import math

import pytest
import torch
import torch.nn.functional as F

from lib.config.core import ConfigNode, flatten
from lib.models.cmr.counterfactual import ERASE_MODES, TargetEraser, box_filter, box_mask
from lib.models.cmr.fusion import ScoreFusion, logit, reliability_features, soft_argmax
from lib.models.cmr.motion import DifferenceMap, MotionEvidenceEncoder, RawDifferenceMotion, resize_to_grid
from lib.models.ostrack import build_ostrack
from lib.registry import REPO_ROOT, get_script
from lib.train.actors.cmrtrack import CMRTrackActor
from lib.utils.errors import ConfigError
from lib.utils.heatmap import generate_heatmap

MEAN = [0.485, 0.456, 0.406]
STD = [0.229, 0.224, 0.225]
CMR = get_script("cmrtrack")


def tiny_cfg(*options: str) -> ConfigNode:
    return CMR.load_config("vit_tiny_synth", list(options))


def inputs(batch: int = 2, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    gen = torch.Generator().manual_seed(seed)
    return (torch.randn(batch, 3, 64, 64, generator=gen), torch.randn(batch, 3, 128, 128, generator=gen),
            torch.randn(batch, 3, 128, 128, generator=gen))


def test_difference_map_is_channel_mean_of_pixel_difference() -> None:
    pixels_t = torch.rand(1, 3, 8, 8)
    pixels_h = torch.rand(1, 3, 8, 8)
    mean, std = torch.tensor(MEAN).view(1, 3, 1, 1), torch.tensor(STD).view(1, 3, 1, 1)
    current, history = (pixels_t - mean) / std, (pixels_h - mean) / std
    expected = (pixels_t - pixels_h).abs().mean(dim=1, keepdim=True)
    difference = DifferenceMap(STD)
    diff = difference(current, history)
    assert diff.shape == (1, 1, 8, 8)
    torch.testing.assert_close(diff, expected)


def test_motion_encoder_shape_and_range() -> None:
    phi = MotionEvidenceEncoder(hidden=16)
    with torch.no_grad():
        motion = phi(torch.rand(2, 1, 128, 128), (16, 16))
    assert motion.shape == (2, 1, 16, 16)
    assert float(motion.min()) >= 0.0 and float(motion.max()) <= 1.0
    assert [type(m).__name__ for m in phi.block1] == ["Conv2d", "BatchNorm2d", "ReLU"]
    assert phi.block1[0].kernel_size == (3, 3) and phi.predict.kernel_size == (1, 1)


def test_motion_encoder_eval_path_equals_the_modules() -> None:
    torch.manual_seed(0)
    phi = MotionEvidenceEncoder(hidden=16)
    phi.train()
    for _ in range(3):
        phi(torch.rand(4, 1, 64, 64), (8, 8))  # moves the BatchNorm running statistics away from 0 / 1
    phi.eval()
    for shape in ((2, 1, 64, 64), (3, 1, 40, 56)):
        diff = torch.rand(shape)
        with torch.no_grad():
            reference = torch.sigmoid(phi.predict(phi.block2(phi.block1(diff))))
            torch.testing.assert_close(phi(diff, shape[-2:]), reference, atol=1e-5, rtol=1e-5)


def test_motion_encoder_eval_weights_follow_parameter_changes() -> None:
    torch.manual_seed(0)
    phi, other = MotionEvidenceEncoder(hidden=8).eval(), MotionEvidenceEncoder(hidden=8)
    with torch.no_grad():  # non-trivial running statistics in ``other``
        other(torch.rand(4, 1, 32, 32), (8, 8))
    other.eval()
    diff = torch.rand(1, 1, 32, 32)

    def reference(module: MotionEvidenceEncoder) -> torch.Tensor:
        return resize_to_grid(torch.sigmoid(module.predict(module.block2(module.block1(diff)))), (8, 8))

    with torch.no_grad():
        torch.testing.assert_close(phi(diff, (8, 8)), reference(phi), atol=1e-5, rtol=1e-5)
        phi.load_state_dict(other.state_dict())  # in-place copies: the folded weights must be recomputed
        torch.testing.assert_close(phi(diff, (8, 8)), reference(other), atol=1e-5, rtol=1e-5)
        phi.double()
        assert phi(diff.double(), (8, 8)).dtype == torch.float64
    with torch.inference_mode():
        assert phi(diff.double(), (8, 8)).dtype == torch.float64
    phi.float()
    phi(diff, (8, 8)).sum().backward()  # eval mode with gradients: they reach the parameters
    assert phi.block1[0].weight.grad is not None and float(phi.block1[0].weight.grad.abs().sum()) > 0


def _trained_encoder(norm: str) -> MotionEvidenceEncoder:
    torch.manual_seed(0)
    phi = MotionEvidenceEncoder(hidden=8, input_stride=2, counterfactual_norm=norm)
    phi.train()
    phi(torch.rand(4, 1, 32, 32), (8, 8))  # running statistics away from 0 / 1
    return phi


def test_factual_norm_pair_keeps_the_factual_pass_and_its_running_statistics() -> None:
    diff, diff_cf = torch.rand(3, 1, 32, 32), 3.0 * torch.rand(3, 1, 32, 32)
    paired, single = _trained_encoder("factual"), _trained_encoder("factual")
    motion, motion_cf = paired.forward_pair(diff, diff_cf, (8, 8))
    torch.testing.assert_close(motion, single(diff, (8, 8)))
    for name, buffer in single.state_dict().items():
        torch.testing.assert_close(paired.state_dict()[name], buffer, msg=name)
    assert motion_cf.shape == motion.shape and not torch.allclose(motion_cf, motion)


def test_factual_norm_counterfactual_map_ignores_the_other_counterfactual_samples() -> None:
    """With the factual batch's statistics, sample 0's M~ depends on D~ of sample 0 and the factual batch only;
    with separate statistics it moves with the rest of the erased batch."""
    diff, diff_cf = torch.rand(3, 1, 32, 32), torch.rand(3, 1, 32, 32)
    other = diff_cf.clone()
    other[1:] = 5.0 * other[1:]
    for norm, same in (("factual", True), ("separate", False)):
        first = _trained_encoder(norm).forward_pair(diff, diff_cf, (8, 8))[1][0]
        second = _trained_encoder(norm).forward_pair(diff, other, (8, 8))[1][0]
        assert torch.allclose(first, second, atol=1e-6) == same, norm


def test_separate_norm_pair_is_two_calls_and_eval_pair_uses_running_statistics() -> None:
    diff, diff_cf = torch.rand(2, 1, 32, 32), torch.rand(2, 1, 32, 32)
    paired, calls = _trained_encoder("separate"), _trained_encoder("separate")
    motion, motion_cf = paired.forward_pair(diff, diff_cf, (8, 8))
    torch.testing.assert_close(motion, calls(diff, (8, 8)))
    torch.testing.assert_close(motion_cf, calls(diff_cf, (8, 8)))
    phi = _trained_encoder("factual").eval()
    with torch.no_grad():
        pair = phi.forward_pair(diff, diff_cf, (8, 8))
        torch.testing.assert_close(pair[1], phi(diff_cf, (8, 8)))


def test_unknown_counterfactual_norm_names_the_key() -> None:
    with pytest.raises(ConfigError, match="MODEL.CMR.COUNTERFACTUAL_NORM"):
        CMR.build_model(tiny_cfg("MODEL.CMR.COUNTERFACTUAL_NORM=running"), training=False)


@pytest.mark.parametrize("box", [(0.30, 0.55, 0.1, 0.12), (0.52, 0.20, 0.07, 0.05), (0.05, 0.8, 0.14, 0.15)])
def test_centred_grid_puts_a_box_where_the_target_map_peaks(box: tuple[float, float, float, float]) -> None:
    x, y, w, h = box
    pixels = torch.zeros(1, 1, 64, 64)  # a box of motion at the target's pixels, 4 pixels per cell of 16
    pixels[..., round(y * 64):round((y + h) * 64), round(x * 64):round((x + w) * 64)] = 1.0
    target = generate_heatmap(torch.tensor([box]), 16)[0]
    peak = divmod(int(target.argmax()), 16)
    centred = resize_to_grid(pixels, (16, 16))[0, 0]
    assert divmod(int(centred.argmax()), 16) == peak
    assert int((centred == centred.max()).sum()) == 1


def test_patch_grid_is_area_interpolation_and_centred_grid_shifts_by_half_a_cell() -> None:
    maps = torch.rand(2, 1, 32, 24)
    torch.testing.assert_close(resize_to_grid(maps, (8, 6), "patch"), F.interpolate(maps, (8, 6), mode="area"))
    centred = resize_to_grid(maps, (8, 6))
    torch.testing.assert_close(centred[..., 1, 1], maps[..., 2:6, 2:6].mean(dim=(-2, -1)))  # rows / cols 2..5
    torch.testing.assert_close(centred[..., 0, 0], maps[..., :2, :2].mean(dim=(-2, -1)))  # cut at the border
    assert resize_to_grid(maps, (32, 24)) is maps
    with pytest.raises(ValueError, match="MODEL.CMR.MOTION_GRID=centred"):
        resize_to_grid(maps, (7, 6))


def test_motion_grid_reaches_the_encoders_and_a_bad_value_names_the_key() -> None:
    patch = CMR.build_model(tiny_cfg("MODEL.CMR.MOTION_GRID=patch"), training=False)
    raw = CMR.build_model(tiny_cfg("MODEL.CMR.MOTION_SOURCE=raw_difference"), training=False)
    assert patch.motion_encoder.grid == "patch" and raw.motion_encoder.grid == "centred"
    with pytest.raises(ConfigError, match="MODEL.CMR.MOTION_GRID"):
        CMR.build_model(tiny_cfg("MODEL.CMR.MOTION_GRID=corner"), training=False)
    with pytest.raises(ConfigError, match="MODEL.CMR.MOTION_INPUT_STRIDE"):  # one Phi pixel per cell
        CMR.build_model(tiny_cfg("MODEL.CMR.MOTION_INPUT_STRIDE=8"), training=False)
    CMR.build_model(tiny_cfg("MODEL.CMR.MOTION_INPUT_STRIDE=8", "MODEL.CMR.MOTION_GRID=patch"), training=False)
    with pytest.raises(ValueError, match="MODEL.CMR.MOTION_GRID"):
        resize_to_grid(torch.zeros(1, 1, 8, 8), (4, 4), "corners")


def test_raw_difference_motion_peaks_at_one() -> None:
    diff = torch.zeros(1, 1, 32, 32)
    diff[..., 8:12, 8:12] = 0.3
    motion = RawDifferenceMotion()(diff, (8, 8))
    assert motion.shape == (1, 1, 8, 8)
    assert math.isclose(float(motion.max()), 1.0, rel_tol=1e-6)
    assert float(motion[0, 0, 2, 2]) == pytest.approx(1.0) and float(motion[0, 0, 6, 6]) == 0.0


def test_soft_argmax_finds_a_sharp_peak() -> None:
    maps = torch.full((1, 1, 10, 10), 1e-4)
    maps[0, 0, 7, 2] = 1 - 1e-4
    centre = soft_argmax(logit(maps))
    torch.testing.assert_close(centre, torch.tensor([[[0.25, 0.75]]]), atol=1e-3, rtol=0)
    pair = soft_argmax(logit(torch.cat([maps, maps.flip(-1)], dim=1)))  # one centre per map
    torch.testing.assert_close(pair, torch.tensor([[[0.25, 0.75], [0.75, 0.75]]]), atol=1e-3, rtol=0)


def test_reliability_features_by_hand() -> None:
    score = torch.full((1, 1, 4, 4), 1e-4)
    motion = torch.full((1, 1, 4, 4), 1e-4)
    score[0, 0, 0, 0] = 0.9
    motion[0, 0, 3, 3] = 0.8
    maps = torch.cat([score, motion], dim=1)
    feats = reliability_features(maps, logit(maps), temperature=0.05)
    assert feats[0, 0] == pytest.approx(0.9) and feats[0, 1] == pytest.approx(0.8)
    # the centres are at cells (0, 0) and (3, 3): 0.125 and 0.875 in each coordinate
    assert feats[0, 2] == pytest.approx(math.hypot(0.75, 0.75) / math.sqrt(2), abs=1e-3)


def test_score_fusion_formula() -> None:
    torch.manual_seed(0)
    fusion = ScoreFusion(beta=0.5).eval()
    score = torch.rand(2, 1, 6, 6).clamp(0.01, 0.99)
    motion = torch.rand(2, 1, 6, 6)
    with torch.no_grad():
        out = fusion(score, motion)
    with torch.no_grad():
        delta = fusion.residual_scale * torch.tanh(fusion.residual(torch.cat([score, motion], 1)))
    motion_score = torch.sigmoid(logit(score) + delta)
    r = out["reliability"].view(-1, 1, 1, 1)
    torch.testing.assert_close(out["score_map"], score + 0.5 * r * (motion_score - score))
    assert out["reliability"].shape == (2, 1)
    assert float(out["delta"].abs().max()) <= fusion.residual_scale
    assert float(out["score_map"].min()) > 0 and float(out["score_map"].max()) < 1


def test_reliability_sees_the_statistics_at_its_temperature_without_a_gradient_to_the_maps() -> None:
    torch.manual_seed(0)
    fusion = ScoreFusion(beta=0.5, temperature=0.05).eval()
    score = torch.rand(2, 1, 6, 6).clamp(0.01, 0.99).requires_grad_()
    motion = torch.rand(2, 1, 6, 6).requires_grad_()
    out = fusion(score, motion)
    maps = torch.cat([score, motion], 1).detach()
    with torch.no_grad():
        expected = fusion.reliability(reliability_features(maps, logit(maps), 0.05))
        at_one = fusion.reliability(reliability_features(maps, logit(maps), 1.0))
    torch.testing.assert_close(out["reliability"], expected)
    assert not torch.allclose(expected, at_one)  # so the temperature is not ignored
    grads = torch.autograd.grad(out["reliability"].sum(), [score, motion], allow_unused=True, retain_graph=True)
    assert all(g is None or float(g.abs().sum()) == 0.0 for g in grads)
    assert float(torch.autograd.grad(out["score_map"].sum(), motion)[0].abs().sum()) > 0


def test_fixed_reliability_is_one() -> None:
    out = ScoreFusion(beta=0.5, learned_reliability=False)(torch.rand(3, 1, 4, 4), torch.rand(3, 1, 4, 4))
    assert torch.equal(out["reliability"], torch.ones(3, 1))


def test_ignoring_the_reliability_fuses_with_beta_and_keeps_the_mlp() -> None:
    torch.manual_seed(0)
    learned = ScoreFusion(beta=0.5).eval()
    ignoring = ScoreFusion(beta=0.5, ignore_reliability=True).eval()
    ignoring.load_state_dict(learned.state_dict(), strict=True)
    score, motion = torch.rand(2, 1, 6, 6).clamp(0.01, 0.99), torch.rand(2, 1, 6, 6)
    with torch.no_grad():
        out, out_one = learned(score, motion), ignoring(score, motion)
    torch.testing.assert_close(out_one["score_map"], score + 0.5 * (out["score_map_motion"] - score))
    torch.testing.assert_close(out_one["reliability"], out["reliability"])
    assert float(out["reliability"].max()) < 1.0 and not torch.allclose(out_one["score_map"], out["score_map"])


def test_test_reliability_one_applies_when_tracking_only_and_names_its_key() -> None:
    cfg = tiny_cfg("TEST.RELIABILITY=one")
    assert CMR.build_model(cfg, training=False).score_fusion.ignore_reliability
    assert not CMR.build_model(cfg, training=True).score_fusion.ignore_reliability
    assert not CMR.build_model(tiny_cfg(), training=False).score_fusion.ignore_reliability
    with pytest.raises(ConfigError, match="TEST.RELIABILITY"):
        CMR.build_model(tiny_cfg("TEST.RELIABILITY=half"), training=False)


def test_box_mask_covers_exactly_the_scaled_box() -> None:
    boxes = torch.tensor([[0.25, 0.5, 0.25, 0.125]])  # 16x16 crop: x 4..8, y 8..10
    mask = box_mask(boxes, 1.0, 16, 16)[0, 0]
    expected = torch.zeros(16, 16, dtype=torch.bool)
    expected[8:10, 4:8] = True
    assert torch.equal(mask, expected)
    doubled = box_mask(boxes, 2.0, 16, 16)[0, 0]  # about the centre (6, 9): x 2..10, y 7..11
    expected = torch.zeros(16, 16, dtype=torch.bool)
    expected[7:11, 2:10] = True
    assert torch.equal(doubled, expected)


@pytest.mark.parametrize("mode", ERASE_MODES)
def test_eraser_changes_only_the_scaled_box_of_valid_samples(mode: str) -> None:
    gen = torch.Generator().manual_seed(0)
    images = torch.randn(2, 3, 32, 32, generator=gen)
    boxes = torch.tensor([[0.25, 0.25, 0.25, 0.25], [0.5, 0.5, 0.25, 0.25]])
    valid = torch.tensor([True, False])
    erased = TargetEraser(MEAN, STD, scale=1.5, mode=mode)(images, boxes, valid, generator=gen)
    mask = box_mask(boxes, 1.5, 32, 32)[0, 0]
    assert torch.equal(erased[1], images[1])
    assert torch.equal(erased[0][:, ~mask], images[0][:, ~mask])
    assert not torch.equal(erased[0][:, mask], images[0][:, mask])


def test_eraser_global_mean_fill_values() -> None:
    images = torch.arange(2 * 8 * 8, dtype=torch.float32).view(1, 2, 8, 8)
    erased = TargetEraser([0.0, 0.0], [1.0, 1.0], mode="global_mean")(
        images, torch.tensor([[0.0, 0.0, 0.5, 0.5]]), torch.tensor([True]))
    torch.testing.assert_close(erased[0, 0, :4, :4], torch.full((4, 4), float(images[0, 0].mean())))
    torch.testing.assert_close(erased[0, 1, :4, :4], torch.full((4, 4), float(images[0, 1].mean())))


def test_eraser_local_mean_fill_is_the_ring_mean_else_the_global_mean() -> None:
    images = torch.full((1, 1, 16, 16), 5.0)
    images[..., 4:12, 4:12] = 2.0  # the ring between the box (6..10) and the box doubled (4..12)
    images[..., 6:10, 6:10] = 9.0  # the box
    box = torch.tensor([[6 / 16, 6 / 16, 4 / 16, 4 / 16]])
    erased = TargetEraser([0.0], [1.0], mode="local_mean")(images, box, torch.tensor([True]))
    torch.testing.assert_close(erased[..., 6:10, 6:10], torch.full((1, 1, 4, 4), 2.0))
    whole = TargetEraser([0.0], [1.0], mode="local_mean")(images, torch.tensor([[0.0, 0.0, 1.0, 1.0]]),
                                                         torch.tensor([True]))  # no ring inside the crop
    torch.testing.assert_close(whole, torch.full_like(images, float(images.mean())))


def test_eraser_noise_fill_has_the_crops_mean_and_spread() -> None:
    gen = torch.Generator().manual_seed(0)
    images = 3.0 + 2.0 * torch.randn(1, 1, 128, 128, generator=gen)
    box = torch.tensor([[0.0, 0.0, 0.75, 0.75]])
    erased = TargetEraser([0.0], [1.0], mode="noise")(images, box, torch.tensor([True]), generator=gen)
    fill = erased[..., :96, :96]
    assert float(fill.mean()) == pytest.approx(float(images.mean()), abs=0.05)
    assert float(fill.std()) == pytest.approx(float(images.std()), rel=0.05)
    assert not torch.equal(fill, images[..., :96, :96])


def test_eraser_zero_fill_is_black_in_pixel_space() -> None:
    erased = TargetEraser(MEAN, STD, mode="zero")(torch.zeros(1, 3, 4, 4), torch.tensor([[0.0, 0.0, 1.0, 1.0]]),
                                                  torch.tensor([True]))
    pixels = erased * torch.tensor(STD).view(1, 3, 1, 1) + torch.tensor(MEAN).view(1, 3, 1, 1)
    torch.testing.assert_close(pixels, torch.zeros_like(pixels), atol=1e-6, rtol=0)


def test_box_filter_equals_a_border_clipped_average_pool_per_sample_radius() -> None:
    images = torch.randn(4, 3, 20, 17, generator=torch.Generator().manual_seed(0))
    radii = torch.tensor([0, 1, 4, 12])
    filtered = box_filter(images, radii)
    for b, radius in enumerate(radii.tolist()):
        expected = F.avg_pool2d(images[b:b + 1], 2 * radius + 1, stride=1, padding=radius, count_include_pad=False)
        torch.testing.assert_close(filtered[b:b + 1], expected)


def test_eraser_blur_fill_is_the_box_filtered_crop_inside_the_box() -> None:
    images = torch.randn(1, 3, 32, 32, generator=torch.Generator().manual_seed(1))
    boxes = torch.tensor([[0.25, 0.25, 0.25, 0.125]])
    erased = TargetEraser(MEAN, STD, mode="blur")(images, boxes, torch.tensor([True]))
    expected = F.avg_pool2d(images, 17, stride=1, padding=8, count_include_pad=False)  # radius = larger side, 8 px
    torch.testing.assert_close(erased[0, :, 8:12, 8:16], expected[0, :, 8:12, 8:16])


def test_cmrtrack_outputs_shapes_and_ranges() -> None:
    torch.manual_seed(0)
    model = CMR.build_model(tiny_cfg(), training=True)
    z, x, h = inputs()
    with torch.no_grad():
        out = model(z, x, h, history_counterfactual=h.flip(-1))
    assert out["pred_boxes"].shape == (2, 1, 4)
    for key in ("score_map", "score_map_app", "motion_map", "motion_map_cf"):
        assert out[key].shape == (2, 1, 16, 16), key
        assert 0.0 <= float(out[key].min()) and float(out[key].max()) <= 1.0, key
    assert out["diff_map"].shape == (2, 1, 128, 128)
    assert out["reliability"].shape == (2, 1)
    assert out["size_map"].shape == (2, 2, 16, 16) and out["offset_map"].shape == (2, 2, 16, 16)
    assert out["backbone_feat"].shape == (2, 64 + 256, 96)


def test_no_counterfactual_map_without_counterfactual_input() -> None:
    model = CMR.build_model(tiny_cfg(), training=False).eval()
    calls = []
    model.motion_encoder.register_forward_hook(lambda *args: calls.append(1))
    out = model(*inputs())
    assert "motion_map_cf" not in out and len(calls) == 1


def test_a_given_difference_map_replaces_the_history() -> None:
    torch.manual_seed(0)
    model = CMR.build_model(tiny_cfg(), training=False).eval()
    z, x, h = inputs()
    with torch.no_grad():
        from_history = model(z, x, h)
        from_diff = model(z, x, diff=from_history["diff_map"])
    for key in ("pred_boxes", "score_map", "motion_map", "reliability"):
        assert torch.equal(from_history[key], from_diff[key]), key
    for bad in ({}, {"history": h, "diff": from_history["diff_map"]}):
        with pytest.raises(ValueError, match="exactly one of history and diff"):
            model(z, x, **bad)


def test_a_given_motion_map_replaces_the_encoders_downstream() -> None:
    torch.manual_seed(0)
    model = CMR.build_model(tiny_cfg(), training=False).eval()
    z, x, h = inputs()
    with torch.no_grad():
        own = model(z, x, h)
        same = model(z, x, h, motion=own["motion_map"])
        given = generate_heatmap(torch.tensor([[0.1, 0.2, 0.1, 0.1], [0.6, 0.5, 0.2, 0.1]]), 16).unsqueeze(1)
        oracle = model(z, x, h, motion=given)
    for key in ("pred_boxes", "score_map", "reliability"):
        assert torch.equal(own[key], same[key]), key
    assert torch.equal(oracle["motion_map"], given) and torch.equal(oracle["diff_map"], own["diff_map"])
    assert not torch.allclose(oracle["score_map"], own["score_map"])
    assert not torch.allclose(oracle["score_map_app"], own["score_map_app"])  # the token modulation saw it
    with pytest.raises(ValueError, match="a given motion map has no counterfactual partner"):
        model(z, x, h, history_counterfactual=h, motion=given)


def test_alpha_and_beta_zero_reproduce_the_baseline() -> None:
    torch.manual_seed(0)
    model = CMR.build_model(tiny_cfg("MODEL.CMR.ALPHA=0", "MODEL.CMR.BETA=0"), training=False).eval()
    baseline = build_ostrack(get_script("ostrack").load_config("vit_tiny_synth"), training=False).eval()
    result = baseline.load_state_dict(model.state_dict(), strict=False)
    assert not result.missing_keys and all(k.startswith(("motion_encoder.", "score_fusion.", "difference."))
                                           for k in result.unexpected_keys)
    z, x, h = inputs()
    with torch.no_grad():
        ours, theirs = model(z, x, h), baseline(z, x)
    for key in ("pred_boxes", "score_map", "size_map", "offset_map", "backbone_feat"):
        assert torch.equal(ours[key], theirs[key]), key


def test_token_modulation_changes_search_tokens_only() -> None:
    torch.manual_seed(0)
    model = CMR.build_model(tiny_cfg("MODEL.CMR.ALPHA=0.5", "MODEL.CMR.SCORE_FUSION=False"), training=False).eval()
    z, x, h = inputs()
    with torch.no_grad():
        out = model(z, x, h)
        feat = model.forward_backbone(z, x)
        fmap = model.search_feature_map(feat) * (1 + 0.5 * out["motion_map"])
        expected = model.forward_head(fmap)
    torch.testing.assert_close(out["score_map"], expected["score_map"])
    assert torch.equal(out["backbone_feat"], feat)


CF_OFF = {"MODEL.CMR.COUNTERFACTUAL": False, "TRAIN.CF_WEIGHT": 0.0, "TRAIN.CF_BG_WEIGHT": 0.0}
ABLATIONS = {  # name: (every config value it changes, a check of the model and training actor it builds)
    "no_counterfactual": (CF_OFF, lambda m, a: a.eraser is None and m.score_fusion.reliability is not None),
    "no_token_modulation": ({"MODEL.CMR.TOKEN_MODULATION": False}, lambda m, a: m.alpha == 0.0),
    "no_score_fusion": ({"MODEL.CMR.SCORE_FUSION": False, "TRAIN.FUSION_WEIGHT": 0.0, "TRAIN.REL_WEIGHT": 0.0},
                        lambda m, a: m.score_fusion is None),
    "no_reliability_supervision": ({"TRAIN.REL_WEIGHT": 0.0},
                                   lambda m, a: m.score_fusion.reliability is not None and a.eraser is not None),
    "raw_difference": ({**CF_OFF, "MODEL.CMR.MOTION_SOURCE": "raw_difference", "MODEL.CMR.RELIABILITY": "fixed",
                        "TRAIN.MOTION_WEIGHT": 0.0, "TRAIN.REL_WEIGHT": 0.0},
                       lambda m, a: isinstance(m.motion_encoder, RawDifferenceMotion)
                       and m.score_fusion.reliability is None and a.eraser is None),
    "supervised_motion": ({**CF_OFF, "MODEL.CMR.RELIABILITY": "fixed", "TRAIN.REL_WEIGHT": 0.0},
                          lambda m, a: isinstance(m.motion_encoder, MotionEvidenceEncoder)
                          and m.score_fusion.reliability is None and a.eraser is None),
    "fusion_without_reliability": ({"MODEL.CMR.RELIABILITY": "fixed", "TRAIN.REL_WEIGHT": 0.0},
                                   lambda m, a: m.score_fusion.reliability is None and a.eraser is not None),
    **{f"erase_{mode}": ({"MODEL.CMR.ERASE_MODE": mode}, lambda m, a, mode=mode: a.eraser.mode == mode)
       for mode in ("zero", "noise", "blur", "local_mean")},
}


@pytest.mark.parametrize("name", sorted(ABLATIONS))
def test_ablation_configs_switch_what_they_claim_and_nothing_else(name: str) -> None:
    changes, check = ABLATIONS[name]
    cfg = CMR.load_config(f"ablations/{name}")
    ours, full = flatten(cfg.to_dict()), flatten(tiny_cfg().to_dict())
    assert {k: v for k, v in ours.items() if full[k] != v} == changes
    model = CMR.build_model(cfg, training=False)
    assert check(model, CMRTrackActor(model, cfg))


@pytest.mark.parametrize("config", ["vitb_256", "vit_tiny_synth"])
def test_cmrtrack_configs_equal_the_baseline_outside_the_plugin(config: str) -> None:
    ours = CMR.load_config(config).to_dict()
    theirs = get_script("ostrack").load_config(config).to_dict()
    plugin_train = {"MOTION_WEIGHT", "CF_WEIGHT", "CF_BG_WEIGHT", "REL_WEIGHT", "FUSION_WEIGHT"}
    assert ours["DATA"] == theirs["DATA"]
    assert {k: v for k, v in ours["TRAIN"].items() if k not in plugin_train} == theirs["TRAIN"]
    assert {k: v for k, v in ours["TEST"].items() if k not in {"HISTORY_MODE", "WINDOW_ON", "RELIABILITY"}} \
        == theirs["TEST"]
    assert {k: v for k, v in ours["MODEL"].items() if k != "CMR"} == theirs["MODEL"]


def test_invalid_plugin_choice_names_the_key() -> None:
    with pytest.raises(ConfigError, match="MODEL.CMR.MOTION_SOURCE"):
        CMR.build_model(tiny_cfg("MODEL.CMR.MOTION_SOURCE=optical_flow"), training=False)


def test_every_ablation_config_is_checked() -> None:
    folder = REPO_ROOT / "experiments" / "cmrtrack" / "ablations"
    assert sorted(p.stem for p in folder.glob("*.yaml")) == sorted(ABLATIONS)
