"""Trainers: the epoch loop with checkpoints and resume (base), and the iteration loop (LTR)."""
from lib.train.trainers.base_trainer import BaseTrainer, TrainSettings
from lib.train.trainers.ltr_trainer import LTRTrainer

__all__ = ["BaseTrainer", "LTRTrainer", "TrainSettings"]
