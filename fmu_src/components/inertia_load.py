"""InertiaLoad: driven machine, an inertia with a speed-dependent load torque (FMI 2.0 CS slave).

Inertia-like block (torque in; angle and speed out)::

    J w' = tau - tau_load(w),    phi' = w,
    tau_load(w) = k_v w + k_q w |w|

The quadratic term is the torque of a centrifugal pump or fan (affinity laws: torque
proportional to the square of the speed; e.g. J. F. Guelich, Centrifugal Pumps, 3rd ed.,
Springer 2014, sec. 3.4); the linear term is viscous drag. Both oppose the rotation.
``tau`` is the torque of the coupling shaft on the load (positive drives it).

Integration within a communication step: classical RK4 in ``ceil(h / max_internal_step)`` equal
sub-steps, the input held or (``input_extrapolation`` 1) extrapolated linearly from its last two
values (``fmi_common.RotorComponent``).
"""
from __future__ import annotations

from .fmi_common import Component, RotorComponent, contract_tables
from gearmodel.fmu_contract import INERTIA_LOAD


class InertiaLoad(RotorComponent, Component):
    """Driven inertia with viscous and quadratic (pump/fan) load torque, shaft torque input."""

    CONTRACT = INERTIA_LOAD
    INPUTS, PARAMETERS, OUTPUTS, FEEDTHROUGH = contract_tables(INERTIA_LOAD)

    @staticmethod
    def load_torque(w, p):
        return p["k_v"] * w + p["k_q"] * w * abs(w)

    def advance(self, t, h, p):
        J = p["J"]
        self.integrate(lambda w, tau: (tau - self.load_torque(w, p)) / J, h, p)

    def outputs(self, p):
        t_l = self.load_torque(self._w, p)
        return {"phi": self._phi, "w": self._w, "tau_load": t_l, "P_load": t_l * self._w}
