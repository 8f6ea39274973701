"""The main job, end to end on the built-in synthetic thermal-IR benchmark, on a laptop CPU.

``python tracking/demo.py`` generates the synthetic benchmark if it is not there (``data/synth_ir``, the same set
as ``python tracking/make_synthetic.py --out data/synth_ir --seed 0 --splits train=40,val=8,test=20 --frames
150``), trains ``ostrack`` and ``cmrtrack`` with their ``vit_tiny_synth`` configs, identical budgets and seeds,
tracks the synthetic test split with both, scores both with the Anti-UAV410 toolkit and prints the comparison
(AUC, P, P_norm, SA, fps and the differences to the baseline). Everything goes to ``output/demo/``: one folder per
tracker (``checkpoints/``, ``logs/``, ``test/`` as train.py and test.py lay them out; ``<script>__budget<b>_seed<k>``
for another ``--budget`` or ``--seed`` than the default; another ``--seed`` also generates its own benchmark,
``data/synth_ir_seed<k>``) and ``report/`` with ``performance.json``, ``report.md`` and
the plots of the last run. A second run reuses every finished step. ``--budget`` scales the number of training
samples (1.0 = the figure stated in the README).
"""
from __future__ import annotations

import argparse
import logging
import math
import time
from pathlib import Path

import _init_paths  # noqa: F401
import torch

from lib.registry import REPO_ROOT
from lib.study.pipeline import BENCHMARK_FRAMES, BENCHMARK_SPLITS, Run, ensure_benchmark, load_split, track, train
from lib.test.analysis.report import evaluate_trackers, write_report
from lib.train.admin.environment import env_settings
from lib.utils.errors import ConfigError, run_cli
from lib.utils.machine import cpu_description

LOGGER = logging.getLogger("demo")
EPOCHS = 6
SAMPLES_PER_EPOCH = 2048
SCRIPTS = ("ostrack", "cmrtrack")


def parse_args() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--budget", type=float, default=1.0,
                        help=f"scales the training samples ({EPOCHS} epochs x {SAMPLES_PER_EPOCH} samples at 1.0)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the benchmark and of both trainings")
    parser.add_argument("--out", default=str(REPO_ROOT / "output" / "demo"), help="output folder")
    parser.add_argument("--data", default=None, help="synthetic benchmark folder (default: env synth_ir_dir, "
                                                     "with _seed<k> appended for --seed k other than 0)")
    parser.add_argument("--threads", type=int, default=0, help="tracking worker processes (0: in this process)")
    return parser.parse_args()


def demo_runs(out: Path, seed: int, budget: float) -> list[Run]:
    """The two trainings, with the same data, schedule and seed; only the script differs."""
    samples = max(int(round(SAMPLES_PER_EPOCH * budget / 64)) * 64, 64)
    options = (f"TRAIN.EPOCH={EPOCHS}", f"TEST.EPOCH={EPOCHS}", f"DATA.TRAIN.SAMPLE_PER_EPOCH={samples}",
               f"TRAIN.LR_DROP_EPOCH={EPOCHS - 1}", "TRAIN.VAL_EPOCH_INTERVAL=0", "TRAIN.SAVE_INTERVAL=1")
    suffix = "" if (budget, seed) == (1.0, 0) else f"__budget{budget:g}_seed{seed}"
    return [Run(name=script, script=script, config="vit_tiny_synth", seed=seed, save_dir=out / f"{script}{suffix}",
                cfg_options=options) for script in SCRIPTS]


def default_data(seed: int) -> Path:
    """The benchmark folder of ``--seed``: ``env_settings().synth_ir_dir`` for 0, ``<it>_seed<k>`` for another."""
    root = env_settings().synth_ir_dir
    return root if seed == 0 else root.with_name(f"{root.name}_seed{seed}")


def step(index: int, total: int, title: str) -> float:
    LOGGER.info("[%d/%d] %s", index, total, title)
    return time.perf_counter()


def main() -> int:
    args = parse_args()
    if not math.isfinite(args.budget) or args.budget <= 0:
        raise ConfigError(f"--budget must be a positive number, got {args.budget}")
    out = Path(args.out).resolve()
    data = Path(args.data).resolve() if args.data else default_data(args.seed)
    runs = demo_runs(out, args.seed, args.budget)
    total = 2 + 2 * len(runs)
    started = time.perf_counter()
    step(1, total, f"synthetic benchmark at {data}")
    ensure_benchmark(data, BENCHMARK_SPLITS, BENCHMARK_FRAMES, args.seed)
    sequences = load_split("synth_ir_test", data)
    results = {}
    for k, run in enumerate(runs):
        step(2 + k, total, f"training {run.name} ({run.config}, seed {run.seed})")
        train(run, data)
    for k, run in enumerate(runs):
        step(2 + len(runs) + k, total, f"tracking synth_ir_test with {run.name}")
        results[run.name] = track(run, "synth_ir_test", sequences, EPOCHS, threads=args.threads)
    step(total, total, "scoring")
    report = evaluate_trackers(sequences, results, baseline=SCRIPTS[0], dataset="synth_ir_test")
    written = write_report(report, out / "report", sequence=sequences[0].name)
    print(report.to_markdown())
    print(f"\nwrote {len(written)} report files to {out / 'report'}; total wall time "
          f"{time.perf_counter() - started:.0f} s on {cpu_description()} with {torch.get_num_threads()} torch "
          "threads (the trained weights, and so the table, depend on both)")
    return 0


if __name__ == "__main__":
    run_cli(main)
