"""simulate_scene end to end: determinism, counts, class shares, truth vs geometry,
shadows, range noise, exposure per viewpoint, write_scene round trip."""

import json

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from rocksight.io import read_cloud
from rocksight.simulation import (
    CLASSES,
    Semantic,
    SimulatedScene,
    simulate_scene,
    simulate_scene_with_details,
    write_scene,
)
from rocksight.simulation.scenarios import subsample_map

from .conftest import SMALL


def test_output_types_and_truth_consistency(small):
    scene, _ = small
    n = SMALL.n_points
    assert isinstance(scene, SimulatedScene)
    assert len(scene) == n
    assert scene.cloud.xyz.shape == (n, 3) and scene.cloud.rgb.shape == (n, 3)
    assert scene.cloud.rgb.dtype == np.uint8
    assert scene.cloud.normals is None and scene.cloud.attributes == {}
    assert scene.label.dtype == np.uint8 and scene.semantic.dtype == np.uint8 and scene.instance.dtype == np.int32
    np.testing.assert_array_equal(scene.label, scene.semantic == Semantic.ROCK)
    np.testing.assert_array_equal(scene.instance >= 0, scene.label == 1)
    assert scene.classes == CLASSES
    assert set(np.unique(scene.semantic)) <= set(CLASSES)
    assert sum(scene.meta["counts"].values()) == n
    json.dumps(scene.meta)  # JSON-ready


def test_same_seed_identical_different_seed_different(small):
    a, _ = small
    b = simulate_scene(SMALL, 3)
    for name in ("label", "semantic", "instance"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.cloud.xyz, b.cloud.xyz)
    np.testing.assert_array_equal(a.cloud.rgb, b.cloud.rgb)
    c = simulate_scene(SMALL, 4)
    assert a.cloud.xyz.shape == c.cloud.xyz.shape
    assert not np.allclose(a.cloud.xyz, c.cloud.xyz)
    assert a.meta["scene"]["n_faces"] != c.meta["scene"]["n_faces"]


def test_every_class_present_in_the_small_scene(small):
    scene, _ = small
    shares = scene.meta["shares"]
    assert 0.1 < shares["rock"] < 0.7
    assert shares["soil"] > 0.1
    for name in ("hard_soil", "vegetation", "gravel"):
        assert shares[name] > 0.002, name
    assert scene.meta["counts"]["trunk"] >= 5  # one thin trunk
    assert scene.meta["rock_instances_seen"] >= 3


def test_rock_points_lie_on_rock_faces(small):
    scene, det = small
    sc = det.scene
    rock_faces = sc.faces_of(Semantic.ROCK)
    rock_mesh = trimesh.Trimesh(sc.vertices, sc.faces[rock_faces], process=False)
    # a dense sample of the rock surfaces (~3 mm spacing), independent of the face ids
    surface, _ = trimesh.sample.sample_surface(rock_mesh, 400_000, seed=0)
    spacing = np.sqrt(rock_mesh.area / 400_000)
    tree = cKDTree(surface)
    rng = np.random.default_rng(0)
    rock_idx = rng.choice(np.flatnonzero(scene.label == 1), 2000, replace=False)
    d_true, _ = tree.query(det.returns.xyz_true[rock_idx])
    assert np.quantile(d_true, 0.99) < 2 * spacing
    d_noisy, _ = tree.query(scene.cloud.xyz[rock_idx])
    assert d_noisy.max() < 5 * SMALL.range_noise + 2 * spacing
    # and non-rock points are not on rock surfaces (except where they touch the ground)
    other = rng.choice(np.flatnonzero(scene.semantic == Semantic.SOIL), 2000, replace=False)
    d_other, _ = tree.query(det.returns.xyz_true[other])
    assert np.median(d_other) > 10 * spacing
    # the instance id is the rock whose faces were hit
    assert (sc.face_instance[det.returns.face[rock_idx]] == scene.instance[rock_idx]).all()
    # soil points are on the terrain surface
    soil = np.flatnonzero(scene.semantic == Semantic.SOIL)[:2000]
    z_ground = sc.terrain.height(det.returns.xyz_true[soil, :2])
    assert np.abs(det.returns.xyz_true[soil, 2] - z_ground).max() < 1e-4


def test_range_noise_sigma(small):
    scene, det = small
    along = np.einsum("nc,nc->n", scene.cloud.xyz - det.returns.xyz_true, det.returns.direction)
    assert np.std(along) == pytest.approx(SMALL.range_noise, rel=0.05)


def test_cast_shadows_darken_same_material(small):
    scene, det = small
    sh = det.shading
    bright = scene.cloud.rgb.astype(float).mean(axis=1)
    facing = sh.cos_sun > 0.4
    for cls in (Semantic.SOIL, Semantic.ROCK):
        m = (scene.semantic == cls) & facing
        shadow, lit = m & sh.in_shadow, m & ~sh.in_shadow
        assert shadow.sum() > 50 and lit.sum() > 50
        # same viewpoint, same class: shadowed points are much darker
        for v in np.unique(det.returns.view):
            s, li = shadow & (det.returns.view == v), lit & (det.returns.view == v)
            if s.sum() > 30 and li.sum() > 30:
                assert np.median(bright[s]) < 0.75 * np.median(bright[li])


def test_exposure_differs_between_viewpoints():
    spec = SMALL.replace(exposure_spread_ev=1.0, n_viewpoints=(4, 4), sensor_noise=0.0)
    scene, det = simulate_scene_with_details(spec, 11)
    gain = np.array(scene.meta["exposures"])
    assert np.ptp(np.log2(gain)) > 0.5
    # the same soil, seen by each viewpoint: brightness follows that viewpoint's gain
    soil = (scene.semantic == Semantic.SOIL) & ~det.shading.in_shadow & (det.shading.cos_sun > 0.5)
    albedo = det.shading.radiance.mean(axis=1)
    dn = []
    for v in range(4):
        m = soil & (det.returns.view == v)
        assert m.sum() > 200
        # compare DN against the scene radiance of the same points: DN = 255 (gain * L) ** (1/2.2)
        dn.append(np.median((scene.cloud.rgb[m].mean(axis=1) / 255.0) ** 2.2 / albedo[m]))
    np.testing.assert_allclose(np.array(dn) / gain, np.mean(np.array(dn) / gain), rtol=0.12)


def test_full_size_s1_counts_and_shares():
    scene = simulate_scene("S1", 0)
    assert len(scene) == 96_788
    shares = scene.meta["shares"]
    assert 0.2 < shares["rock"] < 0.55
    assert shares["soil"] > 0.2
    assert shares["hard_soil"] > 0.0 and shares["vegetation"] > 0.0 and shares["gravel"] > 0.0
    assert scene.meta["n_points_before_subsampling"] > len(scene)


def test_subsample_map_equalises_density():
    rng = np.random.default_rng(0)
    dense = rng.uniform(0, 0.5, (20000, 3)) * [1, 1, 0]  # 25 cells of 0.1 m, 800 points each
    sparse = rng.uniform(0, 0.5, (2000, 3)) * [1, 1, 0] + [1, 0, 0]  # 25 cells, 80 each
    xyz = np.vstack([dense, sparse])
    keep0 = subsample_map(np.random.default_rng(1), xyz, 5500, 0.0)
    keep1 = subsample_map(np.random.default_rng(1), xyz, 5500, 1.0)
    assert len(keep0) == len(keep1) == 5500 and len(np.unique(keep1)) == 5500
    assert np.all(np.diff(keep1) > 0)  # sorted (scan order kept)
    share_sparse0 = np.mean(keep0 >= 20000)
    share_sparse1 = np.mean(keep1 >= 20000)
    assert share_sparse0 == pytest.approx(2000 / 22000, abs=0.02)
    assert share_sparse1 > 0.3  # near-uniform density: sparse half keeps most of its points


def test_write_scene_round_trip(small, tmp_path):
    scene, _ = small
    out = tmp_path / "scene"
    paths = write_scene(scene, out)
    assert sorted(p.name for p in out.iterdir()) == ["cloud.ply", "scene.json", "truth.npz"]
    cloud = read_cloud(paths["cloud"])
    np.testing.assert_array_equal(cloud.xyz, scene.cloud.xyz)
    np.testing.assert_array_equal(cloud.rgb, scene.cloud.rgb)
    with np.load(paths["truth"]) as truth:
        for name in ("label", "semantic", "instance"):
            np.testing.assert_array_equal(truth[name], getattr(scene, name))
            assert truth[name].dtype == getattr(scene, name).dtype
    meta = json.loads(paths["meta"].read_text())
    assert meta["seed"] == 3 and meta["n_points"] == len(scene)
    assert meta["counts"] == scene.meta["counts"]


def test_bad_input():
    with pytest.raises(ValueError, match="unknown scene preset"):
        simulate_scene("nope", 0)
    with pytest.raises(TypeError):
        simulate_scene(42, 0)


def test_camera_parallax_bleeds_colour_only_at_depth_edges(small):
    scene, det = small
    shifted = det.colour.displaced
    assert 0.002 < shifted.mean() < 0.15
    # a displaced sample is where the camera ray ends: on the mesh, off the LiDAR point
    gap = np.linalg.norm(det.colour.points - det.returns.xyz_true, axis=1)
    assert np.median(gap[shifted]) > 0.02
    assert np.median(gap[~shifted]) < 0.02
    # without baseline and calibration error, the camera sees exactly the LiDAR point
    aligned = SMALL.replace(camera_offset=(0.0, 0.0, 0.0), calibration_error_deg=0.0)
    _, det0 = simulate_scene_with_details(aligned, 3)
    assert det0.colour.displaced.mean() < 0.002
    np.testing.assert_allclose(det0.colour.points[~det0.colour.displaced],
                               det0.returns.xyz_true[~det0.colour.displaced], atol=1e-4)


_HASH_SCRIPT = """
import hashlib
from rocksight.simulation import preset_spec, simulate_scene
spec = preset_spec("S1").replace(extent=(4.0, 4.0), n_points=3000, n_viewpoints=(2, 2))
s = simulate_scene(spec, 21)
print(hashlib.sha1(s.cloud.xyz.tobytes() + s.cloud.rgb.tobytes() + s.semantic.tobytes()
                   + s.instance.tobytes()).hexdigest())
"""


def test_deterministic_across_processes_and_hash_seeds():
    import os
    import subprocess
    import sys

    # str hashing differs between processes: no draw may depend on set or dict-of-str order
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run([sys.executable, "-c", _HASH_SCRIPT], env=env, capture_output=True, text=True, check=True)
    here = {}
    exec(compile(_HASH_SCRIPT.replace("print(", "here['digest'] = ("), "<hash>", "exec"), {"here": here})
    assert out.stdout.strip() == here["digest"]
