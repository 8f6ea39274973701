"""Training actors: the network's forward pass on a batch and its losses."""
from lib.train.actors.base_actor import BaseActor
from lib.train.actors.ostrack import OSTrackActor

__all__ = ["BaseActor", "OSTrackActor"]
