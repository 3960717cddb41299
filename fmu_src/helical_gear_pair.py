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
The slave follows the FMI 2.0 co-simulation state machine (instantiated,
initializationMode, stepComplete, stepFailed, terminated, error), as the native backend.

* ``fmi2SetupExperiment``      remembers the start time.
* ``fmi2EnterInitializationMode`` starts initialization mode: outputs read in it show the
  static equilibrium of the values set so far (recomputed after every fmi2SetReal).
* ``fmi2ExitInitializationMode`` validates the parameters (the library's
  ``DynamicParameters``), puts the pair in static equilibrium under ``T1`` at
  ``omega1_start`` and computes the outputs. Invalid parameters: a logged error, the
  outputs read NaN, and the instance is in the error state.
* ``fmi2DoStep``               checks the step (time, size, inputs), calls the library
  stepper ``advance`` with internal sub-steps of at most ``max_internal_step`` (at most
  ``dynamics.MAX_SUBSTEPS`` of them) and commits the result only if it is finite. Any
  problem: a logged message naming it and ``fmi2Discard`` with the state unchanged (the
  instance is then in stepFailed: restore an FMU state or reset).
* ``fmi2Get/SetFMUstate``, ``fmi2(De)SerializeFMUstate``: the whole internal state
  (state machine, time, state vector, inputs, parameters) as a JSON-able dict with a
  SHA-256 checksum; a state is restored only if its outputs follow from its state vector.

No Python exception ever leaves this class. In pythonfmu 0.7 an exception becomes
fmi2Fatal *and* its C++ wrapper then releases the slave's class and instance twice
(``handle_py_exception`` and the destructor both call ``cleanPyObject``), which crashes
the host later. The only status other than fmi2OK a slave can return is ``fmi2Discard``
(``do_step`` returning False). Where the native backend returns fmi2Error (an unknown
value reference, setting an output or a fixed parameter, a call its state does not allow,
failed initialization, a refused FMU state), this slave logs the error and enters the
error state, in which every ``fmi2DoStep`` returns fmi2Discard naming the first error
(``fmi_robust.RobustAccess``).

Log messages reach the host only with logging enabled (``loggingOn`` at
instantiation or ``fmi2SetDebugLogging``): pythonfmu filters them otherwise. Nothing is
logged in ``__init__``: pythonfmu delivers messages after each call except
fmi2Instantiate and fmi2Reset, and one still queued at fmi2FreeInstance reaches a logger
the wrapper has already destroyed (a crash). Damaged resources are reported by the
calls that follow. Every file the slave reads is named in ``resources/gearpair_build.json``
and must be a plain file name inside ``resources/``.
"""
from __future__ import annotations

import json
import math
import os
from xml.etree.ElementTree import Element

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from . import dynamics
from .fmi_robust import (ERROR, INIT_MODE, INITIALIZED, INSTANTIATED, MACHINE_STATES, READABLE, STEP_COMPLETE,
                         STEP_FAILED, TERMINATED, RobustAccess, changed_parameter, complete_model_description, finite,
                         forget_resources_path, seal_problem, seal_state, step_problem)
from .fmu_contract import (GEAR_PAIR_DYNAMIC_PARAMETERS, GEAR_PAIR_MESH_OUTPUTS, GEAR_PAIR_STATE_OUTPUTS,
                           HELICAL_GEAR_PAIR)
from .mesh_table import load_table

BUILD_INFO_FILE = "gearpair_build.json"
STATE_FORMAT = "HelicalGearPair-state/2"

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



def _plain_file_name(name) -> bool:
    """A file name without any directory part (no separator, not '.' or '..')."""
    return (isinstance(name, str) and name not in ("", ".", "..") and "/" not in name and "\\" not in name
            and os.sep not in name and (os.altsep is None or os.altsep not in name) and "\0" not in name)


def _number(key, value) -> float:
    """``value`` (from gearpair_build.json) as a float; ValueError naming ``key`` if it is no number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key}={value!r} is not a number")
    return float(value)


class HelicalGearPair(RobustAccess, Fmi2Slave):
    """Helical gear pair with friction-modulated mesh stiffness, 6 DOF (y, z, theta per gear)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        forget_resources_path(self.resources)
        self._time = 0.0
        self._x = None            # state vector of the library (list of floats), None before init
        self._model = None        # the library's prepared model (table + DynamicParameters)
        self._fixed = None        # parameter values at initialization (fixed variability)
        self._machine = INSTANTIATED  # state of the FMI 2.0 co-simulation state machine
        self._fault = None        # why this instance is in the error state (the first error)
        self._initialized = False  # fmi2ExitInitializationMode succeeded (x, model, fixed valid)
        self._warned_coast = False  # the coast-flank warning is logged once per instance
        self._init_stale = True   # outputs in initialization mode do not reflect the last fmi2SetReal
        self._info, self._table, self._torque_limit, starts = {}, None, {}, {}
        try:  # every read of the resources, the start values' conversion included
            with open(os.path.join(self.resources, BUILD_INFO_FILE), encoding="utf-8") as fh:
                info = json.load(fh)
            table_file = info["table_file"]
            if not _plain_file_name(table_file):
                raise ValueError(f"table_file={table_file!r} is not a plain file name inside resources/")
            table = load_table(os.path.join(self.resources, table_file), expected_hash=info["table_hash"])
            torque_limit = {k: _number(f"torque_limit.{k}", info["torque_limit"][k]) for k in ("T1", "T2")}
            starts = {name: _number(f"{section}.{name}", info[section][name])
                      for section, variables in (("inputs", INPUTS), ("parameters", PARAMETERS))
                      for name, _, _ in variables}
            guid, description, version = (info[k] for k in ("guid", "description", "version"))
            if not all(isinstance(v, str) for v in (guid, description, version)):
                raise ValueError("guid, description and version must be strings")
            self._info, self._table, self._torque_limit = info, table, torque_limit
            self.guid, self.description, self.version = guid, description, version
        except Exception as exc:  # noqa: BLE001 - damaged resources: report, never raise
            # not logged here (see the module docstring): the calls that follow report it
            self._fault = (f"the FMU's resources are damaged ({BUILD_INFO_FILE} or the files it names): "
                           f"{type(exc).__name__}: {exc}")
            self._machine, starts = ERROR, {}
        for name, _, _ in INPUTS + PARAMETERS:
            setattr(self, name, starts.get(name, math.nan))
        for name, _, _ in OUTPUTS:
            setattr(self, name, 0.0 if self._fault is None else math.nan)
        for name, _, desc in INPUTS:
            self._register_real(name, causality=Fmi2Causality.input,
                                variability=Fmi2Variability.continuous, description=desc)
        for name, _, desc in PARAMETERS:
            self._register_real(name, causality=Fmi2Causality.parameter,
                                variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact,
                                description=desc)
        for name, _, desc in OUTPUTS:
            self._register_real(name, causality=Fmi2Causality.output,
                                variability=Fmi2Variability.continuous,
                                initial=Fmi2Initial.calculated, description=desc)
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
        if self._refused("fmi2SetupExperiment", (INSTANTIATED,)) is None:
            if finite(start_time):
                self._time = float(start_time)
            else:
                self._error(f"fmi2SetupExperiment: startTime={start_time!r} s is not finite")

    def enter_initialization_mode(self):
        # Outputs read in initialization mode (libcosim propagates them before
        # fmi2ExitInitializationMode) show the static equilibrium of the values set so
        # far: recomputed on the first read after a change (get_real); exit recomputes it
        # with the final values and reports problems.
        if self._refused("fmi2EnterInitializationMode", (INSTANTIATED,)) is None:
            self._machine, self._init_stale = INIT_MODE, True

    def _refresh_initial_outputs(self):
        self._init_stale = False
        try:
            self._initialize()
        except Exception:  # noqa: BLE001 - never raise; exit_initialization_mode reports
            pass

    def exit_initialization_mode(self):
        if self._refused("fmi2ExitInitializationMode", (INIT_MODE,)) is not None:
            return
        try:
            problem = self._initialize()
        except Exception as exc:  # noqa: BLE001 - never raise (see the module docstring)
            problem = f"{type(exc).__name__}: {exc}"
        if problem is None:
            self._machine, self._initialized = STEP_COMPLETE, True
            self._check_substep_limit()
            return
        # the outputs are undefined: NaN, not the last equilibrium or 0
        self._x, self._model, self._fixed = None, None, None
        for name, _, _ in OUTPUTS:
            setattr(self, name, math.nan)
        self._error(f"fmi2ExitInitializationMode: initialization failed: {problem}")

    def _check_substep_limit(self):
        """Warn if the default experiment's communication step needs more internal steps
        than one fmi2DoStep may take (dynamics.MAX_SUBSTEPS): such steps are discarded."""
        try:
            h = float(self._info["default_experiment"]["stepSize"])
            n, sub = dynamics.internal_step(self._model, h, self.max_internal_step)
        except Exception:  # noqa: BLE001 - a hint only
            return
        if n > dynamics.MAX_SUBSTEPS:
            self.log(f"max_internal_step={self.max_internal_step!r} s: the default communication step of {h!r} s "
                     f"needs {n} internal steps, more than the {dynamics.MAX_SUBSTEPS} one fmi2DoStep may take "
                     f"(steps of at most {dynamics.MAX_SUBSTEPS * sub:.6g} s are taken)", Fmi2Status.warning)

    def _initialize(self):
        values = {name: getattr(self, name) for name, _, _ in PARAMETERS}
        problem = self._parameter_problem(values) or self._check_inputs()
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

    def _parameter_problem(self, values):
        """A message naming the first invalid parameter of ``values``, or None."""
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
        return None

    def _prepare(self, values):
        """The library's prepared model for the parameter values ``values``."""
        kwargs = {k: values[k] for k in DYNAMIC_PARAMETERS}
        if values["omega1_start"] > 0:
            kwargs["omega1"] = values["omega1_start"]  # nominal speed: sets the internal step limit
        return dynamics.prepare(self._table, dynamics.DynamicParameters(**kwargs))

    # ------------------------------------------------------------------ stepping
    def do_step(self, current_time, step_size):
        if self._refused("fmi2DoStep", (STEP_COMPLETE,)) is not None:
            return False      # fmi2Discard; the error is logged, the instance in the error state
        try:
            problem = (step_problem(self._time, current_time, step_size) or changed_parameter(self, self._fixed)
                       or self._check_inputs())
            if problem is None:
                x_new = dynamics.advance(self._x, current_time, step_size, self.T1, self.T2,
                                         self._model, max_step=self.max_internal_step)
                outputs = self._outputs(x_new, self._model)
                if outputs is None:
                    problem = (f"the step from t={current_time!r} s by {step_size!r} s diverged "
                               "(non-finite state); try a smaller max_internal_step")
        except ValueError as exc:  # the library refuses the step (e.g. too many sub-steps)
            problem = f"the library stepper refused the step from t={current_time!r} s: {exc}"
        except Exception as exc:  # noqa: BLE001 - never raise (see the module docstring)
            problem = f"the library stepper failed: {type(exc).__name__}: {exc}"
        if problem is not None:
            self.log(f"doStep discarded, state unchanged: {problem}", Fmi2Status.discard)
            self._machine = STEP_FAILED   # FMI 2.0: restore an FMU state or reset
            return False
        self._commit(current_time + step_size, x_new, outputs)
        return True

    def terminate(self):
        if self._refused("fmi2Terminate", (STEP_COMPLETE, STEP_FAILED)) is None:
            self._machine = TERMINATED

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
        if self._machine == INIT_MODE:
            if self._init_stale:
                self._refresh_initial_outputs()
        elif self._machine not in READABLE:
            self._refused("fmi2GetReal", READABLE)   # the values are returned all the same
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
                self._error(f"fmi2GetReal: no Real variable has value reference {vr}")
                values.append(math.nan)
        return values

    def set_real(self, vrs, values):
        self._init_stale = True
        super().set_real(vrs, values)

    # ------------------------------------------------------------------ FMU state (JSON)
    def _get_fmu_state(self):
        initialized = self._initialized
        try:
            return seal_state({
                "format": STATE_FORMAT,
                "guid": self.guid if self._info else None,
                "machine": self._machine,
                "initialized": initialized,
                "time": self._time,
                "x": list(self._x) if initialized else None,
                "variables": {name: float(getattr(self, name)) for name, _, _ in INPUTS + PARAMETERS + OUTPUTS},
                "fixed": dict(self._fixed) if initialized else None,
                "fault": self._fault,
                "warned": self._warned_coast,
            })
        except Exception as exc:  # noqa: BLE001 - never raise; a state fmi2SetFMUstate refuses
            self._error(f"fmi2GetFMUstate failed: {type(exc).__name__}: {exc}")
            return {"format": None, "error": f"fmi2GetFMUstate failed: {type(exc).__name__}: {exc}"}

    def _set_fmu_state(self, state):
        try:
            problem, restored = self._check_state(state)
        except Exception as exc:  # noqa: BLE001 - never raise (see the module docstring)
            problem = f"{type(exc).__name__}: {exc}"
        if problem is not None:
            # The instance keeps its state and is in the error state (stepping is refused
            # until a valid state is set or the FMU is reset), so that the host notices.
            self._error(f"fmi2SetFMUstate: the state was refused: {problem}")
            return
        variables, time, x, fixed, model = restored
        for name, value in variables.items():
            setattr(self, name, value)
        self._time, self._x, self._fixed, self._model = time, x, fixed, model
        self._machine, self._fault, self._initialized = state["machine"], state["fault"], state["initialized"]
        self._warned_coast, self._init_stale = state["warned"], True

    def _check_state(self, state):
        """(None, (variables, time, x, fixed, model)) for a state this instance can be in,
        else (the reason, None). Nothing is assigned."""
        if self._table is None:
            return f"this instance cannot take any state: {self._fault}", None
        if not isinstance(state, dict) or state.get("format") != STATE_FORMAT:
            return (f"not a {STATE_FORMAT} state" + (f" ({state['error']})" if isinstance(state, dict)
                                                     and "error" in state else "")), None
        if state.get("guid") != self.guid:
            return (f"the state belongs to another FMU build (guid {state.get('guid')!r}, this is {self.guid!r})",
                    None)
        problem = seal_problem(state)
        if problem is not None:
            return problem, None
        names = [name for name, _, _ in INPUTS + PARAMETERS + OUTPUTS]
        variables = state.get("variables")
        if not isinstance(variables, dict) or set(variables) != set(names):
            return "the state's variables do not match this FMU", None
        bad = sorted(k for k, v in variables.items() if isinstance(v, bool) or not isinstance(v, (int, float)))
        if bad:
            return f"the state's variables {bad} are not numbers", None
        machine, initialized, fault = state.get("machine"), state.get("initialized"), state.get("fault")
        if machine not in MACHINE_STATES or not isinstance(initialized, bool) or not isinstance(state.get("warned"),
                                                                                                bool):
            return "the state's state-machine fields are malformed", None
        if (machine in INITIALIZED and not initialized) or (machine in (INSTANTIATED, INIT_MODE) and initialized):
            return f"the state's initialization flag does not match its state {machine}", None
        if (machine == ERROR) != isinstance(fault, str) or (fault is not None and not isinstance(fault, str)):
            return "the state's fault field is malformed", None
        time = state.get("time")
        if not finite(time):
            return "the state's time is malformed", None
        variables = {name: float(variables[name]) for name in names}
        x, fixed = state.get("x"), state.get("fixed")
        if not initialized:
            if x is not None or fixed is not None:
                return "the state vector or the parameters of an uninitialized state are malformed", None
            return None, (variables, float(time), None, None, None)
        if not (isinstance(x, list) and len(x) == dynamics.N_STATE and all(finite(v) for v in x)
                and isinstance(fixed, dict) and set(fixed) == {n for n, _, _ in PARAMETERS}
                and all(finite(v) for v in fixed.values())):
            return "the state vector or the parameters of the state are malformed", None
        x, fixed = [float(v) for v in x], {k: float(v) for k, v in fixed.items()}
        problem = self._parameter_problem(fixed)
        if problem is not None:
            return f"the state's parameters are invalid: {problem}", None
        changed = sorted(k for k, v in fixed.items() if variables[k] != v)
        if changed:
            return f"the state's parameters {changed} differ from their values at initialization", None
        model = self._model if self._model is not None and self._fixed == fixed else self._prepare(fixed)
        outputs = self._outputs(x, model)
        if outputs is None:
            return "the outputs of the state vector are not finite", None
        wrong = sorted(k for k, v in outputs.items() if variables[k] != v)
        if wrong:
            return f"the state's outputs {wrong} do not follow from its state vector", None
        return None, (variables, float(time), x, fixed, model)
