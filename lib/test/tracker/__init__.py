"""Test-time trackers: :class:`~lib.test.tracker.basetracker.BaseTracker` and one subclass per script."""
