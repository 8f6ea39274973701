"""Writing a synthetic benchmark in the Anti-UAV410 layout, with resume and all-or-nothing sequences.

``<out>/<split>/<seq>/000001.jpg ...`` (640x512, 3-channel grey JPEG), ``<out>/<split>/<seq>/IR_label.json`` and
``<out>/<split>/att/<seq>.txt``. A sequence is rendered into a hidden temporary folder (``.tmp-<seq>``, ignored by
:func:`lib.utils.antiuav_io.list_sequences`), its attribute file is written atomically, and the folder is renamed
into place last (a sequence it replaces is first renamed aside to ``.old-<seq>``, then removed): a sequence folder
that exists is complete. On a rerun, complete sequences are kept and anything else is regenerated; every sequence
depends only on (seed, split, index, frames, crossover model), so the result is byte-identical. Temporary and
set-aside folders left by an interrupted run are removed, and until a run completes, the marker
``<out>/.generating`` makes every reader refuse the folder. ``<out>/synth_config.json`` records the arguments (the
crossover model only when it is not the default ``fade``); a rerun with another seed, frame range or crossover
model is refused, and so is an ``--out`` that is neither empty nor a benchmark.
"""
from __future__ import annotations

import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Iterator

import cv2
import numpy as np
from tqdm import tqdm

from lib.synthetic.plan import FrameRange
from lib.synthetic.render import SequenceRenderer
from lib.synthetic.simulate import Simulation, sequence_name, simulate_sequence
from lib.synthetic.target import CROSSOVER_TROUGHS, DEFAULT_CROSSOVER
from lib.utils.antiuav_io import (ATTRIBUTES, INCOMPLETE_MARKER, LABEL_FILE, check_sequence_name, format_attributes,
                                  list_sequences, read_label_file)
from lib.utils.errors import CmrError, DataError
from lib.utils.io import atomic_write_json, atomic_write_text

GENERATOR_VERSION = 1
CONFIG_FILE = "synth_config.json"
JPEG_QUALITY = 90
_SPLIT_ITEM = re.compile(r"^([A-Za-z0-9][A-Za-z0-9_\-]*)=(\d+)$")


def parse_splits(text: str) -> list[tuple[str, int]]:
    """``"train=40,val=8"`` -> ``[("train", 40), ("val", 8)]``; bad syntax raises CmrError naming ``--splits``."""
    splits = []
    for item in text.split(","):
        match = _SPLIT_ITEM.match(item.strip())
        if not match:
            raise CmrError(f"--splits: expected NAME=COUNT[,NAME=COUNT...], got {item.strip()!r} in {text!r}")
        name, count = match.group(1), int(match.group(2))
        if count <= 0 or name in dict(splits) or name == "att":
            raise CmrError(f"--splits: {item.strip()!r} needs a positive count and a new name other than 'att'")
        splits.append((check_sequence_name(name, "--splits"), count))
    return splits


def parse_frames(text: str) -> FrameRange:
    """``"150"`` or ``"100:300"`` (inclusive) -> FrameRange; zero, negative or reversed raise CmrError."""
    parts = text.split(":")
    if len(parts) not in (1, 2) or not all(re.fullmatch(r"[0-9]+", p.strip()) for p in parts):
        raise CmrError(f"--frames: expected N or LO:HI (positive integers), got {text!r}")
    lo, hi = int(parts[0]), int(parts[-1])
    if lo < 2 or hi < lo:
        raise CmrError(f"--frames: need at least 2 frames per sequence and LO <= HI, got {text!r}")
    return FrameRange(lo, hi)


def encode_frame(frame: np.ndarray) -> bytes:
    """JPEG bytes of an (H, W, 3) uint8 frame (quality :data:`JPEG_QUALITY`)."""
    ok, buffer = cv2.imencode(".jpg", frame, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise CmrError("JPEG encoding failed")
    return buffer.tobytes()


def iter_sequence(seed: int, split: str, index: int, frames: FrameRange) -> Iterator[tuple[np.ndarray, int, list]]:
    """Yield ``(frame, exist, gt_rect)`` per frame in memory: (H, W, 3) uint8, 0/1, ``[x, y, w, h]`` or ``[]``."""
    sim = simulate_sequence(seed, split, index, frames)
    labels = sim.label_json()
    for frame, exist, rect in zip(SequenceRenderer(sim, seed, split, index), labels["exist"], labels["gt_rect"]):
        yield frame, exist, rect


def attribute_line(sim: Simulation) -> str:
    """The attribute file content of a simulation."""
    return format_attributes([sim.attributes[name] for name in ATTRIBUTES])


def is_complete(seq_dir: Path, att_file: Path, num_frames: int) -> bool:
    """Whether ``seq_dir`` holds ``num_frames`` frames and valid labels, and its attribute file exists."""
    if not seq_dir.is_dir() or not att_file.is_file():
        return False
    frames = [seq_dir / f"{i + 1:06d}.jpg" for i in range(num_frames)]
    if not all(p.is_file() for p in frames) or (seq_dir / f"{num_frames + 1:06d}.jpg").exists():
        return False
    try:
        read_label_file(seq_dir / LABEL_FILE, num_frames=num_frames)
    except DataError:
        return False
    return True


def write_sequence(split_dir: Path, sim: Simulation, seed: int, split: str, index: int) -> None:
    """Render and write the simulated sequence ``index`` of ``split`` (replacing an incomplete one)."""
    final = split_dir / sim.name
    temp = split_dir / f".tmp-{sim.name}"
    shutil.rmtree(temp, ignore_errors=True)
    temp.mkdir(parents=True)
    for t, frame in enumerate(SequenceRenderer(sim, seed, split, index)):
        (temp / f"{t + 1:06d}.jpg").write_bytes(encode_frame(frame))
    (temp / LABEL_FILE).write_text(json.dumps(sim.label_json()))
    atomic_write_text(split_dir / "att" / f"{sim.name}.txt", attribute_line(sim))
    old = split_dir / f".old-{sim.name}"
    shutil.rmtree(old, ignore_errors=True)
    if final.exists():
        final.rename(old)
    temp.rename(final)
    shutil.rmtree(old, ignore_errors=True)


def check_crossover(model: str, where: str, error: type[CmrError] = CmrError) -> str:
    """``model`` if it names a crossover model of :data:`CROSSOVER_TROUGHS`, else ``error`` naming ``where``."""
    if model not in CROSSOVER_TROUGHS:
        raise error(f"{where}: crossover model must be one of {', '.join(CROSSOVER_TROUGHS)}, got {model!r}")
    return model


@dataclass(frozen=True)
class BenchmarkConfig:
    """The generator seed, frame range and crossover model that ``<out>/synth_config.json`` records (beside the
    generator version)."""

    seed: int
    frames: FrameRange
    crossover: str


def read_config(root: Path) -> BenchmarkConfig:
    """The config of the benchmark generated into ``root``; DataError naming the file when it is missing, malformed
    or names an unknown crossover model."""
    path = root / CONFIG_FILE
    try:
        config = json.loads(path.read_text())
        seed, (lo, hi) = int(config["seed"]), config["frames"]
        crossover = config.get("crossover", DEFAULT_CROSSOVER)
        frames = FrameRange(int(lo), int(hi))
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError) as err:
        raise DataError(f"{path}: not a synthetic benchmark config ({err})") from err
    return BenchmarkConfig(seed, frames, check_crossover(crossover, str(path), DataError))


def _check_config(out: Path, seed: int, frames: FrameRange, crossover: str) -> None:
    """Write ``synth_config.json`` or check that an existing one matches; unwritable ``out`` raises CmrError."""
    config = {"generator_version": GENERATOR_VERSION, "seed": seed, "frames": [frames.lo, frames.hi]}
    if crossover != DEFAULT_CROSSOVER:
        config["crossover"] = crossover
    path = out / CONFIG_FILE
    try:
        if not path.is_file() and out.is_dir() and any(out.iterdir()):
            raise CmrError(f"{out}: not empty and holds no {CONFIG_FILE}, so not a synthetic benchmark; use a new or "
                           "empty --out")
        if path.is_file():
            found = json.loads(path.read_text())
            if isinstance(found, dict) and found.get("crossover") == DEFAULT_CROSSOVER:
                del found["crossover"]
            if found != config:
                raise CmrError(f"{path}: output was generated with {found}, not {config}; use another --out")
            return
        out.mkdir(parents=True, exist_ok=True)
        atomic_write_json(path, config, indent=1)
    except json.JSONDecodeError as err:
        raise CmrError(f"{path}: malformed JSON ({err})") from err
    except OSError as err:
        raise CmrError(f"{out}: cannot write the output folder ({err.strerror or err})") from err


def generate_dataset(out: str | Path, seed: int, splits: list[tuple[str, int]], frames: FrameRange,
                     progress: bool = True, crossover: str = DEFAULT_CROSSOVER) -> dict[str, int]:
    """Write (or complete) the benchmark with the crossover model ``crossover``; returns ``{"written": n,
    "kept": m, "others": k}``, ``others`` counting sequences of the requested splits that an earlier, larger run
    left (they stay). While it writes, ``<out>/.generating`` (:data:`INCOMPLETE_MARKER`) exists: readers refuse
    the folder then, so an interrupted generation is not taken for a smaller benchmark (a rerun completes it)."""
    out = Path(out)
    _check_config(out, seed, frames, check_crossover(crossover, "--crossover"))
    marker = out / INCOMPLETE_MARKER
    marker.touch()
    for split, _ in splits:
        for stale in [*(out / split).glob(".tmp-*"), *(out / split).glob(".old-*")]:
            shutil.rmtree(stale, ignore_errors=True)
    jobs = [(split, index) for split, count in splits for index in range(count)]
    counts = {"written": 0, "kept": 0, "others": 0}
    for split, index in tqdm(jobs, desc="synthetic sequences", unit="seq", disable=not progress):
        split_dir = out / split
        name = sequence_name(split, index)
        sim = simulate_sequence(seed, split, index, frames, crossover)
        if is_complete(split_dir / name, split_dir / "att" / f"{name}.txt", sim.num_frames):
            counts["kept"] += 1
            continue
        write_sequence(split_dir, sim, seed, split, index)
        counts["written"] += 1
    marker.unlink()
    for split, count in splits:
        requested = {sequence_name(split, index) for index in range(count)}
        counts["others"] += len(set(list_sequences(out / split)) - requested)
    return counts
