"""InertiaLoad: driven machine, an inertia with a speed-dependent load torque (FMI 2.0 CS slave).

Inertia-like block (torque in; angle and speed out)::

    J w' = tau - tau_load(w),    phi' = w,
    tau_load(w) = k_v w + k_q w |w|

The quadratic term is the torque of a centrifugal pump or fan (affinity laws: torque
proportional to the square of the speed; e.g. J. F. Guelich, Centrifugal Pumps, 3rd ed.,
Springer 2014, sec. 3.4); the linear term is viscous drag. Both oppose the rotation.
``tau`` is the torque of the coupling shaft on the load (positive drives it).

Integration within a communication step: classical RK4 with the input held, in
``ceil(h / max_internal_step)`` equal sub-steps.
"""
from __future__ import annotations

import math

from .fmi_common import Component, contract_tables, rk4
from gearmodel.fmu_contract import INERTIA_LOAD


class InertiaLoad(Component):
    """Driven inertia with viscous and quadratic (pump/fan) load torque, shaft torque input."""

    CONTRACT = INERTIA_LOAD
    INPUTS, PARAMETERS, OUTPUTS, FEEDTHROUGH = contract_tables(INERTIA_LOAD)
    STATE = ("phi", "w")

    @staticmethod
    def load_torque(w, p):
        return p["k_v"] * w + p["k_q"] * w * abs(w)

    def initialize(self, p):
        self._phi, self._w = p["phi_start"], p["w_start"]

    def advance(self, t, h, p):
        tau, J = self.tau, p["J"]
        n = max(1, math.ceil(h / p["max_internal_step"] - 1e-9))
        self._phi, self._w = rk4(lambda x: (x[1], (tau - self.load_torque(x[1], p)) / J),
                                 (self._phi, self._w), h / n, n)

    def outputs(self, p):
        t_l = self.load_torque(self._w, p)
        return {"phi": self._phi, "w": self._w, "tau_load": t_l, "P_load": t_l * self._w}
