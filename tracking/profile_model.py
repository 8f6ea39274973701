"""Parameters, MACs and forward latency of a registered script's network.

    python tracking/profile_model.py --script ostrack --config vitb_256 [--precision fp32 bf16] [--device cpu]

MACs are counted two ways: (a) every operation, with ``torch.utils.flop_counter.FlopCounterMode`` (MACs =
FLOPs / 2, so attention products count too; the counter does not see the fused CPU attention kernel, so the
attention layers are switched to their explicit, mathematically equal form while counting), and (b) only the
``nn.Conv2d`` / ``nn.Linear`` layers, the convention of published tracker tables (OSTrack-256: 29.1 G). Latency
is the median forward time over ``--runs`` runs after ``--warmup`` runs (the precisions interleaved run by run),
batch 1, under ``torch.inference_mode``; ``bf16`` / ``fp16`` cast the network and inputs.

Inputs: a template (1, 3, DATA.TEMPLATE.SIZE^2) and a search image (1, 3, DATA.SEARCH.SIZE^2). A network that
needs more inputs defines ``profile_inputs(template, search) -> tuple``; its result is passed as ``model(*inputs)``.
"""
from __future__ import annotations

import argparse
import copy
import functools
import statistics
import time
from typing import Callable

import _init_paths  # noqa: F401

import torch
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from lib.models.layers.attn import set_explicit_attention
from lib.registry import get_script
from lib.test.parameter import PRECISIONS
from lib.utils.errors import ConfigError, run_cli


def model_inputs(model: nn.Module, template_size: int, search_size: int, device: torch.device,
                 dtype: torch.dtype = torch.float32) -> tuple[torch.Tensor, ...]:
    """Batch-1 random inputs for ``model`` (see the module docstring for ``profile_inputs``)."""
    gen = torch.Generator().manual_seed(0)
    template = torch.randn(1, 3, template_size, template_size, generator=gen).to(device, dtype)
    search = torch.randn(1, 3, search_size, search_size, generator=gen).to(device, dtype)
    profile_inputs = getattr(model, "profile_inputs", None)
    return tuple(profile_inputs(template, search)) if callable(profile_inputs) else (template, search)


def count_parameters(model: nn.Module) -> int:
    """Number of parameter elements of ``model``."""
    return sum(p.numel() for p in model.parameters())


LAYER_OPS = ("convolution", "mm", "addmm")  # what Conv2d and Linear dispatch to; attention products are bmm


def count_macs(model: nn.Module, inputs: tuple[torch.Tensor, ...]) -> tuple[int, int]:
    """Multiply-accumulates of one forward (FLOPs / 2 of ``FlopCounterMode``, bias excluded): (every operation,
    convolutions and linear layers only). Attention is computed explicitly so that its matrix products are counted
    in the first; the second counts the operations that layers dispatch to, so that a convolution written
    functionally (Phi's folded eval path) counts as the layer it is."""
    counter = FlopCounterMode(display=False)
    set_explicit_attention(model, True)
    try:
        with torch.inference_mode(), counter:
            model(*inputs)
    finally:
        set_explicit_attention(model, False)
    by_op = counter.get_flop_counts()["Global"]
    layers = sum(flops for op, flops in by_op.items() if op.__name__.split(".")[0] in LAYER_OPS)
    return counter.get_total_flops() // 2, layers // 2


def interleaved_latency_ms(forwards: dict[str, Callable[[], object]], device: torch.device, runs: int,
                           warmup: int) -> dict[str, float]:
    """Median wall time (ms) of each ``forwards`` entry over ``runs`` rounds after ``warmup`` rounds.

    Each round calls every entry once, so that a varying load on a shared machine affects all entries alike.
    """
    def sync() -> None:
        if device.type == "cuda":
            torch.cuda.synchronize(device)

    times: dict[str, list[float]] = {name: [] for name in forwards}
    with torch.inference_mode():
        for round_index in range(warmup + runs):
            for name, forward in forwards.items():
                sync()
                start = time.perf_counter()
                forward()
                sync()
                if round_index >= warmup:
                    times[name].append((time.perf_counter() - start) * 1000.0)
    return {name: statistics.median(values) for name, values in times.items()}


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--script", default="ostrack")
    parser.add_argument("--config", default="vitb_256")
    parser.add_argument("--precision", nargs="+", default=["fp32"], choices=sorted(PRECISIONS))
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu", choices=["cpu", "cuda"])
    parser.add_argument("--runs", type=int, default=30)
    parser.add_argument("--warmup", type=int, default=5)
    parser.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    parser.add_argument("--cfg-options", nargs="*", default=[], metavar="KEY=VALUE")
    return parser.parse_args()


def main() -> int:
    args = parse_args()
    if args.device == "cuda" and not torch.cuda.is_available():
        raise ConfigError("--device cuda: no CUDA device is available")
    if "fp16" in args.precision and args.device != "cuda":
        raise ConfigError("--precision fp16 is only supported with --device cuda")
    if args.runs < 1 or args.warmup < 0:
        raise ConfigError("--runs must be >= 1 and --warmup >= 0")
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    spec = get_script(args.script)
    cfg = spec.load_config(args.config, args.cfg_options)
    device = torch.device(args.device)
    model = spec.build_model(cfg, training=False).eval().to(device)
    sizes = (cfg.DATA.TEMPLATE.SIZE, cfg.DATA.SEARCH.SIZE)
    inputs = model_inputs(model, *sizes, device)
    print(f"{args.script} {args.config}: template {sizes[0]}, search {sizes[1]}, device {device}, "
          f"{torch.get_num_threads()} CPU threads")
    print(f"parameters: {count_parameters(model) / 1e6:.2f} M")
    all_ops, layers = count_macs(model, inputs)
    print(f"MACs, all operations (FlopCounterMode): {all_ops / 1e9:.2f} G")
    print(f"MACs, conv/linear layers only: {layers / 1e9:.2f} G")
    forwards = {}
    for name in args.precision:
        net = model if name == "fp32" else copy.deepcopy(model).to(PRECISIONS[name])
        typed = model_inputs(net, *sizes, device, PRECISIONS[name])
        forwards[name] = functools.partial(net, *typed)
    for name, latency in interleaved_latency_ms(forwards, device, args.runs, args.warmup).items():
        print(f"latency {name}: {latency:.1f} ms (median of {args.runs})")
    return 0


if __name__ == "__main__":
    run_cli(main)
