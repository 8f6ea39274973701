"""tracking/profile_model.py: MAC counting by hand on a small network, and the command's report."""
from __future__ import annotations

import subprocess
import sys

import torch
from torch import nn

from conftest import ROOT
from lib.registry import get_script

sys.path.insert(0, str(ROOT / "tracking"))
from profile_model import count_macs, count_parameters  # noqa: E402


def test_conv_linear_macs_by_hand() -> None:
    net = nn.Sequential(nn.Conv2d(3, 8, 3, padding=1), nn.ReLU(), nn.Flatten(), nn.Linear(8 * 4 * 4, 10))
    inputs = (torch.randn(1, 3, 4, 4),)
    all_ops, layers = count_macs(net, inputs)
    assert layers == 4 * 4 * 8 * 3 * 9 + 128 * 10
    assert all_ops == 4 * 4 * 8 * 3 * 9 + 128 * 10  # FlopCounterMode counts only these here
    assert count_parameters(net) == 8 * 27 + 8 + 128 * 10 + 10


class _FunctionalConvAndProduct(nn.Module):
    """A folded (functional) convolution, as Phi's eval path, and an attention-like batched product."""

    def __init__(self) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.randn(8, 3, 3, 3))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.nn.functional.conv2d(x, self.weight * 2.0, padding=1).flatten(2)  # (1, 8, 16)
        return torch.bmm(y, y.transpose(1, 2))  # (1, 8, 8): 8 * 8 * 16 MACs


def test_functional_convolutions_count_as_layers_and_products_do_not() -> None:
    all_ops, layers = count_macs(_FunctionalConvAndProduct(), (torch.randn(1, 3, 4, 4),))
    assert layers == 4 * 4 * 8 * 3 * 9
    assert all_ops == 4 * 4 * 8 * 3 * 9 + 8 * 8 * 16


def test_command_reports_parameters_macs_and_latency() -> None:
    done = subprocess.run([sys.executable, str(ROOT / "tracking" / "profile_model.py"), "--script", "cmrtrack",
                           "--config", "vit_tiny_synth", "--runs", "1", "--warmup", "0", "--precision", "fp32"],
                          capture_output=True, text=True, timeout=120, check=False, cwd=ROOT)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    spec = get_script("cmrtrack")
    model = spec.build_model(spec.load_config("vit_tiny_synth"), training=False)
    assert f"parameters: {count_parameters(model) / 1e6:.2f} M" in lines
    assert any(line.startswith("MACs, all operations") for line in lines)
    assert any(line.startswith("MACs, conv/linear layers only") for line in lines)
    assert any(line.startswith("latency fp32: ") for line in lines)
