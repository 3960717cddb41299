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

from .parameters import N_STATE
from .propagator import PreparedModel, as_prepared


def quasi_static_load(pm: PreparedModel, theta1: float, T1: float, direction: float = 1.0) -> dict:
    """Quasi-static mesh force and load torque at pinion angle theta1 for input torque T1.

    Torque balance of the pinion, T1 = F (r_b1 cb + mu' fric_l1) (table convention),
    and of the gear, T2 = F (r_b2 cb + mu' fric_l2); F [N], T2 [N m]; mu' = direction mu,
    direction = tanh(theta1_dot / friction_speed_scale) (1: forward running).
    """
    ph = float(pm.phase_of(theta1))
    mu = pm.params.mu * direction
    fl1, fl2 = float(pm.interp(pm.fl1_row, ph)), float(pm.interp(pm.fl2_row, ph))
    f = T1 / (pm.rb1 * pm.cb + mu * fl1)
    return {"F": f, "T2": f * (pm.rb2 * pm.cb + mu * fl2), "phase": ph}


def mean_load_torque(pm: PreparedModel, T1: float) -> float:
    """Phase-averaged quasi-static load torque T2 [N m] for input torque T1 (the
    feed-forward of the speed-regulated load; T2/T1 < r_b2/r_b1 by the friction loss)."""
    ph = pm.phase
    mu = pm.params.mu
    f = T1 / (pm.rb1 * pm.cb + mu * pm.interp(pm.fl1_row, ph))
    return float(np.mean(f * (pm.rb2 * pm.cb + mu * pm.interp(pm.fl2_row, ph))))


def static_equilibrium(table, params=None, T1=None, omega1=None, theta1=0.0) -> np.ndarray:
    """State x0 (13,) of quasi-static equilibrium at pinion angle ``theta1`` [rad].

    Rigid-body rotation at omega1 [rad/s] (theta2_dot = omega1 r_b1/r_b2), translations at
    rest; the mesh force F balances T1 [N m] on the pinion (:func:`quasi_static_load`),
    the bearings carry F (1 - mu fric_n) along the tooth normal components, and the mesh
    approach is delta = e + (F + c_m e_dot)/k_e so that F is reproduced. theta2 follows
    from delta. The integrator state xi is 0. Defaults: T1, omega1 from params.
    """
    pm = as_prepared(table, params)
    p = pm.params
    T1 = p.T1 if T1 is None else float(T1)
    omega1 = p.omega1 if omega1 is None else float(omega1)
    if not math.isfinite(T1) or T1 < 0:
        raise ValueError(f"T1={T1!r} N m must be finite and >= 0: a negative pinion torque loads the "
                         "coast flanks, which the model does not contain")
    if not math.isfinite(omega1) or omega1 < 0:
        raise ValueError(f"omega1={omega1!r} rad/s must be finite and >= 0")
    sigma = math.tanh(omega1 / p.friction_speed_scale)  # no friction at standstill
    ql = quasi_static_load(pm, theta1, T1, sigma)
    f, ph = ql["F"], ql["phase"]
    k = float(pm.interp(pm.k_row, ph))
    fn = float(pm.interp(pm.fn_row, ph))
    e, de = (float(v) for v in pm.error(ph))
    e_dot = de * omega1 / pm.pitch
    delta = e + (f + p.c_mesh * e_dot) / k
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
