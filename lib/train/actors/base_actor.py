"""Base class of training actors: an actor runs the network on a batch and turns its outputs into a loss."""
from __future__ import annotations

import torch
from torch import nn

from lib.config.core import ConfigNode


class BaseActor:
    """Holds the network (possibly wrapped in DistributedDataParallel) and the config.

    Subclasses implement :meth:`forward_pass` and :meth:`compute_losses`. ``__call__`` runs the forward pass under
    whatever autocast context the trainer opened, and the losses in float32 with autocast disabled.
    """

    def __init__(self, net: nn.Module, cfg: ConfigNode) -> None:
        self.net = net
        self.cfg = cfg

    def __call__(self, data: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Loss (a scalar tensor) and its statistics (``name -> float``) for one batch."""
        out = self.forward_pass(data)
        device_type = next(iter(t for t in out.values() if torch.is_tensor(t))).device.type
        with torch.autocast(device_type=device_type, enabled=False):
            return self.compute_losses(_as_float32(out), data)

    def forward_pass(self, data: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Network outputs for the batch ``data``."""
        raise NotImplementedError

    def compute_losses(self, out: dict[str, torch.Tensor],
                       data: dict[str, torch.Tensor]) -> tuple[torch.Tensor, dict[str, float]]:
        """Loss and statistics from the network outputs ``out`` and the batch ``data``."""
        raise NotImplementedError

    def train(self, mode: bool = True) -> None:
        """Put the network in training (``True``) or evaluation mode."""
        self.net.train(mode)

    def eval(self) -> None:
        """Put the network in evaluation mode."""
        self.train(False)


def _as_float32(out: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Floating-point tensors of ``out`` cast to float32 (mixed-precision outputs), others unchanged."""
    return {k: v.float() if torch.is_tensor(v) and v.is_floating_point() else v for k, v in out.items()}
