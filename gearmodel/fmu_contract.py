"""The FMU contract: the variables of every FMU the project builds, once.

Each FMU (the gear pair and the drivetrain components) is declared here by its
variables — name, causality, variability, unit, description, start value and value
reference (the position in the list) — and the allowed range of each input and
parameter. Both backends read it: the pythonfmu slaves register their variables from
it, and the native (C) backend generates its variable table and its
``modelDescription.xml`` from it (:mod:`gearmodel.fmu_native`), so the two FMUs of one
model have the same variables, value references, units and descriptions.

Ranges are the physical ones of the library's parameter types (for the gear pair
:class:`gearmodel.dynamics.DynamicParameters`); a value outside makes
``fmi2ExitInitializationMode`` fail (parameters) or ``fmi2DoStep`` discard (inputs).
This module imports only the standard library: it is bundled into the pythonfmu FMUs.

References
----------
.. [1] Modelica Association, Functional Mock-up Interface for Model Exchange and
   Co-Simulation, version 2.0.4 (2022): sections 2.2.7 (ScalarVariable: causality,
   variability, initial), 2.2.8 (ModelStructure), 4.2.4 (co-simulation state machine).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

INPUT, PARAMETER, OUTPUT = "input", "parameter", "output"
INF = math.inf

# ============================================================================ the paper's constants
#: The reference paper's operating point and dynamic parameters, defined once (used by
#: :class:`gearmodel.dynamics.DynamicParameters`, the mesh table, the drivetrain and the
#: paper case; here because this module is stdlib-only and bundled into the FMUs).
#: Power P [W] and pinion torque T1 [N m]; the pinion speed is omega1 = P / T1 [rad/s].
PAPER_POWER = 31.56e3
PAPER_TORQUE = 1000.0
PAPER_SPEED = PAPER_POWER / PAPER_TORQUE
#: Mass of pinion and gear [kg], mesh damping [N s/m], bearing damping [N s/m] and
#: bearing stiffness [N/m].
PAPER_MASS = 42.2
PAPER_MESH_DAMPING = 250.0
PAPER_BEARING_DAMPING = 1.53e4
PAPER_BEARING_STIFFNESS = 5e8


# ============================================================================ the range check
def range_text(lo, hi, lo_open=True, hi_open=True, unit="") -> str:
    """``(lo, hi] unit``: the interval, ``(``/``)`` for an open or infinite bound."""
    lb = "(" if lo_open or math.isinf(lo) else "["
    rb = ")" if hi_open or math.isinf(hi) else "]"
    return f"{lb}{lo:g}, {hi:g}{rb} {unit}".rstrip()


def in_range(value, lo, hi, lo_open=True, hi_open=True) -> bool:
    """True if the float ``value`` is finite and within lo..hi (bounds excluded if open)."""
    v = float(value)
    return (math.isfinite(v) and (v > lo if lo_open else v >= lo)
            and (v < hi if hi_open else v <= hi))


def check_range(name, value, lo, hi, unit="", lo_open=True, hi_open=True, shown=None) -> None:
    """The one range check of the library: ValueError ``name=value unit is outside the
    allowed range [lo, hi] unit`` unless ``value`` is a finite real number within lo..hi.

    ``shown`` replaces ``value unit`` in the message (default ``repr(value)`` and the unit). A value
    that is not a real number (a bool, a string, None) gives ``name=value must be a real
    number``.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name}={value!r} must be a real number")
    try:
        ok = in_range(value, lo, hi, lo_open, hi_open)
    except OverflowError:  # an integer beyond the float range
        ok = False
    if not ok:
        text = f"{value!r} {unit}".rstrip() if shown is None else shown
        raise ValueError(f"{name}={text} is outside the allowed range "
                         f"{range_text(lo, hi, lo_open, hi_open, unit)}")


@dataclass(frozen=True)
class Variable:
    """One FMU variable (FMI 2.0 Real, or Integer with ``type="Integer"``: outputs only).

    ``start`` is the start value (inputs and parameters; None: set by the build, e.g.
    the gear pair's T2 from its mesh table); ``lo``/``hi`` the allowed range with
    ``lo_open``/``hi_open`` telling whether the bounds themselves are excluded;
    ``depends`` the inputs an output depends on directly (direct feedthrough).
    """

    name: str
    causality: str
    unit: str
    description: str
    start: float | None = None
    lo: float = -INF
    hi: float = INF
    lo_open: bool = True
    hi_open: bool = True
    depends: tuple = ()
    type: str = "Real"

    @property
    def variability(self) -> str:
        return "fixed" if self.causality == PARAMETER else "continuous"

    def range_text(self) -> str:
        return range_text(self.lo, self.hi, self.lo_open, self.hi_open, self.unit)

    def problem(self, value) -> str | None:
        """None if ``value`` is allowed, else a message naming the variable, value and range."""
        v = float(value)
        if not in_range(v, self.lo, self.hi, self.lo_open, self.hi_open):
            return f"{self.causality} {self.name}={v!r} is outside the allowed range {self.range_text()}"
        return None


@dataclass(frozen=True)
class Contract:
    """The variables of one FMU; the value reference of a variable is its index."""

    model_name: str
    description: str
    variables: tuple

    def by_causality(self, causality: str) -> tuple:
        return tuple(v for v in self.variables if v.causality == causality)

    @property
    def inputs(self) -> tuple:
        return self.by_causality(INPUT)

    @property
    def parameters(self) -> tuple:
        return self.by_causality(PARAMETER)

    @property
    def outputs(self) -> tuple:
        return self.by_causality(OUTPUT)

    def value_reference(self, name: str) -> int:
        for i, v in enumerate(self.variables):
            if v.name == name:
                return i
        raise ValueError(f"{self.model_name} has no variable {name!r}")

    def units(self) -> dict:
        return {v.name: v.unit for v in self.variables}


def _in(name, unit, desc, start=None, lo=-INF, hi=INF, **kw):
    return Variable(name, INPUT, unit, desc, start, lo, hi, **kw)


def _par(name, unit, desc, start=None, lo=-INF, hi=INF, **kw):
    return Variable(name, PARAMETER, unit, desc, start, lo, hi, **kw)


def _out(name, unit, desc, depends=(), type="Real"):
    return Variable(name, OUTPUT, unit, desc, depends=tuple(depends), type=type)


#: The gear pair. Starts of None come from the build (the gear set's table and blanks);
#: the torque inputs' ranges are the build's limits (``[limits] torque_factor``).
HELICAL_GEAR_PAIR = Contract("HelicalGearPair", "helical gear pair, 6-DOF bending-torsion-axial dynamics", (
    _in("T1", "N.m", "pinion drive torque (positive drives the pinion in its direction of rotation)"),
    _in("T2", "N.m", "gear load torque (positive opposes the gear's rotation)"),
    _par("mu", "1", "tooth friction coefficient (within the mesh table's range)", lo=0.0, lo_open=False),
    _par("c_mesh", "N.s/m", "mesh damping along the tooth normal", lo=0.0, hi=1e8, lo_open=False),
    # below 1e4 N/m a 40 kg gear would hang at 2 Hz: no bearing (and 1e-300 overflows the step)
    _par("k_bearing", "N/m", "bearing stiffness (y and z, both gears)", lo=1e4, hi=1e13, lo_open=False),
    _par("c_bearing", "N.s/m", "bearing damping (y and z, both gears)", lo=0.0, hi=1e9, lo_open=False),
    # lower bounds: a 10 mm steel gear (1e-3 kg, 1e-8 kg m2); below, the mesh mode's period
    # (and so the internal step) shrinks without physical meaning
    _par("m1", "kg", "pinion mass", lo=1e-3, hi=1e5, lo_open=False),
    _par("m2", "kg", "gear mass", lo=1e-3, hi=1e5, lo_open=False),
    _par("J1", "kg.m2", "pinion polar moment of inertia", lo=1e-8, hi=1e4, lo_open=False),
    _par("J2", "kg.m2", "gear polar moment of inertia", lo=1e-8, hi=1e4, lo_open=False),
    _par("omega1_start", "rad/s", "pinion speed at the start (static equilibrium under T1; negative: running "
         "backward)", lo=-1e5, hi=1e5),
    _par("max_internal_step", "s", "largest internal integration step within one communication step",
         lo=1e-8, hi=1.0, lo_open=False, hi_open=False),
    # ISO/TR 10064-2: j_wt on the operating pitch circle; the mesh law uses j_bn = j_wt cos(alpha_wt) cos(beta_b)
    _par("backlash", "m", "circumferential backlash j_wt on the operating pitch circle (0: none; default: the "
         "minimum of ISO/TR 10064-2)", lo=0.0, hi=0.1, lo_open=False, hi_open=False),
    _out("y1", "m", "pinion displacement along y (line-of-action direction)"),
    _out("z1", "m", "pinion axial displacement z"),
    _out("theta1", "rad", "pinion rotation angle"),
    _out("y2", "m", "gear displacement along y"),
    _out("z2", "m", "gear axial displacement z"),
    _out("theta2", "rad", "gear rotation angle"),
    _out("omega1", "rad/s", "pinion angular velocity"),
    _out("omega2", "rad/s", "gear angular velocity"),
    _out("F_mesh", "N", "dynamic mesh force along the tooth normal (> 0 on the drive flanks, < 0 on the coast "
         "flanks, 0 in the backlash)"),
    _out("dte", "m", "dynamic transmission error (mesh approach) along the tooth normal"),
    _out("k_mesh", "N/m", "friction-modulated mesh stiffness along the tooth normal at the current mesh phase"),
    _out("y1_dot", "m/s", "pinion velocity along y (bearing force in y: k_bearing y1 + c_bearing y1_dot)"),
    _out("z1_dot", "m/s", "pinion axial velocity"),
    _out("y2_dot", "m/s", "gear velocity along y"),
    _out("z2_dot", "m/s", "gear axial velocity"),
    _out("friction_power", "W", "power dissipated by tooth friction, mu F (sum s N l / F omega1 - "
         "sum s N (D - l) / F omega2)"),
    _out("contact_state", "1", "flanks in contact: 1 drive, 0 none (inside the backlash), -1 coast", type="Integer"),
    # the shafts carried by the pair (appended: the value references above must not move); all 0: no shafts
    _par("k_shaft_in", "N.m/rad", "input-shaft torsional stiffness between the far end (phi_in) and the pinion "
         "(0 with d_shaft_in 0: no shaft; T1 acts on the pinion either way)", 0.0, lo=0.0, hi=1e10, lo_open=False),
    _par("d_shaft_in", "N.m.s/rad", "input-shaft torsional damping", 0.0, lo=0.0, hi=1e8, lo_open=False),
    _par("k_shaft_out", "N.m/rad", "output-shaft torsional stiffness between the gear and the far end (phi_out) "
         "(0: no shaft)", 0.0, lo=0.0, hi=1e10, lo_open=False),
    _par("d_shaft_out", "N.m.s/rad", "output-shaft torsional damping", 0.0, lo=0.0, hi=1e8, lo_open=False),
    _in("phi_in", "rad", "angle of the input shaft's far end (e.g. the motor rotor), extrapolated at w_in from the "
        "time it was set", 0.0, lo=-1e12, hi=1e12),
    _in("w_in", "rad/s", "speed of the input shaft's far end", 0.0, lo=-1e6, hi=1e6),
    _in("phi_out", "rad", "angle of the output shaft's far end (e.g. the load), extrapolated at w_out from the time "
        "it was set", 0.0, lo=-1e12, hi=1e12),
    _in("w_out", "rad/s", "speed of the output shaft's far end", 0.0, lo=-1e6, hi=1e6),
    # both torques depend on all four far-end inputs: setting any of them restarts the one
    # extrapolation clock (the far ends' age) of all four
    _out("tau_in", "N.m", "input-shaft torque on the pinion, k_shaft_in (phi_in - theta1) + d_shaft_in (w_in - "
         "omega1), with the far end extrapolated to the output's time", ("phi_in", "w_in", "phi_out", "w_out")),
    _out("tau_out", "N.m", "output-shaft torque the gear delivers to the far end, k_shaft_out (theta2 - phi_out) + "
         "d_shaft_out (omega2 - w_out), with the far end extrapolated to the output's time",
         ("phi_in", "w_in", "phi_out", "w_out")),
))

#: Gear-pair outputs read from the library's state vector: name -> index in
#: gearmodel.dynamics.STATE_NAMES; the other outputs come from mesh_output_values().
GEAR_PAIR_STATE_OUTPUTS = {"y1": 0, "z1": 1, "theta1": 2, "y2": 3, "z2": 4, "theta2": 5, "omega1": 8,
                           "omega2": 11, "y1_dot": 6, "z1_dot": 7, "y2_dot": 9, "z2_dot": 10}
GEAR_PAIR_MESH_OUTPUTS = ("F_mesh", "dte", "k_mesh", "friction_power", "contact_state")
#: FMU parameters passed to gearmodel.dynamics.DynamicParameters under the same names.
GEAR_PAIR_DYNAMIC_PARAMETERS = ("mu", "c_mesh", "k_bearing", "c_bearing", "m1", "m2", "J1", "J2", "backlash",
                                "k_shaft_in", "d_shaft_in", "k_shaft_out", "d_shaft_out")
#: The far ends of the shafts (inputs), in the order of gearmodel.dynamics.advance's ``far_ends``.
GEAR_PAIR_FAR_ENDS = ("phi_in", "w_in", "phi_out", "w_out")
#: Outputs from gearmodel.dynamics.shaft_torques(), in its order.
GEAR_PAIR_SHAFT_OUTPUTS = ("tau_in", "tau_out")

INDUCTION_MOTOR = Contract("InductionMotor", "induction motor rotor on a Kloss torque-speed curve", (
    _in("tau", "N.m", "torque of the coupling shaft on the rotor (positive brakes the motor)", 0.0,
        -1e9, 1e9, lo_open=False, hi_open=False),
    _par("J", "kg.m2", "rotor moment of inertia", 0.5, 0.0, 1e4),
    _par("omega_sync", "rad/s", "mechanical synchronous speed (2 pi f_supply / pole pairs)", 32.0, 0.0, 1e4),
    _par("T_breakdown", "N.m", "breakdown (maximum) torque of the Kloss curve", 2500.0, 0.0, 1e7),
    _par("s_breakdown", "1", "breakdown slip of the Kloss curve", 0.1, 0.0, 1.0, hi_open=False),
    _par("phi_start", "rad", "rotor angle at the start", 0.0, -1e9, 1e9),
    _par("w_start", "rad/s", "rotor speed at the start", 31.33, -1e5, 1e5),
    _par("max_internal_step", "s", "largest internal RK4 step within one communication step", 2e-5,
         0.0, 1.0, hi_open=False),
    _out("phi", "rad", "rotor angle"),
    _out("w", "rad/s", "rotor speed"),
    _out("tau_em", "N.m", "electromagnetic torque (Kloss curve at the rotor speed)"),
    _out("P_em", "W", "mechanical power of the electromagnetic torque, tau_em * w"),
    # appended: the value references above must not move
    _par("input_extrapolation", "1", "0: the input torque held over a communication step; 1: extrapolated "
         "linearly from its last two values, tau_n + (tau_n - tau_n-1) (t - t_n) / h_n-1 (a second-order "
         "coupling; held on the first step after initialization)", 0.0, 0.0, 1.0, lo_open=False, hi_open=False),
))

TORSIONAL_SPRING_DAMPER = Contract("TorsionalSpringDamper", "shaft or coupling as a torsional spring-damper", (
    _in("phi_a", "rad", "angle of flange a (driving side)", 0.0, -1e12, 1e12),
    _in("w_a", "rad/s", "speed of flange a", 0.0, -1e6, 1e6),
    _in("phi_b", "rad", "angle of flange b (driven side)", 0.0, -1e12, 1e12),
    _in("w_b", "rad/s", "speed of flange b", 0.0, -1e6, 1e6),
    _par("k", "N.m/rad", "torsional stiffness", 2e4, 0.0, 1e10),
    _par("d", "N.m.s/rad", "torsional damping", 10.0, 0.0, 1e8, lo_open=False),
    _par("phi_rel0", "rad", "unstrained twist phi_a - phi_b", 0.0, -1e6, 1e6),
    _out("tau", "N.m", "torque transmitted from flange a to flange b", ("phi_a", "w_a", "phi_b", "w_b")),
    _out("P_loss", "W", "power dissipated by the damper, d (w_a - w_b)^2", ("w_a", "w_b")),
))

INERTIA_LOAD = Contract("InertiaLoad", "driven inertia with viscous and quadratic (pump/fan) load torque", (
    _in("tau", "N.m", "torque of the coupling shaft on the load (positive drives it)", 0.0,
        -1e9, 1e9, lo_open=False, hi_open=False),
    _par("J", "kg.m2", "moment of inertia of the driven machine", 5.0, 0.0, 1e5),
    _par("k_v", "N.m.s/rad", "viscous load coefficient", 0.0, 0.0, 1e7, lo_open=False),
    _par("k_q", "N.m.s2/rad2", "quadratic (pump/fan) load coefficient", 36.0, 0.0, 1e7, lo_open=False),
    _par("phi_start", "rad", "angle at the start", 0.0, -1e9, 1e9),
    _par("w_start", "rad/s", "speed at the start", 9.5, -1e5, 1e5),
    _par("max_internal_step", "s", "largest internal RK4 step within one communication step", 2e-5,
         0.0, 1.0, hi_open=False),
    _out("phi", "rad", "angle"),
    _out("w", "rad/s", "speed"),
    _out("tau_load", "N.m", "load torque of the driven machine, k_v w + k_q w |w|"),
    _out("P_load", "W", "power absorbed by the driven machine, tau_load * w"),
    # appended: the value references above must not move
    _par("input_extrapolation", "1", "0: the input torque held over a communication step; 1: extrapolated "
         "linearly from its last two values, tau_n + (tau_n - tau_n-1) (t - t_n) / h_n-1 (a second-order "
         "coupling; held on the first step after initialization)", 0.0, 0.0, 1.0, lo_open=False, hi_open=False),
))

#: Every FMU the project builds, by model name.
CONTRACTS = {c.model_name: c for c in (HELICAL_GEAR_PAIR, INDUCTION_MOTOR, TORSIONAL_SPRING_DAMPER, INERTIA_LOAD)}

# The 3-D gear pair's contract has its own module (it needs the definitions above) and enters
# CONTRACTS there; a module import (not a name import) so that either module may be imported first.
from . import fmu_contract_3d  # noqa: E402,F401
