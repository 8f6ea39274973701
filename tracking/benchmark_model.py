"""CPU benchmark of the ViT-B 256 baseline forward (batch 1), in one run:

1. fused attention (``scaled_dot_product_attention``, ours) vs explicit ``softmax(q k^T * scale) v`` (OSTrack's
   code), same weights, fp32; the outputs must agree (max abs difference printed);
2. fp32 vs bf16 (network and inputs cast to bf16) forward of the baseline;
3. a plain ViT-B encoder of the same size (12 blocks + norm on 320 tokens) fp32 vs bf16.

    python tracking/benchmark_model.py [--config vitb_256] [--runs 10] [--threads N]

Prints a markdown table of median latencies; the variants are timed interleaved, run by run. On a machine shared
with other jobs use ``--threads 1``: with more threads than idle cores every parallel region waits for a
preempted thread (milliseconds per operation).
"""
from __future__ import annotations

import argparse
import copy
import functools

import _init_paths  # noqa: F401

import torch
from torch import nn

from lib.models.layers.attn import set_explicit_attention
from lib.registry import get_script
from lib.utils.errors import CmrError, ConfigError, run_cli
from profile_model import interleaved_latency_ms, model_inputs

_CPU = torch.device("cpu")
_TOLERANCE = 1e-4


def max_abs_diff(a: dict[str, torch.Tensor], b: dict[str, torch.Tensor]) -> float:
    """Largest absolute difference over the tensors both output dicts hold."""
    return max(float((a[k].float() - b[k].float()).abs().max()) for k in a if k in b)


def forward_with_attention(model: nn.Module, inputs: tuple, explicit: bool) -> dict[str, torch.Tensor]:
    """``model(*inputs)`` with explicit (True) or fused attention. Both variants run on the same module, so
    they share the weights' memory and a timing difference is the attention's alone."""
    set_explicit_attention(model, explicit)
    return model(*inputs)


class Encoder(nn.Module):
    """The blocks and final norm of a ViT backbone, applied to a token sequence (B, N, C) -> (B, N, C)."""

    def __init__(self, backbone: nn.Module) -> None:
        super().__init__()
        self.blocks = backbone.blocks
        self.norm = backbone.norm

    def forward(self, tokens: torch.Tensor) -> torch.Tensor:
        return self.norm(self.blocks(tokens))


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--config", default="vitb_256", help="experiments/ostrack/<config>.yaml")
    parser.add_argument("--runs", type=int, default=10)
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--threads", type=int, default=0, help="torch CPU threads (0: torch's default)")
    return parser.parse_args()


def main() -> int:
    args = parse_args()
    if args.runs < 1 or args.warmup < 0:
        raise ConfigError("--runs must be >= 1 and --warmup >= 0")
    if args.threads > 0:
        torch.set_num_threads(args.threads)
    spec = get_script("ostrack")
    cfg = spec.load_config(args.config)
    torch.manual_seed(0)
    model = spec.build_model(cfg, training=False).eval()
    inputs = model_inputs(model, cfg.DATA.TEMPLATE.SIZE, cfg.DATA.SEARCH.SIZE, _CPU)

    with torch.inference_mode():
        fused_out = model(*inputs)
        set_explicit_attention(model, True)
        explicit_out = model(*inputs)
        set_explicit_attention(model, False)
    diff = max_abs_diff(fused_out, explicit_out)
    if diff > _TOLERANCE:
        raise CmrError(f"fused and explicit attention disagree: max abs diff {diff:.2e} > {_TOLERANCE:g}")
    bf16_model = copy.deepcopy(model).to(torch.bfloat16)
    bf16_inputs = tuple(t.to(torch.bfloat16) for t in inputs)
    tokens = torch.randn(1, fused_out["backbone_feat"].shape[1], model.backbone.embed_dim)
    encoder, bf16_encoder = Encoder(model.backbone), Encoder(bf16_model.backbone)
    ms = interleaved_latency_ms({
        "explicit": functools.partial(forward_with_attention, model, inputs, True),
        "fused": functools.partial(forward_with_attention, model, inputs, False),
        "bf16": functools.partial(bf16_model, *bf16_inputs),
        "enc_fp32": functools.partial(encoder, tokens),
        "enc_bf16": functools.partial(bf16_encoder, tokens.to(torch.bfloat16)),
    }, _CPU, args.runs, args.warmup)
    explicit_ms, fused_ms, bf16_ms, enc_fp32_ms, enc_bf16_ms = (
        ms[k] for k in ("explicit", "fused", "bf16", "enc_fp32", "enc_bf16"))

    print(f"{args.config}, batch 1, {torch.get_num_threads()} CPU threads, median of {args.runs} runs; "
          f"fused vs explicit attention: max abs diff {diff:.2e}")
    print("| network | variant | ms | speed-up |")
    print("|---|---|---:|---:|")
    print(f"| OSTrack ViT-B 256 | explicit attention, fp32 | {explicit_ms:.1f} | 1.00x |")
    print(f"| OSTrack ViT-B 256 | SDPA attention, fp32 | {fused_ms:.1f} | {explicit_ms / fused_ms:.2f}x |")
    print(f"| OSTrack ViT-B 256 | SDPA attention, bf16 | {bf16_ms:.1f} | {fused_ms / bf16_ms:.2f}x vs fp32 |")
    print(f"| ViT-B encoder, {tokens.shape[1]} tokens | fp32 | {enc_fp32_ms:.1f} | 1.00x |")
    print(f"| ViT-B encoder, {tokens.shape[1]} tokens | bf16 | {enc_bf16_ms:.1f} | "
          f"{enc_fp32_ms / enc_bf16_ms:.2f}x vs fp32 |")
    return 0


if __name__ == "__main__":
    run_cli(main)
