"""A montage of rendered frames with their ground-truth boxes, for docs/images/synth_montage.png."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from lib.synthetic.plan import FrameRange
from lib.synthetic.render import SequenceRenderer
from lib.synthetic.simulate import simulate_sequence
from lib.utils.io import atomic_write

BOX_COLOUR = (0, 200, 0)  # BGR


def annotated_frame(seed: int, split: str, index: int, frames: FrameRange, t: int) -> np.ndarray:
    """Frame ``t`` of a sequence with its box drawn and its name, frame and attributes written on it."""
    sim = simulate_sequence(seed, split, index, frames)
    t = min(t, sim.num_frames - 1)
    image = SequenceRenderer(sim, seed, split, index).frame(t).copy()
    if sim.exist[t]:
        x, y, w, h = sim.boxes[t]
        cv2.rectangle(image, (int(x) - 2, int(y) - 2), (int(x + w) + 2, int(y + h) + 2), BOX_COLOUR, 2)
    flags = " ".join(name for name, on in sim.attributes.items() if on)
    text = f"{sim.name} #{t + 1} {'' if sim.exist[t] else 'ABSENT '}{flags}"
    cv2.putText(image, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2, cv2.LINE_AA)
    return image


def make_montage(path: str | Path, seed: int = 0, split: str = "train",
                 picks: tuple[tuple[int, int], ...] = ((0, 40), (3, 60), (4, 20), (7, 90), (10, 75), (24, 50)),
                 frames: FrameRange = FrameRange(150, 150), columns: int = 3, scale: float = 0.4) -> Path:
    """Write a PNG grid of the ``(sequence index, frame)`` picks, each scaled by ``scale``; returns the path."""
    tiles = [cv2.resize(annotated_frame(seed, split, index, frames, t), None, fx=scale, fy=scale,
                        interpolation=cv2.INTER_AREA) for index, t in picks]
    while len(tiles) % columns:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.concatenate(tiles[i:i + columns], axis=1) for i in range(0, len(tiles), columns)]
    path = Path(path)
    ok, png = cv2.imencode(".png", np.concatenate(rows, axis=0), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    if not ok:
        raise OSError(f"{path}: could not encode the montage")
    atomic_write(path, lambda f: f.write(png.tobytes()))
    return path
