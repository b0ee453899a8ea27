"""Shared small scenes for the simulator tests (generated once per session)."""

import pytest

from rocksight.simulation import preset_spec, simulate_scene_with_details

#: a small S1-like scene: everything present, few points, quick to build
SMALL = preset_spec("S1").replace(
    name="small", extent=(5.0, 5.0), n_points=20_000, n_viewpoints=(3, 3), view_distance=(1.5, 2.2),
    n_trees=(1, 1), n_gravel_piles=(2, 2), n_hard_soil=(2, 2), n_shrubs=(1, 2), trees_inside=1.0,
    range_noise=0.01,
)


@pytest.fixture(scope="session")
def small():
    """(SimulatedScene, SceneDetails) of SMALL with seed 3."""
    return simulate_scene_with_details(SMALL, 3)
