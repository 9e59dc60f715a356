"""Worlds (grid maps, magnetic field), QRL, classical baselines and experiments.

numpy and qubot_fleet.quantum only: never zenoh, mesh, nodes or cli.
"""
