"""Analysis of the 6-DOF model, outside the FMU runtime: the state derivative (vectorised
:func:`rhs` and scalar :func:`_rhs_scalar`) for the ``scipy.integrate.solve_ivp``
reference trajectory (:func:`reference_solution`, DOP853), the reference through changes of
contact state (:func:`reference_through_contact_changes`: DOP853 on one flank's smooth law at a
time, restarted at every located change), the linearised matrices,
natural frequencies and modal damping ratios, and the energy balance (the first law,
with the work of the time-varying mesh stiffness booked explicitly). Equations of motion
as in [1] (mesh force projected on the tooth normal as [2]); friction direction as [6].

Not bundled into the pythonfmu FMU (scipy is imported lazily, and an edit here leaves
the FMU's code and GUID unchanged).

References
----------
[1], [2], [6]: the package docstring (:mod:`gearmodel.dynamics`) lists the sources once.
"""
from __future__ import annotations

import math

import numpy as np

from .mesh_law import mesh_forces, mesh_scalar
from .propagator import PreparedModel, as_prepared
from .parameters import far_end_values, shaft_torque_arrays
from .statics import shaft_torques


def load_torque(x, T2, pm: PreparedModel, omega_ref=None):
    """Load torque on the gear [N m]: T2, or T2 + c_s (th2dot - w2ref) + k_s xi when
    speed-regulated with pinion reference speed ``omega_ref`` (w2ref = omega_ref r_b1/r_b2)."""
    x = np.asarray(x, dtype=float)
    if omega_ref is None:
        return np.broadcast_to(np.asarray(T2, dtype=float), x.shape[:-1]).copy()
    w2 = omega_ref * pm.rb1 / pm.rb2
    return T2 + pm.c_s * (x[..., 11] - w2) + pm.k_s * x[..., 12]


def _bearing_matrices(pm: PreparedModel) -> tuple:
    """(K_b, C_b) 6x6: the bearings alone (y and z of both gears)."""
    p = pm.params
    kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
    cz = p.c_bearing if p.c_bearing_z is None else p.c_bearing_z
    return (np.diag([p.k_bearing, kz, 0.0, p.k_bearing, kz, 0.0]),
            np.diag([p.c_bearing, cz, 0.0, p.c_bearing, cz, 0.0]))


def rhs(x, T1, T2, pm: PreparedModel, omega_ref=None, far_ends=None) -> np.ndarray:
    """State derivative dx/dt of the full nonlinear model (vectorised over leading axes).

    With shafts, ``far_ends`` (:func:`far_end_values`) are the far ends at the states' times:
    the pinion gets + tau_in, the gear - tau_out (:func:`shaft_torque_arrays`)."""
    x = np.asarray(x, dtype=float)
    q, v = x[..., 0:6], x[..., 6:12]
    m = mesh_forces(x, pm)
    gen = -m["F"][..., None] * pm.g + m["Q_fric"]
    if pm.params.has_shafts:
        kb, cbm = _bearing_matrices(pm)
        gen = gen - q @ kb.T - v @ cbm.T
        tau_in, tau_out = shaft_torque_arrays(x, pm, far_ends)
        gen[..., 2] += T1 + tau_in
        gen[..., 5] -= load_torque(x, T2, pm, omega_ref) + tau_out
    else:
        gen = gen - q @ (pm.k_lin - pm.k0 * np.outer(pm.g, pm.g)).T - v @ (pm.c_lin - pm.params.c_mesh * np.outer(pm.g, pm.g)).T
        gen[..., 2] += T1
        gen[..., 5] -= load_torque(x, T2, pm, omega_ref)
    out = np.empty_like(x)
    out[..., 0:6] = v
    out[..., 6:12] = gen / pm.mass
    out[..., 12] = 0.0 if omega_ref is None else x[..., 11] - omega_ref * pm.rb1 / pm.rb2
    return out


def _rhs_scalar(pm: PreparedModel, s, T1, T2, w2, regulated, far_ends=None):
    """dx/dt for one state (list of 13 floats); scalar version of :func:`rhs` for the
    reference integrator (about 20x cheaper per call than the vectorised form). ``far_ends``
    (phi_in, w_in, phi_out, w_out) at the state's time, with shafts."""
    p = pm.params
    mu = p.mu * math.tanh(s[8] / p.friction_speed_scale)
    f, q_n, q_l1, q_l2 = mesh_scalar(pm, s, mu)[:4]  # F, mu' F fric_n, mu' F fric_l1, mu' F fric_l2
    cb, sb = pm.cb, pm.sb
    kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
    cz = p.c_bearing if p.c_bearing_z is None else p.c_bearing_z
    kb, cbr = p.k_bearing, p.c_bearing
    fnet = f - q_n  # along -n on the pinion, +n on the gear
    t2 = T2 + (pm.c_s * (s[11] - w2) + pm.k_s * s[12] if regulated else 0.0)
    if p.has_shafts:   # T1 + tau_in on the pinion, T2 + tau_out against the gear
        tau_in, tau_out = shaft_torques(s, p, (0.0, 0.0, 0.0, 0.0) if far_ends is None else far_ends)
        T1, t2 = T1 + tau_in, t2 + tau_out
    m = pm.mass
    return [s[6], s[7], s[8], s[9], s[10], s[11],
            (-fnet * cb - kb * s[0] - cbr * s[6]) / m[0],
            (-fnet * sb - kz * s[1] - cz * s[7]) / m[1],
            (T1 - f * pm.rb1 * cb - q_l1) / m[2],
            (fnet * cb - kb * s[3] - cbr * s[9]) / m[3],
            (fnet * sb - kz * s[4] - cz * s[10]) / m[4],
            (-t2 + f * pm.rb2 * cb + q_l2) / m[5],
            (s[11] - w2) if regulated else 0.0]


# ---------------------------------------------------------------------------- reference
def reference_solution(x0, t_eval, T1, T2, table, params=None, omega_ref=None,
                       rtol=1e-10, atol=None, method="DOP853", far_ends=None):
    """Reference trajectory by ``scipy.integrate.solve_ivp`` (adaptive, tight tolerance).

    Same model as :func:`advance` (scalar :func:`_rhs_scalar`); T1, T2 constant [N m]; with
    shafts the far ends ``far_ends`` = (phi_in, w_in, phi_out, w_out) at t_eval[0], moving at
    constant speed (as over one call of advance; None: zeros).
    ``atol`` defaults to per-state scales (1e-13 m, 1e-12 rad, 1e-9 m/s, 1e-8 rad/s).
    The step is limited to one interval of the computed table grid at the nominal speed
    so that the kinks of the piecewise-linear k_e(phase) are not stepped over blindly (a
    spline-resampled table has no kinks at its finer points).
    Returns an array (len(t_eval), 13). scipy is imported here only.
    """
    from scipy.integrate import solve_ivp  # lazy: the stepper needs numpy only

    pm = as_prepared(table, params)
    t_eval = np.asarray(t_eval, dtype=float)
    if atol is None:
        atol = np.array([1e-13, 1e-13, 1e-12, 1e-13, 1e-13, 1e-12,
                         1e-9, 1e-9, 1e-8, 1e-9, 1e-9, 1e-8, 1e-12])
    max_step = pm.pitch / max(pm.params.omega1, 1e-9) / pm.n_computed
    regulated = omega_ref is not None
    w2 = float(omega_ref) * pm.rb1 / pm.rb2 if regulated else 0.0
    T1, T2 = float(T1), float(T2)
    if pm.params.has_shafts:
        t0 = float(t_eval[0])
        phi_in, w_in, phi_out, w_out = (0.0,) * 4 if far_ends is None else (float(v) for v in far_ends)

        def f(t, x):
            tau = t - t0
            return _rhs_scalar(pm, x.tolist(), T1, T2, w2, regulated,
                               (phi_in + w_in * tau, w_in, phi_out + w_out * tau, w_out))
    else:
        def f(t, x):
            return _rhs_scalar(pm, x.tolist(), T1, T2, w2, regulated)
    sol = solve_ivp(f, (t_eval[0], t_eval[-1]), np.asarray(x0, dtype=float), method=method,
                    t_eval=t_eval, rtol=rtol, atol=atol, max_step=max_step)
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    return sol.y.T


def _flank_laws(pm: PreparedModel):
    """(approach, drive, coast): approach(s) -> (d, d_dot, pos) of state s (list of 13 floats; d =
    delta - e), and the unclipped laws of the two flanks, law(d, d_dot, pos) -> (F, k, fric_n,
    fric_l1, fric_l2, u): F = k(phi) u + c_m d_dot, u = d - e_0(phi) (drive rows at phi = pos) and
    k_c(phi_c) u + c_m d_dot, u = d + j_bn + e_0,c(phi_c) (coast rows at phi_c = phi_c0 - pos),
    the forms the mesh law clips."""
    from .mesh_law import _tooth_error, phase_interval

    lookup, cm, jn, pc = phase_interval(pm), pm.params.c_mesh, pm.j_bn, pm.coast_offset
    cb, sb, a1, a2, p = pm.cb, pm.sb, pm.cb * pm.rb1, pm.cb * pm.rb2, pm.params

    (ev, ed), (cev, ced) = pm.e0_lists

    def flank(lists, shift):
        (kv, kd), (nv, nd), (av, ad), (bv, bd) = lists

        def law(d, dd, pos):
            i, w = lookup(pos)
            e0 = ev[i] + w * ed[i]
            u = d - e0
            if shift:  # the mesh law's arithmetic: (d - e_0) + (j_bn + e_0 + e_0,c)
                i, w = lookup(pc - pos)
                u = u + (jn + e0 + (cev[i] + w * ced[i]))
            k = kv[i] + w * kd[i]
            return (k * u + cm * dd, k, nv[i] + w * nd[i], av[i] + w * ad[i], bv[i] + w * bd[i], u)
        return law

    def approach(s):
        d = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + a1 * s[2] - a2 * s[5]
        dd = cb * (s[6] - s[9]) + sb * (s[7] - s[10]) + a1 * s[8] - a2 * s[11]
        pos = s[2] / pm.pitch
        if p.error_amplitude:
            e, e_dot = _tooth_error(p, pos, s[8], pm.pitch)
            d, dd = d - e, dd - e_dot
        return d, dd, pos
    return approach, flank(pm.lists, False), flank(pm.coast_lists, True)


def reference_through_contact_changes(x0, t0, dt, T1_steps, T2, table, params=None, rtol=1e-11, samples=4):
    """Reference trajectory through changes of contact state: DOP853 on the smooth law of one
    contact state at a time, restarted at every located change (prescribed load only).

    T1 [N m] is held at ``T1_steps[k]`` over [t0 + k dt, t0 + (k + 1) dt] (the zero-order hold of
    :func:`~gearmodel.dynamics.advance`), T2 [N m] constant. In contact state z the right-hand side
    uses that state's unclipped flank law (:func:`_flank_laws`; zero force in free flight), so
    that the integrator never steps across the kink of the clipped law. After every accepted
    step the dense output is sampled at ``samples`` equally spaced points and classified by the
    mesh law (sign F); the first sample in another state brackets the change, located by Brent's
    method on the switching function of the pair (drive -> free: -F_drive; coast -> free:
    F_coast; free -> drive: min(k u, F_drive); free -> coast: -max(k_c u, F_coast), u the flank's
    spring compression of :func:`_flank_laws`;
    each > 0 in the new state) and nudged onto the new state's side. A change whose switching
    function is already positive at the bracket's start (an excursion shorter than the sample
    spacing) is taken there and counted as ``unresolved``. Step limited to one computed table
    interval (the kinks of k_e). Returns (x (len(T1_steps) + 1, 13) at t0 + k dt, events: list of
    (t, new state), unresolved count). scipy is imported here only.
    """
    from scipy.integrate import DOP853
    from scipy.optimize import brentq

    from .mesh_law import COAST, DRIVE, FREE, mesh_law_scalar

    pm = as_prepared(table, params)
    approach, drive, coast = _flank_laws(pm)
    law = mesh_law_scalar(pm)
    p = pm.params
    cb, sb, rb1, rb2, m = pm.cb, pm.sb, pm.rb1, pm.rb2, pm.mass
    kb, cbr = p.k_bearing, p.c_bearing
    kz = kb if p.k_bearing_z is None else p.k_bearing_z
    cz = cbr if p.c_bearing_z is None else p.c_bearing_z
    T2 = float(T2)

    def state_of(s):
        d, dd, pos = approach(s)
        f = law(d, dd, pos, 0.0)[0]
        return DRIVE if f > 0.0 else (COAST if f < 0.0 else FREE)

    def switching(z, z_new, s):
        d, dd, pos = approach(s)
        if z == DRIVE:
            return -drive(d, dd, pos)[0]
        if z == COAST:
            return coast(d, dd, pos)[0]
        if z_new == DRIVE:
            f, k, *_, u = drive(d, dd, pos)
            return min(k * u, f)
        f, k, *_, u = coast(d, dd, pos)
        return -max(k * u, f)

    def rhs(z, T1):
        flank = drive if z == DRIVE else coast

        def f(t, s):
            if z == FREE:
                F = qn = q1 = q2 = 0.0
            else:
                d, dd, pos = approach(s)
                F, _, fn, fl1, fl2, _ = flank(d, dd, pos)
                mf = p.mu * math.tanh(s[8] / p.friction_speed_scale) * F
                qn, q1, q2 = mf * fn, mf * fl1, mf * fl2
            fnet = F - qn
            return [s[6], s[7], s[8], s[9], s[10], s[11],
                    (-fnet * cb - kb * s[0] - cbr * s[6]) / m[0], (-fnet * sb - kz * s[1] - cz * s[7]) / m[1],
                    (T1 - F * rb1 * cb - q1) / m[2], (fnet * cb - kb * s[3] - cbr * s[9]) / m[3],
                    (fnet * sb - kz * s[4] - cz * s[10]) / m[4], (-T2 + F * rb2 * cb + q2) / m[5], 0.0]
        return f

    atol = np.array([1e-15, 1e-15, 1e-14, 1e-15, 1e-15, 1e-14, 1e-11, 1e-11, 1e-10, 1e-11, 1e-11, 1e-10, 1e-12])
    max_step = pm.pitch / max(p.omega1, 1e-9) / pm.n_computed
    x = np.asarray(x0, dtype=float).copy()
    z = state_of(x.tolist())
    out, events, unresolved = [x.copy()], [], 0
    for k, T1 in enumerate(T1_steps):
        t, t_end = t0 + k * dt, t0 + (k + 1) * dt
        while t_end - t > 1e-15 * max(1.0, abs(t_end)):
            sol = DOP853(rhs(z, float(T1)), t, x, t_end, rtol=rtol, atol=atol, max_step=max_step)
            event = None
            while event is None and sol.status == "running":
                sol.step()
                if sol.status == "failed":
                    raise RuntimeError(f"reference integration failed at t={sol.t!r} s")
                dense, ta, tb = sol.dense_output(), sol.t_old, sol.t
                tp = ta
                for j in range(1, samples + 1):
                    ts = tb if j == samples else ta + (tb - ta) * j / samples
                    z_new = state_of(dense(ts).tolist())
                    if z_new != z:
                        g = lambda tt: switching(z, z_new, dense(tt).tolist())  # noqa: E731
                        if g(tp) > 0.0 or g(ts) <= 0.0:   # no bracket: shorter than the sample spacing
                            te, unresolved = tp, unresolved + 1
                        else:
                            te = brentq(g, tp, ts, xtol=1e-16, rtol=1e-15)
                            while g(te) <= 0.0 and te < ts:      # onto the new state's side
                                te = min(ts, te + max(1e-16, 4e-16 * abs(te)))
                        event = (te, dense(te), z_new)
                        break
                    tp = ts
            if event is None:
                x, t = sol.y.copy(), t_end
            else:
                t, x, z = event
                events.append((t, z))
        out.append(x.copy())
    return np.array(out), events, unresolved


# ---------------------------------------------------------------------------- linear analysis
def linear_matrices(pm: PreparedModel, k_mesh: float | None = None) -> tuple:
    """(M, C, K) 6x6 of the model linearised about a loaded state with constant
    k_e = ``k_mesh`` (default the mean k0), contact maintained, friction factors fixed
    at their means and the load torque prescribed (no speed loop). The friction force
    mu F w with F = k delta + c_m delta_dot adds the non-symmetric terms
    -mu w (k g^T) to K and -mu w (c_m g^T) to C (see the module docstring). The shafts'
    springs and dampers (far ends held) are on the theta1 and theta2 diagonal entries.
    """
    k = pm.k0 if k_mesh is None else float(k_mesh)
    p = pm.params
    kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
    cz = p.c_bearing if p.c_bearing_z is None else p.c_bearing_z
    kb = np.diag([p.k_bearing, kz, p.k_shaft_in, p.k_bearing, kz, p.k_shaft_out])   # bearings and shafts
    cbm = np.diag([p.c_bearing, cz, p.d_shaft_in, p.c_bearing, cz, p.d_shaft_out])
    w = (np.mean(pm.fn_row) * pm.w_n + np.mean(pm.fl1_row) * np.array([0, 0, -1.0, 0, 0, 0])
         + np.mean(pm.fl2_row) * np.array([0, 0, 0, 0, 0, 1.0]))
    g = pm.g
    K = kb + k * np.outer(g, g) - p.mu * k * np.outer(w, g)
    C = cbm + p.c_mesh * np.outer(g, g) - p.mu * p.c_mesh * np.outer(w, g)
    return np.diag(pm.mass), C, K


def natural_frequencies(pm: PreparedModel, k_mesh: float | None = None, damped: bool = True) -> np.ndarray:
    """Natural frequencies [Hz] of :func:`linear_matrices`, ascending, rigid-body mode (0 Hz)
    included. ``damped``: imaginary parts of the eigenvalues of the first-order system
    [[0, I], [-M^-1 K, -M^-1 C]] / 2 pi; otherwise sqrt(eig(M^-1 K)) / 2 pi (undamped)."""
    M, C, K = linear_matrices(pm, k_mesh)
    minv = np.linalg.inv(M)
    if not damped:
        ev = np.linalg.eigvals(minv @ K)
        return np.sort(np.sqrt(np.abs(ev.real))) / (2.0 * math.pi)
    a = np.zeros((12, 12))
    a[:6, 6:] = np.eye(6)
    a[6:, :6] = -minv @ K
    a[6:, 6:] = -minv @ C
    lam = np.linalg.eigvals(a)
    f = np.abs(lam.imag) / (2.0 * math.pi)
    # each oscillatory mode appears as a conjugate pair; keep one of each pair
    f = np.sort(f)
    osc = f[f > 1e-3][::2]  # below 1 mHz: the rigid-body rotation (numerically ~1e-6 Hz)
    n_rigid = 6 - osc.size
    return np.concatenate([np.zeros(max(n_rigid, 0)), osc])


def modal_damping_ratios(pm: PreparedModel, k_mesh: float | None = None) -> np.ndarray:
    """Damping ratios -Re(lambda)/|lambda| of the oscillatory modes, ordered like
    :func:`natural_frequencies` (its non-zero entries)."""
    M, C, K = linear_matrices(pm, k_mesh)
    minv = np.linalg.inv(M)
    a = np.zeros((12, 12))
    a[:6, 6:] = np.eye(6)
    a[6:, :6] = -minv @ K
    a[6:, 6:] = -minv @ C
    lam = np.linalg.eigvals(a)
    lam = lam[lam.imag > 2.0 * math.pi * 1e-3]
    lam = lam[np.argsort(lam.imag)]
    return -lam.real / np.abs(lam)


# ---------------------------------------------------------------------------- energy
def _slope(pm: PreparedModel, row: np.ndarray, phase) -> np.ndarray:
    """d(row)/d(phase) of the periodic piecewise-linear interpolant (per-interval constant)."""
    ph = np.concatenate([pm.phase, [pm.phase[0] + 1.0]])
    vals = np.concatenate([row, [row[0]]])
    slopes = np.diff(vals) / np.diff(ph)
    p = np.mod(np.asarray(phase) - pm.phase[0], 1.0) + pm.phase[0]
    i = np.clip(np.searchsorted(ph, p, side="right") - 1, 0, slopes.size - 1)
    return slopes[i]


def _spring_deflections(pm: PreparedModel, d, e0, e0_coast) -> tuple:
    """(u_d, u_c) [m]: the compressions of the drive spring max(d - e_0, 0) and of the coast
    spring min(d + j_bn + e_0,c, 0) (d - e_0 and 0 without contact loss), with the no-load
    errors ``e0``, ``e0_coast`` at the drive and coast phases."""
    if not pm.params.contact_loss:
        return d - e0, np.zeros_like(d)
    return np.maximum(d - e0, 0.0), np.minimum((d - e0) + (pm.j_bn + e0 + e0_coast), 0.0)


def energy_powers(x, T1, T2_load, pm: PreparedModel, far_ends=None) -> dict:
    """Energies [J] and powers [W] along states ``x`` (N, 13), for the energy balance

        d/dt (E_kin + V) = P_in - P_out - P_bearing - P_mesh_damping - P_friction + P_param

    E_kin = 1/2 qdot^T M qdot; V = bearing springs + 1/2 k_e u_d^2 + 1/2 k_c u_c^2 (d = delta - e,
    drive spring u_d = max(d - e_0, 0), coast spring u_c = min(d + j_bn + e_0,c, 0) with contact
    loss, else u_d = d - e_0, u_c = 0); P_in = T1 theta1_dot; P_out = T2_load theta2_dot; P_bearing =
    qdot^T C_b qdot; P_mesh_damping = (F - k_e u_d - k_c u_c) d_dot (the mesh damper, and the
    energy the clipped law removes at contact loss: the restitution loss of an impact);
    P_friction = -Q_fric . qdot (the power the friction terms withdraw); P_param =
    1/2 (dk_e/dt) u_d^2 + 1/2 (dk_c/dt) u_c^2 - F e_dot - k_e u_d de_0/dt + k_c u_c de_0,c/dt,
    the work rate of the time-varying stiffnesses, of the tooth error and of the no-load errors
    of the modified flanks (from F d_dot = (F - k_e u_d - k_c u_c) d_dot + d/dt(1/2 k_e u_d^2
    + 1/2 k_c u_c^2) - 1/2 k_e_dot u_d^2 - 1/2 k_c_dot u_c^2 + k_e u_d e_0_dot - k_c u_c e_0,c_dot). The last term is a source
    in any model with F = k(t) d (the stiffness changes with the pinion angle, and that
    change does work on the spring); it is booked explicitly here. ``T1``, ``T2_load``
    scalars or arrays (N,).

    With shafts (``far_ends`` (N, 4) at the states' times, :func:`far_end_values`) the balance
    gains the shafts' strain energy V_shaft = 1/2 k_shaft_in (phi_in - theta1)^2 + 1/2 k_shaft_out
    (theta2 - phi_out)^2 (in E_total), their dampers' loss P_shaft_damping = d_shaft_in (w_in -
    theta1_dot)^2 + d_shaft_out (theta2_dot - w_out)^2 and the far ends' powers P_far_in =
    tau_in w_in (in) and P_far_out = tau_out w_out (out): from tau_in theta1_dot = tau_in w_in -
    d/dt(1/2 k_in (phi_in - theta1)^2) - d_in (w_in - theta1_dot)^2, likewise for the output shaft.
    """
    x = np.asarray(x, dtype=float)
    q, v = x[:, 0:6], x[:, 6:12]
    p = pm.params
    m = mesh_forces(x, pm)
    kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
    cz = p.c_bearing if p.c_bearing_z is None else p.c_bearing_z
    d = m["delta"] - m["e"]
    ud, uc = _spring_deflections(pm, d, m["e0"], m["e0_coast"])
    kd, kc = pm.interp(pm.k_row, m["phase"]), pm.interp(pm.coast_rows[0], m["phase_coast"])
    d_dot = m["delta_dot"] - m["e_dot"]
    kdot = _slope(pm, pm.k_row, m["phase"]) * v[:, 2] / pm.pitch
    kcdot = -_slope(pm, pm.coast_rows[0], m["phase_coast"]) * v[:, 2] / pm.pitch  # phi_c falls with theta1
    e0dot = _slope(pm, pm.e0_row, m["phase"]) * v[:, 2] / pm.pitch
    e0cdot = -_slope(pm, pm.e0_coast_row, m["phase_coast"]) * v[:, 2] / pm.pitch
    ekin = 0.5 * np.sum(pm.mass * v ** 2, axis=1)
    vb = 0.5 * p.k_bearing * (q[:, 0] ** 2 + q[:, 3] ** 2) + 0.5 * kz * (q[:, 1] ** 2 + q[:, 4] ** 2)
    vm = 0.5 * kd * ud ** 2 + 0.5 * kc * uc ** 2
    shafts = {}
    if p.has_shafts:
        phi_in, w_in, phi_out, w_out = far_end_values(far_ends, x.shape[:-1])
        tau_in, tau_out = shaft_torque_arrays(x, pm, far_ends)
        shafts = {"V_shaft": 0.5 * p.k_shaft_in * (phi_in - q[:, 2]) ** 2 + 0.5 * p.k_shaft_out * (q[:, 5] - phi_out) ** 2,
                  "P_shaft_damping": p.d_shaft_in * (w_in - v[:, 2]) ** 2 + p.d_shaft_out * (v[:, 5] - w_out) ** 2,
                  "P_far_in": tau_in * w_in, "P_far_out": tau_out * w_out}
    return {
        "E_kin": ekin, "V_bearing": vb, "V_mesh": vm,
        "E_total": ekin + vb + vm + shafts["V_shaft"] if shafts else ekin + vb + vm, **shafts,
        "P_in": np.asarray(T1) * v[:, 2],
        "P_out": np.asarray(T2_load) * v[:, 5],
        "P_bearing": p.c_bearing * (v[:, 0] ** 2 + v[:, 3] ** 2) + cz * (v[:, 1] ** 2 + v[:, 4] ** 2),
        "P_mesh_damping": (m["F"] - kd * ud - kc * uc) * d_dot,
        "P_friction": -np.sum(m["Q_fric"] * v, axis=1),
        "P_param": 0.5 * kdot * ud ** 2 + 0.5 * kcdot * uc ** 2 - m["F"] * m["e_dot"]
        - kd * ud * e0dot + kc * uc * e0cdot,
    }


def _integrate(y, t):
    """Composite Simpson (odd number of equally spaced points) or trapezoid [J]."""
    y, t = np.asarray(y, dtype=float), np.asarray(t, dtype=float)
    n = y.size
    if n >= 3 and n % 2 == 1 and np.allclose(np.diff(t), t[1] - t[0], rtol=1e-9, atol=0):
        h = t[1] - t[0]
        return float(h / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum()))
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def energy_balance(t, x, T1, T2_load, pm: PreparedModel, far_ends=None) -> dict:
    """Integrated energy balance over a recorded run (t (N,), x (N, 13)) [J].

    Returns W_in, W_out, dE (change of kinetic + elastic energy), W_bearing,
    W_mesh_damping, W_friction, W_param, ``dissipation`` = W_bearing + W_mesh_damping +
    W_friction, ``residual`` = W_in - W_out + W_param - dE - dissipation and
    ``residual_without_param`` (the balance with the stiffness-variation work omitted),
    plus the relative residuals (divided by the dissipation).

    With shafts (``far_ends`` (N, 4), the far ends at the times ``t``; :func:`far_ends_at`)
    also W_far_in, W_far_out (the far ends' work, in W_in and W_out) and W_shaft_damping (in
    the dissipation); dE includes the shafts' strain energy (:func:`energy_powers`).
    """
    t = np.asarray(t, dtype=float)
    pw = energy_powers(x, T1, T2_load, pm, far_ends)
    if np.ndim(T1) == 0:  # constant torque: exact input work
        w_in = float(T1) * float(x[-1, 2] - x[0, 2])
    else:
        w_in = _integrate(pw["P_in"], t)
    if np.ndim(T2_load) == 0:
        w_out = float(T2_load) * float(x[-1, 5] - x[0, 5])
    else:
        w_out = _integrate(pw["P_out"], t)
    out = {"W_in": w_in, "W_out": w_out, "dE": float(pw["E_total"][-1] - pw["E_total"][0])}
    for k in ("bearing", "mesh_damping", "friction"):
        out["W_" + k] = _integrate(pw["P_" + k], t)
    if pm.params.has_shafts:
        out["W_far_in"], out["W_far_out"] = _integrate(pw["P_far_in"], t), _integrate(pw["P_far_out"], t)
        out["W_shaft_damping"] = _integrate(pw["P_shaft_damping"], t)
        w_in, w_out = w_in + out["W_far_in"], w_out + out["W_far_out"]
        out["W_in"], out["W_out"] = w_in, w_out
    # stiffness/error work as Stieltjes sums int 1/2 d+^2 dk - int F de (trapezoidal in the
    # integrand, exact increments of k and e): k_e has a slope jump at every table point,
    # which a quadrature of 1/2 k_dot d+^2 in time would straddle.
    m = mesh_forces(x, pm)
    ud, uc = _spring_deflections(pm, m["delta"] - m["e"], m["e0"], m["e0_coast"])
    kd, kc = pm.interp(pm.k_row, m["phase"]), pm.interp(pm.coast_rows[0], m["phase_coast"])
    fd, fc = kd * ud, kc * uc   # the spring forces, whose no-load errors move
    out["W_param"] = float(np.sum(0.25 * (ud[1:] ** 2 + ud[:-1] ** 2) * np.diff(kd))
                           + np.sum(0.25 * (uc[1:] ** 2 + uc[:-1] ** 2) * np.diff(kc))
                           - np.sum(0.5 * (m["F"][1:] + m["F"][:-1]) * np.diff(m["e"]))
                           - np.sum(0.5 * (fd[1:] + fd[:-1]) * np.diff(m["e0"]))
                           + np.sum(0.5 * (fc[1:] + fc[:-1]) * np.diff(m["e0_coast"])))
    diss = out["W_bearing"] + out["W_mesh_damping"] + out["W_friction"]
    if pm.params.has_shafts:
        diss += out["W_shaft_damping"]
    out["dissipation"] = diss
    out["residual"] = w_in - w_out + out["W_param"] - out["dE"] - diss
    out["residual_without_param"] = w_in - w_out - out["dE"] - diss
    out["relative_residual"] = abs(out["residual"]) / abs(diss) if diss else math.inf
    out["relative_residual_without_param"] = abs(out["residual_without_param"]) / abs(diss) if diss else math.inf
    return out
