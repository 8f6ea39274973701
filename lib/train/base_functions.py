"""Building the training datasets and loaders from a config (OSTrack's ``lib/train/base_functions.py``).

The optimiser and scheduler live in :mod:`lib.train.optimization`.

Dataset names (``DATA.TRAIN.DATASETS_NAME``, ``DATA.VAL.DATASETS_NAME``): ``ANTIUAV410_{train,val,test}`` under
``env_settings().antiuav410_dir`` and ``SYNTH_IR_{train,val,test}`` under ``env_settings().synth_ir_dir``.
"""
from __future__ import annotations

from typing import Any

from lib.train.admin.environment import SPLIT_FAMILIES, SPLITS, EnvSettings, env_settings
from lib.train.data.loader import EpochSampler, LTRLoader
from lib.train.data.processing import TrackingProcessing
from lib.train.data.sampler import SamplingSettings, TrackingSampler
from lib.train.dataset.antiuav410 import AntiUAV410
from lib.utils.errors import ConfigError

DATASET_NAMES = tuple(f"{family.upper()}_{split}" for family in SPLIT_FAMILIES for split in SPLITS)


def names2datasets(name_list: list[str], settings: EnvSettings | None = None,
                   key: str = "DATA.TRAIN.DATASETS_NAME") -> list[AntiUAV410]:
    """Build the datasets named in ``name_list``.

    Args:
        name_list: names from :data:`DATASET_NAMES`.
        settings: paths; default :func:`env_settings`.
        key: config key named in errors.

    Raises:
        ConfigError: an unknown name. DataError: a missing or empty dataset folder, or bad labels.
    """
    settings = env_settings() if settings is None else settings
    datasets = []
    for name in name_list:
        if name not in DATASET_NAMES:
            raise ConfigError(f"{key}: unknown dataset {name!r} (available: {', '.join(DATASET_NAMES)})")
        family, _, split = name.rpartition("_")
        datasets.append(AntiUAV410(settings.dataset_root(family.lower()), split, name))
    return datasets


def _check_section(cfg: Any, section: str, per_step: int) -> None:
    """Check ``DATA.<section>``: non-empty names, matching positive ratios, at least one full batch."""
    node = cfg.DATA[section]
    if not node.DATASETS_NAME:
        raise ConfigError(f"DATA.{section}.DATASETS_NAME: no dataset given")
    ratios = node.DATASETS_RATIO
    if len(ratios) != len(node.DATASETS_NAME) or any(not r > 0 for r in ratios):
        raise ConfigError(f"DATA.{section}.DATASETS_RATIO: expected {len(node.DATASETS_NAME)} positive numbers, "
                          f"got {list(ratios)}")
    if node.SAMPLE_PER_EPOCH < per_step:
        raise ConfigError(f"DATA.{section}.SAMPLE_PER_EPOCH: {node.SAMPLE_PER_EPOCH} is less than one batch over "
                          f"all processes ({per_step})")


UNIMPLEMENTED = {"DATA.SAMPLER_MODE": "causal", "DATA.TEMPLATE.NUMBER": 1, "DATA.SEARCH.NUMBER": 1,
                 "TRAIN.FREEZE_LAYERS": [0]}  # OSTrack keys kept for its yaml files; only these values are trained


def check_data_keys(cfg: Any) -> None:
    """Check the sampling and schedule keys shared by both sections, and refuse the OSTrack options of
    :data:`UNIMPLEMENTED` at other values than the one trained."""
    for key, supported in UNIMPLEMENTED.items():
        if cfg.get_path(key) != supported:
            raise ConfigError(f"{key}={cfg.get_path(key)!r} is not implemented (only {supported!r})")
    for key in ("TRAIN.EPOCH", "TRAIN.SAVE_INTERVAL"):
        if cfg.get_path(key) < 1:
            raise ConfigError(f"{key}: must be at least 1, got {cfg.get_path(key)}")
    for key in ("DATA.MEAN", "DATA.STD"):
        values = cfg.get_path(key)
        if len(values) != 3 or (key == "DATA.STD" and min(values) <= 0):
            raise ConfigError(f"{key}: expected three per-channel values{', all positive' * (key == 'DATA.STD')}, "
                              f"got {values}")
    if cfg.DATA.MAX_SAMPLE_INTERVAL < 1:
        raise ConfigError(f"DATA.MAX_SAMPLE_INTERVAL: must be at least 1, got {cfg.DATA.MAX_SAMPLE_INTERVAL}")
    if cfg.DATA.HISTORY.MAX_GAP < 1:
        raise ConfigError(f"DATA.HISTORY.MAX_GAP: must be at least 1, got {cfg.DATA.HISTORY.MAX_GAP}")
    if not 0.0 <= cfg.DATA.NEG_RATIO <= 1.0:
        raise ConfigError(f"DATA.NEG_RATIO: must be in [0, 1], got {cfg.DATA.NEG_RATIO}")
    if cfg.TRAIN.BATCH_SIZE < 1:
        raise ConfigError(f"TRAIN.BATCH_SIZE: must be at least 1, got {cfg.TRAIN.BATCH_SIZE}")
    if cfg.TRAIN.NUM_WORKER < 0:
        raise ConfigError(f"TRAIN.NUM_WORKER: must be at least 0, got {cfg.TRAIN.NUM_WORKER}")


def build_sampler(cfg: Any, section: str, seed: int, settings: EnvSettings | None = None) -> TrackingSampler:
    """The sampler dataset of ``DATA.TRAIN`` (augmented) or ``DATA.VAL`` (not augmented)."""
    node = cfg.DATA[section]
    datasets = names2datasets(list(node.DATASETS_NAME), settings, key=f"DATA.{section}.DATASETS_NAME")
    sampling = SamplingSettings(samples_per_epoch=int(node.SAMPLE_PER_EPOCH),
                                max_interval=int(cfg.DATA.MAX_SAMPLE_INTERVAL),
                                history_max_gap=int(cfg.DATA.HISTORY.MAX_GAP), neg_ratio=float(cfg.DATA.NEG_RATIO))
    processing = TrackingProcessing.from_cfg(cfg, training=section == "TRAIN")
    return TrackingSampler(datasets, [float(r) for r in node.DATASETS_RATIO], sampling, processing, seed)


def build_dataloaders(cfg: Any, seed: int, rank: int = 0, world_size: int = 1,
                      settings: EnvSettings | None = None) -> tuple[LTRLoader, LTRLoader]:
    """Train and validation loaders for this process.

    Each yields ``TRAIN.BATCH_SIZE`` samples per batch (keys in :mod:`lib.train.data.processing`), drops the last
    incomplete batch and has ``len = SAMPLE_PER_EPOCH // (BATCH_SIZE * world_size)``. Call
    ``train_loader.set_epoch(epoch)`` before each epoch; the validation loader always draws the samples of
    epoch 0. Samples depend only on ``(seed, epoch, index)``.

    Args:
        cfg: the script config.
        seed: run seed.
        rank, world_size: this process and the number of DDP processes.
        settings: paths; default :func:`env_settings`.
    """
    per_step = int(cfg.TRAIN.BATCH_SIZE) * world_size
    check_data_keys(cfg)
    loaders = []
    for section, name in (("TRAIN", "train"), ("VAL", "val")):
        _check_section(cfg, section, per_step)
        dataset = build_sampler(cfg, section, seed, settings)
        sampler = EpochSampler(len(dataset), rank, world_size, fixed_epoch=None if section == "TRAIN" else 0)
        loaders.append(LTRLoader(name, dataset, sampler, training=section == "TRAIN",
                                 batch_size=int(cfg.TRAIN.BATCH_SIZE), num_workers=int(cfg.TRAIN.NUM_WORKER),
                                 seed=seed + rank))
    return loaders[0], loaders[1]
