"""Tests of trailersim.model.

(a) Matrices against an independent symbolic derivation from the Lagrangian (the kinetic energy
of the bodies and wheels, virtual work of the wheel and hitch torques), and the constrained
Euler-Lagrange equations solved with multipliers; (b) closed-form cases (straight towing,
passive steady circle); (c) cross-checks (fast kernel vs matrix path, Table 2 vs M̄⁻¹);
invariants (energy, constraints, Properties 1-4); bad input.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
import sympy as sp

from trailersim.errors import ParameterError
from trailersim.model import DEFAULT_PLANT_STEP, ActiveVehicle, PassiveVehicle, rk4_step
from trailersim.model.params import VehicleParams

N_STATES = 50

# A parameter set with every field distinct and nonzero (the paper's a = 0 would hide a mix-up of
# d and d - a).
GENERIC = VehicleParams(
    a=0.11,
    b=0.07,
    d=0.45,
    l=0.04,
    r=0.055,
    m1=1.7,
    m2=0.9,
    m3=0.06,
    m4=0.08,
    Iw=7e-5,
    Itw=5e-5,
    J1=0.006,
    J2=0.0012,
)
PARAM_SETS = {"paper": VehicleParams.paper(), "generic": GENERIC}
FIELDS = ("a", "b", "d", "l", "r", "m1", "m2", "m3", "m4", "Iw", "Itw", "J1", "J2")


# ----------------------------------------------------------------------------------------------
# Independent symbolic model, from the positions of the bodies and wheels.
# ----------------------------------------------------------------------------------------------
@functools.cache
def symbolic_model():
    """Lagrangian model in SymPy; returns lambdified functions of (q, q_dot or u, *params)."""
    prm = sp.symbols(" ".join(FIELDS), positive=True)
    a, b, d, l, r, m1, m2, m3, m4, Iw, Itw, J1, J2 = prm
    q = sp.Matrix(sp.symbols("x1 y1 phi theta", real=True))
    qd = sp.Matrix(sp.symbols("x1d y1d phid thetad", real=True))
    x1, y1, phi, theta = q
    tau = sp.Matrix(sp.symbols("tau_r tau_l tau_m", real=True))

    P = sp.Matrix([x1, y1])
    heading = sp.Matrix([sp.cos(phi), sp.sin(phi)])
    right = sp.Matrix([sp.sin(phi), -sp.cos(phi)])  # unit vector to the tractor's right
    t_dir = sp.Matrix([sp.cos(theta), sp.sin(theta)])
    t_right = sp.Matrix([sp.sin(theta), -sp.cos(theta)])
    Pc = P + l * heading  # tractor centroid
    K = P - d * t_dir  # trailer axle midpoint
    Kc = K + a * t_dir  # trailer centroid
    wheel_r, wheel_l = P + b * right, P - b * right
    twheel_r, twheel_l = K + b * t_right, K - b * t_right

    def vel(point):
        return point.jacobian(q) * qd

    def half_m_v2(m, point):
        v = vel(point)
        return sp.Rational(1, 2) * m * (v.T * v)[0, 0]

    phid, thetad = qd[2], qd[3]
    T = (
        half_m_v2(m1, Pc)
        + sp.Rational(1, 2) * J1 * phid**2  # tractor body (eq. 50)
        + half_m_v2(m2, Kc)
        + sp.Rational(1, 2) * J2 * thetad**2  # trailer body (eq. 51)
        + half_m_v2(m3, wheel_r)
        + half_m_v2(m3, wheel_l)
        + Iw * phid**2  # tractor wheels
        + half_m_v2(m4, twheel_r)
        + half_m_v2(m4, twheel_l)
        + Itw * thetad**2  # trailer wheels
    )
    T = sp.expand(T)
    M = sp.hessian(T, qd)
    dT_dqd = sp.Matrix([sp.diff(T, v) for v in qd])
    # Velocity terms of d/dt(dT/dq_dot) - dT/dq (the q_ddot terms are M q_ddot).
    h = dT_dqd.jacobian(q) * qd - sp.Matrix([sp.diff(T, v) for v in q])
    # Christoffel C: C_kj = sum_i 1/2 (dM_kj/dq_i + dM_ki/dq_j - dM_ij/dq_k) q_dot_i.
    C = sp.zeros(4, 4)
    for k in range(4):
        for j in range(4):
            C[k, j] = sum(
                sp.Rational(1, 2)
                * (sp.diff(M[k, j], q[i]) + sp.diff(M[k, i], q[j]) - sp.diff(M[i, j], q[k]))
                * qd[i]
                for i in range(4)
            )
    M_dot = sum((sp.diff(M, q[i]) * qd[i] for i in range(4)), sp.zeros(4, 4))

    # Generalised forces by virtual work: wheel traction forces along the tractor heading at the
    # wheel contact points, hitch motor torque +tau_m on the trailer and -tau_m on the tractor.
    F_r, F_l = tau[0] / r * heading, tau[1] / r * heading
    Q = wheel_r.jacobian(q).T * F_r + wheel_l.jacobian(q).T * F_l
    Q += tau[2] * (sp.Matrix([0, 0, 0, 1]) - sp.Matrix([0, 0, 1, 0]))
    N = Q.jacobian(tau)

    # Constraints: no lateral velocity at the tractor axle midpoint P and at the trailer's K.
    lat_P = (right.T * vel(P))[0, 0]
    lat_K = (t_right.T * vel(K))[0, 0]
    G_active = sp.Matrix([[sp.diff(lat_P, v) for v in qd]])
    G_passive = sp.Matrix([[sp.diff(c, v) for v in qd] for c in (lat_P, lat_K)])

    out = {
        "T": T,
        "M": M,
        "h": h,
        "C": C,
        "M_dot": M_dot,
        "N": N,
        "G_active": G_active,
        "G_passive": G_passive,
    }
    # Reduced models, eq. 8: S and S_p as in docs/model.md §2, Mbar = S^T M S,
    # Cbar = S^T (M S_dot + C S) with S_dot along q_dot = S u, Nbar = S^T N.
    u3 = sp.Matrix(sp.symbols("v w1 w2", real=True))
    S_a = sp.Matrix([[sp.cos(phi), 0, 0], [sp.sin(phi), 0, 0], [0, 1, 0], [0, 0, 1]])
    S_p = sp.Matrix([[sp.cos(phi), 0], [sp.sin(phi), 0], [0, 1], [sp.sin(phi - theta) / d, 0]])
    for name, S, u, nt in (("active", S_a, u3, 3), ("passive", S_p, u3[:2, :], 2)):
        qd_u = S * u
        sub = dict(zip(qd, qd_u))
        S_dot = sum((sp.diff(S, q[i]) * qd_u[i] for i in range(4)), sp.zeros(*S.shape))
        Mbar = S.T * M * S
        Cbar = S.T * (M * S_dot + C.subs(sub) * S)
        Nbar = S.T * N[:, :nt]
        Mbar_dot = sum((sp.diff(Mbar, q[i]) * qd_u[i] for i in range(4)), sp.zeros(*Mbar.shape))
        G = G_active if name == "active" else G_passive
        out[name] = {
            "S": S,
            "u": u,
            "Mbar": Mbar,
            "Cbar": Cbar,
            "Nbar": Nbar,
            "Mbar_dot": Mbar_dot,
            "GS": (G * S).applyfunc(sp.trigsimp),
        }

    funcs = {}
    for key in ("T", "M", "h", "C", "M_dot", "N", "G_active", "G_passive"):
        funcs[key] = sp.lambdify((q, qd, prm, tau), out[key], "numpy")
    # G_dot q_dot (for the constrained equations solved with multipliers).
    for key in ("G_active", "G_passive"):
        G = out[key]
        G_dot_qd = sum((sp.diff(G, q[i]) * qd[i] for i in range(4)), sp.zeros(*G.shape)) * qd
        funcs[key + "_dot_qd"] = sp.lambdify((q, qd, prm, tau), G_dot_qd, "numpy")
    for name in ("active", "passive"):
        for key in ("S", "Mbar", "Cbar", "Nbar", "Mbar_dot"):
            funcs[f"{name}.{key}"] = sp.lambdify((q, out[name]["u"], prm), out[name][key])
        funcs[f"{name}.GS"] = out[name]["GS"]
    return funcs


def sym(name, *args, params):
    f = symbolic_model()[name]
    return np.array(f(*args, tuple(getattr(params, k) for k in FIELDS)), dtype=float)


def sym_full(name, q, q_dot, params, tau=(0.0, 0.0, 0.0)):
    f = symbolic_model()[name]
    out = np.array(f(q, q_dot, tuple(getattr(params, k) for k in FIELDS), tau), dtype=float)
    return out.ravel() if out.ndim == 2 and out.shape[1] == 1 else out  # column -> vector


def make_vehicle(kind, params):
    return ActiveVehicle(params) if kind == "active" else PassiveVehicle(params)


def random_states(seed, n_u, n=N_STATES):
    """Seeded random (q, u, tau, tau_d); hitch angles over the whole circle."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-2 * np.pi, 2 * np.pi, 2)])
        u = rng.uniform(-1.0, 1.0, n_u) * np.array([0.5, 1.5, 1.5][:n_u])
        tau = rng.uniform(-0.2, 0.2, n_u)
        tau_d = rng.uniform(-0.2, 0.2, n_u)
        yield q, u, tau, tau_d


def lift_qd(vehicle, q, u):
    return vehicle.S(q) @ u


kinds = pytest.mark.parametrize("kind", ["active", "passive"])
param_sets = pytest.mark.parametrize("params", list(PARAM_SETS.values()), ids=list(PARAM_SETS))


def close(actual, expected, rtol=1e-12):
    """Elementwise closeness relative to the overall scale of ``expected``."""
    expected = np.asarray(expected, dtype=float)
    scale = max(1.0, float(np.max(np.abs(expected))))
    np.testing.assert_allclose(actual, expected, rtol=rtol, atol=rtol * scale)


# ----------------------------------------------------------------------------------------------
# (a) Full model against the Lagrangian
# ----------------------------------------------------------------------------------------------
@param_sets
def test_M_matches_lagrangian(params):
    veh = ActiveVehicle(params)
    rng = np.random.default_rng(1)
    for _ in range(N_STATES):
        q = rng.uniform(-4, 4, 4)
        close(veh.M(q), sym_full("M", q, np.zeros(4), params))


@param_sets
def test_kinetic_energy_matches_lagrangian(params):
    for kind in ("active", "passive"):
        veh = make_vehicle(kind, params)
        for q, u, _, _ in random_states(2, veh.n_u):
            T = float(sym_full("T", q, lift_qd(veh, q, u), params))
            assert math.isclose(veh.kinetic_energy(q, u), T, rel_tol=1e-12)


@param_sets
def test_coriolis_vector_matches_lagrangian(params):
    # C is not unique; the Coriolis/centripetal vector C(q, q_dot) q_dot is.
    veh = ActiveVehicle(params)
    rng = np.random.default_rng(3)
    for _ in range(N_STATES):
        q, qd = rng.uniform(-4, 4, 4), rng.uniform(-2, 2, 4)
        close(veh.C(q, qd) @ qd, sym_full("h", q, qd, params))


@param_sets
def test_C_is_the_christoffel_matrix(params):
    # The C of docs/model.md §3 is in fact the Christoffel-symbol choice (reported, not assumed
    # by other tests).
    veh = ActiveVehicle(params)
    rng = np.random.default_rng(4)
    for _ in range(N_STATES):
        q, qd = rng.uniform(-4, 4, 4), rng.uniform(-2, 2, 4)
        close(veh.C(q, qd), sym_full("C", q, qd, params))


@param_sets
def test_property_2_Mdot_minus_2C_skew(params):
    veh = ActiveVehicle(params)
    rng = np.random.default_rng(5)
    for _ in range(N_STATES):
        q, qd = rng.uniform(-4, 4, 4), rng.uniform(-2, 2, 4)
        X = sym_full("M_dot", q, qd, params) - 2.0 * veh.C(q, qd)
        assert np.max(np.abs(X)) > 1e-3  # not trivially zero
        close(X + X.T, np.zeros((4, 4)))


@kinds
@param_sets
def test_N_matches_virtual_work(kind, params):
    veh = make_vehicle(kind, params)
    rng = np.random.default_rng(6)
    for _ in range(N_STATES):
        q = rng.uniform(-4, 4, 4)
        close(veh.N(q), sym_full("N", q, np.zeros(4), params)[:, : veh.n_tau])


@kinds
@param_sets
def test_G_matches_no_slip_and_annihilates_S(kind, params):
    veh = make_vehicle(kind, params)
    key = "G_active" if kind == "active" else "G_passive"
    assert symbolic_model()[f"{kind}.GS"].is_zero_matrix  # symbolically, S in null(G)
    rng = np.random.default_rng(7)
    for _ in range(N_STATES):
        q = rng.uniform(-4, 4, 4)
        G = veh.G(q)
        assert G.shape == ((1, 4) if kind == "active" else (2, 4))
        close(G, sym_full(key, q, np.zeros(4), params))
        close(G @ veh.S(q), np.zeros((G.shape[0], veh.n_u)), rtol=1e-15)


def test_S_shapes_and_passive_trailer_row():
    q = np.array([0.3, -0.2, 1.1, 0.4])
    Sa, Sp = ActiveVehicle().S(q), PassiveVehicle().S(q)
    assert Sa.shape == (4, 3) and Sp.shape == (4, 2)
    assert Sp[3, 0] == pytest.approx(math.sin(0.7) / 0.4, rel=1e-15)


# ----------------------------------------------------------------------------------------------
# (a) Reduced model (eq. 8) against S^T M S etc., and the constrained Euler-Lagrange equations
# ----------------------------------------------------------------------------------------------
@kinds
@param_sets
def test_reduced_matrices_match_symbolic_reduction(kind, params):
    veh = make_vehicle(kind, params)
    for q, u, _, _ in random_states(8, veh.n_u):
        Mbar, Cbar, Nbar = veh.reduced_matrices(q, u)
        n = veh.n_u
        assert Mbar.shape == Cbar.shape == (n, n) and Nbar.shape == (n, veh.n_tau)
        close(Mbar, sym(f"{kind}.Mbar", q, u, params=params))
        close(Cbar, sym(f"{kind}.Cbar", q, u, params=params))
        close(Nbar, sym(f"{kind}.Nbar", q, u, params=params))


@kinds
@param_sets
def test_derivatives_match_constrained_lagrange_equations(kind, params):
    # M q_ddot + h = N tau + G^T lambda,  G q_ddot + G_dot q_dot = 0, solved for (q_ddot, lambda),
    # compared with q_ddot = S_dot u + S u_dot from the reduced model (tau_d = 0).
    veh = make_vehicle(kind, params)
    key = "G_active" if kind == "active" else "G_passive"
    for q, u, tau, _ in random_states(9, veh.n_u):
        qd = lift_qd(veh, q, u)
        tau3 = np.concatenate([tau, np.zeros(3 - veh.n_tau)])
        M = sym_full("M", q, qd, params)
        h = sym_full("h", q, qd, params)
        N = sym_full("N", q, qd, params)
        G = sym_full(key, q, qd, params)
        Gd_qd = sym_full(key + "_dot_qd", q, qd, params)
        k = G.shape[0]
        kkt = np.block([[M, -G.T], [G, np.zeros((k, k))]])
        rhs = np.concatenate([N @ tau3 - h, -Gd_qd])
        q_ddot = np.linalg.solve(kkt, rhs)[:4]

        q_dot, u_dot = veh.derivatives(q, u, tau, np.zeros(veh.n_u))
        close(q_dot, qd)
        eps = 1e-6  # S_dot u by a central difference along q_dot (S is smooth, O(eps^2))
        S_dot_u = (veh.S(q + eps * qd) - veh.S(q - eps * qd)) @ u / (2 * eps)
        close(S_dot_u + veh.S(q) @ u_dot, q_ddot, rtol=1e-8)


@param_sets
def test_passive_reduced_closed_form_of_spec(params):
    # docs/model.md §3 states M̄_p, C̄_p in closed form; the code must agree with it too.
    veh = PassiveVehicle(params)
    p = params
    for q, u, _, _ in random_states(10, 2):
        s, c = math.sin(q[2] - q[3]), math.cos(q[2] - q[3])
        th_dot = u[0] * s / p.d
        Mbar, Cbar, Nbar = veh.reduced_matrices(q, u)
        close(Mbar, np.diag([p.m0 + (p.I_theta / p.d**2 - 2 * p.A / p.d) * s**2, p.I_phi]))
        close(
            Cbar,
            [
                [(p.I_theta / p.d - 2 * p.A) * s * c * (u[1] - th_dot) / p.d, -p.m1 * p.l * u[1]],
                [p.m1 * p.l * u[1], 0.0],
            ],
        )
        close(Nbar, np.array([[1, 1], [p.b, -p.b]]) / p.r)


@param_sets
def test_project_disturbance_is_the_power_equivalent_force(params):
    # Lift the active reduced force tau_d to a configuration-space force F with S_a^T F = tau_d;
    # the passive reduced force is then S_p^T F.
    act, pas = ActiveVehicle(params), PassiveVehicle(params)
    for q, _, _, td in random_states(11, 3):
        F = np.array([td[0] * math.cos(q[2]), td[0] * math.sin(q[2]), td[1], td[2]])
        close(act.S(q).T @ F, td)
        close(pas.project_disturbance(q, td), pas.S(q).T @ F)
        close(act.project_disturbance(q, td), td, rtol=0)


# ----------------------------------------------------------------------------------------------
# Properties 1, 3, 4 and Table 2
# ----------------------------------------------------------------------------------------------
@kinds
@param_sets
def test_properties_1_3_4(kind, params):
    veh = make_vehicle(kind, params)
    for q, u, _, _ in random_states(12, veh.n_u):
        M = veh.M(q)
        Mbar, Cbar, _ = veh.reduced_matrices(q, u)
        for X in (M, Mbar):
            close(X, X.T, rtol=0)
            assert np.min(np.linalg.eigvalsh(X)) > 0
        X = sym(f"{kind}.Mbar_dot", q, u, params=params) - 2.0 * Cbar
        assert np.max(np.abs(X)) > 1e-4  # not trivially zero
        close(X + X.T, np.zeros_like(X))


@param_sets
def test_table_2_coefficients(params):
    # The paper's Table 2 writes M̄⁻¹ out with beta = m0 I_theta - A^2 sin^2(phi - theta) and
    # eqs. 30-32 give u_dot with the coefficients a1..a13, b1..b5 (phi_dot = w1, theta_dot = w2).
    veh = ActiveVehicle(params)
    p = params
    m0, A, Ip, It, m1l, b, r = p.m0, p.A, p.I_phi, p.I_theta, p.m1 * p.l, p.b, p.r
    for q, u, tau, td in random_states(13, 3):
        s, c = math.sin(q[2] - q[3]), math.cos(q[2] - q[3])
        v, w1, w2 = u
        beta = m0 * It - A**2 * s**2
        Mbar_inv = np.linalg.inv(veh.reduced_matrices(q, u)[0])
        close(
            Mbar_inv, [[It / beta, 0, A * s / beta], [0, 1 / Ip, 0], [A * s / beta, 0, m0 / beta]]
        )
        a1, a2, a3 = A**2 * w1 * s * c / beta, m1l * It * w1 / beta, -It * A * w2 * c / beta
        a4, a5 = It / (beta * r), A * s / beta
        a6, a7, a8 = -m1l * w1 / Ip, b / (Ip * r), -1 / Ip
        a9, a10, a11 = m0 * A * w1 * c / beta, A * m1l * w1 * s / beta, -(A**2) * w2 * s * c / beta
        a12, a13 = A * s / (beta * r), m0 / beta
        b1, b2, b3, b4, b5 = -It / beta, -A * s / beta, -1 / Ip, -A * s / beta, -m0 / beta
        tr, tl, tm = tau
        expected = [
            a1 * v + a2 * w1 + a3 * w2 + a4 * (tr + tl) + a5 * tm + b1 * td[0] + b2 * td[2],
            a6 * v + a7 * (tr - tl) + a8 * tm + b3 * td[1],
            a9 * v + a10 * w1 + a11 * w2 + a12 * (tr + tl) + a13 * tm + b4 * td[0] + b5 * td[2],
        ]
        close(veh.derivatives(q, u, tau, td)[1], expected)


# ----------------------------------------------------------------------------------------------
# (c) Fast scalar kernel vs the matrix path
# ----------------------------------------------------------------------------------------------
@kinds
@param_sets
def test_fast_kernel_matches_derivatives(kind, params):
    veh = make_vehicle(kind, params)
    for q, u, tau, td in random_states(14, veh.n_u, n=200):
        q_dot, u_dot = veh.derivatives(q, u, tau, td)
        fq, fu = veh.rhs(
            tuple(q.tolist()), tuple(u.tolist()), tuple(tau.tolist()), tuple(td.tolist())
        )
        assert isinstance(fq, tuple) and isinstance(fu, tuple)
        assert all(type(x) is float for x in fq + fu)
        close(fq, q_dot)
        close(fu, u_dot)


@kinds
def test_rk4_matches_matrix_path_rk4(kind):
    # One RK4 step through the fast kernel equals RK4 written out on derivatives().
    veh = make_vehicle(kind, GENERIC)
    h = 0.01
    for q, u, tau, td in random_states(15, veh.n_u, n=10):

        def f(y, tau=tau, td=td):
            qd, ud = veh.derivatives(y[:4], y[4:], tau, td)
            return np.concatenate([qd, ud])

        y = np.concatenate([q, u])
        k1 = f(y)
        k2 = f(y + h / 2 * k1)
        k3 = f(y + h / 2 * k2)
        k4 = f(y + h * k3)
        y1 = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        qn, un = rk4_step(veh, q, u, tau, td, h)
        close(np.concatenate([qn, un]), y1)


@kinds
def test_rk4_is_fourth_order(kind):
    veh = make_vehicle(kind, GENERIC)
    q0 = np.array([0.1, -0.2, 0.9, 0.2])
    u0 = np.array([0.3, 0.8, -0.6][: veh.n_u])
    tau = np.array([0.02, -0.01, 0.004][: veh.n_tau])
    td = np.zeros(veh.n_u)

    def run(h, t_end=1.0):
        q, u = q0, u0
        for _ in range(round(t_end / h)):
            q, u = rk4_step(veh, q, u, tau, td, h)
        return np.concatenate([q, u])

    ref = run(0.0125)
    e1 = np.max(np.abs(run(0.1) - ref))
    e2 = np.max(np.abs(run(0.05) - ref))
    # Richardson: for order 4, (y_h - y_ref)/(y_{h/2} - y_ref) -> (1 - 8^-4)/(2^-4 - 8^-4) ~ 16.2
    assert 12 < e1 / e2 < 21


# ----------------------------------------------------------------------------------------------
# Invariants along integrated trajectories
# ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "kind, u0", [("active", [0.3, 0.5, -0.4]), ("passive", [0.3, 0.5])], ids=["active", "passive"]
)
def test_energy_conserved_and_constraints_hold(kind, u0):
    veh = make_vehicle(kind, VehicleParams.paper())
    q = np.array([0.0, 0.0, 0.3, -0.2])
    u = np.array(u0)
    zero = np.zeros(veh.n_tau)
    zero_d = np.zeros(veh.n_u)
    E0 = veh.kinetic_energy(q, u)
    h = DEFAULT_PLANT_STEP
    n = round(20.0 / h)
    drift = 0.0
    u_min = u.copy()
    u_max = u.copy()
    worst_fd = 0.0
    for i in range(n):
        q_prev = q
        q, u = rk4_step(veh, q, u, zero, zero_d, h)
        if i % 100 == 0:
            drift = max(drift, abs(veh.kinetic_energy(q, u) - E0) / E0)
            q_dot, _ = veh.derivatives(q, u, zero, zero_d)
            g = veh.G(q) @ q_dot
            assert np.max(np.abs(g)) < 1e-12 * max(1.0, np.max(np.abs(q_dot)))
            # The integrated path itself: G at the midpoint times the secant slope vanishes up to
            # the midpoint rule's error h^2/24 |d3q/dt3| |G|, below h^2 here (speeds < 0.5 m/s,
            # rates < 1 rad/s).
            fd = veh.G(0.5 * (q + q_prev)) @ (q - q_prev) / h
            worst_fd = max(worst_fd, float(np.max(np.abs(fd))))
            u_min, u_max = np.minimum(u_min, u), np.maximum(u_max, u)
    assert worst_fd < h**2
    drift = max(drift, abs(veh.kinetic_energy(q, u) - E0) / E0)
    assert drift < 1e-6
    # The inputs really exchanged energy (so a wrong C̄ could not pass unnoticed).
    assert np.max(u_max - u_min) > 0.05


# ----------------------------------------------------------------------------------------------
# (b) Closed-form cases
# ----------------------------------------------------------------------------------------------
@kinds
@param_sets
def test_straight_towing_closed_form(kind, params):
    # phi = theta, w1 = w2 = 0, equal wheel torques, no hitch torque: the vehicle drives straight
    # with v_dot = 2 tau / (r m0), hitch angle stays exactly 0.
    veh = make_vehicle(kind, params)
    heading = 0.7
    q = np.array([1.0, -2.0, heading, heading])
    u = np.zeros(veh.n_u)
    u[0] = 0.1
    tq = 0.01
    tau = np.zeros(veh.n_tau)
    tau[:2] = tq
    td = np.zeros(veh.n_u)
    h, n = DEFAULT_PLANT_STEP, 3000
    for _ in range(n):
        q, u = rk4_step(veh, q, u, tau, td, h)
    t = n * h
    acc = 2 * tq / (params.r * params.m0)
    assert veh.hitch_angle(q) == 0.0
    assert q[2] == heading and q[3] == heading
    close(u, [0.1 + acc * t] + [0.0] * (veh.n_u - 1))
    s = 0.1 * t + 0.5 * acc * t**2  # distance travelled
    close(q[:2], [1.0 + s * math.cos(heading), -2.0 + s * math.sin(heading)], rtol=1e-11)


@pytest.mark.parametrize("R", [1.0, 2.5])
def test_passive_steady_circle_hitch_angle(R):
    # Kinematics q_dot = S_p(q) u with v, w1 constant: the hitch angle obeys
    # psi_dot = w1 - (v/d) sin(psi) and settles at arcsin(d / R), R = v / w1, with the trailer
    # axle on a circle of radius sqrt(R^2 - d^2) about the tractor's centre (docs/model.md §11.5).
    from scipy.integrate import solve_ivp

    veh = PassiveVehicle()
    d = veh.params.d
    v = 0.3
    u = np.array([v, v / R])
    sol = solve_ivp(
        lambda t, q: veh.S(q) @ u,
        (0.0, 60.0),
        [R, 0.0, np.pi / 2, np.pi / 2],
        method="DOP853",
        rtol=1e-11,
        atol=1e-12,
    )
    assert sol.success
    q_end = sol.y[:, -1]
    assert veh.hitch_angle(q_end) == pytest.approx(math.asin(d / R), abs=1e-8)
    # the tractor point P circles the origin with radius R (started at (R, 0) heading +y)
    assert math.hypot(*q_end[:2]) == pytest.approx(R, rel=1e-9)
    assert math.hypot(*veh.trailer_point(q_end)) == pytest.approx(math.sqrt(R**2 - d**2), rel=1e-8)


def test_passive_steady_circle_dynamic():
    # Dynamics: with tau chosen so that u_dot = 0 at the settled hitch angle (N̄ tau = C̄ u),
    # v and w1 stay constant and the hitch angle stays at arcsin(d / R).
    veh = PassiveVehicle()
    d, R, v = veh.params.d, 1.5, 0.3
    psi = math.asin(d / R)
    q = np.array([R, 0.0, np.pi / 2, np.pi / 2 - psi])
    u = np.array([v, v / R])
    _, Cbar, Nbar = veh.reduced_matrices(q, u)
    tau = np.linalg.solve(Nbar, Cbar @ u)
    for _ in range(2000):
        q, u = rk4_step(veh, q, u, tau, np.zeros(2))
    close(u, [v, v / R])
    assert veh.hitch_angle(q) == pytest.approx(psi, abs=1e-12)


# ----------------------------------------------------------------------------------------------
# Vectorisation, purity, API shape
# ----------------------------------------------------------------------------------------------
def test_trailer_point_and_hitch_angle_vectorised():
    veh = ActiveVehicle(GENERIC)
    rng = np.random.default_rng(16)
    qs = rng.uniform(-3, 3, (5, 7, 4))
    K = veh.trailer_point(qs)
    psi = veh.hitch_angle(qs)
    assert K.shape == (5, 7, 2) and psi.shape == (5, 7)
    for idx in np.ndindex(5, 7):
        q = qs[idx]
        expected = q[:2] - GENERIC.d * np.array([math.cos(q[3]), math.sin(q[3])])
        close(K[idx], expected, rtol=1e-15)
        assert psi[idx] == q[2] - q[3]
    assert veh.trailer_point(qs[0, 0]).shape == (2,)


@kinds
def test_methods_do_not_mutate_inputs(kind):
    veh = make_vehicle(kind, GENERIC)
    q, u, tau, td = next(random_states(17, veh.n_u, n=1))
    originals = [x.copy() for x in (q, u, tau, td)]
    veh.derivatives(q, u, tau, td)
    veh.reduced_matrices(q, u)
    veh.kinetic_energy(q, u)
    veh.C(q, np.ones(4))
    rk4_step(veh, q, u, tau, td)
    veh.rhs(q, u, tau, td)
    veh.trailer_point(q)
    for x, x0 in zip((q, u, tau, td), originals):
        np.testing.assert_array_equal(x, x0)


def test_class_attributes_and_defaults():
    a, p = ActiveVehicle(), PassiveVehicle()
    assert (a.n_q, a.n_u, a.n_tau, a.name) == (4, 3, 3, "active")
    assert (p.n_q, p.n_u, p.n_tau, p.name) == (4, 2, 2, "passive")
    assert a.input_names == ("v", "w1", "w2") and p.input_names == ("v", "w1")
    assert a.torque_names == ("tau_r", "tau_l", "tau_m") and p.torque_names == ("tau_r", "tau_l")
    assert a.params == VehicleParams.paper() == p.params
    assert ActiveVehicle(GENERIC).params is GENERIC


def test_params_must_be_vehicle_params():
    with pytest.raises(ParameterError) as exc:
        ActiveVehicle({"m1": 1.5})  # type: ignore[arg-type]
    assert "ActiveVehicle.params" in str(exc.value) and "VehicleParams" in str(exc.value)


# ----------------------------------------------------------------------------------------------
# Bad input at the public API
# ----------------------------------------------------------------------------------------------
GOOD_Q = np.array([0.0, 0.0, 0.2, 0.1])


@pytest.mark.parametrize(
    "call, argname, shape",
    [
        (lambda v: v.S(np.zeros(3)), "q", "(4,)"),
        (lambda v: v.M(np.zeros((4, 1))), "q", "(4,)"),
        (lambda v: v.C(GOOD_Q, np.zeros(5)), "q_dot", "(4,)"),
        (lambda v: v.G([0.0, 1.0]), "q", "(4,)"),
        (lambda v: v.N(np.zeros(4).reshape(2, 2)), "q", "(4,)"),
        (lambda v: v.reduced_matrices(GOOD_Q, np.zeros(v.n_u + 1)), "u", None),
        (
            lambda v: v.derivatives(
                GOOD_Q, np.zeros(v.n_u), np.zeros(v.n_tau + 1), np.zeros(v.n_u)
            ),
            "tau",
            None,
        ),
        (
            lambda v: v.derivatives(GOOD_Q, np.zeros(v.n_u), np.zeros(v.n_tau), np.zeros(4)),
            "tau_d",
            None,
        ),
        (lambda v: v.kinetic_energy(GOOD_Q, np.zeros(1)), "u", None),
        (lambda v: v.project_disturbance(GOOD_Q, np.zeros(2)), "tau_d", "(3,)"),
        (lambda v: v.trailer_point(np.zeros((3, 3))), "q", "(..., 4)"),
        (lambda v: v.hitch_angle(1.0), "q", "(..., 4)"),
        (
            lambda v: rk4_step(v, GOOD_Q, np.zeros(v.n_u + 1), np.zeros(v.n_tau), np.zeros(v.n_u)),
            "u",
            None,
        ),
    ],
)
@kinds
def test_wrong_shape_names_argument(kind, call, argname, shape):
    veh = make_vehicle(kind, VehicleParams.paper())
    with pytest.raises(ValueError) as exc:
        call(veh)
    msg = str(exc.value)
    assert msg.startswith(f"{argname} must")
    assert "shape" in msg
    if shape is not None:
        assert shape in msg


def test_passive_rejects_active_disturbance_vector():
    # The passive vehicle takes the projected 2-vector, never the raw 3-vector.
    veh = PassiveVehicle()
    with pytest.raises(ValueError, match=r"tau_d must have shape \(2,\), got shape \(3,\)"):
        veh.derivatives(GOOD_Q, [0.1, 0.0], [0.0, 0.0], [0.1, 0.0, 0.0])


def test_non_numeric_array_rejected():
    with pytest.raises(ValueError, match=r"^q must be a real array of shape \(4,\)"):
        ActiveVehicle().S(["a", "b", "c", "d"])
    with pytest.raises(ValueError, match=r"^u must be a real array"):
        ActiveVehicle().kinetic_energy(GOOD_Q, [1j, 0, 0])


@pytest.mark.parametrize("h", [0.0, -1e-3, math.nan, math.inf, "1e-3", True])
def test_rk4_rejects_bad_step(h):
    veh = ActiveVehicle()
    with pytest.raises(ValueError) as exc:
        rk4_step(veh, GOOD_Q, np.zeros(3), np.zeros(3), np.zeros(3), h)
    assert str(exc.value).startswith(f"h = {h!r} s is invalid")


def test_rk4_rejects_non_vehicle():
    with pytest.raises(ValueError, match="vehicle must be"):
        rk4_step(object(), GOOD_Q, np.zeros(3), np.zeros(3), np.zeros(3))
