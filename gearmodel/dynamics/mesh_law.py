"""The mesh law of the helical pair, written once, and the mesh quantities built on it.

Normal mesh force along the tooth normal, with d = delta - e the approach net of the tooth
error, j_bn the normal backlash (ISO/TR 10064-2: j_bn = j_wt cos alpha_wt cos beta_b) and
e_0(phi), e_0,c(phi_c) the table's no-load transmission errors of the modified flanks
(:mod:`gearmodel.mesh_table` ``no_load_te``; 0 for perfect flanks)::

    drive flank   d > e_0:                  F = k_e(phi, mu) (d - e_0) + c_m d_dot,            F := 0 if F < 0
    free flight   -j_bn - e_0,c <= d <= e_0: F = 0
    coast flank   d < -j_bn - e_0,c:         F = k_c(phi_c, mu) (d + j_bn + e_0,c) + c_m d_dot, F := 0 if F > 0
    friction: mu' F fric_n [N], mu' F fric_l1 [N m], mu' F fric_l2 [N m] (rows of the flank in contact)

Both forms write it in the approach net of e_0, d - e_0, and the phase-dependent gap to the
coast flank j_bn + e_0 + e_0,c: the form of perfect flanks, which it is for e_0 = e_0,c = 0.

F > 0 pushes the gear forward (drive), F < 0 pushes the pinion back (coast); the contact
state is sign(F) (drive 1, free 0, coast -1). delta = g . q is the mesh approach along the
tooth normal (the DTE), e(phase) the no-load transmission error with e_y = e cos beta_b,
e_z = e sin beta_b [1] (a displacement of the gear relative to the pinion: the same on
both flanks), the spring along the tooth normal [2]. The drive rows are looked up at the
phase phi = theta1 / pitch, the coast rows (:mod:`gearmodel.mesh_table`: the drive rows
mirrored, friction factors negated) at phi_c = phi_c0 - theta1 / pitch, both mod 1 and
linear between the table points; mu' = mu tanh(theta1_dot / omega_f) is the friction
coefficient signed by the direction of sliding [6]. The generalised friction forces are
mu' F w with w = fric_n [cb, sb, 0, -cb, -sb, 0] + fric_l1 [0, 0, -1, 0, 0, 0] + fric_l2
[0, 0, 0, 0, 0, 1] in both zones (the package docstring gives the equations of motion).
Both flanks act along the drive flanks' line of action (the single-line backlash model
of Kahraman & Singh [7]; docs/theory-dynamics.md, errata). With ``contact_loss=False`` the
drive law holds for every d (linear analysis).

The law exists here once, in two forms with the same arithmetic: :func:`mesh_law_scalar` (one
scalar function of the approach, its rate, the mesh position theta1 / pitch and mu'; the
stepper, :func:`make_mesh_inputs`, :func:`mesh_scalar` and through it
:func:`mesh_output_values` and the reference right-hand side call it) and
:func:`mesh_law_array` (its vectorised form; :func:`mesh_forces` and through it
:func:`mesh_outputs`, ``rhs`` and the energy balance). Part of the FMU runtime.

References
----------
[1], [2], [6], [7]: the package docstring (:mod:`gearmodel.dynamics`) lists the sources once.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from .parameters import shaft_torque_arrays

if TYPE_CHECKING:  # annotations only: the propagator module imports this one
    from .parameters import DynamicParameters
    from .propagator import PreparedModel

#: Contact states, the sign of the mesh force.
DRIVE, FREE, COAST = 1, 0, -1


# ---------------------------------------------------------------------------- THE mesh law
def mesh_law_scalar(pm: PreparedModel):
    """The mesh law of model ``pm`` as one scalar function (built once per model, cached)::

        mesh_force(d, d_dot, pos, mu) -> (F, mu F fric_n, mu F fric_l1, mu F fric_l2)

    ``d`` = delta - e [m] the approach along the tooth normal net of the tooth error,
    ``d_dot`` [m/s] its rate, ``pos`` = theta1 / pitch the mesh position (any real; the
    drive phase is pos mod 1, the coast phase phi_c0 - pos mod 1), ``mu`` the signed
    friction coefficient mu' [-]. F [N] as in the module docstring (signed: > 0 drive,
    < 0 coast, 0 free), the friction terms with the rows of the flank in contact. Floats
    in, a tuple of floats out. The contact state is sign(F).
    """
    return pm.cached("mesh_law", _make_mesh_law)


def _make_mesh_law(pm: PreparedModel):
    (kv, kd), (nv, nd), (av, ad), (bv, bd) = pm.lists          # drive rows: values, forward differences
    (ckv, ckd), (cnv, cnd), (cav, cad), (cbv, cbd) = pm.coast_lists
    (ev, ed), (cev, ced) = pm.e0_lists                         # no-load error, drive and coast
    cm, cl, j_bn, pc = pm.params.c_mesh, pm.params.contact_loss, pm.j_bn, pm.coast_offset
    n, ph0 = pm.n_phase, float(pm.phase[0])
    lookup = phase_interval(pm)
    uniform = pm.uniform

    def mesh_force(d, d_dot, pos, mu):
        if uniform:
            u = ((pos - ph0) % 1.0) * n
            i = int(u)
            if i >= n:  # float rounding at the period end
                i = n - 1
            w = u - i
        else:
            i, w = lookup(pos)
        e0 = ev[i] + w * ed[i]
        d = d - e0                                             # the approach net of e_0: drive spring
        if d > 0.0 or not cl:                                  # drive flank
            f = (kv[i] + w * kd[i]) * d + cm * d_dot
            if cl and f < 0.0:                                 # the teeth would pull: contact lost
                return 0.0, 0.0, 0.0, 0.0
            mf = mu * f
            return f, mf * (nv[i] + w * nd[i]), mf * (av[i] + w * ad[i]), mf * (bv[i] + w * bd[i])
        if uniform:
            u = ((pc - pos - ph0) % 1.0) * n
            i = int(u)
            if i >= n:
                i = n - 1
            w = u - i
        else:
            i, w = lookup(pc - pos)
        jn = j_bn + e0 + (cev[i] + w * ced[i])                 # the gap to the coast flank at d = 0
        if d < -jn:                                            # coast flank
            f = (ckv[i] + w * ckd[i]) * (d + jn) + cm * d_dot
            if f > 0.0:
                return 0.0, 0.0, 0.0, 0.0
            mf = mu * f
            return f, mf * (cnv[i] + w * cnd[i]), mf * (cav[i] + w * cad[i]), mf * (cbv[i] + w * cbd[i])
        return 0.0, 0.0, 0.0, 0.0                              # free flight inside the backlash
    return mesh_force


def mesh_law_array(pm: PreparedModel, d, d_dot, drive, coast, mu, e0=0.0, e0_coast=0.0) -> tuple:
    """:func:`mesh_law_scalar` on arrays: (F, mu F fric_n, mu F fric_l1, mu F fric_l2, k) from the
    approach ``d`` [m], its rate ``d_dot`` [m/s], the drive rows ``drive`` = (k [N/m], fric_n,
    fric_l1, fric_l2) interpolated at the drive phases, the coast rows ``coast`` at the coast
    phases, ``mu`` (mu') and the no-load errors ``e0``, ``e0_coast`` [m] of the drive and coast
    flanks at their phases (0: perfect flanks); arrays broadcasting together. ``k`` is the
    stiffness of the flank in contact (in free flight of the nearer flank, the one whose
    contact point d = e0 or d = -j_bn - e0_coast is closer). The same arithmetic as the scalar law."""
    p = pm.params
    d = np.asarray(d, dtype=float) - e0                        # the approach net of e_0: drive spring
    fd = drive[0] * d + p.c_mesh * d_dot
    if not p.contact_loss:
        f, rows = fd, drive
        k = np.broadcast_to(drive[0], fd.shape)
    else:
        jn = pm.j_bn + e0 + e0_coast                           # the gap to the coast flank at d = 0
        fc = coast[0] * (d + jn) + p.c_mesh * d_dot
        on_drive = (d > 0.0) & (fd >= 0.0)
        on_coast = (d < -jn) & ~(d > 0.0) & (fc <= 0.0)
        f = np.where(on_drive, fd, np.where(on_coast, fc, 0.0))
        near_drive = d > -0.5 * jn
        rows = tuple(np.where(near_drive, a, b) for a, b in zip(drive, coast))
        k = rows[0]
    mf = mu * f
    return f, mf * rows[1], mf * rows[2], mf * rows[3], k


# ---------------------------------------------------------------------------- scalar lookups
def phase_interval(pm: PreparedModel):
    """The scalar table lookup of model ``pm`` (cached): ``lookup(pos) -> (i, w)``, the
    interval i and weight w of the mesh position pos (periodic, any real pos) on the
    table's phase grid (uniform: O(1); otherwise a binary search)."""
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

    Returns f(delta, delta_dot, theta1, theta1_dot, state) -> (r, mu' F fric_n,
    mu' F fric_l1, mu' F fric_l2, F) as a tuple of floats, r = F - k0_s delta - c_s delta_dot
    [N] the remainder of the mesh force over the linear part of contact state ``state``
    (:attr:`PreparedModel.linear_mesh`: drive (k0, c_m), free (0, 0), coast (k0_c, c_m));
    F the mesh law at the mesh position of theta1, with mu' = mu tanh(theta1_dot / omega_f)
    (theta1_dot also gives the rate of the tooth error). The stepper's general path; its
    fused loop does the same with the tooth error absent.
    """
    law = mesh_law_scalar(pm)
    ip, pitch = 1.0 / pm.pitch, pm.pitch
    p = pm.params
    mu, ea, lin = p.mu, p.error_amplitude, pm.linear_mesh
    isc, tanh = 1.0 / p.friction_speed_scale, math.tanh

    def inputs(delta, ddot, th, thd, state):
        pos = th * ip
        if ea:
            e, e_dot = _tooth_error(p, pos, thd, pitch)
            d, dd = delta - e, ddot - e_dot
        else:
            d, dd = delta, ddot
        f, q1, q2, q3 = law(d, dd, pos, mu * tanh(thd * isc))
        k0, cm = lin[state]
        return (f - k0 * delta - cm * ddot, q1, q2, q3, f)
    return inputs


def _input_function(pm: PreparedModel):
    """Varying inputs of the exponential integrator for a full state.

    Returns f(s, state=DRIVE) -> array (r, mu F fric_n, mu F fric_l1, mu F fric_l2) for a
    state given as a list of 13 floats, r the remainder over the linear part of contact
    state ``state``; delta, delta_dot from s, then :func:`make_mesh_inputs` (the function
    the stepper uses; checked against :func:`mesh_forces` in the tests).
    """
    f = pm.mesh_inputs()
    cb, sb, a1, a2 = pm.cb, pm.sb, pm.cb * pm.rb1, pm.cb * pm.rb2

    def full(s, state=DRIVE):
        delta = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + a1 * s[2] - a2 * s[5]
        ddot = cb * (s[6] - s[9]) + sb * (s[7] - s[10]) + a1 * s[8] - a2 * s[11]
        return np.array(f(delta, ddot, s[2], s[8], state)[:4])
    return full


def mesh_scalar(pm: PreparedModel, s, mu) -> tuple:
    """The mesh law at state ``s`` (a sequence of 13 floats) with friction coefficient
    ``mu`` (mu', signed): (F, mu F fric_n, mu F fric_l1, mu F fric_l2, d), d = delta - e.
    The scalar counterpart of :func:`mesh_forces`, for :func:`mesh_output_values` and the
    reference right-hand side.
    """
    pos = s[2] / pm.pitch
    cb, sb = pm.cb, pm.sb
    d = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + cb * (pm.rb1 * s[2] - pm.rb2 * s[5])
    dd = cb * (s[6] - s[9]) + sb * (s[7] - s[10]) + cb * (pm.rb1 * s[8] - pm.rb2 * s[11])
    if pm.params.error_amplitude:
        e, e_dot = _tooth_error(pm.params, pos, s[8], pm.pitch)
        d, dd = d - e, dd - e_dot
    return mesh_law_scalar(pm)(d, dd, pos, mu) + (d,)


# the former private names, still exported by the package
_mesh_inputs, _mesh_scalar = make_mesh_inputs, mesh_scalar


def flank_stiffness(pm: PreparedModel, d, pos) -> float:
    """k [N/m] of the flank in contact at approach ``d`` [m] and mesh position ``pos``: the
    drive row at pos for d - e_0 > -(j_bn + e_0 + e_0,c) / 2 (or without contact loss), else the
    coast row at phi_c0 - pos (in free flight: of the nearer flank)."""
    lookup = phase_interval(pm)
    (ev, ed), (cev, ced) = pm.e0_lists
    i, w = lookup(pos)
    ic, wc = lookup(pm.coast_offset - pos)
    e0 = ev[i] + w * ed[i]
    if d - e0 > -0.5 * (pm.j_bn + e0 + (cev[ic] + wc * ced[ic])) or not pm.params.contact_loss:
        (kv, kd) = pm.lists[0]
    else:
        (kv, kd) = pm.coast_lists[0]
        i, w = ic, wc
    return kv[i] + w * kd[i]


def mesh_output_values(x, pm: PreparedModel) -> tuple:
    """(F_mesh [N], dte [m], k_mesh [N/m], friction_power [W], contact_state) of one state
    ``x``: the scalar fast path of :func:`mesh_outputs` (same equations, about 50x cheaper
    per call), for the FMU's outputs after every communication step. contact_state is the
    int sign(F): 1 drive flank, 0 free, -1 coast flank."""
    s = x.tolist() if isinstance(x, np.ndarray) else list(x)
    mu = pm.params.mu * math.tanh(s[8] / pm.params.friction_speed_scale)
    f, qn, q1, q2, d = mesh_scalar(pm, s, mu)
    cb, sb = pm.cb, pm.sb
    delta = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + cb * (pm.rb1 * s[2] - pm.rb2 * s[5])
    # -Q_fric . qdot of the law's friction terms
    power = q1 * s[8] - q2 * s[11] - qn * (cb * (s[6] - s[9]) + sb * (s[7] - s[10]))
    state = DRIVE if f > 0.0 else (COAST if f < 0.0 else FREE)
    return f, delta, flank_stiffness(pm, d, s[2] / pm.pitch), power, state


# ---------------------------------------------------------------------------- vectorised forms
def _mesh_arrays(x, pm: PreparedModel) -> tuple:
    """(the dict of :func:`mesh_forces`, (mu F fric_n, mu F fric_l1, mu F fric_l2))."""
    x = np.asarray(x, dtype=float)
    q, v = x[..., 0:6], x[..., 6:12]
    phase = pm.phase_of(q[..., 2])
    phase_c = np.mod(pm.coast_offset - q[..., 2] / pm.pitch, 1.0)
    drive = tuple(pm.interp(r, phase) for r in (pm.k_row, pm.fn_row, pm.fl1_row, pm.fl2_row))
    coast = tuple(pm.interp(r, phase_c) for r in pm.coast_rows)
    cb, sb = pm.cb, pm.sb
    delta = cb * (q[..., 0] - q[..., 3]) + sb * (q[..., 1] - q[..., 4]) + cb * (pm.rb1 * q[..., 2] - pm.rb2 * q[..., 5])
    ddot = cb * (v[..., 0] - v[..., 3]) + sb * (v[..., 1] - v[..., 4]) + cb * (pm.rb1 * v[..., 2] - pm.rb2 * v[..., 5])
    e, de = pm.error(phase)
    e_dot = de * v[..., 2] / pm.pitch
    mu = pm.params.mu * np.tanh(v[..., 2] / pm.params.friction_speed_scale)  # direction of sliding
    e0, e0c = pm.interp(pm.e0_row, phase), pm.interp(pm.e0_coast_row, phase_c)
    f, qn, q1, q2, k = mesh_law_array(pm, delta - e, ddot - e_dot, drive, coast, mu, e0, e0c)
    qf = np.zeros(x.shape[:-1] + (6,))
    qf[..., 0] = qn * cb
    qf[..., 1] = qn * sb
    qf[..., 2] = -q1
    qf[..., 3] = -qf[..., 0]
    qf[..., 4] = -qf[..., 1]
    qf[..., 5] = q2
    state = np.sign(f).astype(int)
    return ({"phase": phase, "phase_coast": phase_c, "k_mesh": k, "delta": delta, "delta_dot": ddot, "e": e,
             "e_dot": e_dot, "F": f, "contact_state": state, "fric_n": drive[1], "fric_l1": drive[2],
             "fric_l2": drive[3], "Q_fric": qf, "mu_eff": mu, "e0": e0, "e0_coast": e0c}, (qn, q1, q2))


def mesh_forces(x, pm: PreparedModel) -> dict:
    """Vectorised mesh quantities for states ``x`` of shape (..., 13) (or (..., 12)).

    Returns arrays: ``phase``, ``phase_coast`` [-], ``k_mesh`` (of the flank in contact,
    :func:`flank_stiffness`) [N/m], ``delta`` (DTE along the tooth normal) [m],
    ``delta_dot`` [m/s], ``e`` [m], ``e_dot`` [m/s], ``e0``, ``e0_coast`` (the table's no-load
    errors at the drive and coast phases) [m], ``F`` signed normal mesh force [N],
    ``contact_state`` (sign F), the drive rows ``fric_n`` [-], ``fric_l1`` [m], ``fric_l2``
    [m], the generalised friction forces ``Q_fric`` (..., 6) [N, N, N m, N, N, N m] and
    ``mu_eff`` (mu') [-].
    """
    return _mesh_arrays(x, pm)[0]


def mesh_outputs(x, table, params: DynamicParameters | None = None, far_ends=None) -> dict:
    """Mesh outputs at state(s) ``x``: at least ``F_mesh`` [N] (signed: < 0 on the coast flank),
    ``dte`` [m], ``k_mesh`` [N/m], ``contact_state`` (1 drive, 0 free, -1 coast).

    ``table`` is a MeshTable (then ``params`` is required) or a PreparedModel. Also
    returns ``F_y``, ``F_z`` (mesh force components on the gear [N]), ``phase``,
    ``friction_force`` mu' F fric_n [N], ``friction_torque1`` (on the pinion, -mu' F fric_l1)
    and ``friction_torque2`` (on the gear, +mu' F fric_l2) [N m], ``friction_power`` [W]
    (the power the friction terms withdraw, -Q_fric . qdot, as ``energy_powers``:
    mu' F (fric_l1 theta1_dot - fric_l2 theta2_dot - fric_n (cb (y1_dot - y2_dot)
    + sb (z1_dot - z2_dot))); its rotational part is Sigma mu N_i |v_s,i| >= 0), ``e`` [m].
    mu' = mu tanh(theta1_dot / friction_speed_scale) carries the direction of sliding.

    With ``far_ends`` (the shafts' far ends (phi_in, w_in, phi_out, w_out) at the states' times:
    four scalars or arrays, or an array (..., 4)) also the shaft torques ``tau_in`` (on the
    pinion) and ``tau_out`` (the gear's on the load) [N m] of :func:`gearmodel.dynamics.shaft_torques`
    (0 for an absent shaft).
    """
    from .propagator import as_prepared  # here: the propagator module imports this one

    pm = as_prepared(table, params)
    x = np.asarray(x, dtype=float)
    m, (qn, q1, q2) = _mesh_arrays(x, pm)
    f = m["F"]
    shafts = {}
    if far_ends is not None:
        shafts = dict(zip(("tau_in", "tau_out"), shaft_torque_arrays(x, pm, far_ends)))
    return {**shafts,
        "F_mesh": f, "dte": m["delta"], "k_mesh": m["k_mesh"], "phase": m["phase"], "e": m["e"],
        "contact_state": m["contact_state"],
        "F_y": f * pm.cb, "F_z": f * pm.sb,
        "friction_force": qn,
        "friction_torque1": -q1,
        "friction_torque2": q2,
        "friction_power": -np.sum(m["Q_fric"] * x[..., 6:12], axis=-1),
    }
