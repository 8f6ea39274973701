"""What a measurement ran on: the CPU, as far as it changes float results.

Training on CPU is deterministic under a seed on one machine, but MKL and oneDNN pick their kernels by the CPU's
vendor and instruction set, so the same code, packages and seed give weights that differ in the last bits on another
CPU, and a few hundred optimiser steps carry that into another network (docs/results.md, "The demo's table on
another CPU"). Run records and the demo's last line therefore name the CPU.
"""
from __future__ import annotations

import platform
from pathlib import Path

import torch

CPUINFO = Path("/proc/cpuinfo")


def cpu_model(cpuinfo: Path = CPUINFO) -> str:
    """The first ``model name`` of ``cpuinfo`` (Linux), else :func:`platform.processor` or the machine type."""
    try:
        for line in cpuinfo.read_text(errors="replace").splitlines():
            key, _, value = line.partition(":")
            if key.strip() == "model name" and value.strip():
                return " ".join(value.split())
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown CPU"


def cpu_description(cpuinfo: Path = CPUINFO) -> str:
    """``"<model> (<torch's CPU capability>)"``, e.g. ``"AMD EPYC (AVX512)"``."""
    return f"{cpu_model(cpuinfo)} ({torch.backends.cpu.get_cpu_capability()})"
