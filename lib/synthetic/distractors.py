"""Distractors: static warm look-alikes (lights, hot spots) and moving birds, near or away from the target path.

Positions are world px; distances to the target are measured in the image (the camera model projects both).
A distractor is *near* the target in a frame when its image distance is below :func:`near_distance`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lib.synthetic.camera import CameraPath
from lib.synthetic.plan import IMAGE_HEIGHT, IMAGE_WIDTH
from lib.synthetic.scene import Bounds


@dataclass(frozen=True)
class LookAlike:
    """Static warm blob at world ``(x, y)`` with side ``size`` px and ``contrast`` grey levels."""

    x: float
    y: float
    size: float
    contrast: float


@dataclass(frozen=True)
class Bird:
    """Moving bird: world ``path`` (N, 2), wingspan ``size`` px, ``contrast`` grey levels, flap period in frames."""

    path: np.ndarray
    size: float
    contrast: float
    flap_period: float


def near_distance(side: np.ndarray) -> np.ndarray:
    """Image distance (px) under which a distractor counts as near a target of size ``side``: max(3 s, 30)."""
    return np.maximum(3.0 * side, 30.0)


def image_distance(camera: CameraPath, target_image: np.ndarray, world: np.ndarray) -> np.ndarray:
    """(N,) image distance from the target centre to a distractor (world ``(N, 2)``); inf when it is off-image."""
    point = camera.project(world)
    inside = (point[:, 0] >= 0) & (point[:, 0] < IMAGE_WIDTH) & (point[:, 1] >= 0) & (point[:, 1] < IMAGE_HEIGHT)
    return np.where(inside, np.linalg.norm(point - target_image, axis=1), np.inf)


def _is_far(camera: CameraPath, target_image: np.ndarray, side: np.ndarray, world: np.ndarray) -> bool:
    return bool((image_distance(camera, target_image, world) > 1.5 * near_distance(side)).all())


def place_lookalikes(rng: np.random.Generator, camera: CameraPath, target_image: np.ndarray, target_world: np.ndarray,
                     side: np.ndarray, view: Bounds, near: bool) -> list[LookAlike]:
    """Near: 2-3 blobs 1.6-2.6 sizes from the path at random frames. Else 0-3 blobs kept far from the path."""
    n = len(side)
    placed = []
    count = int(rng.integers(2, 4)) if near else int(rng.integers(0, 4))
    for _ in range(6 * count):
        if len(placed) == count:
            break
        t = int(rng.integers(n))
        if near:
            angle = rng.uniform(0, 2 * np.pi)
            offset = rng.uniform(1.6, 2.6) * side[t] + 6.0
            x, y = target_world[t] + offset / camera.zoom[t] * np.array([np.cos(angle), np.sin(angle)])
            ok = bool((image_distance(camera, target_image, np.tile([x, y], (n, 1))) > 1.2 * side).all())
        else:
            x, y = rng.uniform(view[0], view[2]), rng.uniform(view[1], view[3])
            ok = _is_far(camera, target_image, side, np.tile([x, y], (n, 1)))
        if ok:
            placed.append(LookAlike(float(x), float(y), float(side[t] * rng.uniform(0.7, 1.2)),
                                    float(rng.uniform(25.0, 90.0))))
    return placed


def _bird_path(rng: np.random.Generator, n: int, anchor: np.ndarray, anchor_frame: int) -> np.ndarray:
    """(n, 2) straight flight through ``anchor`` at ``anchor_frame`` at 1.5-5 px/frame with a gentle wave."""
    angle = rng.uniform(0, 2 * np.pi)
    velocity = rng.uniform(1.5, 5.0) * np.array([np.cos(angle), np.sin(angle)])
    t = np.arange(n, dtype=np.float64) - anchor_frame
    wave = rng.uniform(0.0, 6.0) * np.sin(2 * np.pi * t / rng.uniform(20.0, 60.0))
    return anchor + t[:, None] * velocity + wave[:, None] * np.array([-velocity[1], velocity[0]]) / np.hypot(*velocity)


def place_birds(rng: np.random.Generator, camera: CameraPath, target_image: np.ndarray, target_world: np.ndarray,
                side: np.ndarray, view: Bounds, near: bool) -> list[Bird]:
    """Near: 1-2 birds crossing 0.8-1.8 sizes from the target. Else 0-3 birds that stay far from it."""
    n = len(side)
    birds = []
    count = int(rng.integers(1, 3)) if near else int(rng.integers(0, 4))
    for _ in range(6 * count):
        if len(birds) == count:
            break
        t = int(rng.integers(n))
        if near:
            angle = rng.uniform(0, 2 * np.pi)
            offset = rng.uniform(0.8, 1.8) * side[t] / camera.zoom[t] * np.array([np.cos(angle), np.sin(angle)])
            path = _bird_path(rng, n, target_world[t] + offset, t)
            ok = True
        else:
            path = _bird_path(rng, n, np.array([rng.uniform(view[0], view[2]), rng.uniform(view[1], view[3])]), t)
            ok = _is_far(camera, target_image, side, path)
        if ok:
            birds.append(Bird(path=path, size=float(rng.uniform(3.0, 9.0)), contrast=float(rng.uniform(20.0, 70.0)),
                              flap_period=float(rng.uniform(4.0, 10.0))))
    return birds


def nearest_distractor(camera: CameraPath, target_image: np.ndarray, lookalikes: list[LookAlike],
                       birds: list[Bird]) -> np.ndarray:
    """(N,) image distance from the target centre to the nearest visible distractor (inf if none)."""
    n = len(target_image)
    best = np.full(n, np.inf)
    for item in lookalikes:
        best = np.minimum(best, image_distance(camera, target_image, np.tile([item.x, item.y], (n, 1))))
    for bird in birds:
        best = np.minimum(best, image_distance(camera, target_image, bird.path))
    return best
