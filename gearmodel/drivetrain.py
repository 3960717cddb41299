"""The drivetrain: motor -> input shaft -> gear FMU -> output shaft -> load, as FMUs.

:class:`DrivetrainParameters`, :func:`drivetrain_assembly`, :func:`two_stage_assembly`,
:func:`steady_state`: the drivetrain, started at its predicted operating point, and the
steady-state checks (speed ratio, power balance with the mesh friction loss);
:func:`gear_info` reads a built gear FMU (its start values and the library's prepared model
for its own table). It is built on two modules, whose names are re-exported here:

1. **Component FMUs** (:mod:`gearmodel.components`): :func:`build_component_fmus` builds the
   ``InductionMotor``, ``TorsionalSpringDamper`` and ``InertiaLoad`` FMUs.
2. **Assemblies and the master** (:mod:`gearmodel.cosim`: :class:`Assembly`,
   :func:`simulate`): instances of FMUs with start values and output-to-input
   connections, run by a fixed-step master on fmpy's ``FMU2Slave`` API (coupling orders,
   their stability conditions and the initial inputs: its module docstring), or by libcosim
   (:func:`gearmodel.ssp.simulate_libcosim`).

Causality (Modelica Standard Library FMU adaptors, ``GeneralTorqueToAngleAdaptor`` /
``GeneralAngleToTorqueAdaptor``): inertia-like blocks (motor, gear pair, load) take
torques and give angles and speeds; spring-dampers (shafts) take angles and speeds and
give torques::

    motor.phi,w ──> shaft_in.phi_a,w_a      shaft_in.tau ──> motor.tau, gear.T1
    gear.theta1,omega1 ──> shaft_in.phi_b,w_b
    gear.theta2,omega2 ──> shaft_out.phi_a,w_a   shaft_out.tau ──> gear.T2, load.tau
    load.phi,w ──> shaft_out.phi_b,w_b

or, with the shafts carried by the gear FMU (``DrivetrainParameters(shafts="in-gear")``), the
gear pair is angle-and-speed in, torque out at its shafts' far ends::

    motor.phi,w ──> gear.phi_in,w_in     gear.tau_in ──> motor.tau
    load.phi,w ──> gear.phi_out,w_out    gear.tau_out ──> load.tau
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from gearmodel import fmu_build
# re-exported, so that ``gearmodel.drivetrain.X`` keeps working for the names that moved
from gearmodel.components import (COMMON_SOURCE, COMPONENT_DIR, COMPONENTS,  # noqa: F401
                                  build_component_fmu, build_component_fmus)
from gearmodel.cosim import (COUPLINGS, INITIAL_INPUTS, Assembly, Instance, initial_outputs,  # noqa: F401
                             simulate)
from gearmodel.ssp import simulate_libcosim  # noqa: F401
from gearmodel.fmu_contract import PAPER_SPEED, PAPER_TORQUE, check_range


# ============================================================================ the gear FMU, via the library
@dataclass(frozen=True)
class GearInfo:
    """What the master needs to know about a built gear FMU: its start values, the
    library's prepared model for given parameters (the FMU's own table, hash-checked),
    and the ratio r_b2/r_b1."""

    fmu: str
    start: dict
    model: object
    ratio: float


def gear_info(fmu, parameters=None) -> GearInfo:
    """Read a HelicalGearPair FMU: start values of its parameters and inputs, its mesh
    table (``resources/``, either backend's format, checked against the build's hash) and the
    library's :func:`gearmodel.dynamics.prepare` for the FMU's parameters updated by
    ``parameters`` - the same call the slave makes at initialization."""
    import zipfile

    from fmpy import read_model_description

    from gearmodel import dynamics
    from gearmodel.native_table import fmu_table, resource_reader

    md = read_model_description(str(fmu))
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    unknown = sorted(set(parameters or {}) - set(start))
    if unknown:
        raise ValueError(f"gear parameter(s) {unknown} are not parameters or inputs of {Path(fmu).name}")
    start.update({k: float(v) for k, v in (parameters or {}).items()})
    with zipfile.ZipFile(fmu) as zf:
        info = json.loads(zf.read(f"resources/{fmu_build.BUILD_INFO_FILE}"))
        table = fmu_table(info, resource_reader(zf), Path(fmu).name)
    kwargs = {k: start[k] for k in fmu_build.DYNAMIC_PARAMETERS}
    if start["omega1_start"] > 0:
        kwargs["omega1"] = start["omega1_start"]
    model = dynamics.prepare(table, dynamics.DynamicParameters(**kwargs))
    return GearInfo(str(fmu), start, model, model.rb2 / model.rb1)


# ============================================================================ drivetrain parameters
#: Largest communication step times the highest natural frequency of a coupled gear FMU
#: in the "jacobi" coupling (the shaft torques one step stale). Predicted by the linearised
#: drivetrain (docs/drivetrain.md, "Stability of the coupling"; benchmarks/study_coupling.py):
#: 0.19 for the default drivetrain (paper gear set, f_max = 2576 Hz); measured: stable at
#: step = 7e-5 s (0.18), unstable (growing mesh-mode vibration, contact loss) at 8.5e-5 s
#: (0.22); 0.13 keeps a factor 1.4 on the step. The default step 5e-5 s gives 0.129. The
#: "jacobi-feedthrough" coupling has no such limit below its shaft-mode limit (same study).
MAX_STEP_FREQUENCY = 0.13
#: Shaft damping d per k h each shaft needs, by coupling order (:data:`gearmodel.cosim.COUPLINGS`):
#: about twice the first-order stability bound of the shaft mode (docs/drivetrain.md: d > 1.5 k h
#: with the torque one step stale, d > k h / 2 with the feedthrough resolved; Gauss-Seidel,
#: not analysed, keeps Jacobi's rule).
DAMPING_PER_KH = {"jacobi": 2.0, "gauss-seidel": 2.0, "jacobi-feedthrough": 1.0}
#: The rotors' internal RK4 step h (motor, load): at most a quarter of the communication step,
#: and lambda_max h <= ROTOR_LAMBDA_H for the rotor's fastest rate lambda_max = max |dtau/dw| / J
#: (:func:`rotor_internal_step`): the RK4 amplification then differs from exp(-lambda h) by
#: (lambda h)^5 / 120 <= 1e-9 per step. The default motor's Kloss slope, 2 T_b / (s_b w_sync J)
#: = 3.1e3 1/s, gives 1.29e-5 s; the default pump load's, 2 k_q w / J at twice the synchronous
#: speed seen by the load, 2.8e2 1/s, gives 1.4e-4 s.
ROTOR_LAMBDA_H = 0.04


def rotor_internal_step(p: "DrivetrainParameters", op: dict, rotor: str) -> float:
    """``max_internal_step`` [s] of the ``rotor`` ("motor" or "load") of the drivetrain ``p``
    at its operating point ``op`` (:meth:`DrivetrainParameters.operating_point`): min(step / 4,
    ROTOR_LAMBDA_H / lambda_max). lambda_max: the motor's Kloss torque
    2 T_b s s_b / (s^2 + s_b^2), s = (w_sync - w) / w_sync, is steepest at s = 0, slope
    2 T_b / (s_b w_sync); the load's k_v w + k_q w |w| has the slope k_v + 2 k_q |w|, bounded
    at |w| = 2 w_sync / ratio (twice the speed the motor can drive it to)."""
    if rotor == "motor":
        rate = 2.0 * p.motor.T_breakdown / (p.motor.s_breakdown * op["omega_sync"] * p.motor.J)
    elif rotor == "load":
        w_bound = 2.0 * op["omega_sync"] * op["omega_load"] / op["omega1"]
        rate = (op["k_v"] + 2.0 * op["k_q"] * w_bound) / p.load.J
    else:
        raise ValueError(f"rotor={rotor!r} must be 'motor' or 'load'")
    return min(p.step / 4.0, ROTOR_LAMBDA_H / rate)


#: Where the drivetrain's shafts are (:class:`DrivetrainParameters` ``shafts``): ``"fmus"``, a
#: TorsionalSpringDamper FMU each, between the rotor FMUs; ``"in-gear"``, carried by the gear FMU
#: (its parameters k_shaft_in ... d_shaft_out, far ends phi_in, w_in, phi_out, w_out as inputs),
#: which integrates them exactly with the mesh: the motor and the load couple to it directly.
SHAFT_MODELS = ("fmus", "in-gear")
#: Longest communication step [s] of a drivetrain whose gear FMU carries its shafts: what is left
#: to the explicit coupling is the motor's and the load's rotor on the shaft torque, which they
#: extrapolate over the step (docs/drivetrain.md, "The gear pair carries its shafts": limit
#: predicted 5.68e-3 s and measured 5.68-5.75e-3 s for the default shafts, 3.24e-3 /
#: 3.24-3.28e-3 s with the input shaft's damping at 1 N m s/rad); 2e-3 s keeps a factor of 1.6
#: to the lower. Accuracy, not stability, chooses the step below it (docs/drivetrain.md).
MAX_STEP_SHAFTS_IN_GEAR = 2e-3


def _check_shaft(name: str, shaft, step: float, coupling: str) -> None:
    need = DAMPING_PER_KH[coupling] * shaft.k * step
    if shaft.d < need:
        raise ValueError(f"{name}.d={shaft.d!r} N m s/rad is below {DAMPING_PER_KH[coupling]:g} k h = {need:.6g} "
                         f"N m s/rad: the {coupling!r} coupling at step={step!r} s would be unstable "
                         "(reduce step or k, or raise d)")


def _check_step(gear: GearInfo, step: float, what: str, coupling: str = "jacobi") -> None:
    f = gear.model.f_max
    if coupling != "jacobi-feedthrough" and step * f > MAX_STEP_FREQUENCY:
        raise ValueError(f"step={step!r} s is too long for {what} (highest natural frequency {f:.6g} Hz): "
                         f"step * f_max = {step * f:.3g} must be <= {MAX_STEP_FREQUENCY} "
                         f"(use step <= {MAX_STEP_FREQUENCY / f:.3g} s)")

def _positive(obj, name, lo=0.0, hi=math.inf, unit="", lo_open=True):
    check_range(name, getattr(obj, name), lo, hi, unit, lo_open)


@dataclass(frozen=True)
class MotorParameters:
    """Induction motor (``InductionMotor`` FMU): rotor inertia J [kg m^2], breakdown torque
    T_breakdown [N m] and breakdown slip s_breakdown [-] of the Kloss curve. The synchronous
    speed follows from the operating point (:meth:`DrivetrainParameters.operating_point`)."""

    J: float = 0.5
    T_breakdown: float = 2500.0
    s_breakdown: float = 0.1

    def __post_init__(self):
        _positive(self, "J", hi=1e4, unit="kg m^2")
        _positive(self, "T_breakdown", hi=1e7, unit="N m")
        _positive(self, "s_breakdown", hi=1.0)

    def slip(self, torque: float) -> float:
        """Slip of the stable branch (s < s_b) of the Kloss curve at ``torque`` [N m]:
        2 T_b s s_b / (s^2 + s_b^2) = T  <=>  s = s_b (a - sqrt(a^2 - 4)) / 2, a = 2 T_b / T."""
        a = 2.0 * self.T_breakdown / torque
        if a <= 2.0:
            raise ValueError(f"torque={torque!r} N m exceeds the breakdown torque T_breakdown={self.T_breakdown!r} N m")
        return self.s_breakdown * (a - math.sqrt(a * a - 4.0)) / 2.0

    @property
    def starting_torque(self) -> float:
        """Kloss torque at standstill (s = 1): 2 T_b s_b / (1 + s_b^2) [N m]."""
        return 2.0 * self.T_breakdown * self.s_breakdown / (1.0 + self.s_breakdown ** 2)


@dataclass(frozen=True)
class ShaftParameters:
    """Torsional spring-damper (``TorsionalSpringDamper`` FMU): k [N m/rad], d [N m s/rad]."""

    k: float
    d: float

    def __post_init__(self):
        _positive(self, "k", hi=1e10, unit="N m/rad")
        _positive(self, "d", hi=1e8, unit="N m s/rad")


@dataclass(frozen=True)
class LoadParameters:
    """Driven machine (``InertiaLoad`` FMU): inertia J [kg m^2] and the viscous share of
    the load torque at the operating point, viscous_share in [0, 1]; the rest is the
    quadratic pump/fan torque k_q w |w| (both coefficients follow from the operating point)."""

    J: float = 5.0
    viscous_share: float = 0.0

    def __post_init__(self):
        _positive(self, "J", hi=1e5, unit="kg m^2")
        _positive(self, "viscous_share", lo=0.0, hi=1.0 + 1e-12, lo_open=False)


@dataclass(frozen=True)
class DrivetrainParameters:
    """The drivetrain motor -> input shaft -> gear pair -> output shaft -> load.

    ``omega1`` [rad/s] and ``torque`` [N m] are the designed steady operating point of the
    pinion (defaults: the paper's 31.56 rad/s and 1000 N m): the motor's synchronous speed
    and the load coefficients are chosen so that the assembly settles there (see
    :meth:`operating_point`). ``gear`` holds start values of the gear FMU's parameters
    (e.g. ``{"mu": 0.05}``). ``step`` is the communication step [s]. Shaft defaults: an
    elastic coupling on the motor side (2e4 N m/rad, 10 N m s/rad) and a stiffer output
    shaft (2e5 N m/rad, 100 N m s/rad); both satisfy d >= 2 k h (:mod:`gearmodel.cosim`). The
    assemblies also require step * f_max <= :data:`MAX_STEP_FREQUENCY` for every gear FMU
    (f_max its highest natural frequency): the pinion's speed, an input of the shaft, carries
    the mesh mode, and a damper torque fed back one step late excites it. ``coupling`` is the
    coupling order the assembly is meant for (:data:`gearmodel.cosim.COUPLINGS`; pass it on
    to :func:`simulate`): ``"jacobi-feedthrough"`` needs only d >= k h and no f_max condition
    and is stable and accurate at a 2.5x longer step (docs/drivetrain.md). ``shafts`` is
    where the shafts are (:data:`SHAFT_MODELS`): ``"fmus"``, a spring-damper FMU each;
    ``"in-gear"``, carried by the gear FMU, which integrates them with the mesh, so that the
    motor and the load couple to it directly (three FMUs, any coupling order, libcosim's too):
    stable up to about 6e-3 s, the step limited to :data:`MAX_STEP_SHAFTS_IN_GEAR`.
    """

    omega1: float = PAPER_SPEED
    torque: float = PAPER_TORQUE
    motor: MotorParameters = MotorParameters()
    input_shaft: ShaftParameters = ShaftParameters(2e4, 10.0)
    output_shaft: ShaftParameters = ShaftParameters(2e5, 100.0)
    load: LoadParameters = LoadParameters()
    gear: dict = field(default_factory=dict)
    step: float = 5e-5
    coupling: str = "jacobi"
    shafts: str = "fmus"

    def __post_init__(self):
        _positive(self, "omega1", hi=1e4, unit="rad/s")
        _positive(self, "torque", hi=1e7, unit="N m")
        _positive(self, "step", hi=1.0, unit="s")
        for name, kind in (("motor", MotorParameters), ("input_shaft", ShaftParameters),
                           ("output_shaft", ShaftParameters), ("load", LoadParameters)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, not {type(getattr(self, name)).__name__}")
        if not isinstance(self.coupling, str) or self.coupling not in DAMPING_PER_KH:  # a list is unhashable
            shown = repr(self.coupling) if isinstance(self.coupling, str) and len(self.coupling) <= 40 \
                else f"<{type(self.coupling).__name__}>"
            raise ValueError(f"coupling={shown}; allowed: {', '.join(DAMPING_PER_KH)}")
        if not isinstance(self.shafts, str) or self.shafts not in SHAFT_MODELS:
            shown = repr(self.shafts) if isinstance(self.shafts, str) and len(self.shafts) <= 40 \
                else f"<{type(self.shafts).__name__}>"
            raise ValueError(f"shafts={shown}; allowed: {', '.join(SHAFT_MODELS)}")
        if self.shafts == "fmus":
            for name in ("input_shaft", "output_shaft"):
                _check_shaft(name, getattr(self, name), self.step, self.coupling)
        elif self.step > MAX_STEP_SHAFTS_IN_GEAR:
            raise ValueError(f"step={self.step!r} s is too long for shafts='in-gear': at most "
                             f"{MAX_STEP_SHAFTS_IN_GEAR:g} s (the motor and the load on the shaft torques of the "
                             "last communication point; docs/drivetrain.md, 'The gear pair carries its shafts')")
        self.motor.slip(self.torque)  # raises if the torque exceeds the breakdown torque
        object.__setattr__(self, "gear", {str(k): float(v) for k, v in dict(self.gear).items()})

    def replace(self, **changes) -> "DrivetrainParameters":
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d.update(changes)
        return DrivetrainParameters(**d)

    def operating_point(self, gear: GearInfo) -> dict:
        """The designed steady state: pinion speed and torque, gear torque
        T2 = mean_load_torque(T1) (the library's phase-averaged quasi-static torque, lower
        than i T1 by the friction loss), load speed omega1 / i, the motor's synchronous
        speed omega1 / (1 - s) with s the Kloss slip at T1, and the load coefficients
        k_v = share T2 / w_L, k_q = (1 - share) T2 / w_L^2."""
        from gearmodel import dynamics

        t2 = dynamics.mean_load_torque(gear.model, self.torque)
        w_l = self.omega1 / gear.ratio
        s = self.motor.slip(self.torque)
        share = self.load.viscous_share
        return {"omega1": self.omega1, "T1": self.torque, "T2": t2, "omega_load": w_l,
                "omega_sync": self.omega1 / (1.0 - s), "slip": s,
                "k_v": share * t2 / w_l, "k_q": (1.0 - share) * t2 / w_l ** 2,
                "P_friction_quasi_static": self.torque * self.omega1 - t2 * w_l}


def _motor_start(p: DrivetrainParameters, op: dict, phi0: float, w0: float) -> dict:
    return {"J": p.motor.J, "omega_sync": op["omega_sync"], "T_breakdown": p.motor.T_breakdown,
            "s_breakdown": p.motor.s_breakdown, "phi_start": phi0, "w_start": w0,
            "max_internal_step": rotor_internal_step(p, op, "motor")}


def _shaft_start(s: ShaftParameters) -> dict:
    return {"k": s.k, "d": s.d, "phi_rel0": 0.0}


def _load_start(p: DrivetrainParameters, op: dict, phi0: float, w0: float) -> dict:
    return {"J": p.load.J, "k_v": op["k_v"], "k_q": op["k_q"], "phi_start": phi0, "w_start": w0,
            "max_internal_step": rotor_internal_step(p, op, "load")}


def _gear_start(p: DrivetrainParameters, omega1: float, t1: float, t2: float) -> dict:
    return {**p.gear, "omega1_start": omega1, "T1": t1, "T2": t2}


def _gear_connections(gear: str, shaft_in: str, shaft_out: str):
    return [(f"{gear}.theta1", f"{shaft_in}.phi_b"), (f"{gear}.omega1", f"{shaft_in}.w_b"),
            (f"{shaft_in}.tau", f"{gear}.T1"),
            (f"{gear}.theta2", f"{shaft_out}.phi_a"), (f"{gear}.omega2", f"{shaft_out}.w_a"),
            (f"{shaft_out}.tau", f"{gear}.T2")]


START_MODES = ("rest", "operating-point")


def _check_start(start):
    if start not in START_MODES:
        raise ValueError(f"start={start!r}; allowed: {', '.join(START_MODES)}")


def drivetrain_assembly(components: dict, gear_fmu, params: DrivetrainParameters = DrivetrainParameters(),
                        start: str = "rest"):
    """The single-stage drivetrain as an :class:`Assembly`.

    ``components`` is :func:`build_component_fmus`'s dict. ``start``:

    * ``"rest"`` (default): a run-up from standstill. Everything at rest; the input shaft
      pre-twisted by the motor's starting torque T_s = tau_em(0) (so the motor starts in
      torque balance and the gear initializes in static equilibrium under T1 = T_s, its
      FMU requiring T1 > 0), the output shaft by the gear's quasi-static T2(T_s). At rest
      the gear FMU's outputs in initialization mode (zeros until its
      fmi2ExitInitializationMode) equal its initial angle theta1 and speeds, which makes
      the start consistent for masters that propagate values in initialization mode
      (libcosim); its initial theta2 (the mesh deflection, ~1e-5 rad) is the exception.
    * ``"operating-point"``: at the designed steady state (speeds, shaft torques T1/k_in and
      T2/k_out; the gear in static equilibrium under T1 at omega1) - the shortest way to a
      steady state, for this module's master. Not for libcosim: in initialization mode it
      reads the gear FMU's not yet computed zero speeds, and the shaft damper turns them into
      a wrong initial T1.

    Returns ``(assembly, operating_point, gear_info)``.
    """
    _check_start(start)
    if params.shafts == "in-gear":
        return _shafts_in_gear_assembly(components, gear_fmu, params, start)
    gear = gear_info(gear_fmu, {**params.gear, "omega1_start": params.omega1})
    _check_step(gear, params.step, "the gear FMU", params.coupling)
    op = params.operating_point(gear)
    t1, t2, w1, wl = _start_torques_and_speeds(params, gear, op, start)
    g_start = _gear_start(params, w1, t1, t2)
    g0 = initial_outputs(gear_fmu, g_start)
    instances = (
        Instance("motor", components["InductionMotor"],
                 _motor_start(params, op, g0["theta1"] + t1 / params.input_shaft.k, w1)),
        Instance("shaft_in", components["TorsionalSpringDamper"], _shaft_start(params.input_shaft)),
        Instance("gear", gear_fmu, g_start),
        Instance("shaft_out", components["TorsionalSpringDamper"], _shaft_start(params.output_shaft)),
        Instance("load", components["InertiaLoad"],
                 _load_start(params, op, g0["theta2"] - t2 / params.output_shaft.k, wl)),
    )
    connections = [("motor.phi", "shaft_in.phi_a"), ("motor.w", "shaft_in.w_a"), ("shaft_in.tau", "motor.tau"),
                   *_gear_connections("gear", "shaft_in", "shaft_out"),
                   ("load.phi", "shaft_out.phi_b"), ("load.w", "shaft_out.w_b"), ("shaft_out.tau", "load.tau")]
    return Assembly(instances, connections, name="drivetrain"), op, gear


def _start_torques_and_speeds(params: DrivetrainParameters, gear, op: dict, start: str) -> tuple:
    """(T1, T2, motor speed, load speed) at the start: from rest, the motor's starting torque and
    the gear's quasi-static load torque for it; else the operating point ``op``."""
    from gearmodel import dynamics

    if start == "rest":
        t1 = params.motor.starting_torque
        return t1, dynamics.mean_load_torque(gear.model, t1), 0.0, 0.0
    return op["T1"], op["T2"], op["omega1"], op["omega_load"]


def _shaft_parameters(params: DrivetrainParameters) -> dict:
    return {"k_shaft_in": params.input_shaft.k, "d_shaft_in": params.input_shaft.d,
            "k_shaft_out": params.output_shaft.k, "d_shaft_out": params.output_shaft.d}


def _shafts_in_gear_assembly(components: dict, gear_fmu, params: DrivetrainParameters, start: str):
    """:func:`drivetrain_assembly` with ``params.shafts == "in-gear"``: motor, gear FMU (carrying
    both shafts), load; three FMUs::

        motor.phi,w ──> gear.phi_in,w_in     gear.tau_in ──> motor.tau
        load.phi,w ──> gear.phi_out,w_out    gear.tau_out ──> load.tau

    The start as with shaft FMUs: the gear FMU's static equilibrium is computed under the input
    shaft's torque at the start, k_in (phi_in - theta1) with theta1 = 0, so the motor (and the
    gear's far-end input phi_in) start at T1/k_in; the load at theta2 - T2/k_out. The gear's own
    torque inputs T1, T2 stay 0 (the shafts carry the torques)."""
    shafts = _shaft_parameters(params)
    gear = gear_info(gear_fmu, {**params.gear, **shafts, "omega1_start": params.omega1})
    op = params.operating_point(gear)
    t1, t2, w1, wl = _start_torques_and_speeds(params, gear, op, start)
    phi_in = t1 / params.input_shaft.k        # theta1 = 0 at the start (the FMU's static equilibrium)
    g_start = {**params.gear, **shafts, "omega1_start": w1, "T1": 0.0, "T2": 0.0,
               "phi_in": phi_in, "w_in": w1, "w_out": wl}
    g0 = initial_outputs(gear_fmu, g_start)
    phi_out = g0["theta2"] - t2 / params.output_shaft.k
    g_start["phi_out"] = phi_out
    instances = (
        # the rotors extrapolate the shaft torque over the step (second-order coupling: the
        # run-up's torque errors about 4x smaller at 1e-3 s; docs/drivetrain.md)
        Instance("motor", components["InductionMotor"],
                 {**_motor_start(params, op, phi_in, w1), "input_extrapolation": 1.0}),
        Instance("gear", gear_fmu, g_start),
        Instance("load", components["InertiaLoad"],
                 {**_load_start(params, op, phi_out, wl), "input_extrapolation": 1.0}),
    )
    connections = [("motor.phi", "gear.phi_in"), ("motor.w", "gear.w_in"), ("gear.tau_in", "motor.tau"),
                   ("load.phi", "gear.phi_out"), ("load.w", "gear.w_out"), ("gear.tau_out", "load.tau")]
    return Assembly(instances, connections, name="drivetrain"), op, gear


def two_stage_assembly(components: dict, gear_fmu_1, gear_fmu_2,
                       params: DrivetrainParameters = DrivetrainParameters(),
                       intermediate_shaft: ShaftParameters = ShaftParameters(1e5, 50.0),
                       gear_2: dict | None = None, start: str = "rest"):
    """Two gear FMUs (built from two gear configs, each with its own table) in series:
    motor -> shaft_in -> stage1 -> shaft_mid -> stage2 -> shaft_out -> load.

    ``params.gear`` applies to stage 1, ``gear_2`` to stage 2; ``params.torque`` and
    ``params.omega1`` are those of the stage-1 pinion; stage 2 runs at omega1 / i1 with
    the input torque T2 of stage 1. ``start`` as in :func:`drivetrain_assembly`.
    Returns ``(assembly, operating_point, (info1, info2))``; the operating point adds
    ``omega_mid``, ``T_mid`` (stage-2 input) and ``T_out``.
    """
    from gearmodel import dynamics

    _check_start(start)
    if params.shafts != "fmus":
        raise ValueError(f"shafts={params.shafts!r}: the two-stage gearbox has shaft FMUs only (shafts='fmus'); "
                         "its intermediate shaft couples two gear FMUs")
    _check_shaft("intermediate_shaft", intermediate_shaft, params.step, params.coupling)
    g1 = gear_info(gear_fmu_1, {**params.gear, "omega1_start": params.omega1})
    t_mid = dynamics.mean_load_torque(g1.model, params.torque)
    w_mid = params.omega1 / g1.ratio
    g2 = gear_info(gear_fmu_2, {**(gear_2 or {}), "omega1_start": w_mid})
    _check_step(g1, params.step, "gear stage 1", params.coupling)
    _check_step(g2, params.step, "gear stage 2", params.coupling)
    t_out = dynamics.mean_load_torque(g2.model, t_mid)
    w_l = w_mid / g2.ratio
    s = params.motor.slip(params.torque)
    share = params.load.viscous_share
    op = {"omega1": params.omega1, "T1": params.torque, "omega_mid": w_mid, "T_mid": t_mid, "T_out": t_out,
          "T2": t_out, "omega_load": w_l, "omega_sync": params.omega1 / (1.0 - s), "slip": s,
          "k_v": share * t_out / w_l, "k_q": (1.0 - share) * t_out / w_l ** 2,
          "P_friction_quasi_static": params.torque * params.omega1 - t_out * w_l}
    if start == "rest":
        t1 = params.motor.starting_torque
        tm = dynamics.mean_load_torque(g1.model, t1)
        to = dynamics.mean_load_torque(g2.model, tm)
        w1 = wm = wl = 0.0
    else:
        t1, tm, to, w1, wm, wl = params.torque, t_mid, t_out, params.omega1, w_mid, w_l
    s1 = {**params.gear, "omega1_start": w1, "T1": t1, "T2": tm}
    s2 = {**(gear_2 or {}), "omega1_start": wm, "T1": tm, "T2": to}
    o1 = initial_outputs(gear_fmu_1, s1)
    o2 = initial_outputs(gear_fmu_2, s2)
    mid = intermediate_shaft
    instances = (
        Instance("motor", components["InductionMotor"],
                 _motor_start(params, op, o1["theta1"] + t1 / params.input_shaft.k, w1)),
        Instance("shaft_in", components["TorsionalSpringDamper"], _shaft_start(params.input_shaft)),
        Instance("stage1", gear_fmu_1, s1),
        # stage 2's pinion starts at theta = 0 (its static equilibrium): the unstrained twist
        # absorbs stage 1's initial theta2 so that the shaft carries T_mid at the start
        Instance("shaft_mid", components["TorsionalSpringDamper"],
                 {**_shaft_start(mid), "phi_rel0": o1["theta2"] - o2["theta1"] - tm / mid.k}),
        Instance("stage2", gear_fmu_2, s2),
        Instance("shaft_out", components["TorsionalSpringDamper"], _shaft_start(params.output_shaft)),
        Instance("load", components["InertiaLoad"],
                 _load_start(params, op, o2["theta2"] - to / params.output_shaft.k, wl)),
    )
    connections = [("motor.phi", "shaft_in.phi_a"), ("motor.w", "shaft_in.w_a"), ("shaft_in.tau", "motor.tau"),
                   *_gear_connections("stage1", "shaft_in", "shaft_mid"),
                   *_gear_connections("stage2", "shaft_mid", "shaft_out"),
                   ("load.phi", "shaft_out.phi_b"), ("load.w", "shaft_out.w_b"), ("shaft_out.tau", "load.tau")]
    return Assembly(instances, connections, name="two_stage_gearbox"), op, (g1, g2)


# ============================================================================ steady state
def friction_power(res, gear: GearInfo, name: str = "gear") -> np.ndarray:
    """Tooth-friction power [W] from the gear FMU's outputs:
    mu F (fric_l1(phase) omega1 - fric_l2(phase) omega2), phase = theta1 / angular pitch
    (the library's ``dynamics.mesh_outputs`` 'friction_power', evaluated with the FMU's
    table and parameters and the outputs F_mesh, theta1, omega1, omega2)."""
    pm = gear.model
    phase = pm.phase_of(res[f"{name}.theta1"])
    return pm.params.mu * res[f"{name}.F_mesh"] * (pm.interp(pm.fl1_row, phase) * res[f"{name}.omega1"]
                                                   - pm.interp(pm.fl2_row, phase) * res[f"{name}.omega2"])


def _whole_mesh_periods(res, gear: tuple, window: float) -> np.ndarray:
    """The rows of ``res`` in the last ``window`` seconds shortened to a whole number (>= 1) of
    mesh periods of ``gear`` = (instance name, GearInfo), with a first row interpolated
    linearly at the window's start."""
    t = res["time"]
    name, info = gear
    last = res[t >= t[-1] - window - 1e-12]
    omega1 = abs(float(np.trapezoid(last[f"{name}.omega1"], last["time"]) / (last["time"][-1] - last["time"][0])))
    if not omega1 > 0:
        return last
    period = info.model.pitch / omega1
    cycles = math.floor(window / period + 1e-9)
    if cycles < 1:
        return last
    start = t[-1] - cycles * period
    rows = res[t > start + 1e-12 * period]
    k = np.searchsorted(t, start) - 1          # t[k] < start <= t[k + 1]
    if k < 0:
        return last
    first = np.empty(1, dtype=res.dtype)
    a = (start - t[k]) / (t[k + 1] - t[k])
    for n in res.dtype.names:   # Real columns interpolated; others (Integer, Boolean) from the next sample
        first[n] = (1.0 - a) * res[n][k] + a * res[n][k + 1] if res.dtype[n].kind == "f" else res[n][k + 1]
    first["time"] = start
    return np.concatenate([first, rows])


def steady_state(res, assembly: Assembly, gears: dict, window: float) -> dict:
    """Steady-state checks over the last ``window`` seconds of a drivetrain result.

    ``gears`` maps gear instance names to their :class:`GearInfo` (in power-flow order).

    * speed ratio: mean(motor.w) / mean(load.w) against the product of r_b2/r_b1, and
      per stage mean(omega1) / mean(omega2);
    * power balance: P_em = P_load + P_friction + P_shaft_damping + dE/dt, the means over
      the window of the motor's electromagnetic power, the load's absorbed power, the
      tooth-friction power of every gear (:func:`friction_power`), the shafts' damper
      losses, and the change of the kinetic energy of all inertias (motor, pinions, gears,
      load) and of the shafts' strain energy between the window's ends. Not counted: the
      gear pairs' mesh and bearing damping and their stored mesh/bearing strain energy
      (not outputs of the gear FMU; both are small at steady speed, see docs/drivetrain.md).
      ``residual`` is what remains; ``residual_rel_friction`` relates it to P_friction.

    The window used is ``window`` shortened to a whole number of mesh periods of the first gear
    (angular pitch / mean omega1 over ``window``), its start interpolated linearly between
    samples: the steady state is periodic with the mesh, so the means of the fluctuating powers
    (P_em moves by about 17 W at the mesh frequency in the run-up example) are then not biased
    by a part cycle and the stored energies at the two ends are at the same mesh phase.
    Over a part cycle the estimate moved by up to 0.3 % of the friction loss with the phase
    at which the window happened to end (docs/drivetrain.md).
    """
    t = res["time"]
    if not (0 < window <= 0.5 * (t[-1] - t[0])):
        raise ValueError(f"window={window!r} s must be in (0, {0.5 * (t[-1] - t[0]):.4g}] s: at most half of "
                         "the simulated time, so that the run-up before it has settled")
    w = _whole_mesh_periods(res, next(iter(gears.items())), window)
    dur = w["time"][-1] - w["time"][0]

    def mean(x):  # trapezoidal time average over the window
        return float(np.trapezoid(x, w["time"]) / dur)

    out = {"window": dur}
    ratio = 1.0
    for name, g in gears.items():
        ratio *= g.ratio
        out[f"{name}.ratio_measured"] = mean(w[f"{name}.omega1"]) / mean(w[f"{name}.omega2"])
        out[f"{name}.ratio"] = g.ratio
    out["ratio"] = ratio
    out["omega_motor"] = mean(w["motor.w"])
    out["omega_load"] = mean(w["load.w"])
    out["ratio_measured"] = out["omega_motor"] / out["omega_load"]
    out["ratio_error"] = out["ratio_measured"] / ratio - 1.0
    out["P_em"] = mean(w["motor.P_em"])
    out["P_load"] = mean(w["load.P_load"])
    out["P_friction"] = sum(mean(friction_power(w, g, name)) for name, g in gears.items())
    shafts = [i.name for i in assembly.instances if f"{i.name}.P_loss" in w.dtype.names]
    out["P_shaft_damping"] = sum(mean(w[f"{s}.P_loss"]) for s in shafts)
    e = 0.0
    for part, speed, inertia in [("motor", "motor.w", assembly.instance("motor").start["J"]),
                                 ("load", "load.w", assembly.instance("load").start["J"])] + \
            [(n, f"{n}.omega{k}", g.model.J1 if k == 1 else g.model.J2) for n, g in gears.items() for k in (1, 2)]:
        e += 0.5 * inertia * (w[speed][-1] ** 2 - w[speed][0] ** 2)
    conn = dict((dst, src) for src, dst in assembly.connections)
    for s in shafts:
        k, rel0 = assembly.instance(s).start["k"], assembly.instance(s).start.get("phi_rel0", 0.0)
        twist = w[conn[f"{s}.phi_a"]] - w[conn[f"{s}.phi_b"]] - rel0
        e += 0.5 * k * (twist[-1] ** 2 - twist[0] ** 2)
    # shafts carried by a gear FMU: twist and damper loss from the far ends' and the bodies' signals
    for name in gears:
        g = assembly.instance(name).start
        for side, body, sign in (("in", "1", 1.0), ("out", "2", -1.0)):
            k, d = g.get(f"k_shaft_{side}", 0.0), g.get(f"d_shaft_{side}", 0.0)
            if k == 0.0 and d == 0.0:
                continue
            phi, speed = w[conn[f"{name}.phi_{side}"]], w[conn[f"{name}.w_{side}"]]
            twist = sign * (phi - w[f"{name}.theta{body}"])
            out["P_shaft_damping"] += mean(d * (speed - w[f"{name}.omega{body}"]) ** 2)
            e += 0.5 * k * (twist[-1] ** 2 - twist[0] ** 2)
    out["dE_dt"] = e / dur
    out["residual"] = out["P_em"] - out["P_load"] - out["P_friction"] - out["P_shaft_damping"] - out["dE_dt"]
    out["residual_rel_friction"] = out["residual"] / out["P_friction"]
    out["efficiency"] = out["P_load"] / out["P_em"]
    return out
