import numpy as np
import pytest

from rocksight.sampling.temporal import TemporalFilter


def test_single_frame_passes_through_unchanged():
    p = np.array([0.3, -0.1, 0.7])
    np.testing.assert_array_equal(TemporalFilter().update(p), p)


def test_ema_inside_delta():
    f = TemporalFilter(window=1, beta=0.8, delta=0.05)
    p0, p1 = np.zeros(3), np.array([0.01, 0.0, 0.0])
    f.update(p0)
    # (2.17) with N = 1: p_stable = 0.8 * p0 + 0.2 * p1.
    np.testing.assert_allclose(f.update(p1), [0.002, 0, 0], atol=1e-15)
    np.testing.assert_allclose(f.update(p1), [0.002 * 0.8 + 0.2 * 0.01, 0, 0], atol=1e-15)


def test_sliding_mean_smooths_noise():
    rng = np.random.default_rng(0)
    f = TemporalFilter(window=5, beta=0.8, delta=0.05)
    truth = np.array([0.2, 0.1, 0.7])
    raw = truth + rng.normal(0, 0.005, (200, 3))
    out = np.array([f.update(p) for p in raw])
    assert np.linalg.norm(out[50:] - truth, axis=1).std() < 0.3 * np.linalg.norm(raw[50:] - truth, axis=1).std()
    assert np.linalg.norm(out[50:].mean(axis=0) - truth) < 0.002


def test_one_off_jump_is_ignored():
    f = TemporalFilter(window=5, beta=0.8, delta=0.05, relock_frames=3)
    p = np.array([0.0, 0.0, 0.7])
    for _ in range(5):
        f.update(p)
    before = f.stable
    np.testing.assert_array_equal(f.update(p + [0.3, 0, 0]), before)  # the jump frame: held
    after = f.update(p)
    np.testing.assert_allclose(after, p, atol=1e-12)  # history not polluted by the outlier
    assert f.jumps_ignored == 1 and f.relocks == 0


def test_persistent_jump_relocks():
    f = TemporalFilter(window=5, beta=0.8, delta=0.05, relock_frames=3)
    p, q = np.array([0.0, 0.0, 0.7]), np.array([0.4, 0.0, 0.7])
    for _ in range(5):
        f.update(p)
    out = [f.update(q) for _ in range(3)]
    np.testing.assert_allclose(out[0], p, atol=1e-12)
    np.testing.assert_allclose(out[1], p, atol=1e-12)
    np.testing.assert_allclose(out[2], q, atol=1e-12)  # re-locked at the third consistent jump
    assert f.relocks == 1
    np.testing.assert_allclose(f.update(q), q, atol=1e-12)


def test_scattered_jumps_do_not_relock():
    f = TemporalFilter(window=5, delta=0.05, relock_frames=3)
    p = np.zeros(3)
    f.update(p)
    for k in range(6):
        f.update(p + [0.3 * (-1) ** k, 0.2 * k, 0])
    np.testing.assert_allclose(f.stable, p)
    assert f.relocks == 0


def test_validation():
    with pytest.raises(ValueError):
        TemporalFilter(window=0)
    with pytest.raises(ValueError):
        TemporalFilter(beta=1.0)
    with pytest.raises(ValueError):
        TemporalFilter().update([np.nan, 0, 0])
