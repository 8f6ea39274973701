"""The drone: image-plane trajectory (smooth motion, dashes, exits from the frame), size, contrast and orientation.

The target's jitter-free image centre ``Q`` (N, 2) is simulated directly in image px, so its image speed is
controlled; the camera jitter is added on top (``P = Q + jitter``) and the world position follows from the
jitter-free camera (:meth:`CameraPath.unproject_smooth`). Sizes are in image px: ``w = s * a``, ``h = s / a`` with
``s = sqrt(w * h)`` and aspect ``a`` set by the yaw.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lib.synthetic.camera import raised_cosine, smooth_noise
from lib.synthetic.plan import IMAGE_HEIGHT, IMAGE_WIDTH, SequencePlan

SIZE_FLICKER = 0.016  # per-frame log std of w and h (apparent size flicker of a warm blob)
SWEEP_SKEW = 0.7  # < 1: a size sweep lingers near its upper end


@dataclass(frozen=True)
class TargetState:
    """Per-frame target state.

    Attributes:
        path: (N, 2) jitter-free image centre ``Q`` in px (may leave the image).
        size: (N, 2) image ``(w, h)`` in px (unclipped).
        contrast: (N,) grey levels the target adds to the local background before gain (negative: inverted).
        yaw: (N,) orientation in radians (rotor layout).
    """

    path: np.ndarray
    size: np.ndarray
    contrast: np.ndarray
    yaw: np.ndarray


@dataclass(frozen=True)
class Excursion:
    """A staged event: ``ramp`` frames in, ``hold`` frames held, ``ramp`` frames out, from ``start``."""

    start: int
    ramp: int
    hold: int


def absence_length(rng: np.random.Generator) -> int:
    """Length of one staged absence in frames (log-normal, median 12, clipped to 4..30)."""
    return int(np.clip(rng.lognormal(np.log(12.0), 0.5), 4, 30))


def motion_region(scene: str, size: float) -> np.ndarray:
    """(2, 2) ``[[x_lo, y_lo], [x_hi, y_hi]]`` where the smooth path stays; above the ground in ground scenes."""
    margin = 0.6 * size + 12.0
    bottom = 0.62 if scene != "sky" else 0.92
    return np.array([[margin, margin], [IMAGE_WIDTH - margin, IMAGE_HEIGHT * bottom - margin]])


def size_path(rng: np.random.Generator, plan: SequencePlan, zoom: np.ndarray) -> np.ndarray:
    """(N, 2) ``(w, h)``: sweep or trend between ``size_lo`` and ``size_hi``, times zoom, aspect and flicker."""
    n = plan.num_frames
    t = np.arange(n) / max(n - 1, 1)
    lo, hi = np.log(plan.size_lo), np.log(plan.size_hi)
    if plan.size_trend:
        fraction = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - rng.uniform(0.0, 0.2)) / rng.uniform(0.6, 0.8), 0, 1))
        fraction = fraction if rng.random() < 0.5 else 1.0 - fraction
    else:
        phase = np.pi * rng.integers(2) + rng.uniform(-0.3, 0.3)
        fraction = (0.5 + 0.5 * np.cos(phase + 2.0 * np.pi * rng.uniform(0.5, 1.5) * t)) ** SWEEP_SKEW
    side = np.exp(lo + (hi - lo) * fraction) * zoom
    log_aspect = np.log(rng.uniform(1.05, 1.5)) + 0.12 * smooth_noise(rng, n, 0.97)[:, 0]
    flicker = SIZE_FLICKER * rng.standard_normal((n, 2))
    return np.stack([side * np.exp(log_aspect), side * np.exp(-log_aspect)], axis=1) * np.exp(flicker)


# Crossover models: the range of the trough as a fraction of the target's mean contrast. ``fade`` (the default)
# holds about a third of the crossovers near zero, where the target is invisible in a frame and in a frame
# difference alike; ``invert`` (a diagnostic benchmark, docs/synthetic.md) makes every trough an inversion of at least
# a quarter of the contrast, so the target passes through zero only on the ramps. Both take the same random draw, so
# a sequence differs between them in its crossover's depth only.
CROSSOVER_TROUGHS = {"fade": (-0.5, 0.05), "invert": (-0.5, -0.25)}
DEFAULT_CROSSOVER = "fade"


def contrast_path(rng: np.random.Generator, n: int, crossover: bool, model: str = DEFAULT_CROSSOVER) -> np.ndarray:
    """(N,) contrast: 30-90 grey levels with slow variation; a crossover dips it to a trough drawn from
    ``CROSSOVER_TROUGHS[model]`` times its mean (-0.5..0.05 for ``fade``)."""
    base = rng.uniform(30.0, 90.0) * (1.0 + 0.1 * smooth_noise(rng, n, 0.98)[:, 0])
    if not crossover:
        return base
    hold = int(n * rng.uniform(0.12, 0.4))
    ramp = max(2, int(n * rng.uniform(0.03, 0.12)))
    start = int(rng.integers(0, max(1, n - hold - ramp)))
    dip = raised_cosine(n, start, ramp, hold)
    trough = rng.uniform(*CROSSOVER_TROUGHS[model])
    return base * (1.0 - dip) + base.mean() * trough * dip


def yaw_path(rng: np.random.Generator, n: int) -> np.ndarray:
    """(N,) yaw: integrated AR(1) turn rate, up to about 0.1 rad/frame."""
    return rng.uniform(0, 2 * np.pi) + np.cumsum(rng.uniform(0.01, 0.08) * smooth_noise(rng, n, 0.95)[:, 0])


def _reflect(value: float, lo: float, hi: float) -> tuple[float, bool]:
    """Mirror ``value`` into ``[lo, hi]``; the flag says whether it was mirrored."""
    if value < lo:
        return min(2 * lo - value, hi), True
    if value > hi:
        return max(2 * hi - value, lo), True
    return value, False


def smooth_path(rng: np.random.Generator, n: int, speed: float, region: np.ndarray,
                dashes: list[Excursion]) -> np.ndarray:
    """(N, 2) image path: AR(1) velocity of typical magnitude ``speed``, mirrored at the region edges.

    During a dash the velocity is replaced by a 22-45 px/frame push in a fixed random direction.
    """
    velocity = speed * smooth_noise(rng, n, 0.95, 2)
    for dash in dashes:
        angle = rng.uniform(0.0, 2 * np.pi)
        velocity[dash.start:dash.start + dash.hold] = rng.uniform(22.0, 45.0) * np.array([np.cos(angle),
                                                                                           np.sin(angle)])
    position = rng.uniform(region[0], region[1])
    sign = np.ones(2)
    out = np.empty((n, 2))
    for t in range(n):
        out[t] = position
        for axis in range(2):
            value, mirrored = _reflect(position[axis] + sign[axis] * velocity[t, axis], *region[:, axis])
            position[axis] = value
            sign[axis] *= -1.0 if mirrored else 1.0
    return out


def place_dashes(rng: np.random.Generator, n: int, count: int) -> list[Excursion]:
    """``count`` dashes of 3-7 frames at random times."""
    dashes = []
    for _ in range(count):
        hold = int(rng.integers(3, 8))
        dashes.append(Excursion(start=int(rng.integers(1, max(2, n - hold))), ramp=0, hold=hold))
    return dashes


def _exit_point(point: np.ndarray, reach: float) -> np.ndarray:
    """(2,) point ``reach`` px beyond the image border nearest to ``point``."""
    distances = np.array([point[0], IMAGE_WIDTH - point[0], point[1], IMAGE_HEIGHT - point[1]])
    side = int(np.argmin(distances))
    direction = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])[side]
    return point + direction * (distances[side] + reach)


def trapezoid(n: int, start: int, ramp: int, hold: int) -> np.ndarray:
    """(n,) profile rising linearly 0 -> 1 over ``ramp`` frames from ``start``, 1 for ``hold``, falling back."""
    t = np.arange(n, dtype=np.float64) - start
    return np.clip(np.minimum(t / max(ramp, 1), (2 * ramp + hold - t) / max(ramp, 1)), 0.0, 1.0)


def _exit_start(rng: np.random.Generator, n: int, length: int, avoid: list[slice]) -> int | None:
    """Random start of an event of ``length`` frames clear (by 10 frames) of the ``avoid`` windows, or None."""
    starts = [t for t in range(2, max(3, n - length))
              if t < n and not any(w.start - length - 10 < t < w.stop + 10 for w in avoid)]
    return int(rng.choice(starts)) if starts else None


def add_exits(rng: np.random.Generator, path: np.ndarray, count: int, jitter: float,
              avoid: list[slice]) -> np.ndarray:
    """Push the path out of the frame ``count`` times, clear of the ``avoid`` windows.

    Each exit blends the path linearly (about 4-9 px/frame) into a point just beyond the nearest border (by
    2.5 jitter std + 4 px, so that the centre stays outside despite jitter),
    holds it there so that it is outside for about :func:`absence_length` frames, and blends back.
    """
    n = len(path)
    out = path.copy()
    busy = list(avoid)
    for _ in range(count):
        speed = rng.uniform(4.0, 9.0)
        reach = 2.5 * jitter + 4.0
        absent = absence_length(rng)
        hold = max(1, absent - int(2 * reach / speed))
        start = _exit_start(rng, n, hold + 40, busy)
        if start is None:
            break
        exit_point = _exit_point(out[start], reach)
        ramp = int(np.ceil(np.linalg.norm(exit_point - out[start]) / speed))
        weight = trapezoid(n, start, ramp, hold)[:, None]
        out = (1.0 - weight) * out + weight * exit_point
        busy.append(slice(start, min(n, start + 2 * ramp + hold)))
    return out
