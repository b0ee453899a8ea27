"""Issue 9's wider rock forms: jointed tall blocks and slabs, the cliff band, the new presets."""

import numpy as np
import pytest

from rocksight.simulation import PRESETS, SceneSpec, Semantic, preset_spec, simulate_scene_with_details
from rocksight.simulation.raycast import RayCaster
from rocksight.simulation.rocks import jointed_block_mesh
from rocksight.simulation.scenes import build_scene


@pytest.mark.parametrize("size", [(1.2, 0.9, 0.75), (1.2, 1.0, 0.15)])
def test_jointed_block_is_watertight_box_like_and_sized(size):
    mesh = jointed_block_mesh(np.random.default_rng(4), size, subdivisions=4)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    np.testing.assert_allclose(mesh.extents, size, rtol=1e-9)
    # flat faces: a box-like block fills most of its box (a weathered rock_mesh fills 25-75 %)
    assert 0.7 * np.prod(size) < mesh.volume < np.prod(size)
    top = mesh.area_faces[mesh.face_normals[:, 2] > 0.95].sum() / (size[0] * size[1])
    assert top > 0.5  # a flat top over at least half the footprint


def test_tall_block_seen_from_robot_height_has_no_top():
    """The issue's lost boulder: 1.2 m wide, 0.75 m high, LiDAR 0.5 m up and 3 m away."""
    mesh = jointed_block_mesh(np.random.default_rng(0), (1.2, 0.9, 0.75), subdivisions=5)
    v = np.asarray(mesh.vertices) - [0.0, 0.0, mesh.bounds[0, 2] + 0.04]  # sunk 4 cm into flat ground at z = 0
    caster = RayCaster(v, np.asarray(mesh.faces))
    eye = np.array([-3.0, 0.0, 0.5])
    az, el = np.meshgrid(np.radians(np.linspace(-15, 15, 200)), np.radians(np.linspace(-12, 8, 100)))
    d = np.column_stack([np.cos(el.ravel()) * np.cos(az.ravel()), np.cos(el.ravel()) * np.sin(az.ravel()),
                         np.sin(el.ravel())])
    hits = caster.first_hits(np.broadcast_to(eye, d.shape), d)
    p = eye + d[hits.hit] * hits.distance[hits.hit, None]
    above = p[:, 2] > 0.0
    nz = mesh.face_normals[hits.face[hits.hit]][above, 2]
    assert above.sum() > 1000
    assert np.mean(nz < np.cos(np.radians(45))) > 0.9  # nearly every normal > 45 deg from up
    assert np.mean(nz**2) < 0.1


@pytest.fixture(scope="module")
def block_scene():
    spec = preset_spec("blocks").replace(extent=(7.0, 7.0), n_tall_blocks=(4, 4), n_slabs=(3, 3), n_rocks=(2, 4),
                                         n_trees=(0, 0), n_shrubs=(1, 1))
    return build_scene(np.random.default_rng(11), spec), spec


def _areas(scene, faces):
    tri = scene.vertices[scene.faces[faces]]
    return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)


def test_blocks_and_slabs_have_their_proportions(block_scene):
    scene, spec = block_scene
    blocks = [r for r in scene.rocks if r["kind"] == "block"]
    slabs = [r for r in scene.rocks if r["kind"] == "slab"]
    assert len(blocks) >= 3 and len(slabs) >= 2
    for r in blocks:
        w, dpt, h = r["size"]
        assert spec.tall_block_height[0] - 1e-9 <= h / w <= spec.tall_block_height[1] + 1e-9
        faces = scene.face_instance == r["id"]
        steep = np.abs(scene.face_normals[faces, 2]) < 0.5
        area = _areas(scene, faces)
        assert area[steep].sum() / area.sum() > 0.35  # steep sides, not a dome
    for r in slabs:
        w, _, t = r["size"]
        assert spec.slab_thickness[0] <= t <= spec.slab_thickness[1]
        assert r["height_above_ground"] / w < 0.25  # low and wide
        faces = scene.face_instance == r["id"]
        area = _areas(scene, faces)
        assert area[scene.face_normals[faces, 2] > 0.9].sum() / area.sum() > 0.3  # a flat top


def test_block_faces_are_rock_instances(block_scene):
    scene, _ = block_scene
    rock = scene.face_semantic == Semantic.ROCK
    np.testing.assert_array_equal(np.unique(scene.face_instance[rock]), np.arange(len(scene.rocks)))
    assert (scene.face_instance[~rock] == -1).all()


OUTCROP = preset_spec("outcrop").replace(n_points=30_000, cliff_drystone=1.0, cliff_ledge_vegetation=(1.0, 1.0),
                                         n_viewpoints=(3, 3))


@pytest.fixture(scope="module")
def outcrop():
    return simulate_scene_with_details(OUTCROP, 2)


def test_outcrop_face_fills_the_view(outcrop):
    scene, det = outcrop
    assert scene.meta["rock_share"] > 0.5
    cliff = scene.meta["scene"]["cliff"]
    face_points = scene.instance == cliff["instance"]
    assert face_points.mean() > 0.4  # the face itself is most of the cloud
    for name in ("soil", "vegetation", "gravel", "hard_soil"):
        assert scene.meta["shares"][name] > 0.002, name
    kinds = {r["kind"] for r in scene.meta["scene"]["rocks"]}
    assert {"cliff", "drystone"} <= kinds
    # robots stand in front of the face and look at it
    for vp in det.viewpoints:
        assert vp.position[1] < OUTCROP.cliff_offset - OUTCROP.view_distance[0] + 0.01
        assert abs(np.degrees(vp.yaw) - 90) < 4 * OUTCROP.view_yaw_jitter_deg


def test_outcrop_truth_follows_the_surfaces(outcrop):
    scene, det = outcrop
    cliff = scene.meta["scene"]["cliff"]
    p = det.returns.xyz_true
    n = det.scene.face_normals[det.returns.face]
    on_band = (p[:, 1] > cliff["y_foot"] - 0.3) & (p[:, 2] > cliff["base_z"] + 0.3)
    # up-facing shelves on the face carry soil and grass (ledge vegetation = 1): not rock
    shelf = on_band & (n[:, 2] > 0.85) & (p[:, 2] < cliff["base_z"] + cliff["height"] - 0.1)
    assert shelf.sum() > 50
    assert np.mean(scene.label[shelf] == 0) > 0.9
    # the steep face is rock except where moss grows on it
    steep = on_band & (np.abs(n[:, 2]) < 0.5) & (p[:, 2] < cliff["base_z"] + cliff["height"] - 0.1)
    assert np.isin(scene.semantic[steep], [Semantic.ROCK, Semantic.VEGETATION]).mean() > 0.97
    assert scene.label[steep].mean() > 0.7
    # scree (gravel) lies at the foot, in front of the face, lower than the talus plus a stone
    gravel = scene.semantic == Semantic.GRAVEL
    near_face = gravel & (p[:, 1] > cliff["y_foot"] - 3.0)
    assert near_face.sum() > 100
    assert np.quantile(p[near_face, 2] - cliff["base_z"], 0.99) < cliff["talus_height_max"] + 0.2


def test_new_presets_listed_documented_and_round_trip():
    import json

    for name in ("blocks", "slabs", "low_sensor", "outcrop"):
        assert name in PRESETS
        spec = preset_spec(name)
        assert SceneSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
        import rocksight.simulation.spec as module

        assert f"\n{name}\n" in module.__doc__
    assert preset_spec("low_sensor").lidar_height[1] <= 0.5
    assert preset_spec("blocks").lidar_height == (0.4, 0.6)
    # the paper's presets draw none of the new forms
    for name in ("S1", "S2", "S3"):
        s = preset_spec(name)
        assert not s.cliff and s.n_tall_blocks == (0, 0) and s.n_slabs == (0, 0)


@pytest.mark.parametrize("changes", [{"view_layout": "facing"}, {"cliff": True, "cliff_dip_deg": (80, 95)},
                                     {"cliff_drystone": 1.5}, {"slab_thickness": (0.0, 0.1)}])
def test_bad_new_knobs_rejected(changes):
    with pytest.raises(ValueError):
        SceneSpec(**changes)
