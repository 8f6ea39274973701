"""The cmrtrack test tracker: causal history crops, one forward pass per frame, no counterfactual input."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from lib.models.cmr.motion import DifferenceMap
from lib.registry import get_script
from lib.test.evaluation.datasets import get_dataset
from lib.test.tracker.cmrtrack import pixel_difference
from lib.test.tracker.data_utils import Preprocessor
from lib.utils.crop import CropWindow, crop_image
from lib.utils.errors import ConfigError

CMR = get_script("cmrtrack")


def make_tracker(*options: str, precision: str = "fp32"):
    torch.manual_seed(0)
    params = CMR.parameters_fn()("vit_tiny_synth", list(options), checkpoint="unused.pth.tar", device="cpu",
                                 precision=precision)
    network = CMR.build_model(params.cfg, training=False)
    calls: list[dict] = []
    network.register_forward_pre_hook(
        lambda module, args, kwargs: calls.append({"args": [a.clone() for a in args], "kwargs": dict(kwargs)}),
        with_kwargs=True)
    outputs: list[dict] = []
    network.register_forward_hook(lambda module, args, out: outputs.append(out))
    return CMR.tracker_class()(params, network=network), calls, outputs


def frames_and_box(tiny_antiuav: Path) -> tuple[list[np.ndarray], list[float]]:
    sequence = get_dataset("synth_ir_test", root=tiny_antiuav)[0]
    return list(sequence.iter_frames())[:6], sequence.labels.boxes[0].tolist()


def test_pixel_difference_equals_the_networks_difference_map() -> None:
    rng = np.random.default_rng(0)
    current, history = (rng.integers(0, 256, (24, 24, 3), dtype=np.uint8) for _ in range(2))
    cfg = CMR.parameters_fn()("vit_tiny_synth", [], checkpoint="unused.pth.tar", device="cpu").cfg
    preprocessor = Preprocessor(cfg.DATA.MEAN, cfg.DATA.STD)
    expected = DifferenceMap(cfg.DATA.STD)(preprocessor.process(current), preprocessor.process(history))
    diff = pixel_difference(current, history)
    assert diff.shape == (1, 1, 24, 24) and diff.dtype == torch.float32
    torch.testing.assert_close(diff, expected, atol=1e-6, rtol=0)
    by_hand = np.abs(current.astype(np.float64) - history).mean(axis=2) / 255.0
    np.testing.assert_allclose(diff[0, 0].numpy(), by_hand, atol=1e-6)
    assert pixel_difference(current, history, dtype=torch.bfloat16).dtype == torch.bfloat16


def test_aligned_history_of_a_static_scene_gives_no_difference(tiny_antiuav: Path) -> None:
    tracker, calls, outputs = make_tracker()
    frames, box = frames_and_box(tiny_antiuav)
    tracker.initialize(frames[0], {"init_bbox": box})
    for _ in range(3):
        tracker.track(frames[0])
    assert len(calls) == 3
    for call, out in zip(calls, outputs):
        assert float(call["kwargs"]["diff"].abs().max()) == 0.0
        assert float(out["diff_map"].abs().max()) == 0.0


def test_aligned_history_is_the_previous_frame_in_the_current_window(tiny_antiuav: Path) -> None:
    tracker, calls, _ = make_tracker()
    frames, box = frames_and_box(tiny_antiuav)
    tracker.initialize(frames[0], {"init_bbox": box})
    for k in range(1, 4):
        window = tracker.search_window()
        tracker.track(frames[k])
        _, search = calls[-1]["args"]
        assert torch.equal(search, tracker.preprocess(crop_image(frames[k], window)))
        expected = pixel_difference(crop_image(frames[k], window), crop_image(frames[k - 1], window))
        assert torch.equal(calls[-1]["kwargs"]["diff"], expected)


@pytest.mark.parametrize("mode", ["aligned", "stored"])
def test_a_new_sequence_starts_without_the_previous_sequences_history(tiny_antiuav: Path, mode: str) -> None:
    tracker, calls, _ = make_tracker(f"TEST.HISTORY_MODE={mode}")
    first, second = get_dataset("synth_ir_test", root=tiny_antiuav)
    frames = list(first.iter_frames())[:4]
    tracker.initialize(frames[0], {"init_bbox": first.labels.boxes[0].tolist()})
    for frame in frames[1:]:
        tracker.track(frame)
    frames = list(second.iter_frames())[:2]
    tracker.initialize(frames[0], {"init_bbox": second.labels.boxes[0].tolist()})
    window = tracker.search_window()
    tracker.track(frames[1])
    expected = pixel_difference(crop_image(frames[1], window), crop_image(frames[0], window))
    assert torch.equal(calls[-1]["kwargs"]["diff"], expected)


def test_stored_history_is_the_previous_search_crop(tiny_antiuav: Path) -> None:
    tracker, calls, _ = make_tracker("TEST.HISTORY_MODE=stored")
    frames, box = frames_and_box(tiny_antiuav)
    tracker.initialize(frames[0], {"init_bbox": box})
    crops = []
    for k in range(1, 5):
        window = tracker.search_window()
        crops.append(crop_image(frames[k], window))
        if k == 1:
            first_history = crop_image(frames[0], window)
        tracker.track(frames[k])
    assert torch.equal(calls[0]["kwargs"]["diff"], pixel_difference(crops[0], first_history))
    for k in range(1, 4):
        assert torch.equal(calls[k]["kwargs"]["diff"], pixel_difference(crops[k], crops[k - 1]))


def test_one_forward_per_frame_and_no_counterfactual(tiny_antiuav: Path) -> None:
    tracker, calls, outputs = make_tracker()
    frames, box = frames_and_box(tiny_antiuav)
    tracker.initialize(frames[0], {"init_bbox": box})
    results = [tracker.track(frame) for frame in frames[1:]]
    assert len(calls) == len(frames) - 1
    assert all(len(c["args"]) == 2 and set(c["kwargs"]) == {"diff"} for c in calls)
    assert all("motion_map_cf" not in out for out in outputs)
    for result in results:
        x, y, w, h = result["target_bbox"]
        assert w > 0 and h > 0 and np.isfinite([x, y, w, h]).all()
        assert 0.0 <= result["best_score"] <= 1.0


def test_bf16_tracking_keeps_the_score_fusion_in_float32(tiny_antiuav: Path) -> None:
    tracker, _, outputs = make_tracker(precision="bf16")
    network = tracker.network
    assert network.backbone.patch_embed.proj.weight.dtype == torch.bfloat16
    assert network.motion_encoder.predict.weight.dtype == torch.bfloat16
    assert all(p.dtype == torch.float32 for p in network.score_fusion.parameters())
    frames, box = frames_and_box(tiny_antiuav)
    tracker.initialize(frames[0], {"init_bbox": box})
    results = [tracker.track(frame) for frame in frames[1:]]
    assert all(np.isfinite(r["target_bbox"]).all() and len(r["target_bbox"]) == 4 for r in results)
    for out in outputs:
        assert out["score_map_app"].dtype == torch.bfloat16 and out["motion_map"].dtype == torch.bfloat16
        assert out["score_map"].dtype == torch.float32
        with torch.no_grad():
            expected = network.score_fusion(out["score_map_app"].float(), out["motion_map"].float())
        assert torch.equal(out["score_map"], expected["score_map"])


def test_unknown_history_mode_names_the_key() -> None:
    with pytest.raises(ConfigError, match="TEST.HISTORY_MODE"):
        make_tracker("TEST.HISTORY_MODE=future")
    with pytest.raises(ConfigError, match="TEST.WINDOW_ON"):
        make_tracker("TEST.WINDOW_ON=motion")


def test_window_on_appearance_leaves_the_motion_correction_unwindowed() -> None:
    final, _, _ = make_tracker()
    appearance, _, _ = make_tracker("TEST.WINDOW_ON=appearance")
    hann = final.output_window
    s_app = torch.full((1, 1, 16, 16), 0.1)
    s_app[..., 8, 8] = 0.6
    s_final = s_app.clone()
    s_final[..., 2, 3] += 0.3  # motion-aware correction far from the window centre
    out = {"score_map": s_final, "score_map_app": s_app}
    torch.testing.assert_close(final.windowed_score(out), hann * s_final)
    expected = hann * s_app + (s_final - s_app)
    torch.testing.assert_close(appearance.windowed_score(out), expected)
    assert appearance.windowed_score(out)[..., 2, 3] > final.windowed_score(out)[..., 2, 3]
    unchanged = {"score_map": s_app, "score_map_app": s_app}  # no correction: both rules agree
    torch.testing.assert_close(appearance.windowed_score(unchanged), final.windowed_score(unchanged))


def test_each_window_rule_decodes_the_box_at_the_peak_of_its_own_map() -> None:
    """A strong motion correction far from the window's centre wins with ``appearance`` (the correction is not
    windowed) and loses with ``final``; the box is read at that rule's peak cell (offsets 0, size 0.1 of the crop)."""
    s_app = torch.full((1, 1, 16, 16), 0.1)
    s_app[..., 8, 8] = 0.5
    s_final = s_app.clone()
    s_final[..., 2, 3] += 0.6
    out = {"score_map": s_final, "score_map_app": s_app, "size_map": torch.full((1, 2, 16, 16), 0.1),
           "offset_map": torch.zeros(1, 2, 16, 16)}
    window = CropWindow(x0=100.0, y0=50.0, side=64.0, out_size=128)
    for rule, (row, col) in (("final", (8, 8)), ("appearance", (2, 3))):
        tracker, _, _ = make_tracker(f"TEST.WINDOW_ON={rule}")
        box, _ = tracker.decode(out, window)
        cx, cy = 100.0 + col / 16 * 64.0, 50.0 + row / 16 * 64.0  # the cell's point in image pixels
        np.testing.assert_allclose(box, [cx - 3.2, cy - 3.2, 6.4, 6.4], atol=1e-4)


def test_window_on_appearance_tracks_and_decodes_its_own_map(tiny_antiuav: Path) -> None:
    tracker, _, outputs = make_tracker("TEST.WINDOW_ON=appearance")
    frames, box = frames_and_box(tiny_antiuav)
    tracker.initialize(frames[0], {"init_bbox": box})
    result = tracker.track(frames[1])
    out = outputs[-1]
    expected = tracker.output_window * out["score_map_app"] + (out["score_map"] - out["score_map_app"])
    assert result["best_score"] == pytest.approx(float(expected.max()))
