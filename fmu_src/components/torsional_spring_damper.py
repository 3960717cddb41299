"""TorsionalSpringDamper: a shaft or coupling as a torsional spring-damper (FMI 2.0 CS slave).

Spring-damper block (angles and speeds in; torque out), the constitutive law of
``Modelica.Mechanics.Rotational.Components.SpringDamper`` (Modelica Standard Library 4.0)::

    tau = k (phi_a - phi_b - phi_rel0) + d (w_a - w_b)

``tau`` is the torque the shaft transmits from flange a to flange b: it drives the body
at b with +tau and brakes the body at a with -tau. ``P_loss = d (w_a - w_b)^2`` is the
power dissipated by the damper. The outputs follow the inputs directly (direct
feedthrough, declared in ModelStructure); the block has no state.

Typical values: a solid steel shaft of diameter D and length L has k = G pi D^4 / (32 L)
(G = 80 GPa); an elastic coupling adds its own torsional stiffness in series.
"""
from __future__ import annotations

from .fmi_common import Component, contract_tables
from gearmodel.fmu_contract import TORSIONAL_SPRING_DAMPER


class TorsionalSpringDamper(Component):
    """Torsional spring-damper between flanges a and b (torque from a to b)."""

    CONTRACT = TORSIONAL_SPRING_DAMPER
    INPUTS, PARAMETERS, OUTPUTS, FEEDTHROUGH = contract_tables(TORSIONAL_SPRING_DAMPER)

    def outputs(self, p):
        dw = self.w_a - self.w_b
        return {"tau": p["k"] * (self.phi_a - self.phi_b - p["phi_rel0"]) + p["d"] * dw,
                "P_loss": p["d"] * dw * dw}
