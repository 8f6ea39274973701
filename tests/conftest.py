"""Shared test fixtures: a tiny dataset in the Anti-UAV410 layout, written in milliseconds.

``tiny_antiuav`` writes ``<tmp>/tiny/{train,val,test}/<seq>/000001.jpg ...`` with ``IR_label.json`` and
``att/<seq>.txt``: a warm square drifting over a noisy grey sky, absent (``exist`` 0, ``[]``) in a few frames.
It is deliberately simple; the realistic generator lives in ``lib/synthetic``.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


TINY_MODEL_OPTIONS = [
    "MODEL.BACKBONE.EMBED_DIM=32", "MODEL.BACKBONE.DEPTH=1", "MODEL.BACKBONE.NUM_HEADS=2", "MODEL.HEAD.NUM_CHANNELS=16",
    "DATA.SEARCH.SIZE=64", "DATA.TEMPLATE.SIZE=32", "TEST.SEARCH_SIZE=64", "TEST.TEMPLATE_SIZE=32",
    "DATA.TRAIN.DATASETS_NAME=[ANTIUAV410_train]", "DATA.VAL.DATASETS_NAME=[ANTIUAV410_val]",
    "DATA.VAL.SAMPLE_PER_EPOCH=4", "TRAIN.BATCH_SIZE=4", "TRAIN.NUM_WORKER=0", "TRAIN.PRINT_INTERVAL=2"]
"""``--cfg-options`` that shrink ``vit_tiny_synth`` to a one-block model training on ``write_tiny_dataset`` data."""


def write_tiny_sequence(seq_dir: Path, num_frames: int, size: tuple[int, int] = (160, 128), seed: int = 0,
                        absent: tuple[int, ...] = ()) -> dict:
    """Write one sequence; returns its label dict. ``size`` is (width, height)."""
    rng = np.random.default_rng(seed)
    width, height = size
    seq_dir.mkdir(parents=True, exist_ok=True)
    x, y, w, h = width * 0.4, height * 0.4, 12.0, 10.0
    vx, vy = rng.uniform(-2, 2), rng.uniform(-2, 2)
    exist, rects = [], []
    for i in range(num_frames):
        img = rng.normal(90, 6, (height, width)).clip(0, 255)
        x = float(np.clip(x + vx, 2, width - w - 2))
        y = float(np.clip(y + vy, 2, height - h - 2))
        if i in absent:
            exist.append(0)
            rects.append([])
        else:
            img[int(y):int(y + h), int(x):int(x + w)] = 200
            exist.append(1)
            rects.append([round(x, 2), round(y, 2), w, h])
        frame = np.repeat(img.astype(np.uint8)[:, :, None], 3, axis=2)
        cv2.imwrite(str(seq_dir / f"{i + 1:06d}.jpg"), frame)
    labels = {"exist": exist, "gt_rect": rects}
    (seq_dir / "IR_label.json").write_text(json.dumps(labels))
    return labels


def write_tiny_dataset(root: Path, splits: dict[str, int], num_frames: int = 12) -> Path:
    """Write ``root/<split>/seq_XXX`` for each split with the given number of sequences."""
    for s_idx, (split, count) in enumerate(splits.items()):
        for k in range(count):
            name = f"seq_{k:03d}"
            write_tiny_sequence(root / split / name, num_frames, seed=100 * s_idx + k, absent=(5,) if k % 2 else ())
            att = root / split / "att"
            att.mkdir(parents=True, exist_ok=True)
            flags = [0] * 10
            flags[1 + (k % 2) * 3] = 1
            flags[7] = 1
            (att / f"{name}.txt").write_text(",".join(map(str, flags)))
    return root


def write_json(path: Path, res: list) -> Path:
    """An Anti-UAV410 result file ``{"res": [[x, y, w, h] or [] per frame]}``."""
    path.write_text(json.dumps({"res": res}))
    return path


def write_fake_results(folder: Path, seqs: list, shift: float) -> Path:
    """Result files for ``seqs`` (``Sequence`` objects): the ground-truth boxes moved ``shift`` px to the right,
    ``[]`` where the target is absent, 10 ms per frame."""
    folder.mkdir(parents=True, exist_ok=True)
    for seq in seqs:
        res = [(box + [shift, 0, 0, 0]).tolist() if ex else [] for box, ex in zip(seq.labels.boxes, seq.labels.exist)]
        write_json(folder / f"{seq.name}.txt", res)
        (folder / f"{seq.name}_time.txt").write_text("\n".join(["0.01"] * seq.num_frames))
    return folder


def assert_refused_in_one_line(script: str, args: list[str], message: str) -> None:
    """``tracking/<script>`` with ``args`` exits non-zero, prints nothing on stdout and one stderr line with
    ``message``."""
    done = subprocess.run([sys.executable, str(ROOT / "tracking" / script), *args], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    assert done.returncode != 0 and done.stdout == ""
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1


@pytest.fixture(scope="session")
def tiny_antiuav(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Session-wide tiny dataset: train 3, val 1, test 2 sequences of 12 frames (160x128)."""
    return write_tiny_dataset(tmp_path_factory.mktemp("data") / "tiny", {"train": 3, "val": 1, "test": 2})


@pytest.fixture(scope="session")
def synth_pair(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Session-wide realistic benchmark: ``<tmp>/synth_ir/test`` with 2 generated sequences of 14 frames (seed 5)."""
    from lib.synthetic import FrameRange, generate_dataset

    root = tmp_path_factory.mktemp("synth") / "synth_ir"
    generate_dataset(root, 5, [("test", 2)], FrameRange(14, 14), progress=False)
    return root
