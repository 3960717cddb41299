"""InductionMotor: rotor of an induction motor on a Kloss torque-speed curve (FMI 2.0 CS slave).

Inertia-like block (torque in; angle and speed out)::

    J w' = tau_em(w) - tau,    phi' = w

    tau_em(w) = 2 T_b s s_b / (s^2 + s_b^2),   s = (omega_sync - w) / omega_sync

``tau_em`` is Kloss's formula (the steady-state torque of an induction machine with the
stator resistance neglected: maximum T_b at the breakdown slip s_b; written without the
singularity of the usual 2 T_b / (s/s_b + s_b/s) at s = 0; generating for s < 0).
Source: M. Kloss (1911); e.g. I. Boldea, S. A. Nasar, The Induction Machine Handbook,
CRC Press 2002, ch. 11 (steady state, torque-slip curve). ``omega_sync`` is the
mechanical synchronous speed, 2 pi f_supply / pole pairs (a converter-fed motor: set by
the supply frequency). Electrical transients are not modelled.

Integration within a communication step: classical RK4 in ``ceil(h / max_internal_step)`` equal
sub-steps, the input held or (``input_extrapolation`` 1) extrapolated linearly from its last two
values (``fmi_common.RotorComponent``). ``tau`` is the torque of the coupling
shaft on the rotor (positive brakes the motor).
"""
from __future__ import annotations

from .fmi_common import Component, RotorComponent, contract_tables
from gearmodel.fmu_contract import INDUCTION_MOTOR


class InductionMotor(RotorComponent, Component):
    """Induction motor rotor: Kloss torque-speed curve, rotor inertia, shaft torque input."""

    CONTRACT = INDUCTION_MOTOR
    INPUTS, PARAMETERS, OUTPUTS, FEEDTHROUGH = contract_tables(INDUCTION_MOTOR)

    @staticmethod
    def torque(w, p):
        s = (p["omega_sync"] - w) / p["omega_sync"]
        sb = p["s_breakdown"]
        return 2.0 * p["T_breakdown"] * s * sb / (s * s + sb * sb)

    def advance(self, t, h, p):
        J = p["J"]
        self.integrate(lambda w, tau: (self.torque(w, p) - tau) / J, h, p)

    def outputs(self, p):
        t_em = self.torque(self._w, p)
        return {"phi": self._phi, "w": self._w, "tau_em": t_em, "P_em": t_em * self._w}
