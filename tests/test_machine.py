"""The CPU description that run records and the demo name."""
from __future__ import annotations

import platform
from pathlib import Path

import torch

from lib.utils.machine import cpu_description, cpu_model


def test_the_first_model_name_of_cpuinfo_is_taken(tmp_path: Path) -> None:
    info = tmp_path / "cpuinfo"
    info.write_text("processor\t: 0\nvendor_id\t: AuthenticAMD\nmodel name\t:  AMD   EPYC 9R14\n\n"
                    "processor\t: 1\nmodel name\t: other\n")
    assert cpu_model(info) == "AMD EPYC 9R14"
    assert cpu_description(info) == f"AMD EPYC 9R14 ({torch.backends.cpu.get_cpu_capability()})"


def test_without_cpuinfo_the_platform_names_the_processor(tmp_path: Path) -> None:
    expected = platform.processor() or platform.machine() or "unknown CPU"
    assert cpu_model(tmp_path / "missing") == expected
    (tmp_path / "empty").write_text("processor\t: 0\nmodel name\t:\n")
    assert cpu_model(tmp_path / "empty") == expected
