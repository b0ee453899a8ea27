"""The analytic body trajectory: loop shape, gait schedule and exact derivatives."""

import numpy as np
import pytest

from rocksight.simulation.trajectory import GaitSchedule, _smoothstep, plan_loop, plan_schedule


@pytest.mark.parametrize("seed", range(8))
def test_loop_is_a_walkable_closed_curve(seed):
    loop = plan_loop(np.random.default_rng(seed), 27.0, (2.5, 6.0), 0.12)
    u = np.linspace(0, 2 * np.pi, 4000, endpoint=False)
    c, c1, c2 = loop.derivatives(u, 2)
    curvature = (c1[:, 0] * c2[:, 1] - c1[:, 1] * c2[:, 0]) / np.linalg.norm(c1, axis=1) ** 3
    assert 1 / np.abs(curvature).max() > 1.2  # turns a quadruped can walk
    assert loop.length() == pytest.approx(27.0, rel=0.05)  # sized to the walk
    # star-shaped about the origin (the polar angle advances monotonically): never crosses itself
    polar = np.unwrap(np.arctan2(c[:, 1], c[:, 0]))
    step = np.diff(polar)
    assert (step > 0).all() or (step < 0).all()
    np.testing.assert_allclose(loop.derivatives(np.array([0.0, 2 * np.pi]), 0)[0][0],
                               loop.derivatives(np.array([0.0, 2 * np.pi]), 0)[0][1], atol=1e-12)


def test_smoothstep_and_its_integral():
    x = np.linspace(-0.5, 1.5, 2001)
    integral, s, ds, dds = _smoothstep(x)
    h = x[1] - x[0]
    np.testing.assert_allclose(np.gradient(integral, h)[1:-1], s[1:-1], atol=1e-5)
    np.testing.assert_allclose(np.gradient(s, h)[1:-1], ds[1:-1], atol=1e-3)
    np.testing.assert_allclose(np.gradient(ds, h)[2:-2], dds[2:-2], atol=5e-2)
    assert s[0] == 0 and s[-1] == 1 and integral[-1] == pytest.approx(0.5 + 0.5)


def test_schedule_stops_exactly_where_asked():
    omega = 0.2
    sched = plan_schedule(2.0, 60.0, 1.0, omega, [1.0, 2.5], 3.0)
    assert isinstance(sched, GaitSchedule) and np.isinf(sched.down[-1])
    t = np.linspace(0, 40, 40001)
    G, g, _, _ = sched.evaluate(t)
    u = omega * G
    for stop in (1.0, 2.5):
        halted = np.flatnonzero(np.isclose(u, stop, atol=1e-12) & (g == 0))
        assert len(halted) > 2000  # a 3 s pause at exactly that progress
    assert (g[t < 2.0] == 0).all() and g.max() == pytest.approx(1.0)
