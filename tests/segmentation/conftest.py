"""Shared simulated scenes (generated once per test session; skipped if the simulator is absent)."""

import pytest


@pytest.fixture(scope="session")
def simulated():
    """simulate_scene(preset, seed), cached for the session."""
    sim = pytest.importorskip("rocksight.simulation")
    cache = {}

    def get(preset, seed):
        if (preset, seed) not in cache:
            cache[(preset, seed)] = sim.simulate_scene(preset, seed=seed)
        return cache[(preset, seed)]

    return get
