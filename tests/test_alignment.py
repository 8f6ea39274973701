"""lib/test/analysis/alignment.py and tracking/motion_alignment.py: where the motion map peaks against G."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from torch import nn

from conftest import write_tiny_dataset
from lib.registry import REPO_ROOT, get_script
from lib.test.analysis.alignment import alignment_stats, alignment_summary, positive_outputs
from lib.utils.errors import DataError
from lib.utils.heatmap import generate_heatmap

BOXES = torch.tensor([[0.40, 0.40, 0.12, 0.12], [0.10, 0.60, 0.2, 0.1], [0.70, 0.20, 0.1, 0.15]])


def test_stats_count_cells_between_the_peaks() -> None:
    heatmap = generate_heatmap(BOXES, 16).unsqueeze(1)
    exact = alignment_stats(heatmap, heatmap)
    assert exact["at_target"].tolist() == [1.0, 1.0, 1.0] and exact["within_one"].tolist() == [1.0, 1.0, 1.0]
    shifted = alignment_stats(torch.stack([heatmap[0].roll(1, dims=-1), heatmap[1].roll(2, dims=-2),
                                           heatmap[2].roll((1, 1), dims=(-2, -1))]), heatmap)
    assert shifted["at_target"].tolist() == [0.0, 0.0, 0.0]
    assert shifted["within_one"].tolist() == [1.0, 0.0, 1.0]
    assert float(exact["s_f"].min()) > float(shifted["s_f"].max())


class PeakAt(nn.Module):
    """A stand-in network whose motion map is 1 at one cell for every sample."""

    def forward(self, template: torch.Tensor, search: torch.Tensor, history: torch.Tensor) -> dict:
        motion = torch.zeros(search.shape[0], 1, 16, 16)
        motion[..., 7, 7] = 1.0
        return {"motion_map": motion}


def measure_alignment(network: nn.Module, batches: list[dict[str, torch.Tensor]]) -> dict[str, float]:
    """What tracking/motion_alignment.py prints: the summary over the positive samples of ``batches``."""
    return alignment_summary(positive_outputs(network, batches))


def test_measure_uses_positive_samples_only() -> None:
    batch = {"template_images": torch.zeros(3, 3, 8, 8), "search_images": torch.zeros(3, 3, 8, 8),
             "history_images": torch.zeros(3, 3, 8, 8), "search_anno": BOXES,
             "positive": torch.tensor([True, False, True])}
    empty = {**batch, "positive": torch.zeros(3, dtype=torch.bool)}
    result = measure_alignment(PeakAt(), [batch, empty, batch])
    assert result["samples"] == 4.0
    assert result["at_target"] == pytest.approx(0.5)  # box 0's centre is at cell (7, 7), box 2's is not
    with pytest.raises(DataError, match="no positive sample"):
        measure_alignment(PeakAt(), [empty])
    off_grid = {**batch, "search_anno": torch.tensor([[0.94, 0.2, 0.06, 0.1]] * 3)}  # centre rounds to cell 16
    with pytest.raises(DataError, match="no positive sample"):
        measure_alignment(PeakAt(), [off_grid])


def test_cli_prints_the_statistics_of_a_checkpoint(tmp_path: Path) -> None:
    write_tiny_dataset(tmp_path / "synth_ir", {"train": 1, "val": 1})
    options = ["DATA.VAL.SAMPLE_PER_EPOCH=64", "TRAIN.BATCH_SIZE=16", "TRAIN.NUM_WORKER=0",
               "DATA.TRAIN.SAMPLE_PER_EPOCH=64", "MODEL.CMR.MOTION_GRID=patch"]
    spec = get_script("cmrtrack")
    torch.manual_seed(0)
    network = spec.build_model(spec.load_config("vit_tiny_synth", options), training=False)
    checkpoint = tmp_path / "net.pth.tar"
    torch.save({"net": network.state_dict()}, checkpoint)
    command = [sys.executable, str(REPO_ROOT / "tracking" / "motion_alignment.py"), "cmrtrack", "vit_tiny_synth",
               "--checkpoint", str(checkpoint), "--batches", "2", "--cfg-options"]
    env = {**os.environ, "CMRTRACK_DATA_DIR": str(tmp_path)}
    done = subprocess.run(command + options, cwd=REPO_ROOT, env=env, capture_output=True, text=True, timeout=300,
                          check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    words = done.stdout.split()
    assert words[0::2] == ["at_target", "within_one", "s_f", "s_b", "samples"]
    assert 0.0 <= float(words[1]) <= float(words[3]) <= 1.0 and 0 < int(words[9]) <= 32
    both = subprocess.run(command[:-1] + ["--reliability", "--cfg-options"] + options, cwd=REPO_ROOT, env=env,
                          capture_output=True, text=True, timeout=300, check=False)
    assert both.returncode == 0, both.stderr[-2000:]
    first, second = both.stdout.splitlines()
    assert first == done.stdout.strip()  # the alignment line does not change with --reliability
    words = second.split()
    assert words[0::2] == ["r_mean", "r_std", "d_sm_mean", "d_sm_std", "motion_error_mean", "corr_r_error",
                           "corr_p_s_error", "corr_p_m_error", "corr_d_sm_error", "corr_d_peak_error", "samples"]
    assert 0.0 < float(words[1]) < 1.0 and words[-1] == done.stdout.split()[-1]  # the same samples
    for text in ("0.1,x", "0.1,0"):
        refused = subprocess.run(command[:-1] + ["--reliability", "--temperatures", text], cwd=REPO_ROOT, env=env,
                                 capture_output=True, text=True, timeout=300, check=False)
        assert refused.returncode != 0 and "--temperatures" in refused.stderr and refused.stdout == ""
    bad = subprocess.run(command + ["MODEL.CMR.MOTION_GRID=corner"], cwd=REPO_ROOT, env=env, capture_output=True,
                         text=True, timeout=300, check=False)
    assert bad.returncode != 0 and "MODEL.CMR.MOTION_GRID" in bad.stderr
