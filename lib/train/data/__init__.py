"""Training data: sampling (:mod:`.sampler`), cropping and augmentation (:mod:`.processing`, :mod:`.transforms`)
and loaders (:mod:`.loader`)."""
from lib.train.data.loader import EpochSampler, LTRLoader
from lib.train.data.processing import CropSettings, RawSample, TrackingProcessing
from lib.train.data.sampler import SamplingSettings, TrackingSampler
from lib.train.data.transforms import AugSettings

__all__ = ["AugSettings", "CropSettings", "EpochSampler", "LTRLoader", "RawSample", "SamplingSettings",
           "TrackingProcessing", "TrackingSampler"]
