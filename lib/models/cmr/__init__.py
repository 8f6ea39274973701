"""The CMRTrack plugin: motion evidence encoder, token modulation, reliability-aware score fusion."""
from lib.models.cmr.cmrtrack import CMRTrack, build_cmrtrack

__all__ = ["CMRTrack", "build_cmrtrack"]
