"""Camera model: smooth pans and zooms plus per-frame jitter and abrupt shakes.

World coordinates are pixels of the (unzoomed) scene. A camera with centre ``cam`` (the world point at the image
centre) and zoom ``z`` maps a world point ``X`` to the image point ``u = c0 + z * (X - cam)``, ``c0 = (W/2, H/2)``.
The centre is ``cam = smooth - jitter / z``: ``smooth`` holds the pans, ``jitter`` is the image displacement
(px) that jitter and shakes give to every scene point, the target included.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lib.synthetic.plan import IMAGE_HEIGHT, IMAGE_WIDTH

IMAGE_CENTRE = np.array([IMAGE_WIDTH / 2.0, IMAGE_HEIGHT / 2.0])


@dataclass(frozen=True)
class CameraPath:
    """Per-frame camera state.

    Attributes:
        smooth: (N, 2) world ``(x, y)`` of the image centre without jitter.
        jitter: (N, 2) image displacement in px caused by jitter and shakes.
        zoom: (N,) zoom factor (1 = unzoomed).
    """

    smooth: np.ndarray
    jitter: np.ndarray
    zoom: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        """(N, 2) world point at the image centre."""
        return self.smooth - self.jitter / self.zoom[:, None]

    def project(self, world: np.ndarray) -> np.ndarray:
        """Image coordinates of world points ``(..., N, 2)`` (one point per frame)."""
        return IMAGE_CENTRE + self.zoom[:, None] * (world - self.centre)

    def unproject_smooth(self, image: np.ndarray) -> np.ndarray:
        """World points ``(N, 2)`` that the jitter-free camera shows at image points ``image`` ``(N, 2)``."""
        return self.smooth + (image - IMAGE_CENTRE) / self.zoom[:, None]


def smooth_noise(rng: np.random.Generator, n: int, correlation: float, size: int = 1) -> np.ndarray:
    """(n, size) AR(1) noise with unit stationary std and lag-1 correlation ``correlation``."""
    out = np.empty((n, size))
    out[0] = rng.standard_normal(size)
    innovation = np.sqrt(1.0 - correlation ** 2)
    for t in range(1, n):
        out[t] = correlation * out[t - 1] + innovation * rng.standard_normal(size)
    return out


def raised_cosine(n: int, start: int, ramp: int, hold: int) -> np.ndarray:
    """(n,) profile 0 -> 1 over ``ramp`` frames from ``start``, 1 for ``hold`` frames, back to 0 over ``ramp``."""
    t = np.arange(n, dtype=np.float64) - start
    rise = 0.5 - 0.5 * np.cos(np.pi * np.clip(t / max(ramp, 1), 0.0, 1.0))
    fall = 0.5 - 0.5 * np.cos(np.pi * np.clip((t - ramp - hold) / max(ramp, 1), 0.0, 1.0))
    return rise - fall


def _pans(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 2) smooth camera centre: an integrated AR(1) velocity of 0-2.5 px/frame."""
    speed = rng.choice([0.0, rng.uniform(0.2, 1.0), rng.uniform(1.0, 2.5)], p=[0.3, 0.45, 0.25])
    velocity = speed * smooth_noise(rng, n, 0.985, 2)
    return np.cumsum(velocity, axis=0)


def _zoom(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n,) zoom: 1 or one smooth zoom ramp to 0.88-1.18 (in 30 % of sequences)."""
    zoom = np.ones(n)
    if rng.random() < 0.3 and n > 20:
        ramp = int(rng.integers(10, max(11, min(40, n // 3))))
        start = int(rng.integers(0, n - ramp))
        zoom = 1.0 + (rng.uniform(0.88, 1.18) - 1.0) * raised_cosine(n, start, ramp, hold=n)
    return zoom


def _shakes(rng: np.random.Generator, n: int, count: int) -> np.ndarray:
    """(n, 2) image displacement of ``count`` abrupt shakes: 3-6 frames swinging back and forth by 12-30 px."""
    out = np.zeros((n, 2))
    for _ in range(count):
        length = int(rng.integers(3, 7))
        start = int(rng.integers(1, max(2, n - length)))
        frames = np.arange(start, min(n, start + length))
        angle = rng.uniform(0, 2 * np.pi, len(frames)) * 0.3 + rng.uniform(0, 2 * np.pi)
        swing = rng.uniform(12.0, 30.0) * (-1.0) ** (frames - start) * rng.uniform(0.6, 1.0, len(frames))
        out[frames] += swing[:, None] * np.stack([np.cos(angle), np.sin(angle)], axis=1)
    return out


def _staged_pans(rng: np.random.Generator, n: int, windows: list[slice]) -> np.ndarray:
    """(n, 2) extra camera travel: a 3-6 px/frame mostly horizontal pan over each window (+-24 frames)."""
    velocity = np.zeros((n, 2))
    for window in windows:
        angle = rng.uniform(-0.4, 0.4) + np.pi * rng.integers(2)
        profile = raised_cosine(n, max(0, window.start - 28), 4, window.stop - window.start + 48)
        velocity += rng.uniform(3.0, 6.0) * profile[:, None] * np.array([np.cos(angle), np.sin(angle)])
    return np.cumsum(velocity, axis=0)


def simulate_camera(rng: np.random.Generator, n: int, jitter: float, shakes: int,
                    pan_windows: list[slice]) -> CameraPath:
    """Camera path of ``n`` frames.

    Jitter has std ``jitter`` px per axis (lag-1 correlation 0.3); ``shakes`` abrupt shakes; a staged pan over
    each of ``pan_windows`` (the camera sweeps past an occluder while the target hides behind it).
    """
    start = np.array([rng.uniform(-200.0, 200.0), rng.uniform(-40.0, 40.0)])
    smooth = start + _pans(rng, n) + _staged_pans(rng, n, pan_windows)
    shake = _shakes(rng, n, shakes)
    return CameraPath(smooth=smooth, jitter=jitter * smooth_noise(rng, n, 0.3, 2) + shake, zoom=_zoom(rng, n))
