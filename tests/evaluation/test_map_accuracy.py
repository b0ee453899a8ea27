"""Point-to-mesh distances of evaluate map: the triangle routine and the candidate search against brute force."""

import numpy as np

from rocksight.evaluation.mapping import closest_points_on_triangles, map_accuracy, point_mesh_distances


def test_closest_points_on_triangles_match_trimesh():
    import trimesh

    rng = np.random.default_rng(0)
    tri = rng.normal(size=(3000, 3, 3))
    p = rng.normal(size=(3000, 3)) * 2.0                 # inside, beyond edges and beyond vertices
    ours = closest_points_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2])
    ref = trimesh.triangles.closest_point(tri, p)
    assert np.abs(ours - ref).max() < 1e-9


def _heightfield(n=40, size=4.0, seed=1):
    rng = np.random.default_rng(seed)
    x, y = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n))
    z = 0.1 * np.sin(3 * x) * np.cos(2 * y) + 0.01 * rng.normal(size=x.shape)
    vertices = np.column_stack([x.ravel(), y.ravel(), z.ravel()])
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).ravel()
    faces = np.concatenate([np.column_stack([a, a + 1, a + n]), np.column_stack([a + 1, a + n + 1, a + n])])
    return vertices, faces


def test_candidate_search_equals_brute_force_on_a_terrain_mesh():
    rng = np.random.default_rng(2)
    vertices, faces = _heightfield()
    p = np.column_stack([rng.uniform(0.2, 3.8, (400, 2)), rng.normal(0, 0.05, 400)])
    d, _ = point_mesh_distances(p, vertices, faces)
    tri = vertices[faces]
    brute = np.full(len(p), np.inf)
    for k in range(0, len(tri), 500):                  # all faces for every point (the reference)
        t = tri[k:k + 500]
        q = closest_points_on_triangles(np.repeat(p, len(t), axis=0), np.tile(t[:, 0], (len(p), 1)),
                                        np.tile(t[:, 1], (len(p), 1)), np.tile(t[:, 2], (len(p), 1)))
        brute = np.minimum(brute, np.linalg.norm(q - np.repeat(p, len(t), axis=0), axis=1).reshape(len(p), -1).min(axis=1))
    assert np.abs(d - brute).max() < 1e-9


def test_map_accuracy_undoes_the_alignment():
    vertices, faces = _heightfield()
    rng = np.random.default_rng(3)
    on = vertices[faces[rng.integers(0, len(faces), 2000)]].mean(axis=1)    # points on the surface
    T = np.eye(4)
    c, s = np.cos(0.3), np.sin(0.3)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = [1.0, -2.0, 0.5]
    in_map = (on - T[:3, 3]) @ T[:3, :3]               # the map's frame: T maps it into the scene
    acc, d = map_accuracy(in_map, vertices, faces, T_scene_map=T)
    assert acc.median < 1e-9 and acc.within_2cm == 1.0
    off, _ = map_accuracy(in_map + [0, 0, 0.03], vertices, faces, T_scene_map=T)
    assert 0.02 < off.median < 0.031
