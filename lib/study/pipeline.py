"""One experiment run = train a variant with a seed, track a dataset with its checkpoint, score the results.

Every step is resumable: training resumes from the newest complete checkpoint (and does nothing when the last
epoch is there), tracking skips sequences with complete result files, generation keeps complete sequences. Each
run owns a folder ``<save_dir>`` that holds ``checkpoints/``, ``logs/`` and ``test/`` exactly as
``tracking/train.py`` and ``tracking/test.py`` lay them out, so every step can also be rerun by hand with
``--save_dir <save_dir>``.
"""
from __future__ import annotations

import json
import logging
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

from lib.config.core import ConfigNode
from lib.registry import REPO_ROOT, get_script
from lib.synthetic.target import DEFAULT_CROSSOVER
from lib.synthetic.writer import CONFIG_FILE, parse_frames, read_config
from lib.test.evaluation.datasets import Sequence, get_dataset
from lib.test.evaluation.running import run_dataset
from lib.test.evaluation.tracker import Tracker
from lib.test.analysis.results_io import tracker_dir
from lib.test.parameter import build_parameters, config_label, default_checkpoint
from lib.train.admin.environment import env_settings
from lib.train.train_script import TrainRequest, run as run_training
from lib.utils.antiuav_io import INCOMPLETE_MARKER, LABEL_FILE
from lib.utils.errors import CmrError, ConfigError
from lib.utils.io import atomic_write_json

LOGGER = logging.getLogger("lib.study")
BENCHMARK_SPLITS = {"train": 40, "val": 8, "test": 20}
"""Sequences per split of the built-in synthetic benchmark that the demo and the study train and score on."""
BENCHMARK_FRAMES = "150"
"""Frames per sequence of the built-in benchmark (``make_synthetic.py --frames``)."""
STUDY_BENCHMARK_SEED = 0
"""Generator seed of the built-in benchmark that the study trains and scores on (the demo takes ``--seed``)."""
RUN_DATA_FILE = "synth_ir_root.json"
"""In a run folder: the benchmark folder that the run trains on (:func:`claim_data`)."""


@dataclass(frozen=True)
class Run:
    """A variant (script, experiment config, overrides) trained with one seed in its own ``save_dir``."""

    name: str
    script: str
    config: str
    seed: int
    save_dir: Path
    cfg_options: tuple[str, ...] = field(default_factory=tuple)

    def cfg(self) -> ConfigNode:
        """The run's merged configuration."""
        return get_script(self.script).load_config(self.config, list(self.cfg_options))

    def checkpoint(self, epoch: int) -> Path:
        """The run's checkpoint file of ``epoch`` (OSTrack's ``<prefix>_ep0012.pth.tar`` under ``save_dir``)."""
        return default_checkpoint(self.script, self.config, epoch, self.save_dir)

    def results_folder(self, dataset: str, run_id: int | None) -> Path:
        """The run's absolute folder of result files for ``dataset`` tracked as ``run_id`` (the folder a
        :class:`Tracker` with that run id writes under ``save_dir``)."""
        return tracker_dir(self.script, config_label(self.config), dataset, self.save_dir, run_id).resolve()


def benchmark_complete(root: Path, splits: dict[str, int]) -> bool:
    """``root`` holds at least the requested number of labelled sequences in each split and is not being
    generated."""
    if (root / INCOMPLETE_MARKER).exists():
        return False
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


def check_generation(root: Path, seed: int, frames: str) -> None:
    """ConfigError when the ``synth_config.json`` of ``root`` records another generator seed or frame range than
    ``seed`` and ``frames`` (``make_synthetic.py --frames`` syntax); a folder without one is taken as it is."""
    if not (root / CONFIG_FILE).is_file():
        return
    found, wanted = read_config(root), parse_frames(frames)
    if (found.seed, found.frames) != (seed, wanted):
        raise ConfigError(f"{root / CONFIG_FILE}: the benchmark at {root} was generated with seed {found.seed} and "
                          f"frames {found.frames.lo}:{found.frames.hi}, not seed {seed} and frames {frames}; "
                          "use another folder")


def ensure_benchmark(root: Path, splits: dict[str, int], frames: str, seed: int,
                     crossover: str = DEFAULT_CROSSOVER) -> None:
    """Generate the synthetic benchmark at ``root`` with ``tracking/make_synthetic.py`` (crossover model
    ``crossover``) unless it is complete (the generator itself resumes an interrupted generation). A complete one
    must have been generated with ``seed``, ``frames`` and ``crossover`` (ConfigError otherwise)."""
    if benchmark_complete(root, splits):
        check_crossover_model(root, crossover)
        check_generation(root, seed, frames)
        LOGGER.info("synthetic benchmark found at %s", root)
        return
    spec = ",".join(f"{split}={count}" for split, count in splits.items())
    cmd = [sys.executable, str(REPO_ROOT / "tracking" / "make_synthetic.py"), "--out", str(root), "--seed", str(seed),
           "--splits", spec, "--frames", frames, "--crossover", crossover]
    LOGGER.info("generating the synthetic benchmark: %s", " ".join(cmd[1:]))
    if subprocess.run(cmd, check=False).returncode != 0:
        raise CmrError(f"generating the synthetic benchmark at {root} failed (see the message above)")


def claim_data(run: Run, data: Path) -> None:
    """Record in ``<save_dir>/synth_ir_root.json`` (:data:`RUN_DATA_FILE`) that ``run`` trains on the benchmark
    ``data``; ConfigError when the folder already belongs to a run on another benchmark (its checkpoints and
    results would be reused)."""
    path = run.save_dir / RUN_DATA_FILE
    data = str(data.resolve())
    if path.is_file():
        try:
            found = json.loads(path.read_text())["synth_ir_dir"]
        except (OSError, json.JSONDecodeError, KeyError, TypeError) as err:
            raise ConfigError(f"{path}: unreadable run record ({err}); move the folder away") from err
        if found != data:
            raise ConfigError(f"{path}: {run.save_dir} holds a run on the benchmark {found}, not {data}; use another "
                              "output folder")
        return
    atomic_write_json(path, {"synth_ir_dir": data}, indent=1)


def train(run: Run, data: Path | None = None) -> Path:
    """Train ``run`` (resuming) on the ``SYNTH_IR_*`` datasets under ``data`` (default
    ``env_settings().synth_ir_dir``); return its last checkpoint. See :func:`claim_data`."""
    data = env_settings().synth_ir_dir if data is None else data
    claim_data(run, data)
    run_training(TrainRequest(script=run.script, config=run.config, save_dir=run.save_dir.resolve(), seed=run.seed,
                              cfg_options=run.cfg_options, synth_ir_dir=data))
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
