"""Tooth-pair deformation along the line of action, without and with friction.

The deformation of a tooth pair (one transverse slice: pinion + gear cantilever,
fillet foundations and Hertzian contact) at the pinion profile position xi, under a
load q per unit contact length, is

    delta_0(xi)  = q c(xi)                            (no friction)
    delta_mu(xi) = q (c(xi) + s(xi) mu' c_x(xi))      (friction, same normal load)

with c the frictionless compliance, c_x the friction cross-compliance
(:mod:`gearmodel.compliance`), s = sgn(xi - xi_C) and mu' = mu / cos(beta_b). This is
the paper's delta = N / k_m + F_f / k_f: the second term is the frictional bending
effect, and it jumps by 2 q mu' c_x(xi_C) at the pitch point where the sliding
reverses.

At a fixed input torque the friction torque also changes the normal load needed,
q_mu = q r_b1 / (r_b1 + s mu' rho1) (the torque balance of
:mod:`gearmodel.load_sharing`); ``delta_mu_torque`` includes that change too. In the
approach (s = -1) this raises the load while the bending effect lowers the
deflection, in the recess the reverse, so at fixed torque the two partly cancel.

Load basis: the mean load per unit contact length at the nominal torque,
q_ref = F_n / L_mean, F_n = T1 / (r_b1 cos beta_b), L_mean = eps_alpha b / cos beta_b
(the exact mean total contact-line length). Relative values do not depend on it
except through the weak Hertz nonlinearity.

References
----------
.. [1] The reference paper (shared/paper): deformation jump at the pitch point,
   delta_total = N_j / k_m + f_friction,j / k_f.
.. [2] Model notes section 1 item 5 and section 4 (load basis of the paper's figures).
"""
from __future__ import annotations

import math

import numpy as np

from .compliance import hertz_compliance
from .fmu_contract import PAPER_TORQUE, check_range
from .geometry import GearPair
from .load_sharing import MeshOptions, material_of, path_compliance


def reference_load(gear: GearPair, torque: float) -> float:
    """q_ref = F_n / L_mean [N/m] (load basis of the deformation curves); ``torque`` in
    (0, gear.max_torque] N m (the model's validity limit, GearPair.max_torque)."""
    torque = gear.check_torque(torque)
    f_n = torque / (gear.base_radius1 * math.cos(gear.base_helix_angle))
    l_mean = gear.transverse_contact_ratio * gear.face_width / math.cos(gear.base_helix_angle)
    return f_n / l_mean


def deformation_along_path(gear: GearPair = GearPair(), mu: float = 0.1, torque: float = PAPER_TORQUE,
                           options: MeshOptions = MeshOptions(), n_points: int = 401,
                           load: float | None = None) -> dict:
    """Deformation of a tooth pair along the path of contact, with and without friction.

    Parameters
    ----------
    mu : friction coefficient [-]
    torque : pinion torque [N m] (sets the load basis ``load`` if not given)
    load : load per unit contact length [N/m]; default :func:`reference_load`
    n_points : points along the path; the pitch point is included from both sides.

    Returns a dict with ``xi``, ``rho1`` [m], ``delta_0``, ``delta_mu``,
    ``delta_mu_torque`` [m] (arrays; the pitch point appears twice, approach side
    first), and scalars ``load`` [N/m], ``xi_pitch``, ``jump`` [m] (bending effect at
    the pitch point), ``jump_percent`` (of delta_0 there), ``jump_torque`` [m] and
    ``max_dev_away`` [m] (largest |delta_mu - delta_0| farther than 0.1 from xi_C).
    """
    check_range("mu", mu, 0.0, 0.5, lo_open=False, hi_open=False)
    q = reference_load(gear, torque) if load is None else float(load)
    q_max = reference_load(gear, gear.max_torque)
    if not (math.isfinite(q) and 0 < q <= q_max):
        raise ValueError(f"load={q:g} N/m is outside the allowed range (0, {q_max:.4g}] N/m (the load basis "
                         "of GearPair.max_torque, the validity limit of the mesh model)")
    rho = np.linspace(gear.rho_start, gear.rho_end, n_points)
    rho = np.sort(np.concatenate([rho[np.abs(rho - gear.rho_pitch) > 1e-12], [gear.rho_pitch] * 2]))
    comp = path_compliance(gear, options, rho)
    cb = math.cos(gear.base_helix_angle)
    mat = material_of(gear, options)
    line = gear.face_width / cb
    sgn = np.sign(rho - gear.rho_pitch)
    ip = np.flatnonzero(np.abs(rho - gear.rho_pitch) < 1e-12)
    sgn[ip[0]], sgn[ip[1]] = -1.0, 1.0
    mup = mu / cb

    def total(load_q, with_friction):
        c_h = hertz_compliance(np.full(rho.shape, 1.0) * load_q, line, mat, options.hertz) / cb
        c = comp.c_struct + c_h + (sgn * mup * comp.c_cross if with_friction else 0.0)
        return load_q * c

    d0 = total(q, False)
    dmu = total(q, True)
    q_torque = q * gear.base_radius1 / (gear.base_radius1 + sgn * mup * rho)
    dmu_t = total(q_torque, True)
    away = np.abs(gear.xi_from_rho(rho) - gear.xi_pitch) > 0.1
    return {
        "xi": gear.xi_from_rho(rho),
        "rho1": rho,
        "delta_0": d0,
        "delta_mu": dmu,
        "delta_mu_torque": dmu_t,
        "load": q,
        "mu": mu,
        "xi_pitch": gear.xi_pitch,
        "jump": float(dmu[ip[1]] - dmu[ip[0]]),
        "jump_percent": float((dmu[ip[1]] - dmu[ip[0]]) / d0[ip[0]] * 100.0),
        "jump_torque": float(dmu_t[ip[1]] - dmu_t[ip[0]]),
        "max_dev_away": float(np.max(np.abs(dmu - d0)[away])),
        "compliance": comp,
    }
