"""Tests of trailersim.model.train: trains of N on-axle trailers (docs/model.md §13).

(a) N = 1 is the paper's model exactly (both vehicles); (b) for N = 2 and 3 the reduced matrices
equal an independent SymPy derivation from the Lagrangian of the bodies' positions (the passive
S from solving the no-slip constraints symbolically, not from the code's recursion);
(c) Properties 3-4 along trajectories, energy conservation without input, the passive
constraints; (d) the passive steady circle r_i = √(r_{i−1}² − d_i²); (e) geometry, registration,
a closed-loop run, bad input.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import sympy as sp

import trailersim as ts
from trailersim.errors import ParameterError
from trailersim.model import (
    MAX_TRAILERS,
    VEHICLES,
    ActiveVehicle,
    PassiveTrainVehicle,
    PassiveVehicle,
    TrailerParams,
    TrainVehicle,
    rk4_step,
    vehicle_model,
)
from trailersim.model.params import VehicleParams

# Every field distinct and nonzero (a = 0 would hide a mix-up of d and d − a), per cart too.
GENERIC = VehicleParams(a=0.11, b=0.07, d=0.45, l=0.04, r=0.055, m1=1.7, m2=0.9, m3=0.06,
                        m4=0.08, Iw=7e-5, Itw=5e-5, J1=0.006, J2=0.0012)
CARTS = (
    TrailerParams(d=0.45, a=0.11, m2=0.9, J2=0.0012, m4=0.08, Itw=5e-5),
    TrailerParams(d=0.62, a=0.2, m2=1.3, J2=0.004, m4=0.05, Itw=3e-5),
    TrailerParams(d=0.37, a=0.05, m2=0.6, J2=0.002, m4=0.09, Itw=8e-5),
)
KINDS = {"active": TrainVehicle, "passive": PassiveTrainVehicle}
PAPER_KIND = {"active": ActiveVehicle, "passive": PassiveVehicle}
kinds = pytest.mark.parametrize("kind", list(KINDS))


def train(kind, n, params=GENERIC):
    return KINDS[kind](params, trailers=CARTS[:n])


def close(actual, expected, rtol=1e-12):
    """Elementwise closeness relative to the overall scale of ``expected``."""
    expected = np.asarray(expected, dtype=float)
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * scale)


def random_states(seed, n_q, n_u, n=30):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-2 * np.pi, 2 * np.pi, n_q - 2)])
        yield q, rng.uniform(-1, 1, n_u) * 0.8, rng.uniform(-0.2, 0.2, n_u), rng.uniform(
            -0.2, 0.2, 3)


# ----------------------------------------------------------------------------------------------
# (a) N = 1 is the paper's model
# ----------------------------------------------------------------------------------------------
@kinds
@pytest.mark.parametrize("params", [VehicleParams.paper(), GENERIC], ids=["paper", "generic"])
def test_one_trailer_is_the_papers_model(kind, params):
    tr, ref = KINDS[kind](params), PAPER_KIND[kind](params)  # trailers=1: the params' trailer
    assert (tr.n_q, tr.n_u, tr.n_tau) == (ref.n_q, ref.n_u, ref.n_tau)
    assert tr.input_names == ref.input_names  # names numbered by cart: theta1, tau_m1
    assert tr.q_names == ("x1", "y1", "phi", "theta1")
    assert tr.torque_names == ref.torque_names[:2] + (("tau_m1",) if kind == "active" else ())
    assert tr.steered_trailer == ref.steered_trailer
    assert tr.compiled_plant() is not None and ref.compiled_plant() is not None
    for q, u, tau, td in random_states(1, 4, ref.n_u):
        for a, b in zip(tr.reduced_matrices(q, u), ref.reduced_matrices(q, u)):
            close(a, b)
        close(tr.S(q), ref.S(q))
        close(tr.M(q), ref.M(q))
        qd = ref.S(q) @ u
        close(tr.C(q, qd), ref.C(q, qd))
        close(tr.G(q), ref.G(q))
        close(tr.N(q), ref.N(q))
        td_ref = ref.project_disturbance(q, td)
        close(tr.project_disturbance(q, td), td_ref)
        for a, b in zip(tr.derivatives(q, u, tau, td_ref), ref.derivatives(q, u, tau, td_ref)):
            close(a, b)
        close(tr.trailer_point(q), ref.trailer_point(q))
        assert tr.hitch_angle(q) == ref.hitch_angle(q)
        close(tr.trailer_yaw_rate(q, u), ref.trailer_yaw_rate(q, u))
        assert math.isclose(tr.kinetic_energy(q, u), ref.kinetic_energy(q, u), rel_tol=1e-12)


@kinds
def test_one_trailer_closed_loop_is_the_papers_run(kind):
    # The generic loop runs the train; with one trailer it is the paper's experiment.
    sc = ts.Scenario.paper(vehicle=KINDS[kind]()).replace(duration=1.0)
    res = ts.simulate(sc, engine="reference")
    ref = ts.simulate(ts.Scenario.paper(vehicle=kind).replace(duration=1.0))
    assert res.ok and res.engine == "reference"
    close(res.q, ref.q, rtol=1e-9)
    close(res.tau, ref.tau, rtol=1e-9)


# ----------------------------------------------------------------------------------------------
# (b) N = 2, 3 against SymPy
# ----------------------------------------------------------------------------------------------
@functools.cache
def symbolic_train(kind, n):
    """M̄, C̄, N̄, S of the train from its Lagrangian, lambdified in (q, u)."""
    p, carts = GENERIC, CARTS[:n]
    q = sp.Matrix(sp.symbols(f"x y phi theta1:{n + 1}", real=True))
    qd = sp.Matrix(sp.symbols(f"xd yd phid thetad1:{n + 1}", real=True))
    angles, rates = list(q[2:]), list(qd[2:])

    def e(a):
        return sp.Matrix([sp.cos(a), sp.sin(a)])

    def lateral(a):  # unit vector to the body's right
        return sp.Matrix([sp.sin(a), -sp.cos(a)])

    def vel(point):
        return point.jacobian(q) * qd

    def half_mv2(m, point):
        v = vel(point)
        return sp.Rational(1, 2) * m * (v.T * v)[0, 0]

    P = sp.Matrix(q[:2])
    phi = angles[0]
    wheels_P = (P + p.b * lateral(phi), P - p.b * lateral(phi))
    T = half_mv2(p.m1, P + p.l * e(phi)) + sp.Rational(1, 2) * p.J1 * rates[0] ** 2
    T += sum(half_mv2(p.m3, w) for w in wheels_P) + p.Iw * rates[0] ** 2
    K, axles = P, []
    for i, c in enumerate(carts, start=1):
        th = angles[i]
        K = K - c.d * e(th)
        axles.append((K, th))
        T += half_mv2(c.m2, K + c.a * e(th)) + sp.Rational(1, 2) * c.J2 * rates[i] ** 2
        T += half_mv2(c.m4, K + p.b * lateral(th)) + half_mv2(c.m4, K - p.b * lateral(th))
        T += c.Itw * rates[i] ** 2
    M = sp.hessian(sp.expand(T), qd)
    nq = n + 3
    dM = [sp.diff(M, x) for x in q]
    C = sp.Matrix(nq, nq, lambda k, j: sum(
        sp.Rational(1, 2) * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * qd[i] for i in range(nq)))

    # Virtual work: wheel traction forces along the tractor's heading at its wheels; hitch motor
    # i: +tau_mi on cart i, -tau_mi on the body ahead.
    n_tau = n + 2 if kind == "active" else 2
    tau = sp.Matrix(sp.symbols(f"tau0:{n + 2}", real=True))
    Q = (wheels_P[0].jacobian(q).T * (tau[0] / p.r * e(phi))
         + wheels_P[1].jacobian(q).T * (tau[1] / p.r * e(phi)))
    for i in range(1, n + 1):
        Q[2 + i] += tau[1 + i]
        Q[1 + i] -= tau[1 + i]
    Nfull = Q.jacobian(tau)

    v, w1 = sp.symbols("v w1", real=True)
    if kind == "active":
        u = sp.Matrix([v, w1, *sp.symbols(f"w2:{n + 2}", real=True)])
        qd_u = sp.Matrix([v * sp.cos(phi), v * sp.sin(phi), *u[1:]])
    else:
        # the carts' yaw rates from the no-slip constraints, solved symbolically
        u = sp.Matrix([v, w1])
        guess = {qd[0]: v * sp.cos(phi), qd[1]: v * sp.sin(phi), qd[2]: w1}
        eqs = [(lateral(th).T * vel(Ki))[0, 0].subs(guess) for Ki, th in axles]
        sol = sp.solve(eqs, rates[1:], dict=True)[0]
        qd_u = sp.Matrix([guess[qd[0]], guess[qd[1]], w1, *(sol[r] for r in rates[1:])])
    S = qd_u.jacobian(u)
    S_dot = sum((sp.diff(S, q[i]) * qd_u[i] for i in range(nq)), sp.zeros(*S.shape))
    sub = dict(zip(qd, qd_u))
    Mbar = S.T * M * S
    Cbar = S.T * (M * S_dot + C.subs(sub) * S)
    Nbar = S.T * Nfull[:, :n_tau]
    Mbar_dot = sum((sp.diff(Mbar, q[i]) * qd_u[i] for i in range(nq)), sp.zeros(*Mbar.shape))
    return {name: sp.lambdify((q, u), X, "numpy", cse=True) for name, X in (
        ("Mbar", Mbar), ("Cbar", Cbar), ("Nbar", Nbar), ("S", S), ("Mbar_dot", Mbar_dot))}


@kinds
@pytest.mark.parametrize("n", [2, 3])
def test_reduced_matrices_match_the_lagrangian(kind, n):
    veh = train(kind, n)
    f = symbolic_train(kind, n)
    for q, u, _, _ in random_states(2, veh.n_q, veh.n_u, n=20):
        Mbar, Cbar, Nbar = veh.reduced_matrices(q, u)
        assert Mbar.shape == Cbar.shape == (veh.n_u, veh.n_u)
        assert Nbar.shape == (veh.n_u, veh.n_tau)
        close(Mbar, f["Mbar"](q, u))
        close(Cbar, f["Cbar"](q, u))
        close(Nbar, f["Nbar"](q, u))
        close(veh.S(q), f["S"](q, u))
        # Property 4 at this state, with the symbolic M̄̇
        X = f["Mbar_dot"](q, u) - 2.0 * Cbar
        assert np.max(np.abs(X)) > 1e-3
        close(X + X.T, np.zeros_like(X))


# ----------------------------------------------------------------------------------------------
# (c) Properties along trajectories, energy, constraints
# ----------------------------------------------------------------------------------------------
def _run(veh, q, u, tau, steps, h=1e-3):
    out_q, out_u = [q], [u]
    zero_d = np.zeros(veh.n_u)
    for _ in range(steps):
        q, u = rk4_step(veh, q, u, tau, zero_d, h)
        out_q.append(q)
        out_u.append(u)
    return np.array(out_q), np.array(out_u)


def _start(veh):
    n = veh.n_q - 3
    q = np.concatenate([[0.2, -0.1, 0.3], 0.3 - 0.25 * np.arange(1, n + 1) * (-1) ** np.arange(n)])
    u = np.concatenate([[0.3, 0.5], 0.4 * (-1) ** np.arange(veh.n_u - 2)])
    return q, u


@kinds
@pytest.mark.parametrize("n", [2, 3])
def test_properties_3_4_along_a_trajectory(kind, n):
    # At the states of an integrated trajectory: M̄ symmetric positive definite; M̄̇ − 2C̄
    # skew-symmetric, with M̄̇ = dM̄(q(t))/dt by a central difference along q̇ = S(q) u (M̄ depends
    # on q only; error O(ε²) against a skew part that must vanish).
    veh = train(kind, n)
    q0, u0 = _start(veh)
    tau = 0.02 * np.cos(np.arange(veh.n_tau))
    Q, U = _run(veh, q0, u0, tau, 1500)
    eps = 1e-5
    for q, u in zip(Q[::150], U[::150]):
        Mbar, Cbar, _ = veh.reduced_matrices(q, u)
        close(Mbar, Mbar.T, rtol=0)
        assert np.min(np.linalg.eigvalsh(Mbar)) > 0
        qd = veh.S(q) @ u
        Mbar_dot = (veh.reduced_matrices(q + eps * qd, u)[0]
                    - veh.reduced_matrices(q - eps * qd, u)[0]) / (2 * eps)
        X = Mbar_dot - 2.0 * Cbar
        scale = np.max(np.abs(X))
        assert scale > 1e-3
        assert np.max(np.abs(X + X.T)) < 1e-8 * scale


@kinds
@pytest.mark.parametrize("n", [2, 3])
def test_energy_conserved_without_input(kind, n):
    veh = train(kind, n)
    q0, u0 = _start(veh)
    Q, U = _run(veh, q0, u0, np.zeros(veh.n_tau), 3000)
    E = np.array([veh.kinetic_energy(q, u) for q, u in zip(Q[::100], U[::100])])
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-6
    assert np.max(np.ptp(U, axis=0)) > 0.05  # the velocities really exchanged energy


@pytest.mark.parametrize("n", [2, 3])
def test_passive_carts_do_not_slip(n):
    # Along an integrated trajectory with torques: G S = 0 at the samples, and every axle point
    # K_i moves along its own heading (the secant of the recorded K_i against the midpoint
    # heading, up to the midpoint rule's O(h²)).
    veh = train("passive", n)
    q0, u0 = _start(veh)
    h = 1e-3
    Q, U = _run(veh, q0, u0, np.array([0.03, -0.01]), 3000, h)
    K = veh.trailer_points(Q)
    assert K.shape == (Q.shape[0], n, 2)
    for k in range(0, 3000, 100):
        close(veh.G(Q[k]) @ veh.S(Q[k]), np.zeros((n + 1, 2)), rtol=1e-14)
        vel = (K[k + 1] - K[k]) / h
        th = 0.5 * (Q[k + 1, 3:] + Q[k, 3:])
        lat = vel[:, 0] * np.sin(th) - vel[:, 1] * np.cos(th)
        assert np.max(np.abs(lat)) < h**2
        # the cart speeds of docs/model.md §13: v_i = v_{i−1} cos(θ_{i−1} − θ_i)
        speed = vel[:, 0] * np.cos(th) + vel[:, 1] * np.sin(th)
        psi = veh.hitch_angles(0.5 * (Q[k + 1] + Q[k]))
        expected = 0.5 * (U[k + 1, 0] + U[k, 0]) * np.cumprod(np.cos(psi))
        np.testing.assert_allclose(speed, expected, atol=1e-5)
    assert np.max(np.abs(veh.hitch_angles(Q[-1]) - veh.hitch_angles(Q[0]))) > 0.05


# ----------------------------------------------------------------------------------------------
# (d) The passive steady circle
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("R", [1.5, 3.0])
def test_passive_train_steady_circle_radii(R):
    # Kinematics q̇ = S(q) u at constant v, w1 = v / R: P circles the origin at radius R and the
    # carts settle on r_i = √(r_{i−1}² − d_i²), r_0 = R (docs/model.md §12, §13).
    from scipy.integrate import solve_ivp

    veh = train("passive", 3)
    v = 0.3
    u = np.array([v, v / R])
    q0 = np.array([R, 0.0, np.pi / 2, np.pi / 2, np.pi / 2, np.pi / 2])
    sol = solve_ivp(lambda t, q: veh.S(q) @ u, (0.0, 120.0), q0, method="DOP853", rtol=1e-11,
                    atol=1e-12)
    assert sol.success
    q_end = sol.y[:, -1]
    assert math.hypot(*q_end[:2]) == pytest.approx(R, rel=1e-9)
    radii = np.hypot(*veh.trailer_points(q_end).T)
    expected, r = [], R
    for c in CARTS:
        r = math.sqrt(r**2 - c.d**2)
        expected.append(r)
    np.testing.assert_allclose(radii, expected, atol=1e-7)
    # hitch angles: each cart's chord, sin ψ_i = d_i / r_{i−1}
    prev = np.array([R, *expected[:-1]])
    np.testing.assert_allclose(veh.hitch_angles(q_end), np.arcsin([c.d for c in CARTS] / prev),
                               atol=1e-7)


# ----------------------------------------------------------------------------------------------
# (e) Geometry, disturbance, registration, bad input
# ----------------------------------------------------------------------------------------------
@kinds
def test_geometry_vectorised(kind):
    veh = train(kind, 3)
    rng = np.random.default_rng(5)
    qs = rng.uniform(-3, 3, (4, 5, 6))
    K, psi = veh.trailer_points(qs), veh.hitch_angles(qs)
    assert K.shape == (4, 5, 3, 2) and psi.shape == (4, 5, 3)
    for idx in np.ndindex(4, 5):
        q = qs[idx]
        Ki = q[:2]
        for i, c in enumerate(CARTS):
            Ki = Ki - c.d * np.array([math.cos(q[3 + i]), math.sin(q[3 + i])])
            close(K[idx][i], Ki, rtol=1e-14)
        np.testing.assert_array_equal(psi[idx], [q[2] - q[3], q[3] - q[4], q[4] - q[5]])
    close(veh.trailer_point(qs), K[..., -1, :], rtol=0)
    np.testing.assert_array_equal(veh.hitch_angle(qs), psi[..., 0])
    assert veh.trailer_points(qs[0, 0]).shape == (3, 2)


@kinds
def test_yaw_rates_are_the_kinematics(kind):
    veh = train(kind, 3)
    for q, u, _, _ in random_states(6, veh.n_q, veh.n_u, n=10):
        rates = veh.trailer_yaw_rates(q, u)
        close(rates, (veh.S(q) @ u)[3:])
        assert veh.trailer_yaw_rate(q, u) == rates[0]
        stacked = np.stack([q, q]), np.stack([u, u])
        close(veh.trailer_yaw_rates(*stacked), np.stack([rates, rates]))


@kinds
def test_disturbance_is_the_power_equivalent_force(kind):
    # F = [τd1 cos φ, τd1 sin φ, τd2, τd3, 0, …] is the configuration-space force whose active
    # single-trailer reduction is τd; every train receives Sᵀ F: the power at any u is τd·[v, w1,
    # θ̇1].
    veh = train(kind, 3)
    for q, u, _, td in random_states(7, veh.n_q, veh.n_u, n=10):
        proj = veh.project_disturbance(q, td)
        assert proj.shape == (veh.n_u,)
        theta1_dot = (veh.S(q) @ u)[3]
        assert float(proj @ u) == pytest.approx(td @ [u[0], u[1], theta1_dot], rel=1e-12)
    if kind == "active":
        close(veh.project_disturbance(q, td), [*td, 0.0, 0.0], rtol=0)


def test_sizes_names_and_defaults():
    a, p = TrainVehicle(trailers=3), PassiveTrainVehicle(trailers=3)
    assert (a.n_q, a.n_u, a.n_tau, a.n_trailers) == (6, 5, 5, 3)
    assert (p.n_q, p.n_u, p.n_tau, p.n_trailers) == (6, 2, 2, 3)
    assert a.q_names == p.q_names == ("x1", "y1", "phi", "theta1", "theta2", "theta3")
    assert a.input_names == ("v", "w1", "w2", "w3", "w4")
    assert a.torque_names == ("tau_r", "tau_l", "tau_m1", "tau_m2", "tau_m3")
    assert a.carts == (TrailerParams.paper(),) * 3 and a.params == VehicleParams.paper()
    assert TrainVehicle().n_trailers == 1
    # with a count, new params carry the trailer (model mismatch scales it); given carts stay
    heavy = VehicleParams.paper().replace(m2=2.0)
    assert a.with_params(heavy).carts[2].m2 == 2.0
    assert train("active", 2).with_params(heavy).carts == CARTS[:2]
    assert TrainVehicle(trailers=list(CARTS)).trailers == CARTS  # a list is kept as a tuple
    assert hash(TrainVehicle(trailers=2)) == hash(TrainVehicle(trailers=2))


def test_registered_by_name():
    assert VEHICLES["train"] is TrainVehicle and VEHICLES["passive_train"] is PassiveTrainVehicle
    veh = vehicle_model("passive_train", GENERIC)
    assert isinstance(veh, PassiveTrainVehicle) and veh.params is GENERIC and veh.n_q == 4
    assert ts.Scenario(vehicle="train").model == TrainVehicle()


@pytest.mark.parametrize("trailers, fragment", [
    (0, "trailers = 0 is invalid: give a number of trailers from 1 to 20"),
    (MAX_TRAILERS + 1, "trailers = 21 is invalid"),
    (True, "trailers = True is invalid: give a count"),
    ("3", "trailers = '3' is invalid"),
    ((), "trailers has 0 entries: give 1 to 20 TrailerParams"),
    ([TrailerParams.paper(), {"d": 0.4}], "is invalid: give a count"),
])
def test_bad_trailers_refused(trailers, fragment):
    with pytest.raises(ParameterError) as exc:
        TrainVehicle(trailers=trailers)
    assert fragment in str(exc.value) and "TrainVehicle.trailers" in str(exc.value)
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("field, value, fragment", [
    ("d", 0.0, "TrailerParams.d = 0.0 m is invalid: a length must be a finite number > 0"),
    ("m2", -1.0, "TrailerParams.m2 = -1.0 kg is invalid"),
    ("J2", math.nan, "TrailerParams.J2 = nan"),
    ("m4", True, "TrailerParams.m4 = True is invalid: give a wheel mass as a finite real"),
    ("Itw", "0", "TrailerParams.Itw = '0' is invalid"),
    ("a", 0.4, "TrailerParams.a = 0.4 m is invalid with d = 0.4 m"),
])
def test_bad_trailer_params_refused(field, value, fragment):
    with pytest.raises(ParameterError) as exc:
        TrailerParams.paper().replace(**{field: value})
    assert str(exc.value).startswith(fragment)


def test_unknown_trailer_field_refused():
    with pytest.raises(ParameterError, match="unknown field.*'b'.*valid fields are d, a"):
        TrailerParams.paper().replace(b=0.1)


@kinds
def test_wrong_shapes_name_the_argument(kind):
    veh = train(kind, 2)
    with pytest.raises(ValueError, match=r"^q must have shape \(5,\)"):
        veh.reduced_matrices(np.zeros(4), np.zeros(veh.n_u))
    with pytest.raises(ValueError, match=r"^tau_d must have shape \(3,\)"):
        veh.project_disturbance(np.zeros(5), np.zeros(4))
    with pytest.raises(ValueError, match=r"^q must have shape \(\.\.\., 5\)"):
        veh.trailer_points(np.zeros((2, 4)))


@pytest.mark.parametrize("n", [1, 2, 3])
def test_active_mbar_closed_form_of_the_docs(n):
    # docs/model.md §13: M̄ = [[m0, 0, −A_i sin(φ − θ_i)], [0, Iφ, 0], [·, 0, Iθ_i δ_ij +
    # d_i A_j cos(θ_i − θ_j) (i < j)]], A_i and Iθ_i of cart i with everything behind it.
    veh = train("active", n)
    p, carts = GENERIC, CARTS[:n]
    behind = [sum(c.m2 + 2 * c.m4 for c in carts[i + 1:]) for i in range(n)]
    A = [c.m2 * (c.d - c.a) + 2 * c.m4 * c.d + c.d * mb for c, mb in zip(carts, behind)]
    I_theta = [c.m2 * (c.d - c.a) ** 2 + c.J2 + 2 * c.m4 * (c.d**2 + p.b**2) + 2 * c.Itw
               + c.d**2 * mb for c, mb in zip(carts, behind)]
    m0 = p.m1 + 2 * p.m3 + sum(c.m2 + 2 * c.m4 for c in carts)
    for q, u, _, _ in random_states(8, veh.n_q, veh.n_u, n=10):
        phi, th = q[2], q[3:]
        expected = np.zeros((n + 2, n + 2))
        expected[0, 0], expected[1, 1] = m0, p.I_phi
        for i in range(n):
            expected[0, 2 + i] = expected[2 + i, 0] = -A[i] * math.sin(phi - th[i])
            expected[2 + i, 2 + i] = I_theta[i]
            for j in range(i + 1, n):
                expected[2 + i, 2 + j] = expected[2 + j, 2 + i] = (
                    carts[i].d * A[j] * math.cos(th[i] - th[j]))
        close(veh.reduced_matrices(q, u)[0], expected)
        # and the velocity terms C̄ u: the centripetal forces of every body
        v, w1, rates = u[0], u[1], u[2:]
        cu = np.zeros(n + 2)
        cu[0] = -p.m1 * p.l * w1**2 + sum(A[j] * rates[j] ** 2 * math.cos(phi - th[j])
                                          for j in range(n))
        cu[1] = p.m1 * p.l * v * w1
        for i in range(n):
            cu[2 + i] = -A[i] * math.cos(phi - th[i]) * v * w1 - sum(
                carts[min(i, j)].d * A[max(i, j)] * rates[j] ** 2 * math.sin(th[j] - th[i])
                for j in range(n) if j != i)
        _, Cbar, _ = veh.reduced_matrices(q, u)
        close(Cbar @ u, cu)


@pytest.mark.parametrize("field, value", [("d", 1e300), ("d", 1e160)])
def test_a_cart_far_outside_any_physical_range_is_refused_as_the_vehicle_is(field, value):
    """As ``VehicleParams`` refuses ``d = 1e300`` (its inertia overflows), so does a cart of a
    train: before, the run produced inf metrics and failed writing them."""
    with pytest.raises(ParameterError, match="overflows"):
        TrailerParams.paper().replace(**{field: value})
    with pytest.raises(ParameterError):
        VehicleParams.paper().replace(d=1e300)
