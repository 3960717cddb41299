"""The mesh law of the helical pair, written once, and the mesh quantities built on it.

Normal mesh force along the tooth normal (compressive, >= 0; zero when the teeth
separate) and the friction terms, with d = delta - e the approach net of the tooth error::

    F = k_e(phase, mu) d + c_m d_dot,   F = 0 if d <= 0 or F < 0   (contact loss)
    friction: mu' F fric_n [N], mu' F fric_l1 [N m], mu' F fric_l2 [N m]

delta = g . q is the mesh approach along the tooth normal (the DTE), e(phase) the no-load
transmission error with e_y = e cos beta_b, e_z = e sin beta_b [1], the spring along the
tooth normal [2]; k_e and the friction factors fric_* = Sigma s_i N_i (1, l_i, D - l_i) / F
are the table's rows at params.mu [1], linear in phase between the table points;
mu' = mu tanh(theta1_dot / omega_f) is the friction coefficient signed by the direction of
sliding [6]. The generalised friction forces are mu' F w with
w = fric_n [cb, sb, 0, -cb, -sb, 0] + fric_l1 [0, 0, -1, 0, 0, 0] + fric_l2 [0, 0, 0, 0, 0, 1]
(the package docstring gives the equations of motion and the sign convention).

The law exists here once, in two forms with the same arithmetic: :func:`mesh_law_scalar` (one
scalar function of the approach, its rate, the table interval/weight and mu'; the
stepper's fused loop, :func:`make_mesh_inputs`, :func:`mesh_scalar` and through it
:func:`mesh_output_values` and the reference right-hand side call it) and
:func:`mesh_law_array` (its vectorised wrapper; :func:`mesh_forces` and through it
:func:`mesh_outputs`, ``rhs`` and the energy balance). Part of the FMU runtime.

References
----------
[1], [2], [6]: the package docstring (:mod:`gearmodel.dynamics`) lists the sources once.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotations only: the propagator module imports this one
    from .parameters import DynamicParameters
    from .propagator import PreparedModel


# ---------------------------------------------------------------------------- THE mesh law
def mesh_law_scalar(pm: PreparedModel):
    """The mesh law of model ``pm`` as one scalar function (built once per model, cached)::

        mesh_force(d, d_dot, i, w, mu) -> (F, mu F fric_n, mu F fric_l1, mu F fric_l2)

    ``d`` = delta - e [m] the approach along the tooth normal net of the tooth error,
    ``d_dot`` [m/s] its rate, ``i`` the table interval and ``w`` in [0, 1] the weight in it
    (:func:`phase_interval`: k_e = k[i] + w (k[i+1] - k[i]), periodic), ``mu`` the signed
    friction coefficient mu' [-]. F [N] is k_e d + c_m d_dot, set to 0 with contact loss
    when d <= 0 or F < 0; the friction terms are mu' F fric_n [N], mu' F fric_l1 and
    mu' F fric_l2 [N m] (the module docstring). Floats in, a tuple of floats out.
    """
    return pm.cached("mesh_law", _make_mesh_law)


def _make_mesh_law(pm: PreparedModel):
    (kv, kd), (nv, nd), (av, ad), (bv, bd) = pm.lists   # values and forward differences
    cm, cl = pm.params.c_mesh, pm.params.contact_loss

    def mesh_force(d, d_dot, i, w, mu):
        f = (kv[i] + w * kd[i]) * d + cm * d_dot
        if cl and (d <= 0.0 or f < 0.0):
            f = 0.0
        mf = mu * f
        return f, mf * (nv[i] + w * nd[i]), mf * (av[i] + w * ad[i]), mf * (bv[i] + w * bd[i])
    return mesh_force


def mesh_law_array(pm: PreparedModel, d, d_dot, k, fric_n, fric_l1, fric_l2, mu) -> tuple:
    """:func:`mesh_law_scalar` on arrays: (F, mu F fric_n, mu F fric_l1, mu F fric_l2) from the
    approach ``d`` [m], its rate ``d_dot`` [m/s], the table rows already interpolated at
    the phases (``k`` [N/m], ``fric_*``) and ``mu`` (mu', arrays broadcasting together).
    The same arithmetic in the same order as the scalar law."""
    f = k * d + pm.params.c_mesh * d_dot
    if pm.params.contact_loss:
        f = np.where((d <= 0.0) | (f < 0.0), 0.0, f)
    mf = mu * f
    return f, mf * fric_n, mf * fric_l1, mf * fric_l2


# ---------------------------------------------------------------------------- scalar lookups
def phase_interval(pm: PreparedModel):
    """The scalar table lookup of model ``pm`` (cached): ``lookup(pos) -> (i, w)``, the
    interval i and weight w of the mesh position pos = theta1 / pitch (periodic, any real
    pos) on the table's phase grid (uniform: O(1); otherwise a binary search)."""
    return pm.cached("phase_interval", _make_phase_interval)


def _make_phase_interval(pm: PreparedModel):
    n, phase = pm.n_phase, pm.phase
    if pm.uniform:
        ph0 = float(phase[0])

        def uniform(pos):
            u = ((pos - ph0) % 1.0) * n
            i = int(u)
            if i >= n:  # float rounding at the period end
                i = n - 1
            return i, u - i
        return uniform

    def general(pos):
        ph = pos % 1.0
        i = int(np.searchsorted(phase, ph, side="right")) - 1
        if i < 0:
            lo, hi = phase[-1] - 1.0, phase[0]
            return n - 1, (ph - lo) / (hi - lo)
        hi = phase[i + 1] if i + 1 < n else phase[0] + 1.0
        return i, (ph - phase[i]) / (hi - phase[i])
    return general


def _tooth_error(p: DynamicParameters, pos, theta1_dot, pitch) -> tuple:
    """(e [m], e_dot [m/s]) of the no-load transmission error at mesh position ``pos``."""
    arg = 2.0 * math.pi * pos + p.error_phase
    return p.error_amplitude * math.sin(arg), p.error_amplitude * 2.0 * math.pi * math.cos(arg) * theta1_dot / pitch


# ---------------------------------------------------------------------------- scalar forms
def make_mesh_inputs(pm: PreparedModel):
    """Scalar varying inputs of the exponential integrator.

    Returns f(delta, delta_dot, theta1, theta1_dot) -> (r, mu' F fric_n, mu' F fric_l1,
    mu' F fric_l2) as a tuple of floats, r = F - k0 delta - c_m delta_dot [N]: the mesh
    law at the phase of theta1, with mu' = mu tanh(theta1_dot / omega_f) (theta1_dot also
    gives the rate of the tooth error). The stepper's general path; its fused loop does
    the same with the uniform lookup written out.
    """
    lookup, law = phase_interval(pm), mesh_law_scalar(pm)
    ip, pitch = 1.0 / pm.pitch, pm.pitch
    p = pm.params
    mu, k0, cm, ea = p.mu, pm.k0, p.c_mesh, p.error_amplitude
    isc, tanh = 1.0 / p.friction_speed_scale, math.tanh

    def inputs(delta, ddot, th, thd):
        pos = th * ip
        i, w = lookup(pos)
        if ea:
            e, e_dot = _tooth_error(p, pos, thd, pitch)
            d, dd = delta - e, ddot - e_dot
        else:
            d, dd = delta, ddot
        f, q1, q2, q3 = law(d, dd, i, w, mu * tanh(thd * isc))
        return (f - k0 * delta - cm * ddot, q1, q2, q3)
    return inputs


def _input_function(pm: PreparedModel):
    """Varying inputs of the exponential integrator for a full state.

    Returns f(s) -> array (r, mu F fric_n, mu F fric_l1, mu F fric_l2) for a state
    given as a list of 13 floats, r = F - k0 delta - c_m delta_dot; delta, delta_dot
    from s, then :func:`make_mesh_inputs` (the function the stepper uses; checked against
    :func:`mesh_forces` in the tests).
    """
    f = pm.mesh_inputs()
    cb, sb, a1, a2 = pm.cb, pm.sb, pm.cb * pm.rb1, pm.cb * pm.rb2

    def full(s):
        delta = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + a1 * s[2] - a2 * s[5]
        ddot = cb * (s[6] - s[9]) + sb * (s[7] - s[10]) + a1 * s[8] - a2 * s[11]
        return np.array(f(delta, ddot, s[2], s[8]))
    return full


def mesh_scalar(pm: PreparedModel, s, mu) -> tuple:
    """The mesh law at state ``s`` (a sequence of 13 floats) with friction coefficient
    ``mu`` (mu', signed): (F, mu F fric_n, mu F fric_l1, mu F fric_l2, i, w), i and w
    the table interval and weight of the state's mesh phase. The scalar counterpart of
    :func:`mesh_forces`, for :func:`mesh_output_values` and the reference right-hand side.
    """
    pos = s[2] / pm.pitch
    i, w = phase_interval(pm)(pos)
    cb, sb = pm.cb, pm.sb
    d = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + cb * (pm.rb1 * s[2] - pm.rb2 * s[5])
    dd = cb * (s[6] - s[9]) + sb * (s[7] - s[10]) + cb * (pm.rb1 * s[8] - pm.rb2 * s[11])
    if pm.params.error_amplitude:
        e, e_dot = _tooth_error(pm.params, pos, s[8], pm.pitch)
        d, dd = d - e, dd - e_dot
    return mesh_law_scalar(pm)(d, dd, i, w, mu) + (i, w)


# the former private names, still exported by the package
_mesh_inputs, _mesh_scalar = make_mesh_inputs, mesh_scalar


def mesh_output_values(x, pm: PreparedModel) -> tuple:
    """(F_mesh [N], dte [m], k_mesh [N/m], friction_power [W]) of one state ``x``: the
    scalar fast path of :func:`mesh_outputs` (same equations, about 50x cheaper per
    call), for the FMU's outputs after every communication step."""
    s = x.tolist() if isinstance(x, np.ndarray) else list(x)
    mu = pm.params.mu * math.tanh(s[8] / pm.params.friction_speed_scale)
    f, _, _, _, i, w = mesh_scalar(pm, s, mu)
    (kv, kd), (nv, nd), (av, ad), (bv, bd) = pm.lists
    cb, sb = pm.cb, pm.sb
    delta = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + cb * (pm.rb1 * s[2] - pm.rb2 * s[5])
    # -Q_fric . qdot of the law's friction terms, factored as mu' F (...)
    fn, fl1, fl2 = nv[i] + w * nd[i], av[i] + w * ad[i], bv[i] + w * bd[i]
    power = mu * f * (fl1 * s[8] - fl2 * s[11] - fn * (cb * (s[6] - s[9]) + sb * (s[7] - s[10])))
    return f, delta, kv[i] + w * kd[i], power


# ---------------------------------------------------------------------------- vectorised forms
def _mesh_arrays(x, pm: PreparedModel) -> tuple:
    """(the dict of :func:`mesh_forces`, (mu F fric_n, mu F fric_l1, mu F fric_l2))."""
    x = np.asarray(x, dtype=float)
    q, v = x[..., 0:6], x[..., 6:12]
    phase = pm.phase_of(q[..., 2])
    k = pm.interp(pm.k_row, phase)
    fn = pm.interp(pm.fn_row, phase)
    fl1 = pm.interp(pm.fl1_row, phase)
    fl2 = pm.interp(pm.fl2_row, phase)
    cb, sb = pm.cb, pm.sb
    delta = cb * (q[..., 0] - q[..., 3]) + sb * (q[..., 1] - q[..., 4]) + cb * (pm.rb1 * q[..., 2] - pm.rb2 * q[..., 5])
    ddot = cb * (v[..., 0] - v[..., 3]) + sb * (v[..., 1] - v[..., 4]) + cb * (pm.rb1 * v[..., 2] - pm.rb2 * v[..., 5])
    e, de = pm.error(phase)
    e_dot = de * v[..., 2] / pm.pitch
    mu = pm.params.mu * np.tanh(v[..., 2] / pm.params.friction_speed_scale)  # direction of sliding
    f, qn, q1, q2 = mesh_law_array(pm, delta - e, ddot - e_dot, k, fn, fl1, fl2, mu)
    qf = np.zeros(x.shape[:-1] + (6,))
    qf[..., 0] = qn * cb
    qf[..., 1] = qn * sb
    qf[..., 2] = -q1
    qf[..., 3] = -qf[..., 0]
    qf[..., 4] = -qf[..., 1]
    qf[..., 5] = q2
    return ({"phase": phase, "k_mesh": k, "delta": delta, "delta_dot": ddot, "e": e, "e_dot": e_dot,
             "F": f, "fric_n": fn, "fric_l1": fl1, "fric_l2": fl2, "Q_fric": qf, "mu_eff": mu}, (qn, q1, q2))


def mesh_forces(x, pm: PreparedModel) -> dict:
    """Vectorised mesh quantities for states ``x`` of shape (..., 13) (or (..., 12)).

    Returns arrays: ``phase`` [-], ``k_mesh`` [N/m], ``delta`` (DTE along the tooth
    normal) [m], ``delta_dot`` [m/s], ``e`` [m], ``e_dot`` [m/s], ``F`` normal mesh force
    [N], ``fric_n`` [-], ``fric_l1`` [m], ``fric_l2`` [m], the generalised friction
    forces ``Q_fric`` (..., 6) [N, N, N m, N, N, N m] and ``mu_eff`` (mu') [-].
    """
    return _mesh_arrays(x, pm)[0]


def mesh_outputs(x, table, params: DynamicParameters | None = None) -> dict:
    """Mesh outputs at state(s) ``x``: at least ``F_mesh`` [N], ``dte`` [m], ``k_mesh`` [N/m].

    ``table`` is a MeshTable (then ``params`` is required) or a PreparedModel. Also
    returns ``F_y``, ``F_z`` (mesh force components on the gear [N]), ``phase``,
    ``friction_force`` mu' F fric_n [N], ``friction_torque1`` (on the pinion, -mu' F fric_l1)
    and ``friction_torque2`` (on the gear, +mu' F fric_l2) [N m], ``friction_power`` [W]
    (the power the friction terms withdraw, -Q_fric . qdot, as ``energy_powers``:
    mu' F (fric_l1 theta1_dot - fric_l2 theta2_dot - fric_n (cb (y1_dot - y2_dot)
    + sb (z1_dot - z2_dot))); its rotational part is Sigma mu N_i |v_s,i| >= 0), ``e`` [m].
    mu' = mu tanh(theta1_dot / friction_speed_scale) carries the direction of sliding.
    """
    from .propagator import as_prepared  # here: the propagator module imports this one

    pm = as_prepared(table, params)
    x = np.asarray(x, dtype=float)
    m, (qn, q1, q2) = _mesh_arrays(x, pm)
    f = m["F"]
    return {
        "F_mesh": f, "dte": m["delta"], "k_mesh": m["k_mesh"], "phase": m["phase"], "e": m["e"],
        "F_y": f * pm.cb, "F_z": f * pm.sb,
        "friction_force": qn,
        "friction_torque1": -q1,
        "friction_torque2": q2,
        "friction_power": -np.sum(m["Q_fric"] * x[..., 6:12], axis=-1),
    }
