"""Training datasets (pytracking style): :class:`AntiUAV410` reads the Anti-UAV410 and synthetic layouts."""
from lib.train.dataset.antiuav410 import AntiUAV410
from lib.train.dataset.base_video_dataset import BaseVideoDataset

__all__ = ["AntiUAV410", "BaseVideoDataset"]
