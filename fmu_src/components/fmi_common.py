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

The FMI life cycle is :class:`slave_base.SlaveBase`'s (shared with the HelicalGearPair
slave): no Python exception ever leaves a slave; the slaves follow the FMI 2.0
co-simulation state machine; what the native backend returns as fmi2Error (an unknown value reference,
setting an output or a fixed parameter, a call the state does not allow, failed
initialization, a refused FMU state) is a logged error that puts the instance into the
error state, in which ``fmi2DoStep`` returns ``fmi2Discard`` naming it
(``fmi_robust.RobustAccess``); a failed step is ``fmi2Discard`` and the state stepFailed.
A step needing more than :data:`MAX_SUBSTEPS` internal steps is discarded. FMU states
carry a SHA-256 checksum and are restored only if their outputs follow from their
internal state. Log messages reach the host only with logging on; nothing is logged in
``__init__`` (pythonfmu would deliver it only with the next call).

The build (:func:`gearmodel.drivetrain.build_component_fmu`) bundles this module and the
component's module as one package whose name carries the hash of their sources, so
that components of different code versions never share a module in one interpreter.
"""
from __future__ import annotations

import math

from ..fmi_robust import ERROR, INIT_MODE, INITIALIZED, INSTANTIATED, MACHINE_STATES, finite
from ..slave_base import SlaveBase

STATE_FORMAT = "gearmodel-component-state/3"
#: The most RK4 sub-steps of ``ceil(h / max_internal_step)`` one fmi2DoStep takes (about
#: 0.6 s of CPython at ~5.5 us each); a longer step is discarded.
MAX_SUBSTEPS = 100_000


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


def rk4_input(f, x, u, rate, h, n):
    """``n`` classical Runge-Kutta steps of size ``h`` of ``x' = f(x, u(t))`` with the input
    affine in the time t since the first step's start, u(t) = u + rate t (stages at the step's
    start, middle and end); :func:`rk4` with u held when ``rate`` is 0. The C rotors
    (fmu_src/native/rotor.c) do the same operations in the same order."""
    for i in range(n):
        t0 = i * h
        u1, u2, u4 = u + rate * t0, u + rate * (t0 + 0.5 * h), u + rate * (t0 + h)
        k1 = f(x, u1)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k1)), u2)
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k2)), u2)
        k4 = f(tuple(a + h * b for a, b in zip(x, k3)), u4)
        x = tuple(a + h / 6.0 * (b + 2.0 * c + 2.0 * d + e) for a, b, c, d, e in zip(x, k1, k2, k3, k4))
    return x


class RotorComponent:
    """The input-torque handling shared by the inertia-like components (motor, load): with the
    parameter ``input_extrapolation`` 1 the torque over a step is extrapolated linearly from the
    torque of this step's start and that of the previous step, (tau_n - tau_prev) / h_prev per
    second; 0 (default) holds it. The previous torque and step are internal state
    (``tau_prev``, ``h_prev``; h_prev = 0: none yet, the torque held)."""

    STATE = ("phi", "w", "tau_prev", "h_prev")

    def check_parameters(self, p):
        problem = super().check_parameters(p)
        if problem is None and p["input_extrapolation"] not in (0.0, 1.0):
            problem = (f"parameter input_extrapolation={p['input_extrapolation']!r} must be 0 (torque held) "
                       "or 1 (extrapolated linearly)")
        return problem

    def initialize(self, p):
        self._phi, self._w = p["phi_start"], p["w_start"]
        self._tau_prev, self._h_prev = 0.0, 0.0

    def integrate(self, f, h, p):
        """Advance (phi, w) over h by RK4 of (phi, w)' = (w, f(w, tau)) with the torque input held
        or extrapolated, and keep this step's torque and length for the next."""
        tau = self.tau
        n = max(1, math.ceil(h / p["max_internal_step"] - 1e-9))
        if p["input_extrapolation"] == 1.0 and self._h_prev > 0.0:
            rate = (tau - self._tau_prev) / self._h_prev
            self._phi, self._w = rk4_input(lambda x, u: (x[1], f(x[1], u)), (self._phi, self._w), tau, rate, h / n, n)
        else:
            self._phi, self._w = rk4(lambda x: (x[1], f(x[1], tau)), (self._phi, self._w), h / n, n)
        self._tau_prev, self._h_prev = tau, h


def contract_tables(contract) -> tuple:
    """(INPUTS, PARAMETERS, OUTPUTS, FEEDTHROUGH) of :class:`Component` from an FMU contract
    (gearmodel.fmu_contract): the one declaration of the component's variables."""
    return (tuple((v.name, v.unit, v.description, v.start) for v in contract.inputs),
            tuple((v.name, v.unit, v.description, v.start) for v in contract.parameters),
            tuple((v.name, v.unit, v.description) for v in contract.outputs),
            {v.name: v.depends for v in contract.outputs if v.depends})


class Component(SlaveBase):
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

    def start_values(self):
        self.author = "gearmodel"
        self.version = "1"
        for name in self.STATE:
            setattr(self, "_" + name, 0.0)
        return {name: float(start) for name, _, _, start in self.INPUTS + self.PARAMETERS}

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

    # ------------------------------------------------------------------ life cycle hooks
    def _parameters(self) -> dict:
        return {name: getattr(self, name) for name, _, _, _ in self.PARAMETERS}

    def initialize_slave(self):
        p = self._parameters()
        problem = next((f"parameter {k}={v!r} must be a finite number" for k, v in p.items()
                        if not finite(v)), None) or self.check_parameters(p) or self.check_inputs()
        if problem is None:
            self.initialize(p)
            self._fixed = p
            problem = self._refresh()
        return problem

    def take_step(self, t, h):
        saved = {name: getattr(self, "_" + name) for name in self.STATE}
        self.advance(float(t), float(h), self._fixed)
        problem = self._refresh()
        if problem is not None:
            for name, value in saved.items():
                setattr(self, "_" + name, value)
        return problem

    def check_step(self, t, h):
        problem = super().check_step(t, h)
        if problem is None and "max_internal_step" in self._fixed:
            n = math.ceil(float(h) / self._fixed["max_internal_step"] - 1e-9)
            if n > MAX_SUBSTEPS:
                problem = (f"the step of {h!r} s needs {n} internal steps of at most max_internal_step="
                           f"{self._fixed['max_internal_step']!r} s, more than the limit of {MAX_SUBSTEPS} per "
                           "fmi2DoStep; take shorter communication steps or a larger max_internal_step")
        return problem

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

    def _computed_outputs(self, p: dict) -> dict:
        """The outputs of the current internal state and inputs, as floats (non-finite ones too)."""
        return {name: float(value) for name, value in self.outputs(p).items()}

    def update_outputs_for_read(self):
        if self._machine != ERROR and (self.FEEDTHROUGH or self._fixed is None):
            try:
                if self._fixed is not None:  # direct feedthrough: outputs follow the inputs
                    for name, value in self._computed_outputs(self._fixed).items():
                        setattr(self, name, value)
                else:  # in initialization mode: outputs of the current start values
                    self._provisional_outputs()
            except Exception as exc:  # noqa: BLE001
                self._error(f"fmi2GetReal: {type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ FMU state (JSON)
    def fmu_state(self):
        names = [v[0] for v in self.INPUTS + self.PARAMETERS + self.OUTPUTS]
        if self._fixed is not None and self.FEEDTHROUGH and self._machine != ERROR:
            try:  # outputs with direct feedthrough as of the current inputs (consistent state)
                for name, value in self._computed_outputs(self._fixed).items():
                    setattr(self, name, value)
            except Exception:  # noqa: BLE001 - never raise; the state is checked when set
                pass
        return {"format": STATE_FORMAT, "model": type(self).__name__, "machine": self._machine,
                "time": self._time, "variables": {n: float(getattr(self, n)) for n in names},
                "state": {n: float(getattr(self, "_" + n)) for n in self.STATE},
                "fixed": None if self._fixed is None else dict(self._fixed), "fault": self._fault}

    def state_identity_problem(self, state):
        if not (isinstance(state, dict) and state.get("format") == STATE_FORMAT
                and state.get("model") == type(self).__name__):
            return "not a state of this FMU" + (f" ({state['error']})" if isinstance(state, dict)
                                                and "error" in state else "")
        return None

    def restore_fmu_state(self, state):
        # The check assigns tentatively: undone if the state is refused (or the check raises).
        saved = {name: getattr(self, name) for name in self._state_attributes()}
        try:
            problem = self._state_problem(state)
        except Exception as exc:  # noqa: BLE001 - never raise
            problem = f"{type(exc).__name__}: {exc}"
        if problem is not None:
            for name, value in saved.items():
                setattr(self, name, value)
        return problem

    def _state_attributes(self):
        return ([v[0] for v in self.INPUTS + self.PARAMETERS + self.OUTPUTS] + ["_" + n for n in self.STATE]
                + ["_time", "_fixed"])

    def _state_problem(self, state):
        """Why the sealed ``state`` of this component is not a state this instance can be in,
        or None (the state is then assigned, except its state-machine fields)."""
        names = [v[0] for v in self.INPUTS + self.PARAMETERS + self.OUTPUTS]
        variables, internal, fixed = state.get("variables"), state.get("state"), state.get("fixed")
        if not (isinstance(variables, dict) and set(variables) == set(names)
                and isinstance(internal, dict) and set(internal) == set(self.STATE)):
            return "the state's variables do not match this FMU"
        values = {**variables, **internal, **(fixed if isinstance(fixed, dict) else {})}
        if any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in values.values()):
            return "the state's variables are not all numbers"
        machine, fault, time = state.get("machine"), state.get("fault"), state.get("time")
        if machine not in MACHINE_STATES or not finite(time):
            return "the state's state machine or time is malformed"
        if (machine == ERROR) != isinstance(fault, str) or (fault is not None and not isinstance(fault, str)):
            return "the state's fault field is malformed"
        initialized = fixed is not None
        if (machine in INITIALIZED and not initialized) or (machine in (INSTANTIATED, INIT_MODE) and initialized):
            return f"the state's parameters do not match its state {machine}"
        if initialized:
            if not isinstance(fixed, dict) or set(fixed) != {v[0] for v in self.PARAMETERS}:
                return "the state's parameters do not match this FMU"
            if not all(finite(v) for v in list(fixed.values()) + list(internal.values())):
                return "the state's parameters or internal state are not finite"
            problem = self.check_parameters(fixed)
            if problem is not None:
                return f"the state's parameters are invalid: {problem}"
            if any(float(variables[k]) != float(v) for k, v in fixed.items()):
                return "the state's parameters differ from their values at initialization"
        for name in names:   # assigned tentatively (undone by the caller if refused)
            setattr(self, name, float(variables[name]))
        for name, value in internal.items():
            setattr(self, "_" + name, float(value))
        self._time = float(time)
        self._fixed = None if fixed is None else {k: float(v) for k, v in fixed.items()}
        if initialized:
            computed = self._computed_outputs(self._fixed)
            wrong = sorted(k for k, v in computed.items()
                           if not (v == getattr(self, k) or (math.isnan(v) and math.isnan(getattr(self, k)))))
            if wrong:
                return f"the state's outputs {wrong} do not follow from its internal state and inputs"
        return None
