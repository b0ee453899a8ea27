"""Field-scene simulator: procedural rocks, soil, hard soil, vegetation, trees and
gravel as triangle meshes with per-face truth; LiDAR ray casting from robot poses;
camera-like colour (sun, cast and canopy shadows, exposure, noise).

Main entry points: :func:`simulate_scene`, :func:`write_scene`, :class:`SceneSpec`,
:func:`preset_spec`, :data:`PRESETS`, :func:`rock_mesh`, :func:`jointed_block_mesh`;
close-range camera-frame views with the hand-eye: :func:`simulate_camera_view`,
:func:`write_camera_view`, :data:`CLOSERANGE_PRESETS`.
"""


import importlib

# Names resolve on first use (PEP 562), so importing one simulator module (the
# sequence source, say) does not import every other one and trimesh with them.
_EXPORTS = {
    "CLOSERANGE_PRESETS": "closerange", "CameraView": "closerange", "simulate_camera_view": "closerange",
    "write_camera_view": "closerange",
    "jointed_block_mesh": "rocks", "rock_mesh": "rocks",
    "SceneDetails": "scenarios", "SimulatedScene": "scenarios", "simulate_scene": "scenarios",
    "simulate_scene_with_details": "scenarios", "write_scene": "scenarios",
    "CLASSES": "scenes", "Semantic": "scenes",
    "PRESETS": "spec", "SceneSpec": "spec", "preset_spec": "spec",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
