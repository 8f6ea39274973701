"""Pixel rendering of a :class:`~lib.synthetic.simulate.Simulation` into 640x512 8-bit thermal frames.

Per frame, in float32 grey levels: a warped view of the static background texture (``cv2.warpAffine`` with the
camera's inverse map, so pans, jitter, shakes and zooms move the whole scene), drifting and evolving clouds from
two low-resolution periodic tiles (shown only where the sky is visible), the drone and the birds as small
separable-Gaussian sprites hidden where the foreground mask is set, then the sensor: vignetting, global gain,
temporal Gaussian noise (random windows of a noise bank), fixed-pattern column noise and hot pixels. The result
is clipped to uint8 and replicated to 3 channels as in Anti-UAV410.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Iterator

import cv2
import numpy as np

from lib.synthetic.camera import raised_cosine
from lib.synthetic.plan import IMAGE_HEIGHT, IMAGE_WIDTH
from lib.synthetic.rng import RENDER_STREAM, sequence_rng
from lib.synthetic.simulate import Simulation
from lib.synthetic.textures import BackgroundTexture, build_background, periodic_clouds

CLOUD_SCALE = 4  # drifting clouds are rendered at 1/CLOUD_SCALE resolution
CLOUD_TILE = 192
NOISE_MARGIN = 48
_WARP = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP


@dataclass(frozen=True)
class Sensor:
    """Per-sequence sensor model.

    Attributes:
        vignette: (H, W) float32 multiplicative fall-off.
        offset: (H, W) float32 fixed pattern: column offsets plus hot pixels.
        noise: (H + m, W + m) float32 temporal noise bank (already scaled by its std).
        gain: (N,) global gain per frame (automatic gain control steps).
    """

    vignette: np.ndarray
    offset: np.ndarray
    noise: np.ndarray
    gain: np.ndarray


@dataclass(frozen=True)
class CloudLayer:
    """Drifting clouds: two periodic tiles (2, T, T) blended over time, wind in world px/frame, brightness."""

    tiles: np.ndarray
    wind: np.ndarray
    brightness: float
    period: float


def _sensor(rng: np.random.Generator, n: int) -> Sensor:
    xs = (np.arange(IMAGE_WIDTH, dtype=np.float32) - IMAGE_WIDTH / 2) ** 2
    ys = (np.arange(IMAGE_HEIGHT, dtype=np.float32) - IMAGE_HEIGHT / 2) ** 2
    radius2 = (ys[:, None] + xs[None, :]) / np.float32((IMAGE_WIDTH / 2) ** 2 + (IMAGE_HEIGHT / 2) ** 2)
    vignette = (1.0 - np.float32(rng.uniform(0.05, 0.3)) * radius2).astype(np.float32)
    offset = np.broadcast_to(rng.uniform(0.5, 2.0) * rng.standard_normal(IMAGE_WIDTH).astype(np.float32),
                             (IMAGE_HEIGHT, IMAGE_WIDTH)).copy()
    hot = int(rng.integers(5, 31))
    offset[rng.integers(0, IMAGE_HEIGHT, hot), rng.integers(0, IMAGE_WIDTH, hot)] += rng.uniform(80, 160, hot)
    noise = rng.standard_normal((IMAGE_HEIGHT + NOISE_MARGIN, IMAGE_WIDTH + NOISE_MARGIN), dtype=np.float32)
    noise *= np.float32(rng.uniform(1.5, 4.0))
    gain = np.ones(n)
    if rng.random() < 0.35:
        for _ in range(int(rng.integers(1, 3))):
            ramp = int(rng.integers(3, 11))
            gain *= 1.0 + (rng.uniform(0.85, 1.2) - 1.0) * raised_cosine(n, int(rng.integers(0, n)), ramp, n)
    return Sensor(vignette=vignette, offset=offset, noise=noise, gain=gain)


def _clouds(rng: np.random.Generator) -> CloudLayer:
    cover = rng.uniform(0.1, 0.5)
    tiles = np.stack([periodic_clouds(rng, CLOUD_TILE, cover), periodic_clouds(rng, CLOUD_TILE, cover)], axis=-1)
    angle = rng.uniform(0, 2 * np.pi)
    wind = rng.uniform(0.1, 0.8) * np.array([np.cos(angle), 0.3 * np.sin(angle)])
    return CloudLayer(tiles=tiles, wind=wind, brightness=float(rng.uniform(8.0, 35.0)),
                      period=float(rng.uniform(80.0, 300.0)))


def _axis_profile(coords: np.ndarray, centre: float, sigma: float) -> np.ndarray:
    return np.exp(-0.5 * ((coords - centre) / max(sigma, 0.6)) ** 2)


def drone_sprite(xs: np.ndarray, ys: np.ndarray, centre: np.ndarray, size: np.ndarray, yaw: float) -> np.ndarray:
    """(len(ys), len(xs)) float32 drone intensity in [0, 1] at pixel centres ``xs``, ``ys`` (image px).

    A body blob and four rotor blobs at yaw-dependent positions, all inside the ``size`` = (w, h) box at ``centre``.
    """
    w, h = float(size[0]), float(size[1])
    sprite = np.outer(_axis_profile(ys, centre[1], 0.2 * h), _axis_profile(xs, centre[0], 0.15 * w))
    for k in range(4):
        angle = yaw + k * np.pi / 2
        rx, ry = centre[0] + 0.33 * w * np.cos(angle), centre[1] - 0.12 * h + 0.18 * h * np.sin(angle)
        sprite += 0.75 * np.outer(_axis_profile(ys, ry, 0.08 * h), _axis_profile(xs, rx, 0.09 * w))
    return np.minimum(sprite, 1.0).astype(np.float32)


def bird_sprite(xs: np.ndarray, ys: np.ndarray, centre: np.ndarray, span: float, phase: float) -> np.ndarray:
    """(len(ys), len(xs)) float32 bird: a body and two wings whose height flaps with ``phase``."""
    lift = 0.25 * span * np.sin(phase)
    sprite = np.outer(_axis_profile(ys, centre[1], 0.12 * span), _axis_profile(xs, centre[0], 0.12 * span))
    for side in (-1.0, 1.0):
        sprite += 0.8 * np.outer(_axis_profile(ys, centre[1] - lift, 0.08 * span),
                                 _axis_profile(xs, centre[0] + side * 0.3 * span, 0.15 * span))
    return np.minimum(sprite, 1.0).astype(np.float32)


class SequenceRenderer:
    """Renders the frames of one simulation; textures are built once in the constructor."""

    def __init__(self, sim: Simulation, seed: int, split: str, index: int) -> None:
        rng = sequence_rng(seed, split, index, RENDER_STREAM)
        self.sim = sim
        self.background: BackgroundTexture = build_background(rng, sim.layout, sim.ground, sim.lookalikes)
        self.sky_low = cv2.resize(1.0 - self.background.foreground, None, fx=1.0 / CLOUD_SCALE,
                                  fy=1.0 / CLOUD_SCALE, interpolation=cv2.INTER_AREA)
        self.clouds = _clouds(rng)
        self.sensor = _sensor(rng, sim.num_frames)
        self.noise_offsets = rng.integers(0, NOISE_MARGIN, (sim.num_frames, 2))
        self.centre = sim.camera.centre
        self.image_centre = sim.image_centre

    def _matrix(self, t: int, scale: float, shift: np.ndarray) -> np.ndarray:
        """(2, 3) inverse map from (scaled) image px to (scaled) texture px whose world origin is ``shift``."""
        z = float(self.sim.camera.zoom[t])
        corner = self.centre[t] - np.array([IMAGE_WIDTH, IMAGE_HEIGHT]) / (2.0 * z) - shift
        return np.array([[1.0 / z, 0.0, scale * corner[0]], [0.0, 1.0 / z, scale * corner[1]]], np.float32)

    def _cloud_view(self, t: int) -> np.ndarray:
        """(H, W) float32 drifting clouds shown where the sky is visible."""
        size = (IMAGE_WIDTH // CLOUD_SCALE, IMAGE_HEIGHT // CLOUD_SCALE)
        scale = 1.0 / CLOUD_SCALE
        tiles = cv2.warpAffine(self.clouds.tiles, self._matrix(t, scale, self.clouds.wind * t), size,
                               flags=_WARP, borderMode=cv2.BORDER_WRAP)
        mix = 0.5 + 0.5 * np.sin(2 * np.pi * t / self.clouds.period)
        sky = cv2.warpAffine(self.sky_low, self._matrix(t, scale, np.array(self.background.origin)), size,
                             flags=_WARP, borderMode=cv2.BORDER_REPLICATE)
        low = (tiles[..., 0] * (1.0 - mix) + tiles[..., 1] * mix) * (self.clouds.brightness * sky)
        return cv2.resize(low, (IMAGE_WIDTH, IMAGE_HEIGHT), interpolation=cv2.INTER_LINEAR)

    def _paste(self, frame: np.ndarray, t: int, centre: np.ndarray, reach: np.ndarray, amount: float,
               sprite_fn: Callable[[np.ndarray, np.ndarray], np.ndarray]) -> None:
        """Add ``amount * sprite`` in the patch ``centre +- reach`` where the foreground mask is clear."""
        x0, y0 = np.maximum(np.floor(centre - reach).astype(int), 0)
        x1 = min(IMAGE_WIDTH, int(np.ceil(centre[0] + reach[0])) + 1)
        y1 = min(IMAGE_HEIGHT, int(np.ceil(centre[1] + reach[1])) + 1)
        if x1 <= x0 or y1 <= y0:
            return
        matrix = self._matrix(t, 1.0, np.array(self.background.origin))
        matrix[:, 2] += matrix[:, :2] @ np.array([x0, y0], np.float32)
        hidden = cv2.warpAffine(self.background.foreground, matrix, (x1 - x0, y1 - y0), flags=_WARP,
                                borderMode=cv2.BORDER_REPLICATE)
        sprite = sprite_fn(np.arange(x0, x1) + 0.5, np.arange(y0, y1) + 0.5)
        frame[y0:y1, x0:x1] += amount * sprite * (1.0 - hidden)

    def _objects(self, frame: np.ndarray, t: int) -> None:
        sim = self.sim
        centre, size = self.image_centre[t], sim.target.size[t]
        self._paste(frame, t, centre, 0.6 * size + 2.0, float(sim.target.contrast[t]),
                    lambda xs, ys: drone_sprite(xs, ys, centre, size, float(sim.target.yaw[t])))
        for bird in sim.birds:
            where = sim.camera.project(bird.path)[t]
            span = bird.size * float(sim.camera.zoom[t])
            phase = 2 * np.pi * t / bird.flap_period
            self._paste(frame, t, where, np.array([span, span]), bird.contrast,
                        lambda xs, ys: bird_sprite(xs, ys, where, span, phase))

    def frame(self, t: int) -> np.ndarray:
        """Frame ``t`` as (H, W, 3) uint8 (three equal channels)."""
        background = self.background
        matrix = self._matrix(t, 1.0, np.array(background.origin))
        frame = cv2.warpAffine(background.intensity, matrix, (IMAGE_WIDTH, IMAGE_HEIGHT), flags=_WARP,
                               borderMode=cv2.BORDER_REPLICATE)
        frame += self._cloud_view(t)
        self._objects(frame, t)
        sensor = self.sensor
        np.multiply(frame, sensor.vignette, out=frame)
        oy, ox = self.noise_offsets[t]
        cv2.scaleAdd(frame, float(sensor.gain[t]), sensor.noise[oy:oy + IMAGE_HEIGHT, ox:ox + IMAGE_WIDTH], dst=frame)
        frame += sensor.offset
        np.clip(frame, 0.0, 255.0, out=frame)
        return cv2.cvtColor(frame.astype(np.uint8), cv2.COLOR_GRAY2BGR)

    def __iter__(self) -> Iterator[np.ndarray]:
        for t in range(self.sim.num_frames):
            yield self.frame(t)
