"""The OSTrack baseline model."""
from lib.models.ostrack.ostrack import OSTrack, build_ostrack

__all__ = ["OSTrack", "build_ostrack"]
