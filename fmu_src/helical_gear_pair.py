"""HelicalGearPair: FMI 2.0 co-simulation slave of a helical gear pair (pythonfmu 0.7).

The slave is a thin adapter. It owns nothing physical: the mesh-stiffness table and
the 6-DOF bending-torsion-axial dynamics are the library's (``mesh_table.py`` and
``dynamics.py`` of :mod:`gearmodel`). ``build_fmu.py`` bundles them, and this file as
``slave.py``, into the FMU's ``resources/`` as one package whose name is unique to
the build (``gearmodel_rt_<hash>``), so the imports below are relative: two FMUs built
from different gear sets or code versions run side by side in one interpreter, and
an installed :mod:`gearmodel` is never imported. pythonfmu's entry module
(``helicalgearpair_<hash>.py``) only imports :class:`HelicalGearPair` from there.

FMI calls and what they do here
-------------------------------
* ``fmi2SetupExperiment``      remembers the start time.
* ``fmi2EnterInitializationMode`` starts initialization mode: outputs read in it show the
  static equilibrium of the values set so far (recomputed after every fmi2SetReal).
* ``fmi2ExitInitializationMode`` validates the parameters (the library's
  ``DynamicParameters``), puts the pair in static equilibrium under ``T1`` at
  ``omega1_start`` and computes the outputs. Invalid parameters: a logged error, and
  every ``fmi2DoStep`` returns ``fmi2Discard`` naming the problem.
* ``fmi2DoStep``               checks the step (time, size, inputs, fixed parameters),
  calls the library stepper ``advance`` with internal sub-steps of at most
  ``max_internal_step`` and commits the result only if it is finite. Any problem:
  a logged message naming it and ``fmi2Discard`` with the state unchanged.
* ``fmi2Get/SetFMUstate``, ``fmi2(De)SerializeFMUstate``: the whole internal state
  (time, state vector, inputs, parameters, initialization flag) as a JSON-able dict.

No Python exception ever leaves this class. In pythonfmu 0.7 an exception becomes
fmi2Fatal *and* its C++ wrapper then releases the slave's class and instance twice
(``handle_py_exception`` and the destructor both call ``cleanPyObject``), which crashes
the host later. Every entry point therefore catches, logs and reports through the
statuses it can return: ``fmi2Discard`` from ``fmi2DoStep``.

Log messages reach the host only with logging enabled (``loggingOn`` at
instantiation or ``fmi2SetDebugLogging``): pythonfmu filters them otherwise.
Every file the slave reads is named in ``resources/gearpair_build.json``.
"""
from __future__ import annotations

import json
import math
import os
import sys
from xml.etree.ElementTree import Element

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from . import dynamics
from .fmi_robust import RobustAccess, changed_parameter, complete_model_description, finite, step_problem
from .fmu_contract import (GEAR_PAIR_DYNAMIC_PARAMETERS, GEAR_PAIR_MESH_OUTPUTS, GEAR_PAIR_STATE_OUTPUTS,
                           HELICAL_GEAR_PAIR)
from .mesh_table import load_table

BUILD_INFO_FILE = "gearpair_build.json"
STATE_FORMAT = "HelicalGearPair-state/1"

#: (name, unit, description) from the FMU contract. Order = value references.
INPUTS = tuple((v.name, v.unit, v.description) for v in HELICAL_GEAR_PAIR.inputs)
PARAMETERS = tuple((v.name, v.unit, v.description) for v in HELICAL_GEAR_PAIR.parameters)
OUTPUTS = tuple((v.name, v.unit, v.description) for v in HELICAL_GEAR_PAIR.outputs)
#: Outputs taken from the state vector: name -> index (q = [y1,z1,th1,y2,z2,th2], then qdot).
STATE_OUTPUTS = GEAR_PAIR_STATE_OUTPUTS
#: Outputs from the library's mesh_output_values(), in its order.
MESH_OUTPUTS = GEAR_PAIR_MESH_OUTPUTS
#: Parameters passed to the library's DynamicParameters (the others are the slave's own).
DYNAMIC_PARAMETERS = GEAR_PAIR_DYNAMIC_PARAMETERS



class HelicalGearPair(RobustAccess, Fmi2Slave):
    """Helical gear pair with friction-modulated mesh stiffness, 6 DOF (y, z, theta per gear)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._time = 0.0
        self._x = None            # state vector of the library (list of floats), None before init
        self._model = None        # the library's prepared model (table + DynamicParameters)
        self._fixed = None        # parameter values at initialization (fixed variability)
        self._fault = None        # why this instance cannot step (bad resources/parameters/state)
        self._init_mode = False   # between fmi2EnterInitializationMode and fmi2ExitInitializationMode
        self._warned_coast = False  # the coast-flank warning is logged once per instance
        self._init_stale = True   # outputs in initialization mode do not reflect the last fmi2SetReal
        self._info, self._table = {}, None
        try:
            with open(os.path.join(self.resources, BUILD_INFO_FILE), encoding="utf-8") as fh:
                self._info = json.load(fh)
            self._table = load_table(os.path.join(self.resources, self._info["table_file"]),
                                     expected_hash=self._info["table_hash"])
            self._torque_limit = {k: float(self._info["torque_limit"][k]) for k in ("T1", "T2")}
            self.guid = self._info["guid"]
            self.description = self._info["description"]
            self.version = self._info["version"]
        except Exception as exc:  # noqa: BLE001 - damaged resources: report, never raise
            self._fault = f"the FMU's resources are damaged: {type(exc).__name__}: {exc}"
            self.log(self._fault, Fmi2Status.error)
        starts = {**self._info.get("inputs", {}), **self._info.get("parameters", {})}
        for name, _, _ in INPUTS + PARAMETERS:
            setattr(self, name, float(starts.get(name, math.nan)))
        for name, _, _ in OUTPUTS:
            setattr(self, name, 0.0)
        for name, _, desc in INPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous, description=desc))
        for name, _, desc in PARAMETERS:
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact,
                                        description=desc))
        for name, _, desc in OUTPUTS:
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.calculated, description=desc))
        self._real_names = {vr: var.name for vr, var in self.vars.items() if isinstance(var, Real)}

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options=None) -> Element:
        """pythonfmu's description plus units, the build's default experiment and a complete
        ModelStructure. Build time only. Co-simulation outputs are states of the pair or
        functions of them: no direct feedthrough from T1/T2 within a communication point;
        at initialization they depend on T1 and the parameters (static equilibrium)."""
        root = super().to_xml({} if model_options is None else model_options)
        experiment = root.find("DefaultExperiment")
        if experiment is not None:
            root.remove(experiment)
        experiment = Element("DefaultExperiment", {k: repr(float(v)) for k, v in
                                                   self._info["default_experiment"].items()})
        root.insert(list(root).index(root.find("ModelVariables")), experiment)
        units = {name: unit for name, unit, _ in INPUTS + PARAMETERS + OUTPUTS}
        return complete_model_description(root, units, [name for name, _, _ in OUTPUTS])

    # ------------------------------------------------------------------ life cycle
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._time = float(start_time)
        # The pythonfmu wrapper prepends resources/ to sys.path on every fmi2Instantiate and
        # never removes it: drop it now that the slave module is imported, so the FMU's files
        # shadow nothing in the host and repeated instantiation does not grow sys.path.
        while self.resources in sys.path:
            sys.path.remove(self.resources)

    def enter_initialization_mode(self):
        # Outputs read in initialization mode (libcosim propagates them before
        # fmi2ExitInitializationMode) show the static equilibrium of the values set so
        # far: recomputed on the first read after a change (get_real); exit recomputes it
        # with the final values and reports problems.
        self._init_mode, self._init_stale = True, True

    def _refresh_initial_outputs(self):
        self._init_stale = False
        try:
            if self._fault is None:
                self._initialize()
        except Exception:  # noqa: BLE001 - never raise; exit_initialization_mode reports
            pass

    def exit_initialization_mode(self):
        self._init_mode = False
        try:
            problem = self._fault or self._initialize()
        except Exception as exc:  # noqa: BLE001 - never raise (see the module docstring)
            problem = f"initialization failed: {type(exc).__name__}: {exc}"
        if problem is not None:
            self._fault = f"initialization failed: {problem}"
            self.log(self._fault, Fmi2Status.error)

    def _initialize(self):
        values = {name: getattr(self, name) for name, _, _ in PARAMETERS}
        for name, value in values.items():
            if not finite(value):
                return f"parameter {name}={value!r} must be a finite number"
        for variable in HELICAL_GEAR_PAIR.parameters:   # the ranges both backends enforce
            problem = variable.problem(values[variable.name])
            if problem is not None:
                return problem
        if values["max_internal_step"] <= 0:
            return f"parameter max_internal_step={values['max_internal_step']!r} s must be > 0"
        mu_max = self._table.mu_max
        if not 0.0 <= values["mu"] <= mu_max:
            return f"parameter mu={values['mu']!r} is outside the mesh table's range [0, {mu_max}]"
        problem = self._check_inputs()
        if problem is not None:
            return problem
        try:
            model = self._prepare(values)
            x0 = dynamics.static_equilibrium(model, None, self.T1, values["omega1_start"])
            outputs = self._outputs(x0, model)
        except ValueError as exc:   # the library's parameter validation names the parameter
            return f"parameter check of the library: {exc}"
        if outputs is None:
            return "the static equilibrium is not finite"
        self._model, self._fixed = model, values
        self._commit(self._time, x0, outputs)
        return None

    def _prepare(self, values):
        """The library's prepared model for the parameter values ``values``."""
        kwargs = {k: values[k] for k in DYNAMIC_PARAMETERS}
        if values["omega1_start"] > 0:
            kwargs["omega1"] = values["omega1_start"]  # nominal speed: sets the internal step limit
        return dynamics.prepare(self._table, dynamics.DynamicParameters(**kwargs))

    # ------------------------------------------------------------------ stepping
    def do_step(self, current_time, step_size):
        try:
            problem = self._check_step(current_time, step_size)
            if problem is None:
                x_new = dynamics.advance(self._x, current_time, step_size, self.T1, self.T2,
                                         self._model, max_step=self.max_internal_step)
                outputs = self._outputs(x_new, self._model)
                if outputs is None:
                    problem = (f"the step from t={current_time!r} s by {step_size!r} s diverged "
                               "(non-finite state); try a smaller max_internal_step")
        except Exception as exc:  # noqa: BLE001 - never raise (see the module docstring)
            problem = f"the library stepper failed: {type(exc).__name__}: {exc}"
        if problem is not None:
            self.log(f"doStep discarded, state unchanged: {problem}", Fmi2Status.discard)
            return False
        self._commit(current_time + step_size, x_new, outputs)
        return True

    def _check_step(self, current_time, step_size):
        if self._fault is not None:
            return self._fault
        if self._x is None:
            return "the FMU is not initialized (call fmi2ExitInitializationMode first)"
        return (step_problem(self._time, current_time, step_size) or changed_parameter(self, self._fixed)
                or self._check_inputs())

    def _check_inputs(self):
        for name in ("T1", "T2"):
            value = getattr(self, name)
            if not finite(value):
                return f"input {name}={value!r} N.m is not a finite number"
            if abs(value) > self._torque_limit[name]:
                return (f"input {name}={value!r} N.m is beyond the model's range "
                        f"|{name}| <= {self._torque_limit[name]:.6g} N.m")
        if self.T1 < 0.0 and not self._warned_coast:
            self._warned_coast = True
            self.log(f"input T1={self.T1!r} N.m < 0 loads the coast flanks, which the model does not "
                     "contain: the teeth separate (F_mesh = 0) until T1 drives again", Fmi2Status.warning)
        return None

    def _outputs(self, x, model):
        """The output values for state ``x``, or None if any is not finite."""
        s = x.tolist() if isinstance(x, np.ndarray) else [float(v) for v in x]
        if not all(map(math.isfinite, s)):
            return None
        values = {name: s[i] for name, i in STATE_OUTPUTS.items()}
        values.update(zip(MESH_OUTPUTS, dynamics.mesh_output_values(s, model)))
        if not all(map(math.isfinite, values.values())):
            return None
        return values

    def _commit(self, time, x, outputs):
        self._time = float(time)
        self._x = [float(v) for v in x] if not isinstance(x, np.ndarray) else x.tolist()
        for name, value in outputs.items():
            setattr(self, name, value)

    # ------------------------------------------------------------------ variable access
    # pythonfmu's versions raise on an unknown value reference (a crash, see above).
    def get_real(self, vrs):
        if self._init_mode and self._init_stale:
            self._refresh_initial_outputs()
        names = self._real_names
        try:
            return [float(getattr(self, names[vr])) for vr in vrs]  # the per-step path
        except KeyError:
            pass
        values = []
        for vr in vrs:
            if vr in names:
                values.append(float(getattr(self, names[vr])))
            else:
                self.log(f"fmi2GetReal: no Real variable has value reference {vr}", Fmi2Status.error)
                values.append(math.nan)
        return values

    def set_real(self, vrs, values):
        self._init_stale = True
        super().set_real(vrs, values)

    # ------------------------------------------------------------------ FMU state (JSON)
    def _get_fmu_state(self):
        return {
            "format": STATE_FORMAT,
            "guid": self.guid if self._info else None,
            "time": self._time,
            "x": None if self._x is None else list(self._x),
            "variables": {name: float(getattr(self, name)) for name, _, _ in INPUTS + PARAMETERS + OUTPUTS},
            "fixed": None if self._fixed is None else dict(self._fixed),
            "fault": self._fault,
        }

    def _set_fmu_state(self, state):
        try:
            problem = self._check_state(state)
            if problem is None:
                fixed = None if state["fixed"] is None else {k: float(v) for k, v in state["fixed"].items()}
                model = None if fixed is None else self._prepare(fixed)
                variables = {name: float(value) for name, value in state["variables"].items()}
                x = None if state["x"] is None else [float(v) for v in state["x"]]
                time, fault = float(state["time"]), state["fault"]
        except Exception as exc:  # noqa: BLE001 - never raise (see the module docstring)
            problem = f"{type(exc).__name__}: {exc}"
        if problem is not None:
            # The instance keeps its state; stepping is refused until a valid state is set
            # or the FMU is reset, so that the host notices.
            self._fault = f"the last fmi2SetFMUstate was refused: {problem}"
            self.log(self._fault, Fmi2Status.error)
            return
        for name, value in variables.items():
            setattr(self, name, value)
        self._time, self._x, self._fixed, self._model, self._fault = time, x, fixed, model, fault

    def _check_state(self, state):
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            return f"not a {STATE_FORMAT} state" + (f" ({state['error']})" if isinstance(state, dict)
                                                    and "error" in state else "")
        if state.get("guid") != self.guid:
            return f"the state belongs to another FMU build (guid {state.get('guid')!r}, this is {self.guid!r})"
        names = {name for name, _, _ in INPUTS + PARAMETERS + OUTPUTS}
        variables = state.get("variables")
        if not isinstance(variables, dict) or set(variables) != names:
            return "the state's variables do not match this FMU"
        bad = sorted(k for k, v in variables.items() if isinstance(v, bool) or not isinstance(v, (int, float)))
        if bad:
            return f"the state's variables {bad} are not numbers"
        x, fixed = state.get("x"), state.get("fixed")
        if (x is None) != (fixed is None) or (x is not None and not (
                isinstance(x, list) and len(x) == dynamics.N_STATE and all(finite(v) for v in x)
                and isinstance(fixed, dict) and set(fixed) == {n for n, _, _ in PARAMETERS}
                and all(finite(v) for v in fixed.values()))):
            return "the state vector or the parameters of the state are malformed"
        if state.get("fault") is not None and not isinstance(state.get("fault"), str):
            return "the state's fault field is malformed"
        if not finite(state.get("time")):
            return "the state's time is malformed"
        return None


