"""holdout4's generator: deterministic, and its labels match its geometry (fast: one scene, twice)."""

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks" / "holdout4"))

pytest.importorskip("embreex")
import generator as gen
from scipy.spatial import cKDTree

SEED = 5   # a tors scene, spinning 32-beam (the quickest to build)


def closest_on_triangles(p, a, b, c):
    """Closest point on triangles (a, b, c) to points p, all (M, 3) (Ericson, RTCD 5.1.5)."""
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = np.einsum("ij,ij->i", ab, ap), np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3, d4 = np.einsum("ij,ij->i", ab, bp), np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5, d6 = np.einsum("ij,ij->i", ab, cp), np.einsum("ij,ij->i", ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    den = np.where(np.abs(va + vb + vc) > 0, va + vb + vc, 1e-30)
    v, w = vb / den, vc / den
    out = a + ab * v[:, None] + ac * w[:, None]                                    # interior
    with np.errstate(divide="ignore", invalid="ignore"):
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        t_ac = d2 / (d2 - d6)
        t_ab = d1 / (d1 - d3)
    regions = [
        (va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0), b + (c - b) * t_bc[:, None],
        (vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * t_ac[:, None],
        (vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * t_ab[:, None],
        (d6 >= 0) & (d5 <= d6), c,
        (d3 >= 0) & (d4 <= d3), b,
        (d1 <= 0) & (d2 <= 0), a,
    ]
    for mask, q in reversed([(regions[i], regions[i + 1]) for i in range(0, len(regions), 2)]):
        out = np.where(mask[:, None], q, out)
    return out


def distance_to_faces(points, tri, k=400):
    """Distance from each point to the nearest of the k triangles whose centroids are nearest."""
    tree = cKDTree(tri.mean(axis=1))
    _, idx = tree.query(points, k=min(k, len(tri)))
    P = np.repeat(points, idx.shape[1], axis=0)
    T = tri[idx.ravel()]
    q = closest_on_triangles(P, T[:, 0], T[:, 1], T[:, 2])
    return np.linalg.norm(q - P, axis=1).reshape(len(points), -1).min(axis=1)


def test_closest_on_triangles_against_brute_force():
    rng = np.random.default_rng(0)
    a, b, c = (rng.normal(size=(400, 3)) for _ in range(3))
    p = rng.normal(size=(400, 3)) * 2
    q = closest_on_triangles(p, a, b, c)
    # brute force: a dense barycentric grid on each triangle
    u, v = np.meshgrid(np.linspace(0, 1, 151), np.linspace(0, 1, 151))
    m = (u + v) <= 1
    u, v = u[m], v[m]
    grid = a[:, None] + (b - a)[:, None] * u[None, :, None] + (c - a)[:, None] * v[None, :, None]
    brute = np.linalg.norm(grid - p[:, None], axis=2).min(axis=1)
    exact = np.linalg.norm(q - p, axis=1)
    assert np.all(exact <= brute + 1e-12)
    assert np.max(brute - exact) < 0.05


@pytest.fixture(scope="module")
def scenes():
    return gen.generate(SEED, with_mesh=True), gen.generate(SEED)


def test_deterministic(scenes):
    a, b = scenes
    assert a.meta == b.meta
    for name in ("xyz", "rgb", "cls", "inst", "kinds", "true_xyz", "mixed"):
        x, y = getattr(a, name), getattr(b, name)
        assert x is not None and np.array_equal(x, y), name


def test_size_classes_and_noise(scenes):
    sc = scenes[0]
    assert 80000 <= len(sc.xyz) <= 150000
    assert 0.01 < sc.is_rock.mean() < 0.6
    assert np.all((sc.inst >= 0) == sc.is_rock)
    assert len(np.unique(sc.cls)) >= 5
    assert sc.xyz.dtype == np.float64 and sc.rgb.dtype == np.uint8
    # range noise: the measured point is near its true surface point (not for mixed edge returns)
    err = np.linalg.norm(sc.xyz - sc.true_xyz, axis=1)[~sc.mixed]
    sigma = sc.meta["range_noise_m"]
    assert 0.5 * sigma < np.median(err) < 2.0 * sigma
    assert 0.0 < sc.mixed.mean() < 0.2


def test_labels_lie_on_their_meshes(scenes):
    sc = scenes[0]
    rng = np.random.default_rng(1)
    tri = sc.mesh.triangles
    rock_tri = tri[sc.face_cls == gen.C["rock"]]
    clean = ~sc.mixed
    rock = np.flatnonzero(sc.is_rock & clean)
    other = np.flatnonzero(~sc.is_rock & clean)
    rock = rng.choice(rock, min(3000, len(rock)), replace=False)
    other = rng.choice(other, 3000, replace=False)
    d_rock = distance_to_faces(sc.true_xyz[rock], rock_tri)
    assert np.quantile(d_rock, 0.999) < 2e-4, "points labelled rock must lie on rock meshes"
    d_other = distance_to_faces(sc.true_xyz[other], rock_tri)
    assert np.mean(d_other > 2e-4) > 0.99, "non-rock points must not lie on rock meshes"
    # and every point lies on some mesh face of its own class
    for c in np.unique(sc.cls[other]):
        sel = other[sc.cls[other] == c][:500]
        d = distance_to_faces(sc.true_xyz[sel], tri[sc.face_cls == c])
        assert np.quantile(d, 0.99) < 2e-4, gen.CLASSES[c]


def test_evaluator_reads_ply_and_scores(tmp_path):
    import evaluate as ev
    rng = np.random.default_rng(2)
    xyz = rng.normal(size=(50, 3))
    rgb = rng.integers(0, 256, (50, 3)).astype(np.uint8)
    gen.write_ply(tmp_path / "a.ply", xyz, rgb)
    p = ev.read_ply(tmp_path / "a.ply")
    assert np.allclose(np.column_stack([p["x"], p["y"], p["z"]]), xyz, atol=1e-6)
    assert np.array_equal(np.column_stack([p["red"], p["green"], p["blue"]]), rgb)
    (tmp_path / "b.ply").write_text("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n"
                                    "property uchar label\nend_header\n1.5 1\n-2 0\n")
    q = ev.read_ply(tmp_path / "b.ply")
    assert q["x"].tolist() == [1.5, -2.0] and q["label"].tolist() == [1, 0]
    # 4 rock points (instances 0, 1 of kinds block, talus), 6 others (soil, stump)
    cls = np.array([0, 0, 0, 0, 1, 1, 1, 1, 7, 7])
    inst = np.array([0, 0, 1, 1, -1, -1, -1, -1, -1, -1])
    kinds = np.array([gen.K["block"], gen.K["talus"]])
    pred = np.array([1, 1, 0, 0, 0, 0, 0, 1, 1, 0], bool)
    r = ev.score(cls, inst, kinds, pred)
    assert r["accuracy"] == pytest.approx(0.6)
    assert r["iou"] == pytest.approx(2 / 6) and r["precision"] == 0.5 and r["recall"] == 0.5
    assert r["false_rock_by_class"]["soil"]["labelled_rock"] == 0.25
    assert r["false_rock_by_class"]["stump"]["share_of_false_rock"] == 0.5
    assert r["missed_rock_by_kind"]["block"]["missed"] == 0.0
    assert r["missed_rock_by_kind"]["talus"] == {"points": 2, "missed": 1.0, "instances": 1, "lost_whole": 1}
