"""Field-scene simulator: procedural rocks, soil, hard soil, vegetation, trees and
gravel as triangle meshes with per-face truth; LiDAR ray casting from robot poses;
camera-like colour (sun, cast and canopy shadows, exposure, noise).

Main entry points: :func:`simulate_scene`, :func:`write_scene`, :class:`SceneSpec`,
:func:`preset_spec`, :data:`PRESETS`, :func:`rock_mesh`.
"""

from rocksight.simulation.rocks import rock_mesh
from rocksight.simulation.scenarios import (
    SceneDetails,
    SimulatedScene,
    simulate_scene,
    simulate_scene_with_details,
    write_scene,
)
from rocksight.simulation.scenes import CLASSES, Semantic
from rocksight.simulation.spec import PRESETS, SceneSpec, preset_spec

__all__ = [
    "CLASSES",
    "PRESETS",
    "SceneDetails",
    "SceneSpec",
    "Semantic",
    "SimulatedScene",
    "preset_spec",
    "rock_mesh",
    "simulate_scene",
    "simulate_scene_with_details",
    "write_scene",
]
