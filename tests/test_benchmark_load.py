"""tracking/benchmark_load.py runs both measurements end to end on tiny inputs and reports them."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

from conftest import ROOT, write_tiny_dataset

TINY = ["--script", "ostrack", "--config", "vit_tiny_synth"]


def run(*args: str, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "tracking" / "benchmark_load.py"), *args], cwd=ROOT,
                          env={**os.environ, **(env or {})}, capture_output=True, text=True, timeout=300, check=False)


def test_memory_mode_reports_readings_over_the_sequence(tmp_path: Path) -> None:
    done = run("memory", *TINY, "--frames", "30", "--every", "10", "--out", str(tmp_path))
    assert done.returncode == 0, done.stderr[-2000:]
    readings = [line for line in done.stdout.splitlines() if line.startswith("| ") and line[2].isdigit()]
    assert [r.split("|")[1].strip() for r in readings] == ["0", "10", "20", "29"]
    assert "change from frame 10 to frame 29" in done.stdout


def test_loader_mode_reports_three_rates(tmp_path: Path) -> None:
    write_tiny_dataset(tmp_path / "synth_ir", {"train": 2, "val": 1})
    done = run("loader", *TINY, "--workers", "1", "--batches", "2", "--warmup", "1",
               env={"CMRTRACK_DATA_DIR": str(tmp_path)})
    assert done.returncode == 0, done.stderr[-2000:]
    for row in ("| loader alone |", "| training step alone (batch in memory) |", "| training with the loader |"):
        assert row in done.stdout
    assert "the step waited for data" in done.stdout
