import numpy as np
import pytest

from rocksight.geometry.transforms import invert, is_rigid, look_at, read_transform, format_transform, transform_points
from rocksight.errors import InputError
from rocksight.sampling.frames import V_REF, standoff_transform, target_transform, tool_rotation


def _random_unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_target_transform_is_rigid_with_z_approach_and_point_translation():
    rng = np.random.default_rng(0)
    for approach, point in zip(_random_unit(rng, 200), rng.uniform(-1, 1, (200, 3))):
        T = target_transform(point, approach)
        R = T[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert abs(np.linalg.det(R) - 1.0) < 1e-9
        np.testing.assert_allclose(T[3], [0, 0, 0, 1], atol=0)
        np.testing.assert_allclose(T[:3, 2], approach, atol=1e-9)
        np.testing.assert_allclose(T[:3, 3], point, atol=1e-12)
        # x from v_ref by Gram-Schmidt: in the plane of v_ref and z, on v_ref's side.
        x = T[:3, 0]
        assert abs(np.dot(np.cross(V_REF, approach), x)) < 1e-9
        assert x @ V_REF > 0
        np.testing.assert_allclose(T[:3, 1], np.cross(T[:3, 2], T[:3, 0]), atol=1e-12)


@pytest.mark.parametrize("approach", [(1, 0, 0), (-1, 0, 0), (1, 1e-9, 0)])
def test_gram_schmidt_fallback_when_approach_parallel_to_vref(approach):
    R = tool_rotation(np.array(approach, float))
    z = np.asarray(approach, float) / np.linalg.norm(approach)
    assert np.all(np.isfinite(R))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert abs(np.linalg.det(R) - 1) < 1e-9
    np.testing.assert_allclose(R[:, 2], z, atol=1e-9)
    # The fallback reference (0, 1, 0) gives x along +y.
    np.testing.assert_allclose(R[:, 0], [0, 1, 0], atol=1e-6)


def test_nearly_parallel_approach_still_orthonormal():
    R = tool_rotation(np.array([1.0, 1e-5, 0.0]))
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)


def test_standoff_is_back_along_the_normal():
    T = target_transform([0.5, 0.1, 0.2], [0.0, 0.0, -1.0])
    S = standoff_transform(T, 0.1)
    np.testing.assert_allclose(S[:3, :3], T[:3, :3])
    np.testing.assert_allclose(S[:3, 3], [0.5, 0.1, 0.3], atol=1e-12)  # normal is +z: back = up


def test_invert_and_look_at():
    T = look_at([1.0, 2.0, 3.0], [0.0, 0.0, 0.0])
    assert is_rigid(T, 1e-12)
    np.testing.assert_allclose(invert(T) @ T, np.eye(4), atol=1e-12)
    # The target is straight ahead on the optical axis.
    p = transform_points(invert(T), [0.0, 0.0, 0.0])
    np.testing.assert_allclose(p[:2], 0, atol=1e-12)
    assert p[2] > 0


def test_read_transform_round_trip_and_errors(tmp_path):
    T = look_at([0.3, -0.2, 0.9], [0.5, 0.0, 0.0])
    f = tmp_path / "T.txt"
    f.write_text("# T_base_cam\n" + format_transform(T))
    np.testing.assert_allclose(read_transform(f), T, atol=1e-11)
    assert is_rigid(read_transform(f), 1e-12)
    bad = {
        "short.txt": "1 0 0 0\n0 1 0 0\n0 0 1 0\n",
        "word.txt": "1 0 0 x\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
        "scaled.txt": "2 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
        "mirror.txt": "-1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
        "nan.txt": "nan 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n",
        "lastrow.txt": "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 1 1\n",
    }
    for name, text in bad.items():
        (tmp_path / name).write_text(text)
        with pytest.raises(InputError) as e:
            read_transform(tmp_path / name)
        assert name in str(e.value)
    with pytest.raises(InputError, match="not found"):
        read_transform(tmp_path / "missing.txt")
