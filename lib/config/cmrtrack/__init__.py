"""The ``cmrtrack`` script: counterfactual motion reliability learning on top of the OSTrack baseline."""
from lib.registry import ScriptSpec

SCRIPT = ScriptSpec(
    name="cmrtrack",
    config="lib.config.cmrtrack.config",
    model="lib.models.cmr:build_cmrtrack",
    actor="lib.train.actors.cmrtrack:CMRTrackActor",
    tracker="lib.test.tracker.cmrtrack:CMRTrackTracker",
    parameters="lib.test.parameter.cmrtrack:parameters",
    checkpoint_prefix="CMRTrack",
)
