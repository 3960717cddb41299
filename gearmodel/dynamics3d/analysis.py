"""Statics, linear and modal analysis and the energy balance of the 3-D model, and the
textbook helical force components the static bearing loads are checked against.

References
----------
[1], [7], [9]: the package docstring (:mod:`gearmodel.dynamics3d`) lists the sources once.
"""
from __future__ import annotations

import math

import numpy as np

from .model import Model3D, generalised_forces, outputs
from .parameters import BEARING_DOFS, N_DOF, N_STATE, PX1, PX2, PY1, PY2, TH1, TH2, X1, X2, Y1, Y2


# ---------------------------------------------------------------------------- statics
def quasi_static_load(model: Model3D, theta1: float, T1: float, direction: float = 1.0) -> dict:
    """Mesh force F [N] and load torque T2 [N m] of the pinion's and the gear's torque
    balance at pinion angle theta1: T1 = F (r_b1 cb + mu' fric_l1), T2 = F (r_b2 cb + mu' fric_l2),
    mu' = direction mu (the table convention, as gearmodel.dynamics)."""
    ph = float(model.phase_of(theta1))
    mu = model.params.mu * direction
    f = T1 / (model.rb1 * model.cb + mu * float(model.interp(model.rows["fric_l1"], ph)))
    return {"F": f, "T2": f * (model.rb2 * model.cb + mu * float(model.interp(model.rows["fric_l2"], ph))), "phase": ph}


def mean_load_torque(model: Model3D, T1: float) -> float:
    """Phase-averaged quasi-static load torque [N m] for input torque T1."""
    mu = model.params.mu
    f = T1 / (model.rb1 * model.cb + mu * model.rows["fric_l1"])
    return float(np.mean(f * (model.rb2 * model.cb + mu * model.rows["fric_l2"])))


def static_equilibrium(model: Model3D, T1: float | None = None, omega1: float | None = None,
                       theta1: float = 0.0) -> np.ndarray:
    """State (25,) of quasi-static equilibrium at pinion angle ``theta1`` [rad].

    Rigid rotation at omega1 (theta2_dot = omega1 r_b1 / r_b2), bodies at rest otherwise; F
    from :func:`quasi_static_load`; every bearing-supported DOF carries its share of the
    mesh and friction forces and moments, K_b q = -F g + mu' F w (locked tilts stay 0);
    theta2 such that the approach at the load centre is delta = e + (F + c_m e_dot) / k_e.
    K_b couples a translation with one tilt only (x with psi_y, y with psi_x, for a body off
    its bearings' mid-span): each such 2 x 2 block is solved by elimination (:func:`_solve_pair`).
    """
    p = model.params
    T1 = p.T1 if T1 is None else float(T1)
    omega1 = p.omega1 if omega1 is None else float(omega1)
    if not math.isfinite(T1) or T1 < 0:
        raise ValueError(f"T1={T1!r} N m is outside the allowed range [0, inf) N m (coast flanks are not modelled)")
    if not math.isfinite(omega1) or omega1 < 0:
        raise ValueError(f"omega1={omega1!r} rad/s is outside the allowed range [0, inf) rad/s")
    sigma = math.tanh(omega1 / p.friction_speed_scale)
    ql = quasi_static_load(model, theta1, T1, sigma)
    f, ph = ql["F"], ql["phase"]
    r = {k: float(model.interp(model.rows[k], ph))
         for k in ("k_mesh", "lever", "fric_n", "fric_l1", "fric_l2", "fric_z")}
    g = model.structure_vector(r["lever"])
    w = model.friction_vector(r["fric_n"], r["fric_l1"], r["fric_l2"], r["fric_z"])
    applied = -f * g + sigma * p.mu * f * w
    q = np.zeros(N_DOF)
    for j in BEARING_DOFS:
        if model.free[j]:
            q[j] = applied[j] / model.k_b[j]
    if model.coupled:
        for jt, jr in PLANE_PAIRS:
            if model.free[jr]:
                q[jt], q[jr] = _solve_pair(model.k_b[jt], model.k_bo[jt, jr], model.k_b[jr], applied[jt], applied[jr])
    q[TH1] = theta1
    arg = 2.0 * math.pi * theta1 / model.pitch + p.error_phase
    e = p.error_amplitude * math.sin(arg)
    e_dot = p.error_amplitude * 2.0 * math.pi * math.cos(arg) * omega1 / model.pitch
    delta = e + (f + p.c_mesh * e_dot) / r["k_mesh"]
    q[TH2] = (float(np.dot(g, q)) - delta) / (model.rb2 * model.cb)
    x = np.zeros(N_STATE)
    x[0:N_DOF] = q
    x[N_DOF + TH1] = omega1
    x[N_DOF + TH2] = omega1 * model.rb1 / model.rb2
    return x


#: The (translation, tilt) pairs K_b couples: x with psi_y, y with psi_x, per gear.
PLANE_PAIRS = ((X1, PY1), (Y1, PX1), (X2, PY2), (Y2, PX2))


def _solve_pair(k_tt: float, k_tr: float, k_rr: float, b_t: float, b_r: float) -> tuple:
    """(u, psi) of [[k_tt, k_tr], [k_tr, k_rr]] (u, psi) = (b_t, b_r) by eliminating u
    (k_tt > 0; the block is positive definite, its Schur complement k_rr - k_tr^2/k_tt the
    mid-span tilting stiffness). The native unit uses the same operations."""
    psi = (b_r - k_tr * (b_t / k_tt)) / (k_rr - k_tr * (k_tr / k_tt))
    return (b_t - k_tr * psi) / k_tt, psi


def helical_force_components(model: Model3D, T1: float) -> dict:
    """Textbook force components of a helical mesh without friction for pinion torque T1
    [N m], at the working pitch circle [9]: tangential F_t = T1 / r_w1, radial F_r = F_t
    tan(alpha_wt), axial F_a = F_t tan(beta_w) with tan(beta_w) = tan(beta_b) / cos(alpha_wt),
    and the axial force's moment about each gear's centre, M_a1 = F_a r_w1, M_a2 = F_a r_w2
    (r_wi = r_bi / cos(alpha_wt)) [N, N m]."""
    ca = math.cos(model.alpha_wt)
    rw1, rw2 = model.rb1 / ca, model.rb2 / ca
    ft = T1 / rw1
    fa = ft * (model.sb / model.cb) / ca
    return {"F_t": ft, "F_r": ft * math.tan(model.alpha_wt), "F_a": fa, "M_a1": fa * rw1, "M_a2": fa * rw2}


# ---------------------------------------------------------------------------- linear and modal analysis
def linear_matrices(model: Model3D, k_mesh: float | None = None) -> tuple:
    """(M, C, K) over the free DOFs, linearised about a loaded state with k_e = k_mesh
    (default k0), the lever at its mean a0, contact maintained, friction factors at their
    means and the load torque prescribed: K = K_b + k g0 g0^T - mu k w g0^T and
    C = C_b + c_m g0 g0^T - mu c_m w g0^T (the friction force mu F w follows F). Returns
    also the indices of the free DOFs as a fourth element."""
    k = model.k0 if k_mesh is None else float(k_mesh)
    p = model.params
    r = model.rows
    w = model.friction_vector(*(float(np.mean(r[n])) for n in ("fric_n", "fric_l1", "fric_l2", "fric_z")))
    g = model.g0
    K = np.diag(model.k_b) + model.k_bo + k * np.outer(g, g) - p.mu * k * np.outer(w, g)
    C = np.diag(model.c_b) + model.c_bo + p.c_mesh * np.outer(g, g) - p.mu * p.c_mesh * np.outer(w, g)
    fi = np.flatnonzero(model.free)
    ix = np.ix_(fi, fi)
    return np.diag(model.mass[fi]), C[ix], K[ix], fi


def _eigenvalues(model: Model3D, k_mesh=None):
    M, C, K, fi = linear_matrices(model, k_mesh)
    n = fi.size
    minv = np.diag(1.0 / np.diag(M))
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -minv @ K
    a[n:, n:] = -minv @ C
    return np.linalg.eigvals(a), n


def natural_frequencies(model: Model3D, k_mesh: float | None = None) -> np.ndarray:
    """Damped natural frequencies [Hz] (imaginary parts of the first-order eigenvalues /
    2 pi), ascending, the rigid-body rotation as 0 Hz."""
    lam, n = _eigenvalues(model, k_mesh)
    lam = lam[lam.imag > 2.0 * math.pi * 1e-3]
    osc = np.sort(lam.imag) / (2.0 * math.pi)
    return np.concatenate([np.zeros(max(n - osc.size, 0)), osc])


def modal_damping_ratios(model: Model3D, k_mesh: float | None = None) -> np.ndarray:
    """Damping ratios -Re(lambda)/|lambda| of the oscillatory modes, in the order of
    :func:`natural_frequencies` (its non-zero entries)."""
    lam, _ = _eigenvalues(model, k_mesh)
    lam = lam[lam.imag > 2.0 * math.pi * 1e-3]
    lam = lam[np.argsort(lam.imag)]
    return -lam.real / np.abs(lam)


# ---------------------------------------------------------------------------- energy
def _slope(model: Model3D, name: str, phase) -> np.ndarray:
    """d(row)/d(phase) of the periodic piecewise-linear row (constant per interval)."""
    ph = np.r_[model.phase, model.phase[0] + 1.0]
    vals = np.r_[model.rows[name], model.rows[name][0]]
    slopes = np.diff(vals) / np.diff(ph)
    p = np.mod(np.asarray(phase) - model.phase[0], 1.0) + model.phase[0]
    i = np.clip(np.searchsorted(ph, p, side="right") - 1, 0, slopes.size - 1)
    return slopes[i]


def _mesh_series(model: Model3D, xs) -> dict:
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    p = model.params
    n = xs.shape[0]
    keys = ("F", "delta", "k_mesh", "lever", "e", "e_dot", "P_fric")
    out = {k: np.empty(n) for k in keys}
    for i, s in enumerate(xs):
        m = generalised_forces(model, s)
        arg = 2.0 * math.pi * s[TH1] / model.pitch + p.error_phase
        out["F"][i], out["delta"][i], out["k_mesh"][i], out["lever"][i] = m["F"], m["delta"], m["k_mesh"], m["lever"]
        out["e"][i] = p.error_amplitude * math.sin(arg)
        out["e_dot"][i] = p.error_amplitude * 2.0 * math.pi * math.cos(arg) * s[N_DOF + TH1] / model.pitch
        out["P_fric"][i] = -float(np.dot(m["Q_fric"], s[N_DOF:2 * N_DOF]))
    return out


def energy_powers(model: Model3D, xs, T1, T2_load) -> dict:
    """Energies [J] and powers [W] along states ``xs`` (N, 25) for

        d/dt (E_kin + V) = P_in - P_out - P_bearing - P_mesh_damping - P_friction + P_param

    E_kin = 1/2 qdot^T M qdot; V = 1/2 q^T K_b q + 1/2 k_e d+^2 (d = delta - e at the load
    centre, d+ = max(d, 0) with contact loss); P_bearing = qdot^T C_b qdot; P_mesh_damping =
    (F - k_e d+) (g . qdot - e_dot); P_friction = -Q_fric . qdot; P_param = 1/2 (dk_e/dt) d+^2
    + k_e d+ (dg/dt . q) - F e_dot: the work of the stiffness variation, of the moving load
    centre (dg/dt . q = (da/dt)(psi_x1 - psi_x2)) and of the tooth error."""
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    q, v = xs[:, 0:N_DOF], xs[:, N_DOF:2 * N_DOF]
    m = _mesh_series(model, xs)
    d = m["delta"] - m["e"]
    dp = np.maximum(d, 0.0) if model.params.contact_loss else d
    ph = model.phase_of(q[:, TH1])
    rate = v[:, TH1] / model.pitch
    gdot_q = _slope(model, "lever", ph) * rate * (q[:, PX1] - q[:, PX2])
    g_v = np.array([float(np.dot(model.structure_vector(a), vv)) for a, vv in zip(m["lever"], v)])
    ekin = 0.5 * np.sum(model.mass * np.where(model.free, v, 0.0) ** 2, axis=1)
    vb = 0.5 * np.sum(model.k_b * q ** 2, axis=1)
    pb = np.sum(model.c_b * v ** 2, axis=1)
    if model.coupled:
        vb = vb + 0.5 * np.einsum("ni,ij,nj->n", q, model.k_bo, q)
        pb = pb + np.einsum("ni,ij,nj->n", v, model.c_bo, v)
    vm = 0.5 * m["k_mesh"] * dp ** 2
    return {"E_kin": ekin, "V_bearing": vb, "V_mesh": vm, "E_total": ekin + vb + vm,
            "P_in": np.asarray(T1) * v[:, TH1], "P_out": np.asarray(T2_load) * v[:, TH2],
            "P_bearing": pb,
            "P_mesh_damping": (m["F"] - m["k_mesh"] * dp) * (g_v - m["e_dot"]),
            "P_friction": m["P_fric"],
            "P_param": (0.5 * _slope(model, "k_mesh", ph) * rate * dp ** 2 + m["k_mesh"] * dp * gdot_q
                        - m["F"] * m["e_dot"]),
            "_series": m, "_dp": dp}


def _integrate(y, t):
    """Composite Simpson (odd number of equally spaced points) or trapezoid."""
    y, t = np.asarray(y, dtype=float), np.asarray(t, dtype=float)
    if y.size >= 3 and y.size % 2 == 1 and np.allclose(np.diff(t), t[1] - t[0], rtol=1e-9, atol=0):
        h = t[1] - t[0]
        return float(h / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum()))
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def energy_balance(model: Model3D, t, xs, T1, T2_load) -> dict:
    """Integrated energy balance of a recorded run (t (N,), xs (N, 25)) [J]: W_in, W_out,
    dE, W_bearing, W_mesh_damping, W_friction, W_param, ``dissipation`` (the sum of the
    three dissipations), ``residual`` = W_in - W_out + W_param - dE - dissipation and
    ``relative_residual`` = |residual| / dissipation. W_param is booked as Stieltjes sums
    (int 1/2 d+^2 dk + int k d+ dpsi dA - int F de, trapezoidal integrands, exact increments)
    because k_e and the lever a have a slope jump at every table point."""
    t = np.asarray(t, dtype=float)
    xs = np.asarray(xs, dtype=float)
    pw = energy_powers(model, xs, T1, T2_load)
    w_in = float(T1) * float(xs[-1, TH1] - xs[0, TH1]) if np.ndim(T1) == 0 else _integrate(pw["P_in"], t)
    w_out = (float(T2_load) * float(xs[-1, TH2] - xs[0, TH2]) if np.ndim(T2_load) == 0
             else _integrate(pw["P_out"], t))
    out = {"W_in": w_in, "W_out": w_out, "dE": float(pw["E_total"][-1] - pw["E_total"][0])}
    for k in ("bearing", "mesh_damping", "friction"):
        out["W_" + k] = _integrate(pw["P_" + k], t)
    m, dp = pw["_series"], pw["_dp"]
    d2 = dp ** 2
    kdp_psi = m["k_mesh"] * dp * (xs[:, PX1] - xs[:, PX2])
    out["W_param"] = float(np.sum(0.25 * (d2[1:] + d2[:-1]) * np.diff(m["k_mesh"]))
                           + np.sum(0.5 * (kdp_psi[1:] + kdp_psi[:-1]) * np.diff(m["lever"]))
                           - np.sum(0.5 * (m["F"][1:] + m["F"][:-1]) * np.diff(m["e"])))
    diss = out["W_bearing"] + out["W_mesh_damping"] + out["W_friction"]
    out["dissipation"] = diss
    out["residual"] = w_in - w_out + out["W_param"] - out["dE"] - diss
    out["relative_residual"] = abs(out["residual"]) / abs(diss) if diss else math.inf
    return out


def steady_summary(model: Model3D, xs) -> dict:
    """Means of the bearing loads (2, 5) and the y-z and x-y correlation coefficients of
    each gear's centre motion over states ``xs`` (a steady-state window)."""
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    out = outputs(model, xs)
    res = {"bearing_mean": out["bearing"].mean(axis=0)}
    for g, o in ((1, 0), (2, 6)):
        x, y, z = xs[:, o], xs[:, o + 1], xs[:, o + 2]
        res[f"corr_yz{g}"] = float(np.corrcoef(y, z)[0, 1])
        res[f"corr_xy{g}"] = float(np.corrcoef(x, y)[0, 1]) if np.std(x) > 0 else 0.0
    return res
