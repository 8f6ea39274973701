"""Experiments built from the platform's pieces: the demo and the reproduction study (train, track, score)."""
