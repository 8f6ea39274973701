"""The training sampler: a torch Dataset whose item ``(epoch, index)`` is one processed sample.

Every sample is a deterministic function of ``(seed, epoch, index)``: all its random draws come from
``np.random.default_rng([seed, epoch, index])``, so the data do not depend on the number of DataLoader workers,
on the process that draws it, or on what was drawn before (a resumed or a DDP run sees the same samples).

Drawing one sample (OSTrack's ``causal`` mode plus a history frame and negatives):

1. a dataset by ``DATASETS_RATIO``, a sequence uniformly, a labelled template frame ``z``;
2. with probability ``NEG_RATIO`` the sample is negative: the search frame ``t`` is a frame where the target is
   absent (``exist`` 0) within ``MAX_SAMPLE_INTERVAL`` of ``z`` if there is one, the window then placed where the
   target was last labelled at the template's size; otherwise ``t`` is labelled and the window is placed away from
   the target. Positives: ``t`` is labelled, after ``z`` and within the interval, ``z < t <= z + interval`` (any
   order if none is; OSTrack's range ends one frame earlier, its ``max_id`` being exclusive);
3. the history frame is ``max(t - k, 0)``, ``k`` uniform in ``[1, HISTORY.MAX_GAP]`` (so the history is the search
   frame itself where ``t`` is 0, a motion-free pair).

A frame that cannot be read (missing, truncated, corrupt) is logged with its file name and the sample is drawn
again from the same generator; the number of such skips is returned as ``skipped``. After ``max_failures``
consecutive failed draws a DataError is raised.
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from lib.train.data.processing import RawSample, TrackingProcessing
from lib.train.dataset.base_video_dataset import BaseVideoDataset
from lib.utils.errors import DataError

LOGGER = logging.getLogger(__name__)


@dataclass(frozen=True)
class SamplingSettings:
    """Frame sampling parameters (``DATA.*``).

    Attributes:
        samples_per_epoch: length of the dataset (``DATA.TRAIN.SAMPLE_PER_EPOCH``).
        max_interval: ``DATA.MAX_SAMPLE_INTERVAL``, frames between template and search.
        history_max_gap: ``DATA.HISTORY.MAX_GAP``.
        neg_ratio: ``DATA.NEG_RATIO``, probability of a negative sample.
        max_failures: consecutive failed draws before giving up.
    """

    samples_per_epoch: int
    max_interval: int
    history_max_gap: int
    neg_ratio: float
    max_failures: int = 100


@dataclass(frozen=True)
class FramePlan:
    """Frame ids chosen for one sample (0-based) and how the search window is placed.

    Attributes:
        positive: the search crop must hold the target.
        search_labelled: the search frame has a box (False: a negative on a frame where the target is absent).
    """

    seq_id: int
    template: int
    search: int
    history: int
    positive: bool
    search_labelled: bool


def _choose(rng: np.random.Generator, candidates: np.ndarray) -> int | None:
    return int(candidates[rng.integers(len(candidates))]) if len(candidates) else None


def frame_near(rng: np.random.Generator, mask: np.ndarray, template: int, interval: int) -> int | None:
    """A frame where ``mask`` holds, after ``template`` and within ``interval`` of it, else in either direction."""
    ids = np.arange(len(mask))
    causal = np.flatnonzero(mask & (ids > template) & (ids <= template + interval))
    if len(causal):
        return _choose(rng, causal)
    return _choose(rng, np.flatnonzero(mask & (np.abs(ids - template) <= interval) & (ids != template)))


def anchor_box(info: dict[str, torch.Tensor], frame: int, size: np.ndarray) -> np.ndarray:
    """(4,) ``xywh`` box of ``size`` (w, h) centred on the target's box in the labelled frame closest to ``frame``."""
    labelled = np.flatnonzero(info["valid"].numpy())
    nearest = info["bbox"][int(labelled[np.argmin(np.abs(labelled - frame))])].numpy().astype(np.float64)
    return np.concatenate([nearest[:2] + 0.5 * (nearest[2:] - size), size])


class TrackingSampler(Dataset):
    """Samples template / search / history triplets from several datasets (see the module docstring).

    Args:
        datasets: the datasets to draw from.
        ratios: relative frequency of each dataset (``DATASETS_RATIO``).
        settings: sampling parameters.
        processing: turns the drawn frames into tensors.
        seed: run seed.
    """

    def __init__(self, datasets: list[BaseVideoDataset], ratios: list[float], settings: SamplingSettings,
                 processing: TrackingProcessing, seed: int) -> None:
        self.datasets = datasets
        weights = np.asarray(ratios, dtype=np.float64)
        self.probabilities = weights / weights.sum()
        self.settings = settings
        self.processing = processing
        self.seed = int(seed)

    def __len__(self) -> int:
        return self.settings.samples_per_epoch

    def __getitem__(self, key: int | tuple[int, int]) -> dict[str, torch.Tensor]:
        """Sample ``key = (epoch, index)``; a plain ``index`` means epoch 0."""
        epoch, index = key if isinstance(key, tuple) else (0, key)
        return self.sample(int(epoch), int(index))

    def sample(self, epoch: int, index: int) -> dict[str, torch.Tensor]:
        """The sample for ``(epoch, index)``: processing's keys plus ``skipped`` (int64 scalar)."""
        rng = np.random.default_rng([self.seed, epoch, index])
        skipped = 0
        last_error = "no sequence with a labelled frame"
        for _ in range(self.settings.max_failures):
            dataset = self.datasets[int(rng.choice(len(self.datasets), p=self.probabilities))]
            plan = self.plan(dataset, rng)
            if plan is None:
                continue
            try:
                raw = self.load(dataset, plan)
            except DataError as err:
                LOGGER.warning("skipping a training sample (%s, epoch %d, index %d): %s", dataset.get_name(),
                               epoch, index, err)
                skipped += 1
                last_error = str(err)
                continue
            out = self.processing(raw, rng)
            out["skipped"] = torch.tensor(skipped, dtype=torch.int64)
            return out
        names = ", ".join(d.get_name() for d in self.datasets)
        raise DataError(f"{names}: {self.settings.max_failures} consecutive training samples failed "
                        f"(last: {last_error})")

    def plan(self, dataset: BaseVideoDataset, rng: np.random.Generator) -> FramePlan | None:
        """Choose a sequence and the frame ids; None if the drawn sequence cannot give a sample."""
        seq_id = int(rng.integers(dataset.get_num_sequences()))
        info = dataset.get_sequence_info(seq_id)
        valid, visible = info["valid"].numpy(), info["visible"].numpy()
        template = _choose(rng, np.flatnonzero(valid))
        if template is None:
            return None
        interval = self.settings.max_interval
        positive = bool(rng.random() >= self.settings.neg_ratio)
        absent = None if positive else frame_near(rng, ~visible, template, interval)
        search_labelled = absent is None
        if search_labelled:
            labelled = frame_near(rng, valid, template, interval)
            search = template if labelled is None else labelled
        else:
            search = absent
        history = max(search - int(rng.integers(1, self.settings.history_max_gap + 1)), 0)
        return FramePlan(seq_id, template, search, history, positive, search_labelled)

    @staticmethod
    def load(dataset: BaseVideoDataset, plan: FramePlan) -> RawSample:
        """Read the planned frames; an unreadable frame raises DataError."""
        info = dataset.get_sequence_info(plan.seq_id)
        frames, anno = dataset.get_frames(plan.seq_id, [plan.template, plan.search, plan.history], info)
        valid = info["valid"].numpy()
        boxes = [anno["bbox"][i].numpy().astype(np.float64) if valid[f] else None
                 for i, f in enumerate((plan.template, plan.search, plan.history))]
        search_box = boxes[1] if plan.search_labelled else None
        anchor = anchor_box(info, plan.search, boxes[0][2:]) if search_box is None else None
        return RawSample(template_image=frames[0], template_box=boxes[0], search_image=frames[1],
                         search_box=search_box, history_image=frames[2], history_box=boxes[2],
                         positive=plan.positive, anchor_box=anchor)
