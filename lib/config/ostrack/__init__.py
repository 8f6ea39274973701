"""The ``ostrack`` script: the OSTrack one-stream baseline."""
from lib.registry import ScriptSpec

SCRIPT = ScriptSpec(
    name="ostrack",
    config="lib.config.ostrack.config",
    model="lib.models.ostrack:build_ostrack",
    actor="lib.train.actors.ostrack:OSTrackActor",
    tracker="lib.test.tracker.ostrack:OSTrackTracker",
    parameters="lib.test.parameter.ostrack:parameters",
    checkpoint_prefix="OSTrack",
)
