"""Quasi-static equilibrium of the helical pair: the mesh force and load torque of the
pinion's and the gear's torque balance (the table convention of [1], T1 = F (r_b1 cos
beta_b + mu' fric_l1)), the phase-averaged load torque and the equilibrium state the
simulations and the FMUs start from. Part of the FMU runtime.

References
----------
[1], [6]: the package docstring (:mod:`gearmodel.dynamics`) lists the sources once.
"""
from __future__ import annotations

import math

import numpy as np

from .parameters import N_STATE, far_end_tuple
from .propagator import PreparedModel, as_prepared


def _flank_rows(pm: PreparedModel, theta1: float, T1: float) -> tuple:
    """(phase, k, fric_n, fric_l1, fric_l2, e0) of the flank T1 loads: the drive rows at the
    drive phase for T1 >= 0, the coast rows at the coast phase for T1 < 0 (e0 the flank's
    no-load error)."""
    if T1 >= 0.0:
        ph = float(pm.phase_of(theta1))
        rows = (pm.k_row, pm.fn_row, pm.fl1_row, pm.fl2_row, pm.e0_row)
    else:
        ph = float((pm.coast_offset - theta1 / pm.pitch) % 1.0)
        rows = pm.coast_rows + (pm.e0_coast_row,)
    return (ph,) + tuple(float(pm.interp(r, ph)) for r in rows)


def quasi_static_load(pm: PreparedModel, theta1: float, T1: float, direction: float = 1.0) -> dict:
    """Quasi-static mesh force and load torque at pinion angle theta1 for input torque T1.

    Torque balance of the pinion, T1 = F (r_b1 cb + mu' fric_l1) (table convention),
    and of the gear, T2 = F (r_b2 cb + mu' fric_l2); F [N] (negative on the coast flank,
    T1 < 0, with the coast rows), T2 [N m]; mu' = direction mu, direction =
    tanh(theta1_dot / friction_speed_scale) (1: forward running). ``phase`` is the phase
    of the loaded flank (the coast phase for T1 < 0).
    """
    ph, _, _, fl1, fl2, _ = _flank_rows(pm, theta1, T1)
    mu = pm.params.mu * direction
    f = T1 / (pm.rb1 * pm.cb + mu * fl1)
    return {"F": f, "T2": f * (pm.rb2 * pm.cb + mu * fl2), "phase": ph}


def mean_load_torque(pm: PreparedModel, T1: float) -> float:
    """Phase-averaged quasi-static load torque T2 [N m] for input torque T1 (the
    feed-forward of the speed-regulated load; |T2/T1| < r_b2/r_b1 by the friction loss
    in forward running; the coast rows for T1 < 0)."""
    ph = pm.phase
    mu = pm.params.mu
    rows = (pm.fl1_row, pm.fl2_row) if T1 >= 0 else pm.coast_rows[2:]
    f = T1 / (pm.rb1 * pm.cb + mu * pm.interp(rows[0], ph))
    return float(np.mean(f * (pm.rb2 * pm.cb + mu * pm.interp(rows[1], ph))))


def shaft_input_torque(pm: PreparedModel, T1: float, omega1: float, theta1: float, far_ends) -> float:
    """The total pinion torque T1 + k_shaft_in (phi_in - theta1) + d_shaft_in (w_in - omega1)
    [N m] of the static equilibrium: the input shaft twisted by its far end ``far_ends`` =
    (phi_in, w_in, phi_out, w_out) (None: zeros) against the pinion at ``theta1``, ``omega1``;
    T1 itself without shafts."""
    p = pm.params
    if not p.has_shafts:
        return T1
    fe = far_end_tuple(far_ends)
    return T1 + p.k_shaft_in * (fe[0] - theta1) + p.d_shaft_in * (fe[1] - omega1)


def shaft_torques(x, model, far_ends) -> tuple:
    """(tau_in, tau_out) [N m] at state ``x`` (13,) with the shafts' far ends ``far_ends`` =
    (phi_in, w_in, phi_out, w_out) at the same time::

        tau_in  = k_shaft_in  (phi_in - theta1) + d_shaft_in  (w_in - theta1_dot)    (drives the pinion)
        tau_out = k_shaft_out (theta2 - phi_out) + d_shaft_out (theta2_dot - w_out)  (the gear drives the load)

    ``model`` a PreparedModel (or DynamicParameters). 0.0 for a shaft without stiffness and damping
    (then its far end is not read)."""
    p = getattr(model, "params", model)
    s = x.tolist() if isinstance(x, np.ndarray) else list(x)
    tau_in = tau_out = 0.0
    if p.k_shaft_in or p.d_shaft_in:
        tau_in = p.k_shaft_in * (float(far_ends[0]) - s[2]) + p.d_shaft_in * (float(far_ends[1]) - s[8])
    if p.k_shaft_out or p.d_shaft_out:
        tau_out = p.k_shaft_out * (s[5] - float(far_ends[2])) + p.d_shaft_out * (s[11] - float(far_ends[3]))
    return tau_in, tau_out


def static_equilibrium(table, params=None, T1=None, omega1=None, theta1=0.0, far_ends=None) -> np.ndarray:
    """State x0 (13,) of quasi-static equilibrium at pinion angle ``theta1`` [rad].

    Rigid-body rotation at omega1 [rad/s] (any sign; theta2_dot = omega1 r_b1/r_b2),
    translations at rest; the mesh force F balances T1 [N m] on the pinion
    (:func:`quasi_static_load`; T1 < 0 on the coast flank, F < 0), the bearings carry
    F (1 - mu' fric_n) along the tooth normal components, and the mesh approach is
    delta = e + (F + c_m e_dot)/k_e (drive) or e + (F + c_m e_dot)/k_c - j_bn (coast) so
    that F is reproduced; the drive flank's no-load error e_0 adds to delta, the coast
    flank's e_0,c subtracts (the law's F = k_e (d - e_0), k_c (d + j_bn + e_0,c);
    :mod:`gearmodel.dynamics.mesh_law`). theta2 follows from delta. The integrator state xi is 0.
    Defaults: T1, omega1 from params.

    Shafts (``params.has_shafts``): the pinion's torque is the total
    T1 + k_shaft_in (phi_in - theta1) + d_shaft_in (w_in - omega1) of the input shaft twisted
    by its far end ``far_ends`` = (phi_in, w_in, phi_out, w_out) at the start (None: zeros;
    :func:`shaft_input_torque`); the gear side is as without shafts (a consistent start has
    the output shaft carry the rest of the quasi-static load torque T2_qs, phi_out = theta2 -
    (T2_qs - T2) / k_shaft_out with T2 the gear's own torque input, and w_out = the gear's
    speed: the host's choice).
    """
    pm = as_prepared(table, params)
    p = pm.params
    T1 = p.T1 if T1 is None else float(T1)
    omega1 = p.omega1 if omega1 is None else float(omega1)
    if not math.isfinite(T1) or abs(T1) >= 1e7:
        raise ValueError(f"T1={T1!r} N m is outside the allowed range (-1e+07, 1e+07) N m")
    if not math.isfinite(omega1) or abs(omega1) >= 1e5:
        raise ValueError(f"omega1={omega1!r} rad/s is outside the allowed range (-100000, 100000) rad/s")
    if p.has_shafts:   # the input shaft's twist adds to T1 (the same range, naming the total)
        T1 = shaft_input_torque(pm, T1, omega1, theta1, far_ends)
        if not math.isfinite(T1) or abs(T1) >= 1e7:
            raise ValueError(f"T1 + k_shaft_in (phi_in - theta1) + d_shaft_in (w_in - omega1)={T1!r} N m (the "
                             "total pinion torque with the input shaft) is outside the allowed range "
                             "(-1e+07, 1e+07) N m")
    sigma = math.tanh(omega1 / p.friction_speed_scale)  # no friction at standstill
    ph, k, fn, _, _, e0 = _flank_rows(pm, theta1, T1)
    f = quasi_static_load(pm, theta1, T1, sigma)["F"]
    e, de = (float(v) for v in pm.error(float(pm.phase_of(theta1))))
    e_dot = de * omega1 / pm.pitch
    if T1 < 0.0:  # coast: the law's d + j_bn + e_0,c, or without contact loss the drive law's d - e_0
        e0 = -e0 if p.contact_loss else float(pm.interp(pm.e0_row, pm.phase_of(theta1)))
    delta = e + (f + p.c_mesh * e_dot) / k + e0 - (pm.j_bn if T1 < 0 and p.contact_loss else 0.0)
    kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
    fb = f * (1.0 - sigma * p.mu * fn)  # net force on the pinion along -n (mesh minus friction projection)
    y1, z1 = -fb * pm.cb / p.k_bearing, -fb * pm.sb / kz
    y2, z2 = -y1, -z1
    # delta = cb (y1 - y2) + sb (z1 - z2) + cb (rb1 th1 - rb2 th2)
    th2 = (pm.cb * (y1 - y2) + pm.sb * (z1 - z2) + pm.cb * pm.rb1 * theta1 - delta) / (pm.cb * pm.rb2)
    x = np.zeros(N_STATE)
    x[0:6] = (y1, z1, theta1, y2, z2, th2)
    x[8] = omega1
    x[11] = omega1 * pm.rb1 / pm.rb2
    return x
