"""Shading on hand-made scenes with known answers: cast shadows, exposure, tone curve."""

import numpy as np
import pytest
import trimesh

from rocksight.simulation.materials import Material
from rocksight.simulation.raycast import RayCaster
from rocksight.simulation.scenes import FieldScene, Heightfield, Semantic, _face_normals
from rocksight.simulation.shading import Lighting, shade_points, sun_direction


def _scene(with_roof: bool):
    """A 4 m x 4 m grey ground square at z=0 and, optionally, a 1 m roof slab at z=1 over x<0."""
    ground = trimesh.creation.box(extents=(4, 4, 0.02))
    ground.apply_translation((0, 0, -0.01))
    meshes = [ground]
    if with_roof:
        roof = trimesh.creation.box(extents=(1.5, 4, 0.05))
        roof.apply_translation((-1.0, 0, 1.0))
        meshes.append(roof)
    mesh = trimesh.util.concatenate(meshes)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    nf = len(f)
    return FieldScene(
        vertices=v, faces=f, vertex_albedo=np.full((len(v), 3), 0.3, np.float32),
        face_semantic=np.full(nf, Semantic.SOIL, np.uint8), face_instance=np.full(nf, -1, np.int32),
        face_material=np.full(nf, Material.HARD_SOIL, np.uint8), face_normals=_face_normals(v, f),
        terrain=Heightfield(-2, -2, 4.0, np.zeros((2, 2))),
    )


def _lighting(ev=(0.0,), noise=0.0, elevation=90.0):
    k = len(ev)
    return Lighting(np.deg2rad(elevation), 0.0, 1.0, 0.2, (1.0, 1.0, 1.0), (1.0, 1.0, 1.0), 0.0,
                    tuple(ev), tuple((1.0, 1.0, 1.0) for _ in range(k)), noise)


def _ground_points(scene, xy):
    """Hit the ground from above at xy (N, 2): points, faces, uv, directions."""
    caster = RayCaster(scene.vertices, scene.faces)
    top = np.column_stack([xy, np.full(len(xy), 0.5)])
    down = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
    hits = caster.first_hits(top, down)
    assert hits.hit.all()
    return caster, top + down * hits.distance[:, None], hits.face, hits.uv, down


def _open_ground(seed, n):
    """The roofless scene, its generator, and the ray-cast ground points under ``n`` random (x, y)."""
    scene = _scene(with_roof=False)
    rng = np.random.default_rng(seed)
    return (scene, rng, *_ground_points(scene, rng.uniform(-1.5, 1.5, (n, 2))))


def test_cast_shadow_darkens_points_under_the_roof():
    scene = _scene(with_roof=True)
    rng = np.random.default_rng(0)
    xy = np.column_stack([rng.uniform(-1.9, 1.9, 4000), rng.uniform(-1.5, 1.5, 4000)])
    caster, p, face, uv, d = _ground_points(scene, xy)
    ok = np.abs(p[:, 2]) < 1e-6  # ground hits only (below the roof height rays start under it)
    sh = shade_points(rng, scene, caster, p[ok], face[ok], uv[ok], d[ok], np.zeros(ok.sum(), int),
                      _lighting(), sky_rays=4)
    x = p[ok, 0]
    under = (x > -1.6) & (x < -0.4)  # roof spans x in [-1.75, -0.25]; sun at zenith
    clear = x > 0.3
    assert sh.in_shadow[under].mean() > 0.98
    assert sh.in_shadow[clear].mean() < 0.02
    bright = sh.rgb.astype(float).mean(axis=1)
    # lit: 0.3 * (1 + ~0.2 sky); shadow: only (partly blocked) sky + bounce -> several times darker
    assert bright[under].mean() < 0.6 * bright[clear].mean()
    assert sh.sky_visible[under].mean() < sh.sky_visible[clear].mean()


def test_sun_cosine_law_and_no_shadow_without_occluder():
    scene, rng, caster, p, face, uv, d = _open_ground(1, 2000)
    view = np.zeros(len(p), int)
    r = {}
    for elev in (90.0, 30.0):
        sh = shade_points(rng, scene, caster, p, face, uv, d, view, _lighting(elevation=elev), sky_rays=0)
        assert not sh.in_shadow.any()
        r[elev] = np.median(sh.radiance[:, 1])
    # radiance = 0.3 * (sun * cos + sky * 1 + bounce): the sun term scales with sin(elevation)
    bounce = lambda e: 0.04 * (np.sin(np.deg2rad(e)) + 0.2)  # noqa: E731
    sun90 = r[90.0] / 0.3 - 0.2 - bounce(90)
    sun30 = r[30.0] / 0.3 - 0.2 - bounce(30)
    assert sun30 / sun90 == pytest.approx(0.5, rel=0.05)


def test_exposure_difference_between_viewpoints_is_measurable():
    scene, rng, caster, p, face, uv, d = _open_ground(2, 6000)
    view = np.arange(len(p)) % 2
    sh = shade_points(rng, scene, caster, p, face, uv, d, view, _lighting(ev=(0.0, -1.0)), sky_rays=0)
    m0 = sh.rgb[view == 0].astype(float).mean()
    m1 = sh.rgb[view == 1].astype(float).mean()
    # the same surface, one EV darker: DN ratio 2**(-1/2.2) through the tone curve
    assert m1 / m0 == pytest.approx(2 ** (-1 / 2.2), rel=0.03)
    assert sh.exposure[0] / sh.exposure[1] == pytest.approx(2.0, rel=0.02)  # auto exposure ~ equal


def test_strong_exposure_saturates_and_noise_is_bounded():
    scene, rng, caster, p, face, uv, d = _open_ground(3, 3000)
    view = np.zeros(len(p), int)
    over = shade_points(rng, scene, caster, p, face, uv, d, view, _lighting(ev=(3.0,)), sky_rays=0)
    assert (over.rgb == 255).all(axis=1).mean() > 0.9
    noisy = shade_points(rng, scene, caster, p, face, uv, d, view, _lighting(noise=1.0), sky_rays=0)
    clean = shade_points(rng, scene, caster, p, face, uv, d, view, _lighting(noise=0.0), sky_rays=0)
    # material grain is the same model in both; sensor noise adds a few DN of spread
    extra = noisy.rgb.astype(float).std() ** 2 - clean.rgb.astype(float).std() ** 2
    assert 1.0 < extra < 60.0


def test_sun_direction():
    np.testing.assert_allclose(sun_direction(np.pi / 2, 0.3), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(sun_direction(0.0, np.pi / 2), [0, 1, 0], atol=1e-12)
