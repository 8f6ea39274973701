"""One experiment run = train a variant with a seed, track a dataset with its checkpoint, score the results.

Every step is resumable: training resumes from the newest complete checkpoint (and does nothing when the last
epoch is there), tracking skips sequences with complete result files, generation keeps complete sequences. Each
run owns a folder ``<save_dir>`` that holds ``checkpoints/``, ``logs/`` and ``test/`` exactly as
``tracking/train.py`` and ``tracking/test.py`` lay them out, so every step can also be rerun by hand with
``--save_dir <save_dir>``.
"""
from __future__ import annotations

import logging
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from lib.registry import REPO_ROOT, get_script
from lib.synthetic.target import DEFAULT_CROSSOVER
from lib.synthetic.writer import CONFIG_FILE, read_config
from lib.test.evaluation.datasets import Sequence, get_dataset
from lib.test.evaluation.running import run_dataset
from lib.test.evaluation.tracker import Tracker
from lib.test.parameter import build_parameters, default_checkpoint
from lib.train.train_script import TrainRequest, run as run_training
from lib.utils.antiuav_io import LABEL_FILE
from lib.utils.errors import CmrError, ConfigError

LOGGER = logging.getLogger("lib.study")
BENCHMARK_SPLITS = {"train": 40, "val": 8, "test": 20}
"""Sequences per split of the built-in synthetic benchmark that the demo and the study train and score on."""
BENCHMARK_FRAMES = "150"
"""Frames per sequence of the built-in benchmark (``make_synthetic.py --frames``)."""


@dataclass(frozen=True)
class Run:
    """A variant (script, experiment config, overrides) trained with one seed in its own ``save_dir``."""

    name: str
    script: str
    config: str
    seed: int
    save_dir: Path
    cfg_options: tuple[str, ...] = field(default_factory=tuple)

    def cfg(self):
        """The run's merged configuration."""
        return get_script(self.script).load_config(self.config, list(self.cfg_options))

    def checkpoint(self, epoch: int) -> Path:
        return default_checkpoint(self.script, self.config, epoch, self.save_dir)


def benchmark_complete(root: Path, splits: dict[str, int]) -> bool:
    """``root`` holds at least the requested number of labelled sequences in each split."""
    return all(len(list((root / split).glob(f"*/{LABEL_FILE}"))) >= count for split, count in splits.items())


def check_crossover_model(root: Path, crossover: str) -> None:
    """ConfigError when the benchmark at ``root`` was not generated with the crossover model ``crossover``: its
    ``synth_config.json`` records another one, or it has none (a folder not written by the generator, accepted
    for the default model only)."""
    if not (root / CONFIG_FILE).is_file():
        if crossover != DEFAULT_CROSSOVER:
            raise ConfigError(f"{root}: no {CONFIG_FILE}, so not a benchmark with {crossover!r} crossovers")
        return
    found = read_config(root).crossover
    if found != crossover:
        raise ConfigError(f"{root / CONFIG_FILE}: the benchmark at {root} has {found!r} crossovers, this option "
                          f"needs {crossover!r}")


def ensure_benchmark(root: Path, splits: dict[str, int], frames: str, seed: int,
                     crossover: str = DEFAULT_CROSSOVER) -> None:
    """Generate the synthetic benchmark at ``root`` with ``tracking/make_synthetic.py`` (crossover model
    ``crossover``) unless it is complete (the generator itself resumes an interrupted generation)."""
    if benchmark_complete(root, splits):
        check_crossover_model(root, crossover)
        LOGGER.info("synthetic benchmark found at %s", root)
        return
    spec = ",".join(f"{split}={count}" for split, count in splits.items())
    cmd = [sys.executable, str(REPO_ROOT / "tracking" / "make_synthetic.py"), "--out", str(root), "--seed", str(seed),
           "--splits", spec, "--frames", frames, "--crossover", crossover]
    LOGGER.info("generating the synthetic benchmark: %s", " ".join(cmd[1:]))
    if subprocess.run(cmd, check=False).returncode != 0:
        raise CmrError(f"generating the synthetic benchmark at {root} failed (see the message above)")


def train(run: Run) -> Path:
    """Train ``run`` (resuming); return its last checkpoint."""
    run_training(TrainRequest(script=run.script, config=run.config, save_dir=run.save_dir.resolve(), seed=run.seed,
                              cfg_options=run.cfg_options))
    return run.checkpoint(run.cfg().TRAIN.EPOCH)


def track(run: Run, dataset: str, sequences: list[Sequence], epoch: int, precision: str = "fp32",
          threads: int = 0, run_id: int | None = None) -> Path:
    """Track ``sequences`` of ``dataset`` with the checkpoint of ``epoch``; return the results folder.

    Raises:
        CmrError: a sequence failed (its one-line error is in the message).
    """
    params = build_parameters(run.script, run.config, list(run.cfg_options), checkpoint=run.checkpoint(epoch),
                              device="cpu", precision=precision, save_dir=run.save_dir)
    tracker = Tracker(params, dataset, save_dir=run.save_dir, run_id=run_id)
    summary = run_dataset(sequences, tracker, threads=threads)
    if summary.failed:
        raise CmrError(f"{run.name}: tracking failed: {summary.describe()}")
    return tracker.results_dir


def load_split(dataset: str, root: Path) -> list[Sequence]:
    """The sequences of ``dataset`` (e.g. ``synth_ir_test``) under the benchmark ``root``."""
    return get_dataset(dataset, root=root)
