"""Field-scene simulator: procedural rocks, soil, hard soil, vegetation, trees and
gravel as triangle meshes with per-face truth; LiDAR ray casting from robot poses;
camera-like colour (sun, cast and canopy shadows, exposure, noise).

Main entry points: :func:`simulate_scene`, :func:`write_scene`, :class:`SceneSpec`,
:func:`preset_spec`, :data:`PRESETS`, :func:`rock_mesh`, :func:`jointed_block_mesh`;
close-range camera-frame views with the hand-eye: :func:`simulate_camera_view`,
:func:`write_camera_view`, :data:`CLOSERANGE_PRESETS`.
"""

from rocksight.simulation.closerange import CLOSERANGE_PRESETS, CameraView, simulate_camera_view, write_camera_view
from rocksight.simulation.rocks import jointed_block_mesh, rock_mesh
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
    "CLOSERANGE_PRESETS",
    "CameraView",
    "jointed_block_mesh",
    "simulate_camera_view",
    "write_camera_view",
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
