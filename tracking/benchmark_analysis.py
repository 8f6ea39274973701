"""Time the evaluation toolkit at the real test set's size: 120 sequences x 1500 frames x 10 trackers.

Ground truth and noisy predictions (with absent frames and empty predictions) are generated under a seed; the
results are written to JSON files in a temporary folder (not timed) and then read and scored (timed), as
``tracking/analysis_results.py`` does. Pass ``--in_memory`` to time the scoring alone. Run on one core::

    taskset -c 0 python tracking/benchmark_analysis.py
"""
import argparse
import json
import os
import tempfile
import time
from pathlib import Path

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

import _init_paths  # noqa: F401,E402

from lib.test.analysis.report import evaluate_predictions, evaluate_trackers  # noqa: E402
from lib.test.analysis.results_io import Prediction  # noqa: E402
from lib.test.evaluation.datasets import Sequence  # noqa: E402
from lib.utils.antiuav_io import ATTRIBUTES, SequenceLabels  # noqa: E402
from lib.utils.errors import run_cli  # noqa: E402


def make_sequence(rng: np.random.Generator, index: int, num_frames: int) -> Sequence:
    """A random walk of a small box, absent in about 5 % of the frames, with random attributes."""
    exist = rng.random(num_frames) > 0.05
    exist[0] = True
    xy = np.cumsum(rng.normal(0.0, 2.0, (num_frames, 2)), axis=0) + 300.0
    wh = rng.uniform(8.0, 40.0, 2) * np.ones((num_frames, 2))
    boxes = np.where(exist[:, None], np.concatenate([xy, wh], axis=1), 0.0)
    labels = SequenceLabels(exist=exist, boxes=boxes, labelled=exist.copy())
    attributes = {att: bool(flag) for att, flag in zip(ATTRIBUTES, rng.random(len(ATTRIBUTES)) > 0.6)}
    return Sequence(f"seq_{index:03d}", "benchmark", labels, attributes=attributes)


def make_prediction(rng: np.random.Generator, seq: Sequence, noise: float) -> Prediction:
    """The gt plus Gaussian noise; empty where the target is absent (mostly) and in 2 % of the other frames."""
    n = seq.num_frames
    present = np.where(seq.labels.exist, rng.random(n) > 0.02, rng.random(n) > 0.8)
    boxes = seq.labels.boxes + rng.normal(0.0, noise, (n, 4))
    boxes[:, 2:] = np.abs(boxes[:, 2:]) + 1.0
    boxes[~present] = 0.0
    return Prediction(boxes=boxes, present=present, times=rng.uniform(0.005, 0.02, n))


def write_results(folder: Path, predictions: dict[str, Prediction]) -> None:
    """Write ``<seq>.txt`` (JSON) and ``<seq>_time.txt`` for one tracker."""
    folder.mkdir(parents=True)
    for name, pred in predictions.items():
        res = [box.tolist() if p else [] for box, p in zip(np.round(pred.boxes, 3), pred.present)]
        (folder / f"{name}.txt").write_text(json.dumps({"res": res}))
        (folder / f"{name}_time.txt").write_text("\n".join(f"{t:.6f}" for t in pred.times))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sequences", type=int, default=120)
    parser.add_argument("--frames", type=int, default=1500)
    parser.add_argument("--trackers", type=int, default=10)
    parser.add_argument("--in_memory", action="store_true", help="time the scoring alone, without reading files")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    sequences = [make_sequence(rng, i, args.frames) for i in range(args.sequences)]
    predictions = {f"tracker_{t}": {s.name: make_prediction(rng, s, 1.0 + t) for s in sequences}
                   for t in range(args.trackers)}
    with tempfile.TemporaryDirectory() as tmp:
        if args.in_memory:
            start = time.perf_counter()
            report = evaluate_predictions(sequences, predictions, baseline="tracker_0", dataset="benchmark")
        else:
            folders = {name: Path(tmp) / name for name in predictions}
            for name, folder in folders.items():
                write_results(folder, predictions[name])
            start = time.perf_counter()
            report = evaluate_trackers(sequences, folders, baseline="tracker_0", dataset="benchmark")
        seconds = time.perf_counter() - start
    mode = "scoring in memory" if args.in_memory else "reading + scoring"
    print(f"{mode}: {args.sequences} sequences x {args.frames} frames x {args.trackers} trackers "
          f"in {seconds:.2f} s (AUC of tracker_0: {report.trackers['tracker_0'].overall.auc:.3f})")
    return 0


if __name__ == "__main__":
    run_cli(main)
