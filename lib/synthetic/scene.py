"""Scene geometry in world px: the ground/treeline, buildings, masts and dense clouds that can hide the target.

Every foreground shape answers ``contains(x, y)`` (vectorised); the label simulation uses it for the occluded share
of the target box and the renderer rasterises the same predicate, so labels and pixels agree. Shapes other than
the staged occluder are placed where they never overlap the target's path.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

Bounds = tuple[float, float, float, float]  # (x0, y0, x1, y1) world px, x1/y1 exclusive


@dataclass(frozen=True)
class Rect:
    """Axis-aligned building or mast ``[x0, x1) x [y0, y1)``; ``kind`` is ``building``, ``mast`` or ``tower``."""

    x0: float
    y0: float
    x1: float
    y1: float
    kind: str = "building"

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return (x >= self.x0) & (x < self.x1) & (y >= self.y0) & (y < self.y1)

    def bounds(self) -> Bounds:
        return self.x0, self.y0, self.x1, self.y1


@dataclass(frozen=True)
class Ellipse:
    """Dense cloud bank: the ellipse with centre ``(cx, cy)`` and semi-axes ``(ax, ay)``."""

    cx: float
    cy: float
    ax: float
    ay: float
    kind: str = "cloud"

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return ((x - self.cx) / self.ax) ** 2 + ((y - self.cy) / self.ay) ** 2 <= 1.0

    def bounds(self) -> Bounds:
        return self.cx - self.ax, self.cy - self.ay, self.cx + self.ax, self.cy + self.ay


@dataclass(frozen=True)
class Ground:
    """Everything below ``horizon - bumps(x)``; ``bumps`` (0..``amplitude``) shapes a treeline."""

    horizon: float
    amplitude: float
    frequencies: tuple[float, float]
    phases: tuple[float, float]
    kind: str = "ground"

    def top(self, x: np.ndarray) -> np.ndarray:
        """World y of the ground's upper edge at ``x``."""
        f, p = self.frequencies, self.phases
        bumps = 0.5 * (np.abs(np.sin(f[0] * x + p[0])) + np.abs(np.sin(f[1] * x + p[1])))
        return self.horizon - self.amplitude * bumps

    def contains(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        return y >= self.top(x)

    def bounds(self) -> Bounds:
        return -np.inf, self.horizon - self.amplitude, np.inf, np.inf


Shape = Rect | Ellipse | Ground

_GRID = (np.arange(5) + 0.5) / 5.0 - 0.5  # 5 x 5 sample points across a box


def covered_fraction(shapes: list[Shape], centre: np.ndarray, size: np.ndarray) -> np.ndarray:
    """(N,) share of each box (world ``centre`` (N, 2), ``size`` (N, 2)) covered by any shape (5x5 samples)."""
    gx, gy = np.meshgrid(_GRID, _GRID)
    x = centre[:, 0, None] + size[:, 0, None] * gx.ravel()[None]
    y = centre[:, 1, None] + size[:, 1, None] * gy.ravel()[None]
    covered = np.zeros(x.shape, dtype=bool)
    for shape in shapes:
        covered |= shape.contains(x, y)
    return covered.mean(axis=1)


@dataclass(frozen=True)
class SceneLayout:
    """Foreground geometry of one sequence.

    Attributes:
        kind: ``sky``, ``treeline`` or ``buildings``.
        shapes: foreground shapes, in front of the target plane.
        occluders: indices into ``shapes`` of the staged occluders.
        view: world bounds seen by the camera over the sequence.
    """

    kind: str
    shapes: list[Shape] = field(default_factory=list)
    occluders: list[int] = field(default_factory=list)
    view: Bounds = (0.0, 0.0, 0.0, 0.0)


def view_bounds(centre: np.ndarray, zoom: np.ndarray, width: int, height: int) -> Bounds:
    """World bounds of all camera views (``centre`` (N, 2), ``zoom`` (N,))."""
    half = np.stack([width / 2.0 / zoom, height / 2.0 / zoom], axis=1)
    low, high = (centre - half).min(axis=0), (centre + half).max(axis=0)
    return float(low[0]), float(low[1]), float(high[0]), float(high[1])


def _touches_path(shape: Shape, centre: np.ndarray, size: np.ndarray, margin: float) -> bool:
    """Whether ``shape`` covers any sample of the target boxes grown by ``margin`` px."""
    return bool(covered_fraction([shape], centre, size + 2.0 * margin).max() > 0.0)


def make_ground(rng: np.random.Generator, kind: str, centre: np.ndarray, size: np.ndarray) -> Ground:
    """Ground whose treeline stays 15-60 px below the lowest target box bottom."""
    amplitude = rng.uniform(4.0, 22.0) if kind == "treeline" else rng.uniform(0.0, 4.0)
    lowest = float((centre[:, 1] + size[:, 1] / 2.0).max())
    return Ground(horizon=lowest + amplitude + rng.uniform(15.0, 60.0), amplitude=amplitude,
                  frequencies=(rng.uniform(0.02, 0.08), rng.uniform(0.1, 0.3)),
                  phases=(rng.uniform(0, np.pi), rng.uniform(0, np.pi)))


def place_structures(rng: np.random.Generator, ground: Ground, view: Bounds, centre: np.ndarray,
                     size: np.ndarray, count: int, kind: str) -> list[Rect]:
    """Up to ``count`` buildings or masts standing on the ground and clear of the target path."""
    placed = []
    for _ in range(4 * count):
        if len(placed) == count:
            break
        if kind == "mast":
            width, height = rng.uniform(3.0, 7.0), rng.uniform(60.0, 220.0)
        else:
            width, height = rng.uniform(30.0, 160.0), rng.uniform(20.0, 170.0)
        x0 = rng.uniform(view[0] - width, view[2])
        rect = Rect(x0, ground.horizon - height, x0 + width, ground.horizon + 40.0, kind)
        if not _touches_path(rect, centre, size, 6.0):
            placed.append(rect)
    return placed


def staged_occluder(rng: np.random.Generator, kind: str, ground: Ground | None, centre: np.ndarray,
                    size: np.ndarray) -> Shape:
    """Occluder covering all target boxes (world ``centre``, ``size`` over the hidden frames) with a margin.

    A building (``tower``) standing on the ground in ground scenes, a dense cloud bank in sky scenes.
    """
    margin = rng.uniform(3.0, 12.0)
    x0, y0 = (centre - size / 2.0).min(axis=0) - margin
    x1, y1 = (centre + size / 2.0).max(axis=0) + margin
    if kind != "sky" and ground is not None:
        return Rect(float(x0), float(y0), float(x1), ground.horizon + 40.0, "tower")
    cx, cy = (x0 + x1) / 2.0, (y0 + y1) / 2.0
    return Ellipse(float(cx), float(cy), float((x1 - x0) / np.sqrt(2.0)), float((y1 - y0) / np.sqrt(2.0)))
