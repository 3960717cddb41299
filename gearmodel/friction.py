"""Sliding at the tooth contact, direction of the friction force, friction coefficient.

Sliding: with rho1, rho2 the distances of the contact point from the base-circle
tangency points T1, T2 along the line of action (the radii of curvature of the two
profiles), the surface velocities along the profile are omega1 rho1 and omega2 rho2,
both directed toward the pinion root (the contact point climbs the pinion flank from
root to tip). Define

    v_s = omega1 rho1 - omega2 rho2 ,

zero at the pitch point C (rho1 = rho_C); the pinion surface slides relative to the
gear surface with speed |v_s|, toward the pinion root where v_s > 0 (recess). Friction
on the pinion opposes that sliding: in the approach (rho1 < rho_C) it points toward the
pinion root, in the recess toward its tip; on the gear it is equal and opposite, so in
the recess it points toward the gear tip as well. The sign s = sgn(rho1 - rho_C) therefore gives the direction on both teeth
(s = +1: toward the tips). Friction power mu N |v_s| >= 0 always.

Coefficient models
------------------
* ``constant``: a fixed mu (Coulomb). The paper gives no value; the paper-case default
  is mu = 0.05, the ISO/TR 14179-2 mean coefficient of the paper's operating point
  (1000 N m, 31.56 rad/s) for a mineral oil of 30 mPa s and Ra = 0.5 um (0.050), inside
  the 0.04-0.1 range of gear-friction dynamics studies (Vaishya & Singh 2001; He, Gunda
  & Singh 2007); results are reported for mu in {0.02, 0.05, 0.1, 0.15}.
* ``iso14179``: the mean coefficient of ISO/TR 14179-2 (Schlenk / Niemann-Winter),
  mu_mz = 0.048 (F_bt/b / (v_sumC rho_redC))^0.2 eta_oil^-0.05 Ra^0.25 X_L
  in its original units (N/mm, m/s, mm, mPa s, um), evaluated at the pitch point.

References
----------
.. [1] G. Niemann, H. Winter, Maschinenelemente Band II, Springer 1989 (sliding
   velocity, direction of friction on driver and driven gear).
.. [2] ISO/TR 14179-2:2001, Gears - Thermal capacity - Part 2: Thermal load-carrying
   capacity (mean coefficient of friction, eq. for mu_mz).
.. [3] M. Vaishya, R. Singh, "Sliding friction-induced non-linearity and parametric
   effects in gear dynamics", J. Sound Vib. 248 (2001) 671-694.
.. [4] S. He, R. Gunda, R. Singh, "Effect of sliding friction on the dynamics of spur
   gear pair with realistic time-varying stiffness", J. Sound Vib. 301 (2007) 927-949.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .fmu_contract import check_range
from .geometry import GearPair

PAPER_CASE_MU = 0.05


def sliding_velocity(gear: GearPair, rho1, omega1: float):
    """v_s = omega1 rho1 - omega2 rho2 [m/s], omega2 = omega1 z1/z2, rho2 = T1T2 - rho1 [1]."""
    rho1 = np.asarray(rho1, dtype=float)
    omega2 = omega1 * gear.z1 / gear.z2
    return omega1 * rho1 - omega2 * (gear.path_length - rho1)


def friction_direction(gear: GearPair, rho1):
    """s = sgn(rho1 - rho_C): +1 (recess) friction toward both tips, -1 (approach) toward
    both roots, 0 exactly at the pitch point [1]."""
    return np.sign(np.asarray(rho1, dtype=float) - gear.rho_pitch)


def friction_power(gear: GearPair, rho1, normal_force, mu, omega1: float):
    """Power dissipated by sliding friction, mu N |v_s| [W] (never negative)."""
    return np.asarray(mu) * np.asarray(normal_force) * np.abs(sliding_velocity(gear, rho1, omega1))


def iso14179_mean_coefficient(tangential_force: float, face_width: float, sum_velocity: float,
                              reduced_radius: float, viscosity: float, roughness: float,
                              lubricant_factor: float = 1.0) -> float:
    """ISO/TR 14179-2 mean coefficient of friction mu_mz [-] [2].

    Parameters (SI)
    ---------------
    tangential_force : F_bt, transverse tangential force at the base circle [N]
    face_width : b [m]
    sum_velocity : v_sumC, sum of the tangential velocities at the pitch point [m/s]
    reduced_radius : rho_redC, reduced radius of curvature at the pitch point [m]
    viscosity : eta_oil, dynamic viscosity at oil temperature [Pa s]
    roughness : Ra = (Ra1 + Ra2) / 2 [m]
    lubricant_factor : X_L (mineral oil 1.0) [-]
    """
    for name, v in (("tangential_force", tangential_force), ("face_width", face_width),
                    ("sum_velocity", sum_velocity), ("reduced_radius", reduced_radius),
                    ("viscosity", viscosity), ("roughness", roughness),
                    ("lubricant_factor", lubricant_factor)):
        if not (math.isfinite(v) and v > 0):
            raise ValueError(f"{name}={v!r} must be finite and > 0")
    load = (tangential_force / (face_width * 1e3)) / (sum_velocity * reduced_radius * 1e3)
    return 0.048 * load ** 0.2 * (viscosity * 1e3) ** -0.05 * (roughness * 1e6) ** 0.25 * lubricant_factor


@dataclass(frozen=True)
class FrictionModel:
    """Friction coefficient model.

    kind : 'constant' (``mu``) or 'iso14179' (mean coefficient of ISO/TR 14179-2 at the
        operating point; ``viscosity`` [Pa s], ``roughness`` Ra [m], ``lubricant_factor``).
    """

    kind: str = "constant"
    mu: float = PAPER_CASE_MU
    viscosity: float = 0.03
    roughness: float = 0.5e-6
    lubricant_factor: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in ("constant", "iso14179"):
            raise ValueError(f"friction kind={self.kind!r} is not one of 'constant', 'iso14179'")
        check_range("mu", self.mu, 0.0, 0.5, lo_open=False, hi_open=False)
        for name in ("viscosity", "roughness", "lubricant_factor"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name}={v!r} must be finite and > 0")

    def coefficient(self, gear: GearPair, torque: float, omega1: float) -> float:
        """The friction coefficient at pinion torque ``torque`` [N m] and speed ``omega1`` [rad/s]."""
        if self.kind == "constant":
            return self.mu
        if not (math.isfinite(torque) and torque > 0 and math.isfinite(omega1) and omega1 > 0):
            raise ValueError(f"iso14179 needs torque > 0 and omega1 > 0, got {torque!r}, {omega1!r}")
        f_bt = torque / gear.base_radius1
        v_t = omega1 * gear.pitch_radius1 * math.cos(gear.transverse_pressure_angle) / math.cos(
            gear.working_pressure_angle)
        v_sum = 2.0 * v_t * math.sin(gear.working_pressure_angle)
        r1 = gear.rho_pitch
        r2 = gear.path_length - gear.rho_pitch
        rho_red = r1 * r2 / (r1 + r2) / math.cos(gear.base_helix_angle)
        return iso14179_mean_coefficient(f_bt, gear.face_width, v_sum, rho_red, self.viscosity,
                                         self.roughness, self.lubricant_factor)
