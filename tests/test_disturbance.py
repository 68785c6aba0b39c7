"""Disturbances: eq. 47, the composable shapes, seeding."""

from __future__ import annotations

import numpy as np
import pytest

from trailersim.errors import SettingsError
from trailersim.sim.disturbance import (
    Constant,
    NoDisturbance,
    PaperDisturbance,
    Ramp,
    Scaled,
    Sinusoid,
    Step,
    Sum,
    UniformNoise,
    Window,
)


def test_paper_disturbance_eq47_window_and_bounds():
    d = PaperDisturbance()
    t = np.arange(0, 80, 0.001)
    x = d.sample(t, seed=3)
    inside = (t >= 30) & (t <= 40)
    assert np.all(x[~inside] == 0)
    s = np.sin(0.05 * t[inside])
    lo = np.column_stack([0.1 + 0.2 * s, 0.05 + 0.1 * s, 0.05 + 0.1 * s])
    hi = lo + np.array([0.02, 0.01, 0.01])
    assert np.all(x[inside] >= lo - 1e-15) and np.all(x[inside] <= hi + 1e-15)
    # the random part is uniform on [0, 1]: its mean over 1000 draws is near 1/2
    rho = (x[inside] - lo) / np.array([0.02, 0.01, 0.01])
    assert abs(rho.mean() - 0.5) < 0.03
    # and it is held over 10 ms: constant within each 10 ms bin from t = 30 s
    bins = np.floor((t[inside] - 30.0) / 0.01 + 1e-9).astype(int)
    for b in (0, 1, 500, 999):
        sel = rho[bins == b, 0]
        assert sel.size >= 10 and np.ptp(sel) < 1e-9
    assert np.ptp(rho[:, 0]) > 0.9


def test_same_seed_same_draws_whatever_the_grid():
    d = PaperDisturbance()
    fine = d.sample(np.arange(0, 50, 0.0005), seed=7)[::2]
    coarse = d.sample(np.arange(0, 50, 0.001), seed=7)
    np.testing.assert_array_equal(fine, coarse)
    other = d.sample(np.arange(0, 50, 0.001), seed=8)
    assert not np.array_equal(other, coarse)
    # a scalar call agrees with the vector
    np.testing.assert_array_equal(d(35.0123, seed=7), d.sample(np.array([35.0123]), seed=7)[0])


def test_shapes_and_composition():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    c = Constant((1.0, 2.0, 3.0))
    np.testing.assert_allclose(c.sample(t), np.tile([1, 2, 3], (4, 1)))
    np.testing.assert_allclose(Step(1.0, time=2.0).sample(t)[:, 0], [0, 0, 1, 1])
    np.testing.assert_allclose(Ramp(0.5, start=1.0).sample(t)[:, 1], [0, 0, 0.5, 1.0])
    sin = Sinusoid(amplitude=(1, 0, 0), omega=np.pi / 2)
    np.testing.assert_allclose(sin.sample(t)[:, 0], [0, 1, 0, -1], atol=1e-12)
    w = Window(c, 1.0, 2.0)
    np.testing.assert_allclose(w.sample(t)[:, 2], [0, 3, 3, 0])
    total = c + Step(1.0, time=2.0)
    assert isinstance(total, Sum) and len(total.terms) == 2
    np.testing.assert_allclose(total.sample(t)[:, 0], [1, 1, 2, 2])
    np.testing.assert_allclose((2 * c).sample(t), 2 * c.sample(t))
    assert isinstance(c * 2, Scaled)
    np.testing.assert_allclose(NoDisturbance().sample(t), 0)


def test_noise_terms_in_a_sum_get_different_streams():
    n = UniformNoise(low=-1, high=1)
    both = (n + n).sample(np.arange(0, 1, 0.01), seed=1)
    single = n.sample(np.arange(0, 1, 0.01), seed=1)
    assert not np.allclose(both, 2 * single)
    assert np.all(np.abs(single) <= 1)


@pytest.mark.parametrize(
    "make, field",
    [
        (lambda: Constant((1, 2)), "value"),
        (lambda: Constant(np.nan), "value"),
        (lambda: PaperDisturbance(hold=0), "hold"),
        (lambda: PaperDisturbance(start=40, end=30), "end"),
        (lambda: Window(Constant(1), 5, 1), "end"),
        (lambda: UniformNoise(low=1, high=0), "low"),
        (lambda: Step(1, time=float("inf")), "time"),
        (lambda: Sinusoid(omega="fast"), "omega"),
    ],
)
def test_bad_disturbances_are_refused(make, field):
    with pytest.raises(SettingsError) as err:
        make()
    assert field in str(err.value)
