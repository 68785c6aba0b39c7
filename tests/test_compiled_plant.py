"""The compiled dynamics of every built-in vehicle against its readable twin, at random states:
one RK4 step, M̄ a + C̄ u, M̄ and C̄ u, N̄⁻¹ F, the disturbance's projection."""

from __future__ import annotations

import numpy as np
import pytest

from trailersim.model import (
    ActiveVehicle,
    PassiveTrainVehicle,
    PassiveVehicle,
    TrailerParams,
    TrainVehicle,
    rk4_step,
)
from trailersim.model import compiled as mc

RNG = np.random.default_rng(11)
CARTS = [TrailerParams.paper().replace(d=0.55, a=0.05, m2=1.2), TrailerParams.paper()]
MODELS = {
    "active": ActiveVehicle(),
    "passive": PassiveVehicle(),
    "train3": TrainVehicle(trailers=[*CARTS, TrailerParams.paper().replace(d=0.3)]),
    "passive_train2": PassiveTrainVehicle(trailers=CARTS),
}
GROUP = {"closed_form": (mc.rk4_one, mc.force_one, mc.reduced_one, mc.project_one, mc.torque_one),
         "train": (mc.rk4_train, mc.force_train, mc.reduced_train, mc.project_train,
                   mc.torque_train)}


def _states(model, n=8):
    for _ in range(n):
        q = RNG.normal(size=model.n_q) * 0.6
        u = RNG.normal(size=model.n_u) * 0.3
        yield q, u


@pytest.mark.parametrize("name", sorted(MODELS))
def test_the_compiled_functions_equal_the_models_methods(name):
    model = MODELS[name]
    cp = model.compiled_plant()
    assert (cp.n_q, cp.n_u, cp.n_tau) == (model.n_q, model.n_u, model.n_tau)
    rk4, force, reduced, project, torque = GROUP[cp.group]
    k1, k2, k3, k4, tmp, Mb, cu, rhs, W = mc.workspace(cp)
    m, nq = model.n_u, model.n_q
    taud = RNG.normal(size=(3, 3)) * 0.2
    for q, u in _states(model):
        x = np.concatenate([q, u])
        M, C, N = model.reduced_matrices(q, u)
        reduced(cp.family, cp.k, x, nq, Mb, cu, W)
        np.testing.assert_allclose(Mb, M, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(cu, C @ u, rtol=1e-12, atol=1e-12)
        a, F = RNG.normal(size=m), np.empty(m)
        force(cp.family, cp.k, x, nq, a, F, Mb, cu, W)
        np.testing.assert_allclose(F, M @ a + C @ u, rtol=1e-12, atol=1e-12)
        tau = np.empty(max(m, 3))
        torque(cp.family, cp.k, cp.Nbar_inv, F, tau)
        np.testing.assert_allclose(tau[: model.n_tau], np.linalg.solve(N, F), rtol=1e-10,
                                   atol=1e-12)
        td = np.zeros(max(m, 3))
        project(cp.family, cp.k, x, taud, 1, td)
        np.testing.assert_allclose(td[:m], model.project_disturbance(q, taud[1]), rtol=1e-12,
                                   atol=1e-12)
        t_in = np.zeros(max(model.n_tau, 3))
        t_in[: model.n_tau] = RNG.normal(size=model.n_tau) * 0.5
        xs = x.copy()
        rk4(cp.family, cp.k, cp.Nbar, xs, nq, t_in, td, 1e-3, k1, k2, k3, k4, tmp, Mb, cu, rhs, W)
        qn, un = rk4_step(model, q, u, t_in[: model.n_tau], td[:m], 1e-3)
        np.testing.assert_allclose(xs, np.concatenate([qn, un]), rtol=1e-12, atol=1e-13)


def test_the_groups_are_the_models_own():
    assert {MODELS[n].compiled_plant().group for n in ("active", "passive")} == {"closed_form"}
    assert {MODELS[n].compiled_plant().group for n in ("train3", "passive_train2")} == {"train"}
