"""lib/test/analysis/reliability.py and ``tracking/motion_alignment.py --reliability``: what r_t responds to."""
from __future__ import annotations

import math

import pytest
import torch
from torch import nn

from lib.models.cmr.fusion import ScoreFusion, logit, soft_argmax
from lib.test.analysis.alignment import positive_outputs
from lib.test.analysis.reliability import (correlation, peak_centres, reliability_samples, reliability_summary,
                                           reliability_temperature, summarise)
from lib.utils.errors import ConfigError, DataError
from lib.utils.heatmap import generate_heatmap


def peaked(cells: list[tuple[int, int]], low: float = 0.01, high: float = 0.9) -> torch.Tensor:
    """(N, 1, 16, 16) maps at ``low`` with ``high`` at one (row, col) cell each."""
    maps = torch.full((len(cells), 1, 16, 16), low)
    for index, (row, col) in enumerate(cells):
        maps[index, 0, row, col] = high
    return maps


def test_peak_centres_use_the_soft_argmax_cell_convention() -> None:
    maps = peaked([(2, 5), (15, 0), (9, 13)])
    assert torch.equal(peak_centres(maps), torch.tensor([[5.5, 2.5], [0.5, 15.5], [13.5, 9.5]]) / 16)
    assert torch.allclose(peak_centres(maps), soft_argmax(logit(maps), temperature=1e-3)[:, 0])


def test_samples_measure_distances_between_the_peaks() -> None:
    heatmap = peaked([(8, 8), (8, 8)], low=0.0, high=1.0)
    out = {"score_map_app": peaked([(8, 8), (8, 8)]), "motion_map": peaked([(8, 8), (8, 11)], high=0.7),
           "reliability": torch.tensor([[0.9], [0.2]])}
    sharp = reliability_samples(out, heatmap, temperature=0.01, other_temperatures=(1.0,))
    assert sharp["r"].tolist() == pytest.approx([0.9, 0.2])
    assert sharp["p_s"].tolist() == pytest.approx([0.9, 0.9]) and sharp["p_m"].tolist() == pytest.approx([0.7, 0.7])
    assert sharp["motion_error"].tolist() == pytest.approx([0.0, 3 / 16 / math.sqrt(2.0)])
    assert sharp["d_peak"].tolist() == pytest.approx(sharp["motion_error"].tolist())
    assert sharp["d_sm"].tolist() == pytest.approx(sharp["d_peak"].tolist(), abs=1e-4)
    assert sharp["d_sm_T1"].tolist() == pytest.approx(reliability_samples(out, heatmap, 1.0)["d_sm"].tolist())
    # with T = 1 the odds of 255 background cells at 0.06 outweigh the peak's: the centre moves to the middle
    flat = reliability_samples({**out, "motion_map": peaked([(8, 8), (8, 11)], low=0.06)}, heatmap, temperature=1.0)
    assert float(flat["d_sm"][0]) < float(flat["d_sm"][1]) < 0.5 * float(sharp["d_sm"][1])


def test_summary_reports_spread_and_correlations() -> None:
    error = torch.linspace(0.0, 0.3, 10)
    samples = {"r": 1.0 - error, "d_sm": torch.full((10,), 0.02), "d_peak": 2.0 * error, "motion_error": error}
    summary = summarise(samples)
    assert summary["corr_r_error"] == pytest.approx(-1.0) and summary["corr_d_peak_error"] == pytest.approx(1.0)
    assert math.isnan(summary["corr_d_sm_error"]) and summary["d_sm_std"] == pytest.approx(0.0, abs=1e-6)
    assert summary["r_mean"] == pytest.approx(0.85) and summary["motion_error_mean"] == pytest.approx(0.15)
    assert summary["samples"] == 10.0 and "corr_motion_error_error" not in summary
    assert correlation(error, error.flip(0)) == pytest.approx(-1.0)


class FixedMaps(nn.Module):
    """A stand-in network: fixed S_t and M_t peaks, r_t from its own fusion module's reliability MLP."""

    def __init__(self, learned: bool = True) -> None:
        super().__init__()
        self.score_fusion = ScoreFusion(beta=0.5, learned_reliability=learned)

    def forward(self, template: torch.Tensor, search: torch.Tensor, history: torch.Tensor) -> dict:
        score, motion = peaked([(7, 7)] * len(search)), peaked([(7, 9)] * len(search))
        return {"score_map_app": score, "motion_map": motion,
                "reliability": self.score_fusion(score, motion)["reliability"]}


def batch(positive: list[bool]) -> dict[str, torch.Tensor]:
    images = torch.zeros(len(positive), 3, 8, 8)
    return {"template_images": images, "search_images": images, "history_images": images,
            "search_anno": torch.tensor([[0.40, 0.40, 0.1, 0.1]] * len(positive)),
            "positive": torch.tensor(positive)}


def measure_reliability(network: nn.Module, batches: list[dict[str, torch.Tensor]],
                        other_temperatures: tuple[float, ...] = ()) -> dict[str, float]:
    """What ``tracking/motion_alignment.py --reliability`` prints for ``batches``."""
    temperature = reliability_temperature(network)
    return reliability_summary(positive_outputs(network, batches), temperature, other_temperatures)


def test_measure_needs_a_learned_reliability_and_two_samples() -> None:
    torch.manual_seed(0)
    network = FixedMaps()
    assert generate_heatmap(batch([True])["search_anno"], 16)[0].argmax() == 7 * 16 + 7
    result = measure_reliability(network, [batch([True, False, True]), batch([False])], other_temperatures=(0.01,))
    assert result["samples"] == 2.0 and 0.0 < result["r_mean"] < 1.0
    assert result["motion_error_mean"] == pytest.approx(2 / 16 / math.sqrt(2.0))  # M's peak two columns from G's
    assert 0.0 < result["d_sm_mean"] < result["motion_error_mean"]  # S_t and M_t two columns apart, pulled inwards
    assert "corr_d_sm_T0.01_error" in result
    with pytest.raises(DataError, match="only one positive sample"):
        measure_reliability(network, [batch([True, False])])
    with pytest.raises(ConfigError, match="no learned reliability"):
        measure_reliability(FixedMaps(learned=False), [batch([True, True])])
