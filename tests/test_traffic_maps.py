"""The MAPF benchmark maps: shipped as made, loadable by name, connected, as described."""

from __future__ import annotations

from importlib import resources

import numpy as np
import pytest

from qubot_fleet.world.grid import load_world, shipped_worlds
from qubot_fleet.world.mapf_maps import MAPF_MAPS, mapf_map_text, random_map


@pytest.mark.parametrize("name", sorted(MAPF_MAPS))
def test_shipped_file_is_what_the_generator_makes(name: str) -> None:
    shipped = resources.files("qubot_fleet").joinpath("data", "worlds", f"{name}.txt").read_text(encoding="utf-8")
    assert shipped == mapf_map_text(name)
    assert name in shipped_worlds()


@pytest.mark.parametrize("name", sorted(MAPF_MAPS))
def test_every_free_cell_reaches_every_other(name: str) -> None:
    world = load_world(name)
    dist = world.distances_to(world.start)
    assert np.isfinite(dist[~world.blocked]).all()


@pytest.mark.parametrize(("name", "share"), [("random-32-32-10", 0.10), ("random-32-32-20", 0.20)])
def test_random_maps_have_their_obstacle_share(name: str, share: float) -> None:
    world = load_world(name)
    assert world.blocked.shape == (32, 32)
    # walled-in pockets may add a little: within 2 points of nominal
    assert round(share * 1024) <= world.blocked.sum() <= (share + 0.02) * 1024


def test_warehouse_aisles_are_one_cell_wide() -> None:
    world = load_world("warehouse")
    free = ~world.blocked
    square = free[:-1, :-1] & free[1:, :-1] & free[:-1, 1:] & free[1:, 1:]
    assert not square.any()  # no 2x2 free square anywhere: every aisle is one cell wide
    assert world.blocked.mean() > 0.4  # and most of the floor is shelves


def test_random_map_is_seeded() -> None:
    a, b, c = random_map(12, 12, 0.2, 1), random_map(12, 12, 0.2, 1), random_map(12, 12, 0.2, 2)
    assert (a.blocked == b.blocked).all()
    assert not (a.blocked == c.blocked).all()
