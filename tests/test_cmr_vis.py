"""tracking/vis_responses.py's engine: panels of X_t, D_t, M_t, S_t and S_final for chosen frames."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from lib.registry import get_script
from lib.test.analysis.responses import _extent, _peak, collect_responses, write_responses
from lib.test.evaluation.datasets import get_dataset
from lib.utils.errors import ConfigError


def tracker(script: str):
    torch.manual_seed(0)
    spec = get_script(script)
    params = spec.parameters_fn()("vit_tiny_synth", checkpoint="unused.pth.tar", device="cpu")
    return spec.tracker_class()(params, network=spec.build_model(params.cfg, training=False))


def test_panels_for_the_chosen_frames(tiny_antiuav: Path, tmp_path: Path) -> None:
    sequence = get_dataset("synth_ir_test", root=tiny_antiuav)[0]
    responses = collect_responses(sequence, tracker("cmrtrack"), [3, 6], baseline=tracker("ostrack"))
    assert [r.frame for r in responses] == [3, 6]
    for r in responses:
        assert r.crop.shape == (128, 128)
        assert r.maps["diff_map"].shape == (128, 128) and r.maps["score_map"].shape == (16, 16)
        assert r.gt_centre is not None and r.baseline_centre is not None
    paths = write_responses(responses, tmp_path, sequence.name, "cmrtrack:vit_tiny_synth")
    assert [p.name for p in paths] == [f"{sequence.name}_000003.png", f"{sequence.name}_000006.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and p.stat().st_size > 10_000 for p in paths)


def test_frames_outside_the_tracked_range_are_refused(tiny_antiuav: Path) -> None:
    sequence = get_dataset("synth_ir_test", root=tiny_antiuav)[0]
    with pytest.raises(ConfigError, match="--frames"):
        collect_responses(sequence, tracker("cmrtrack"), [1, 99])


def test_a_network_without_a_motion_branch_is_refused_and_the_hook_removed(tiny_antiuav: Path) -> None:
    sequence = get_dataset("synth_ir_test", root=tiny_antiuav)[0]
    baseline = tracker("ostrack")
    with pytest.raises(ConfigError, match="no diff_map, motion_map, score_map_app"):
        collect_responses(sequence, baseline, [3])
    assert not baseline.network._forward_hooks


def test_grid_maps_are_drawn_around_the_points_their_cells_stand_for() -> None:
    grid = np.zeros((16, 16))
    grid[2, 3] = 1.0
    assert _peak(grid, 128).tolist() == [24.0, 16.0]  # cell (row 2, col 3) of 8-pixel cells: the point (24, 16)
    assert _extent(grid, 128) == (-4.0, 124.0, 124.0, -4.0)
    assert _extent(np.zeros((128, 128)), 128) == (0.0, 128.0, 128.0, 0.0)
