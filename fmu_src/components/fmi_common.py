"""Shared base of the drivetrain component FMUs (pythonfmu 0.7 co-simulation slaves).

A component declares its variables as class-level tables of
``(name, unit, description, start)``; :class:`Component` registers them, writes the
units and a complete ``ModelStructure`` (``Outputs`` with their direct dependencies,
``InitialUnknowns``) into the model description, validates the parameters at
``fmi2ExitInitializationMode`` and checks every ``fmi2DoStep``.

Causality follows the Modelica Standard Library's FMU adaptors
(``Modelica.Mechanics.Rotational.Components.GeneralTorqueToAngleAdaptor`` and
``GeneralAngleToTorqueAdaptor``): an inertia-like block takes a torque and gives angle
and speed; a spring-damper takes angles and speeds and gives torques.

No Python exception ever leaves a slave: in pythonfmu 0.7 an exception becomes
fmi2Fatal and its C++ wrapper then frees the slave twice (see the HelicalGearPair
slave, ``fmu_src/helical_gear_pair.py``). Problems are logged and reported through
``fmi2Discard`` from ``fmi2DoStep``. Log messages reach the host only with logging on.

The build (:func:`gearmodel.drivetrain.build_component_fmu`) bundles this module and the
component's module as one package whose name carries the hash of their sources, so
that components of different code versions never share a module in one interpreter.
"""
from __future__ import annotations

import math
from xml.etree.ElementTree import Element

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from .fmi_robust import RobustAccess, changed_parameter, complete_model_description, finite, step_problem

STATE_FORMAT = "gearmodel-component-state/1"


def rk4(f, x, h, n):
    """``n`` classical Runge-Kutta steps of size ``h`` of ``x' = f(x)`` (x a tuple of floats).

    Kutta (1901); e.g. Hairer, Norsett, Wanner, Solving ODEs I, 2nd ed., Springer 1993, II.1.
    """
    for _ in range(n):
        k1 = f(x)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k1)))
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k2)))
        k4 = f(tuple(a + h * b for a, b in zip(x, k3)))
        x = tuple(a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4))
    return x


def contract_tables(contract) -> tuple:
    """(INPUTS, PARAMETERS, OUTPUTS, FEEDTHROUGH) of :class:`Component` from an FMU contract
    (gearmodel.fmu_contract): the one declaration of the component's variables."""
    return (tuple((v.name, v.unit, v.description, v.start) for v in contract.inputs),
            tuple((v.name, v.unit, v.description, v.start) for v in contract.parameters),
            tuple((v.name, v.unit, v.description) for v in contract.outputs),
            {v.name: v.depends for v in contract.outputs if v.depends})


class Component(RobustAccess, Fmi2Slave):
    """Base of a component slave. Subclasses set ``CONTRACT`` and the tables below (from
    :func:`contract_tables`) and implement :meth:`outputs`, and with a ``STATE`` also
    :meth:`initialize` and :meth:`advance` (the base versions raise NotImplementedError)."""

    #: The component's FMU contract (gearmodel.fmu_contract.Contract).
    CONTRACT = None

    #: (name, unit, description, start) of the continuous inputs.
    INPUTS = ()
    #: (name, unit, description, start) of the fixed parameters.
    PARAMETERS = ()
    #: (name, unit, description) of the continuous outputs.
    OUTPUTS = ()
    #: output name -> the inputs it depends on directly (direct feedthrough).
    FEEDTHROUGH = {}
    #: Names of the internal state variables (saved by fmi2Get/SetFMUstate).
    STATE = ()

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.author = "gearmodel"
        self.version = "1"
        self._time = 0.0
        self._fixed = None      # parameter values at initialization
        self._fault = None      # why this instance cannot step
        for name in self.STATE:
            setattr(self, "_" + name, 0.0)
        for name, _, _, start in self.INPUTS + self.PARAMETERS:
            setattr(self, name, float(start))
        for name, _, _ in self.OUTPUTS:
            setattr(self, name, 0.0)
        for name, _, desc, _ in self.INPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous, description=desc))
        for name, _, desc, _ in self.PARAMETERS:
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact,
                                        description=desc))
        for name, _, desc in self.OUTPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.calculated, description=desc))

    # ------------------------------------------------------------------ to be implemented
    def check_parameters(self, p: dict):
        """A message naming the bad parameter, its value and the allowed range, or None:
        the ranges of the FMU contract (gearmodel.fmu_contract, ``CONTRACT``)."""
        for v in self.CONTRACT.parameters:
            problem = v.problem(p[v.name])
            if problem is not None:
                return problem
        return None

    def initialize(self, p: dict) -> None:
        """Set the internal state from the parameters ``p`` (validated)."""
        if self.STATE:
            raise NotImplementedError(f"{type(self).__name__} has a state and must implement initialize")

    def advance(self, t: float, h: float, p: dict) -> None:
        """Advance the internal state from ``t`` by ``h`` with the inputs held."""
        if self.STATE:
            raise NotImplementedError(f"{type(self).__name__} has a state and must implement advance")

    def outputs(self, p: dict) -> dict:
        """Output values from the internal state and the current inputs."""
        raise NotImplementedError(f"{type(self).__name__} must implement outputs")

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options=None) -> Element:
        """pythonfmu's description plus units and a complete ModelStructure (build time)."""
        root = super().to_xml({} if model_options is None else model_options)
        units = {v[0]: v[1] for v in self.INPUTS + self.PARAMETERS + self.OUTPUTS}
        return complete_model_description(root, units, [v[0] for v in self.OUTPUTS], self.FEEDTHROUGH)

    # ------------------------------------------------------------------ life cycle
    def _parameters(self) -> dict:
        return {name: getattr(self, name) for name, _, _, _ in self.PARAMETERS}

    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._time = float(start_time)

    def exit_initialization_mode(self):
        try:
            p = self._parameters()
            problem = next((f"parameter {k}={v!r} must be a finite number" for k, v in p.items()
                            if not finite(v)), None) or self.check_parameters(p) or self._check_inputs()
            if problem is None:
                self.initialize(p)
                self._fixed = p
                problem = self._refresh()
        except Exception as exc:  # noqa: BLE001 - never raise (module docstring)
            problem = f"{type(exc).__name__}: {exc}"
        if problem is not None:
            self._fault = f"initialization failed: {problem}"
            self.log(self._fault, Fmi2Status.error)

    def do_step(self, current_time, step_size):
        try:
            problem = self._check_step(current_time, step_size)
            if problem is None:
                saved = {name: getattr(self, "_" + name) for name in self.STATE}
                self.advance(float(current_time), float(step_size), self._fixed)
                problem = self._refresh()
                if problem is not None:
                    for name, value in saved.items():
                        setattr(self, "_" + name, value)
        except Exception as exc:  # noqa: BLE001 - never raise (module docstring)
            problem = f"{type(exc).__name__}: {exc}"
        if problem is not None:
            self.log(f"doStep discarded, state unchanged: {problem}", Fmi2Status.discard)
            return False
        self._time = float(current_time) + float(step_size)
        return True

    def _check_step(self, t, h):
        if self._fault is not None:
            return self._fault
        if self._fixed is None:
            return "the FMU is not initialized (call fmi2ExitInitializationMode first)"
        return step_problem(self._time, t, h) or changed_parameter(self, self._fixed) or self._check_inputs()

    def _check_inputs(self):
        for name, unit, _, _ in self.INPUTS:
            if not finite(getattr(self, name)):
                return f"input {name}={getattr(self, name)!r} {unit} is not a finite number"
        return None

    def _provisional_outputs(self):
        """Outputs in initialization mode, from the parameters and inputs set so far (a
        master that propagates values in initialization mode, like libcosim, reads them)."""
        p = self._parameters()
        if all(finite(v) for v in p.values()) and self.check_parameters(p) is None:
            self.initialize(p)
            for name, value in self.outputs(p).items():
                if math.isfinite(value):
                    setattr(self, name, float(value))

    def _refresh(self):
        """Recompute the outputs; a message if one is not finite."""
        values = self.outputs(self._fixed)
        for name, value in values.items():
            if not math.isfinite(value):
                return f"output {name} is not finite ({value!r})"
        for name, value in values.items():
            setattr(self, name, float(value))
        return None

    # ------------------------------------------------------------------ variable access
    def get_real(self, vrs):
        if self._fault is None and (self.FEEDTHROUGH or self._fixed is None):
            try:
                if self._fixed is not None:  # direct feedthrough: outputs follow the inputs
                    self._refresh()
                else:  # before/in initialization mode: outputs of the current start values
                    self._provisional_outputs()
            except Exception as exc:  # noqa: BLE001
                self.log(f"fmi2GetReal: {type(exc).__name__}: {exc}", Fmi2Status.error)
        values = []
        for vr in vrs:
            var = self.vars.get(vr)
            if isinstance(var, Real):
                values.append(float(var.getter()))
            else:
                self.log(f"fmi2GetReal: no Real variable has value reference {vr}", Fmi2Status.error)
                values.append(math.nan)
        return values

    # ------------------------------------------------------------------ FMU state (JSON)
    def _get_fmu_state(self):
        names = [v[0] for v in self.INPUTS + self.PARAMETERS + self.OUTPUTS]
        return {"format": STATE_FORMAT, "model": type(self).__name__, "time": self._time,
                "variables": {n: float(getattr(self, n)) for n in names},
                "state": {n: float(getattr(self, "_" + n)) for n in self.STATE},
                "fixed": self._fixed, "fault": self._fault}

    def _set_fmu_state(self, state):
        # Everything is parsed and checked before anything is assigned, and nothing raises:
        # a Python exception here would become fmi2Fatal (see the module docstring).
        names = {v[0] for v in self.INPUTS + self.PARAMETERS + self.OUTPUTS}
        try:
            if not (isinstance(state, dict) and state.get("format") == STATE_FORMAT
                    and state.get("model") == type(self).__name__):
                raise ValueError("not a state of this FMU")
            if set(state["variables"]) != names or set(state["state"]) != set(self.STATE):
                raise ValueError("the state's variables do not match this FMU")
            variables = {n: float(v) for n, v in state["variables"].items()}
            internal = {n: float(v) for n, v in state["state"].items()}
            fixed = state["fixed"]
            if fixed is not None:
                if set(fixed) != {v[0] for v in self.PARAMETERS}:
                    raise ValueError("the state's parameters do not match this FMU")
                fixed = {n: float(v) for n, v in fixed.items()}
            time, fault = float(state["time"]), state["fault"]
            if not (math.isfinite(time) and (fault is None or isinstance(fault, str))):
                raise ValueError("the state's time or fault is malformed")
        except Exception as exc:  # noqa: BLE001 - never raise
            self._fault = f"the last fmi2SetFMUstate was refused: {exc}"
            self.log(self._fault, Fmi2Status.error)
            return
        for name, value in variables.items():
            setattr(self, name, value)
        for name, value in internal.items():
            setattr(self, "_" + name, value)
        self._time, self._fixed, self._fault = time, fixed, fault
