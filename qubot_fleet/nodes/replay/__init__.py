"""Replay and analysis of recordings: pure readers (reader, scan, info, cat, tasks, export,
recover, plot, bench; no zenoh) and the player (play; zenoh)."""

from qubot_fleet.nodes.replay.reader import Recording, ReplayError, reading

__all__ = ["Recording", "ReplayError", "reading"]
