"""Label simulation of one sequence: camera, target, scene geometry, distractors, labels and attributes.

No pixels are rendered here: :func:`simulate_sequence` takes milliseconds, so the calibration can be checked on
many sequences. The renderer (:mod:`lib.synthetic.render`) draws exactly this simulation.

Labels: the target *exists* when its centre is inside the image and less than ``OCCLUDED_SHARE`` of its box is
covered by a foreground shape; its box is then the unclipped box clipped to the image, rounded to 0.01 px.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from lib.synthetic import target as tgt
from lib.synthetic.attributes import OCCLUDED_SHARE, Evidence, derive_attributes
from lib.synthetic.camera import CameraPath, simulate_camera
from lib.synthetic.distractors import Bird, LookAlike, nearest_distractor, place_birds, place_lookalikes
from lib.synthetic.plan import IMAGE_HEIGHT, IMAGE_WIDTH, FrameRange, SequencePlan, draw_plan
from lib.synthetic.rng import SIM_STREAM, sequence_rng
from lib.synthetic.scene import (Ground, SceneLayout, Shape, covered_fraction, make_ground, place_structures,
                                 staged_occluder, view_bounds)


@dataclass(frozen=True)
class Simulation:
    """Everything about one sequence except pixels.

    Attributes:
        name: sequence folder name.
        plan: the scenario.
        camera: per-frame camera.
        target: per-frame target state (image px).
        world: (N, 2) target world centre.
        ground: the ground, or None in sky scenes.
        layout: foreground geometry.
        lookalikes, birds: distractors.
        exist: (N,) bool labels.
        boxes: (N, 4) ``[x, y, w, h]`` labels (zeros where absent).
        outside: (N,) target centre outside the image.
        attributes: the 10 flags.
    """

    name: str
    plan: SequencePlan
    camera: CameraPath
    target: tgt.TargetState
    world: np.ndarray
    ground: Ground | None
    layout: SceneLayout
    lookalikes: list[LookAlike]
    birds: list[Bird]
    exist: np.ndarray
    boxes: np.ndarray
    outside: np.ndarray
    attributes: dict[str, bool]

    @property
    def num_frames(self) -> int:
        return int(self.exist.shape[0])

    @property
    def image_centre(self) -> np.ndarray:
        """(N, 2) unclipped target centre in the image (with jitter)."""
        return self.target.path + self.camera.jitter

    def label_json(self) -> dict[str, list]:
        """``{"exist": [...], "gt_rect": [[x, y, w, h] or []]}`` as in ``IR_label.json``."""
        rects = [[round(float(v), 2) for v in box] if ok else [] for ok, box in zip(self.exist, self.boxes)]
        return {"exist": [int(v) for v in self.exist], "gt_rect": rects}


def sequence_name(split: str, index: int) -> str:
    """Folder name of sequence ``index`` of ``split``: ``synth_<split>_<index:04d>``."""
    return f"synth_{split}_{index:04d}"


def _event_count(n: int) -> int:
    """Staged absences per sequence: one per 300 frames, at least one."""
    return max(1, int(round(n / 300)))


def _fast_motion(rng: np.random.Generator, plan: SequencePlan) -> tuple[int, int]:
    """(camera shakes, target dashes) staged for the FM intent: shakes only, dashes only, or one of each."""
    if not plan.fm:
        return 0, 0
    mechanism = rng.random()
    if mechanism < 0.35:
        return int(rng.integers(1, 3)), 0
    if mechanism < 0.8:
        return 0, int(rng.integers(1, 3))
    return 1, 1


def _target(rng: np.random.Generator, plan: SequencePlan, camera: CameraPath, dashes: int,
            hidden: list[slice], crossover: str) -> tgt.TargetState:
    n = plan.num_frames
    size = tgt.size_path(rng, plan, camera.zoom)
    region = tgt.motion_region(plan.scene, float(size.max()))
    path = tgt.smooth_path(rng, n, plan.target_speed, region, tgt.place_dashes(rng, n, dashes))
    if plan.ov:
        path = tgt.add_exits(rng, path, _event_count(n), plan.jitter, hidden)
    return tgt.TargetState(path=path, size=size, contrast=tgt.contrast_path(rng, n, plan.tc, crossover),
                           yaw=tgt.yaw_path(rng, n))


def _inside(points: np.ndarray) -> np.ndarray:
    return (points[:, 0] >= 0) & (points[:, 0] < IMAGE_WIDTH) & (points[:, 1] >= 0) & (points[:, 1] < IMAGE_HEIGHT)


def _hiding_windows(rng: np.random.Generator, n: int, count: int) -> list[slice]:
    """Frame windows (about :func:`absence_length` long, 10 frames apart) in which the target is staged hidden."""
    windows: list[slice] = []
    for _ in range(count):
        hold = tgt.absence_length(rng)
        starts = [t for t in range(10, n - hold - 10) if not any(w.start - hold - 10 < t < w.stop + 10
                                                                   for w in windows)]
        if starts:
            start = int(rng.choice(starts))
            windows.append(slice(start, start + hold))
    return windows


def _fits_inside(image: np.ndarray, size: np.ndarray) -> bool:
    """Whether all boxes (centre ``image`` (M, 2), ``size`` (M, 2)) lie inside the image."""
    low, high = image - size / 2.0, image + size / 2.0
    return bool((low >= 0).all() and (high[:, 0] < IMAGE_WIDTH).all() and (high[:, 1] < IMAGE_HEIGHT).all())


def _contained_occluder(rng: np.random.Generator, scene: str, ground: Ground | None, world: np.ndarray,
                        world_size: np.ndarray, window: slice) -> Shape | None:
    """An occluder over the ``window`` boxes that hides no frame more than 20 frames away from the window.

    A tower (ground scenes) is tried first, then a cloud bank; None if both would hide the target elsewhere.
    """
    away = np.ones(len(world), dtype=bool)
    away[max(0, window.start - 20):window.stop + 20] = False
    for kind in dict.fromkeys((scene, "sky")):
        occluder = staged_occluder(rng, kind, ground, world[window], world_size[window])
        if not (covered_fraction([occluder], world[away], world_size[away]) >= OCCLUDED_SHARE).any():
            return occluder
    return None


def _layout(rng: np.random.Generator, plan: SequencePlan, camera: CameraPath, state: tgt.TargetState,
            world: np.ndarray, hidden: list[slice]) -> tuple[Ground | None, SceneLayout]:
    """Ground, structures clear of the path, and an occluder over each hiding window the target is inside."""
    world_size = state.size / camera.zoom[:, None]
    view = view_bounds(camera.centre, camera.zoom, IMAGE_WIDTH, IMAGE_HEIGHT)
    ground = make_ground(rng, plan.scene, world, world_size) if plan.scene != "sky" else None
    shapes: list[Shape] = [] if ground is None else [ground]
    if ground is not None:
        shapes += place_structures(rng, ground, view, world, world_size, int(rng.integers(0, 3)), "mast")
        if plan.scene == "buildings":
            shapes += place_structures(rng, ground, view, world, world_size, int(rng.integers(3, 9)), "building")
    occluders = []
    image = state.path + camera.jitter
    for window in hidden:
        if not _fits_inside(image[window], state.size[window]):
            continue
        occluder = _contained_occluder(rng, plan.scene, ground, world, world_size, window)
        if occluder is not None:
            occluders.append(len(shapes))
            shapes.append(occluder)
    return ground, SceneLayout(kind=plan.scene, shapes=shapes, occluders=occluders, view=view)


def _labels(camera: CameraPath, state: tgt.TargetState, world: np.ndarray,
            layout: SceneLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(exist, boxes, outside) from the geometry (see module docstring)."""
    centre = state.path + camera.jitter
    outside = ~_inside(centre)
    covered = covered_fraction(layout.shapes, world, state.size / camera.zoom[:, None])
    exist = ~outside & (covered < OCCLUDED_SHARE)
    top_left = np.clip(centre - state.size / 2.0, 0.0, None)
    bottom_right = np.minimum(centre + state.size / 2.0, [IMAGE_WIDTH, IMAGE_HEIGHT])
    boxes = np.concatenate([top_left, bottom_right - top_left], axis=1)
    boxes = np.where(exist[:, None], np.round(boxes, 2), 0.0)
    return exist, boxes, outside


def simulate_sequence(seed: int, split: str, index: int, frames: FrameRange,
                      crossover: str = tgt.DEFAULT_CROSSOVER) -> Simulation:
    """Simulate sequence ``index`` of ``split`` (deterministic in the arguments) with the crossover model
    ``crossover`` (a key of :data:`lib.synthetic.target.CROSSOVER_TROUGHS`)."""
    rng = sequence_rng(seed, split, index, SIM_STREAM)
    plan = draw_plan(seed, split, index, frames, rng)
    shakes, dashes = _fast_motion(rng, plan)
    hidden = _hiding_windows(rng, plan.num_frames, _event_count(plan.num_frames)) if plan.oc else []
    camera = simulate_camera(rng, plan.num_frames, plan.jitter, shakes, hidden)
    state = _target(rng, plan, camera, dashes, hidden, crossover)
    world = camera.unproject_smooth(state.path)
    ground, layout = _layout(rng, plan, camera, state, world, hidden)
    image = state.path + camera.jitter
    side = np.sqrt(state.size.prod(axis=1))
    lookalikes = place_lookalikes(rng, camera, image, world, side, layout.view, plan.dbc)
    birds = place_birds(rng, camera, image, world, side, layout.view, plan.dbc)
    exist, boxes, outside = _labels(camera, state, world, layout)
    evidence = Evidence(exist=exist, boxes=boxes, outside=outside, side=side, contrast=state.contrast,
                        nearest=nearest_distractor(camera, image, lookalikes, birds))
    return Simulation(name=sequence_name(split, index), plan=plan, camera=camera, target=state, world=world,
                      ground=ground, layout=layout, lookalikes=lookalikes, birds=birds, exist=exist, boxes=boxes,
                      outside=outside, attributes=derive_attributes(evidence))
