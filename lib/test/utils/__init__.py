"""Test-time helpers shared by the trackers (cosine windows)."""
