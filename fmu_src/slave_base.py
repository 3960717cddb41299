"""SlaveBase: the FMI 2.0 co-simulation life cycle every gearmodel pythonfmu slave shares.

A slave (the HelicalGearPair, the drivetrain components) declares its variables by its
FMU contract (``CONTRACT``, :mod:`gearmodel.fmu_contract`) and implements the hooks below;
the base owns the rest:

* the registration of the contract's variables in its order (inputs continuous, parameters fixed and
  exact, outputs continuous and calculated, in this order: the value references), their
  units and a complete ModelStructure in the model description;
* the FMI 2.0 co-simulation state machine (instantiated, initializationMode,
  stepComplete, stepFailed, terminated, error): a call its state does not allow, failed
  initialization, an unknown value reference or a refused FMU state is a logged error
  that puts the instance into the error state (``fmi_robust.RobustAccess``);
* ``fmi2DoStep``: the step checks (time, size, unchanged parameters, inputs), the step
  itself, and ``fmi2Discard`` with the state unchanged (state stepFailed) on any problem;
* robust ``fmi2GetReal``/``fmi2SetReal`` (nothing raises on a bad value reference);
* the FMU state as a JSON-able dict sealed with a SHA-256 checksum.

No Python exception ever leaves a slave: in pythonfmu 0.7 an exception becomes fmi2Fatal
and its C++ wrapper then frees the slave twice (``handle_py_exception`` and the
destructor both call ``cleanPyObject``), which crashes the host later. Nothing is logged
in ``__init__`` (pythonfmu would deliver it only with the next call, or to a destroyed
logger at fmi2FreeInstance).

Hooks (those without a default raise NotImplementedError):
:meth:`start_values`, :meth:`initialize_slave`, :meth:`take_step`, :meth:`fmu_state`,
:meth:`restore_fmu_state`; with defaults: :meth:`check_inputs`, :meth:`check_step`,
:meth:`step_failure`, :meth:`initialized`, :meth:`clear_initialization`,
:meth:`update_outputs_for_read`, :meth:`state_identity_problem`,
:meth:`edit_model_description`.

:class:`GearPairSlave` implements these hooks for the two gear-pair slaves (6-DOF and 3-D) over
a few model hooks of its own (the library's table, prepare, equilibrium, stepper, outputs).
"""
from __future__ import annotations

import json
import math
import os
from xml.etree.ElementTree import Element

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from .fmi_robust import (ERROR, INIT_MODE, INITIALIZED, INSTANTIATED, MACHINE_STATES, READABLE, STEP_COMPLETE,
                         STEP_FAILED, TERMINATED, RobustAccess, changed_parameter, complete_model_description, finite,
                         forget_resources_path, seal_problem, seal_state, step_problem)


class SlaveBase(RobustAccess, Fmi2Slave):
    """Base of a gearmodel slave: the FMI life cycle of its ``CONTRACT`` (module docstring)."""

    #: The slave's FMU contract (gearmodel.fmu_contract.Contract).
    CONTRACT = None

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        forget_resources_path(self.resources)
        self._time = 0.0
        self._fixed = None            # parameter values at initialization (None before it succeeded)
        self._machine = INSTANTIATED  # state of the FMI 2.0 co-simulation state machine
        self._fault = None            # why this instance is in the error state (the first error)
        starts = self.start_values()
        contract = self.CONTRACT
        for v in contract.inputs + contract.parameters:
            setattr(self, v.name, starts.get(v.name, math.nan))
        for v in contract.outputs:
            setattr(self, v.name, 0.0 if self._fault is None else math.nan)
        # in the contract's order: pythonfmu numbers the variables as they are registered, and the
        # value reference of a variable is its position in the contract (appended ones included)
        for v in contract.variables:
            if v.causality == "input":
                self._register_real(v.name, causality=Fmi2Causality.input,
                                    variability=Fmi2Variability.continuous, description=v.description)
                continue
            if v.causality == "parameter":
                self._register_real(v.name, causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed, initial=Fmi2Initial.exact,
                                    description=v.description)
                continue
            if v.type == "Integer":   # discrete: an Integer changes only at communication points
                self._register_integer(v.name, causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.calculated, description=v.description)
                continue
            self._register_real(v.name, causality=Fmi2Causality.output,
                                variability=Fmi2Variability.continuous,
                                initial=Fmi2Initial.calculated, description=v.description)
        self._real_names = {vr: var.name for vr, var in self.vars.items() if isinstance(var, Real)}

    # ------------------------------------------------------------------ hooks
    def start_values(self) -> dict:
        """``{name: start value}`` of the inputs and parameters (a missing one is NaN). Called
        in ``__init__`` before the registration; a slave that cannot start sets ``_fault``
        and ``_machine = ERROR`` here (its outputs are then NaN). Must not log or raise."""
        raise NotImplementedError(f"{type(self).__name__} must implement start_values")

    def initialize_slave(self):
        """fmi2ExitInitializationMode: validate the parameters, set the internal state, the
        outputs and ``_fixed``; a message naming the problem, or None."""
        raise NotImplementedError(f"{type(self).__name__} must implement initialize_slave")

    def initialized(self) -> None:
        """After a successful initialization (the instance is in stepComplete)."""

    def clear_initialization(self) -> None:
        """After a failed initialization: forget what :meth:`initialize_slave` set."""
        self._fixed = None

    def check_inputs(self):
        """A message naming the first input that is not a finite number, or None."""
        for v in self.CONTRACT.inputs:
            if not finite(getattr(self, v.name)):
                return f"input {v.name}={getattr(self, v.name)!r} {v.unit} is not a finite number"
        return None

    def check_step(self, t, h):
        """Why the step from ``t`` by ``h`` is refused, or None."""
        return step_problem(self._time, t, h) or changed_parameter(self, self._fixed) or self.check_inputs()

    def take_step(self, t, h):
        """Advance from ``t`` by ``h`` (checked) and commit the internal state and the
        outputs, or return a message (the state unchanged). The base then sets the time."""
        raise NotImplementedError(f"{type(self).__name__} must implement take_step")

    def step_failure(self, t, exc) -> str:
        """The message of a step that raised ``exc``."""
        return f"{type(exc).__name__}: {exc}"

    def update_outputs_for_read(self) -> None:
        """Before fmi2GetReal in a readable state (e.g. outputs with direct feedthrough)."""

    def fmu_state(self) -> dict:
        """The instance's whole state as a JSON-able dict (the base seals it)."""
        raise NotImplementedError(f"{type(self).__name__} must implement fmu_state")

    def state_identity_problem(self, state):
        """Why ``state`` (not yet checked against its seal) is not a state of this FMU, or None."""
        return None if isinstance(state, dict) else "not a state of this FMU"

    def restore_fmu_state(self, state):
        """Restore a sealed ``state`` except its ``machine`` and ``fault`` fields (the base
        sets them), or return why it is refused with the instance unchanged."""
        raise NotImplementedError(f"{type(self).__name__} must implement restore_fmu_state")

    def edit_model_description(self, root: Element) -> None:
        """Change pythonfmu's model description before the units and ModelStructure go in."""

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options=None) -> Element:
        """pythonfmu's description plus units and a complete ModelStructure (build time)."""
        root = super().to_xml({} if model_options is None else model_options)
        self.edit_model_description(root)
        contract = self.CONTRACT
        units = {v.name: v.unit for v in contract.inputs + contract.parameters + contract.outputs if v.type == "Real"}
        feedthrough = {v.name: v.depends for v in contract.outputs if v.depends}
        return complete_model_description(root, units, [v.name for v in contract.outputs], feedthrough)

    # ------------------------------------------------------------------ life cycle
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        if self._refused("fmi2SetupExperiment", (INSTANTIATED,)) is None:
            if finite(start_time):
                self._time = float(start_time)
            else:
                self._error(f"fmi2SetupExperiment: startTime={start_time!r} s is not finite")

    def enter_initialization_mode(self):
        if self._refused("fmi2EnterInitializationMode", (INSTANTIATED,)) is None:
            self._machine = INIT_MODE

    def exit_initialization_mode(self):
        if self._refused("fmi2ExitInitializationMode", (INIT_MODE,)) is not None:
            return
        try:
            problem = self.initialize_slave()
        except Exception as exc:  # noqa: BLE001 - never raise (module docstring)
            problem = f"{type(exc).__name__}: {exc}"
        if problem is None:
            self._machine = STEP_COMPLETE
            self.initialized()
            return
        self.clear_initialization()
        for v in self.CONTRACT.outputs:   # undefined: NaN, not provisional values or 0
            setattr(self, v.name, math.nan)
        self._error(f"fmi2ExitInitializationMode: initialization failed: {problem}")

    def do_step(self, current_time, step_size):
        if self._refused("fmi2DoStep", (STEP_COMPLETE,)) is not None:
            return False      # fmi2Discard; the error is logged, the instance in the error state
        try:
            problem = self.check_step(current_time, step_size)
            if problem is None:
                problem = self.take_step(current_time, step_size)
        except Exception as exc:  # noqa: BLE001 - never raise (module docstring)
            problem = self.step_failure(current_time, exc)
        if problem is not None:
            self.log(f"doStep discarded, state unchanged: {problem}", Fmi2Status.discard)
            self._machine = STEP_FAILED   # FMI 2.0: restore an FMU state or reset
            return False
        self._time = float(current_time) + float(step_size)
        return True

    def terminate(self):
        if self._refused("fmi2Terminate", (STEP_COMPLETE, STEP_FAILED)) is None:
            self._machine = TERMINATED

    # ------------------------------------------------------------------ variable access
    # pythonfmu's versions raise on an unknown value reference (a crash, see above).
    def get_real(self, vrs):
        if self._machine not in READABLE:
            self._refused("fmi2GetReal", READABLE)   # the values are returned all the same
        else:
            self.update_outputs_for_read()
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

    # ------------------------------------------------------------------ FMU state (JSON)
    def _get_fmu_state(self):
        try:
            return seal_state(self.fmu_state())
        except Exception as exc:  # noqa: BLE001 - never raise; a state fmi2SetFMUstate refuses
            self._error(f"fmi2GetFMUstate failed: {type(exc).__name__}: {exc}")
            return {"format": None, "error": f"fmi2GetFMUstate failed: {type(exc).__name__}: {exc}"}

    def _set_fmu_state(self, state):
        # Everything is checked before the state machine changes, and nothing raises: a
        # refused state leaves the instance as it was, in the error state (the host notices).
        try:
            problem = (self.state_identity_problem(state) or seal_problem(state)
                       or self.restore_fmu_state(state))
        except Exception as exc:  # noqa: BLE001 - never raise (module docstring)
            problem = f"{type(exc).__name__}: {exc}"
        if problem is not None:
            self._error(f"fmi2SetFMUstate: the state was refused: {problem}")
            return
        self._machine, self._fault = state["machine"], state["fault"]


def plain_file_name(name) -> bool:
    """A file name without any directory part (no separator, not '.' or '..')."""
    return (isinstance(name, str) and name not in ("", ".", "..") and "/" not in name and "\\" not in name
            and os.sep not in name and (os.altsep is None or os.altsep not in name) and "\0" not in name)


def build_number(key, value) -> float:
    """``value`` (from the build's JSON file) as a float; ValueError naming ``key`` if it is no number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{key}={value!r} is not a number")
    return float(value)


class GearPairSlave(SlaveBase):
    """The adapter both gear-pair slaves share (the 6-DOF ``helical_gear_pair.py`` and the
    3-D ``helical_gear_pair_3d.py``): the build's resources (``BUILD_INFO_FILE``: table,
    start values, torque limits, identity), the static equilibrium at initialization (also
    shown in initialization mode), the checked step, the outputs, and the FMU state.

    A slave sets ``BUILD_INFO_FILE``, ``STATE_FORMAT``, ``N_STATE`` and implements
    :meth:`load_mesh_table`, :meth:`prepare_model`, :meth:`equilibrium`, :meth:`advance_state`,
    :meth:`output_values` and, for its own parameter rules, :meth:`model_parameter_problem`.
    """

    BUILD_INFO_FILE = None
    STATE_FORMAT = None
    N_STATE = None

    # ------------------------------------------------------------------ model hooks
    def load_mesh_table(self, path, expected_hash):
        """The library's table read from ``path``, checked against ``expected_hash``."""
        raise NotImplementedError(f"{type(self).__name__} must implement load_mesh_table")

    def prepare_model(self, values):
        """The library's prepared model for the parameter values ``values`` ({name: float})."""
        raise NotImplementedError(f"{type(self).__name__} must implement prepare_model")

    def equilibrium(self, model, T1, omega1_start):
        """The library's static-equilibrium state vector under ``T1`` at ``omega1_start``."""
        raise NotImplementedError(f"{type(self).__name__} must implement equilibrium")

    def advance_state(self, model, x, current_time, step_size):
        """The library stepper's state after ``step_size`` from ``x`` (inputs T1, T2 held)."""
        raise NotImplementedError(f"{type(self).__name__} must implement advance_state")

    def output_values(self, s, model):
        """``{output name: value}`` at the finite state vector ``s`` (a list of floats)."""
        raise NotImplementedError(f"{type(self).__name__} must implement output_values")

    def output_values_at(self, s, model, variables):
        """:meth:`output_values` with the input values of ``variables`` ({name: float}, e.g. an FMU
        state's) instead of the instance's: for outputs with direct feedthrough. Default: the
        outputs do not depend on the inputs."""
        return self.output_values(s, model)

    def model_parameter_problem(self, values):
        """A message naming a parameter the contract's ranges admit but the slave does not, or None."""
        return None

    def internal_steps(self, model, dt):
        """(n, h, the most sub-steps one fmi2DoStep may take) of the library stepper for a
        communication step ``dt``, or None (no hint at initialization)."""
        return None

    # ------------------------------------------------------------------ resources
    def start_values(self):
        self._x = None            # state vector of the library (list of floats), None before init
        self._model = None        # the library's prepared model
        self._initialized = False  # fmi2ExitInitializationMode succeeded (x, model, fixed valid)
        self._init_stale = True   # outputs in initialization mode do not reflect the last fmi2SetReal
        self._info, self._table, self._torque_limit, starts = {}, None, {}, {}
        try:  # every read of the resources, the start values' conversion included
            with open(os.path.join(self.resources, self.BUILD_INFO_FILE), encoding="utf-8") as fh:
                info = json.load(fh)
            table_file = info["table_file"]
            if not plain_file_name(table_file):
                raise ValueError(f"table_file={table_file!r} is not a plain file name inside resources/")
            table = self.load_mesh_table(os.path.join(self.resources, table_file), info["table_hash"])
            # the build's start values and input limits; a variable the build does not name (one
            # with a start value of its own, e.g. the shafts' far ends) keeps the contract's start
            # and range
            limits = info["torque_limit"]
            torque_limit = {k.name: build_number(f"torque_limit.{k.name}", limits[k.name])
                            for k in self.CONTRACT.inputs if k.start is None or k.name in limits}
            starts = {v.name: build_number(f"{section}.{v.name}", info[section][v.name]
                                           if v.start is None or v.name in info[section] else v.start)
                      for section, variables in (("inputs", self.CONTRACT.inputs),
                                                 ("parameters", self.CONTRACT.parameters))
                      for v in variables}
            guid, description, version = (info[k] for k in ("guid", "description", "version"))
            if not all(isinstance(v, str) for v in (guid, description, version)):
                raise ValueError("guid, description and version must be strings")
            self._info, self._table, self._torque_limit = info, table, torque_limit
            self.guid, self.description, self.version = guid, description, version
        except Exception as exc:  # noqa: BLE001 - damaged resources: report, never raise
            # not logged here (see the module docstring): the calls that follow report it
            self._fault = (f"the FMU's resources are damaged ({self.BUILD_INFO_FILE} or the files it names): "
                           f"{type(exc).__name__}: {exc}")
            self._machine, starts = ERROR, {}
        return starts

    # ------------------------------------------------------------------ model description
    def edit_model_description(self, root):
        """The build's default experiment (build time only)."""
        experiment = root.find("DefaultExperiment")
        if experiment is not None:
            root.remove(experiment)
        experiment = Element("DefaultExperiment", {k: repr(float(v)) for k, v in
                                                   self._info["default_experiment"].items()})
        root.insert(list(root).index(root.find("ModelVariables")), experiment)

    # ------------------------------------------------------------------ initialization
    def enter_initialization_mode(self):
        # Outputs read in initialization mode (libcosim propagates them before
        # fmi2ExitInitializationMode) show the static equilibrium of the values set so
        # far: recomputed on the first read after a change (get_real); exit recomputes it
        # with the final values and reports problems.
        super().enter_initialization_mode()
        if self._machine == INIT_MODE:
            self._init_stale = True

    def update_outputs_for_read(self):
        if self._machine == INIT_MODE and self._init_stale:
            self._init_stale = False
            try:
                self._initialize()
            except Exception:  # noqa: BLE001 - never raise; exit_initialization_mode reports
                pass

    def initialize_slave(self):
        return self._initialize()

    def initialized(self):
        self._initialized = True
        self._check_substep_limit()

    def clear_initialization(self):
        self._x, self._model, self._fixed = None, None, None

    def _check_substep_limit(self):
        """Warn if the default experiment's communication step needs more internal steps
        than one fmi2DoStep may take: such steps are discarded."""
        try:
            dt = float(self._info["default_experiment"]["stepSize"])
            n, sub, most = self.internal_steps(self._model, dt)
        except Exception:  # noqa: BLE001 - a hint only (also: no internal_steps hook)
            return
        if n > most:
            self.log(f"max_internal_step={self.max_internal_step!r} s: the default communication step of {dt!r} s "
                     f"needs {n} internal steps, more than the {most} one fmi2DoStep may take "
                     f"(steps of at most {most * sub:.6g} s are taken)", Fmi2Status.warning)

    def _initialize(self):
        values = {v.name: getattr(self, v.name) for v in self.CONTRACT.parameters}
        problem = self.parameter_problem(values) or self.check_inputs()
        if problem is not None:
            return problem
        try:
            model = self.prepare_model(values)
            x0 = self.equilibrium(model, self.T1, values["omega1_start"])
            outputs = self._outputs(x0, model)
        except ValueError as exc:   # the library's parameter validation names the parameter
            return f"parameter check of the library: {exc}"
        if outputs is None:
            return "the static equilibrium is not finite"
        self._model, self._fixed = model, values
        self._commit(x0, outputs)
        return None

    def parameter_problem(self, values):
        """A message naming the first invalid parameter of ``values``, or None."""
        for name, value in values.items():
            if not finite(value):
                return f"parameter {name}={value!r} must be a finite number"
        for variable in self.CONTRACT.parameters:   # the ranges both backends enforce
            problem = variable.problem(values[variable.name])
            if problem is not None:
                return problem
        problem = self.model_parameter_problem(values)
        if problem is not None:
            return problem
        mu_max = self._table.mu_max
        if not 0.0 <= values["mu"] <= mu_max:
            return f"parameter mu={values['mu']!r} is outside the mesh table's range [0, {mu_max}]"
        return None

    # ------------------------------------------------------------------ stepping
    def take_step(self, current_time, step_size):
        x_new = self.advance_state(self._model, self._x, current_time, step_size)
        outputs = self._outputs(x_new, self._model)
        if outputs is None:
            return (f"the step from t={current_time!r} s by {step_size!r} s diverged "
                    "(non-finite state); try a smaller max_internal_step")
        self._commit(x_new, outputs)
        return None

    def step_failure(self, current_time, exc):
        if isinstance(exc, ValueError):   # the library refuses the step (e.g. too many sub-steps)
            return f"the library stepper refused the step from t={current_time!r} s: {exc}"
        return f"the library stepper failed: {type(exc).__name__}: {exc}"

    def check_inputs(self):
        for v in self.CONTRACT.inputs:
            value, limit = getattr(self, v.name), self._torque_limit.get(v.name)
            if not finite(value):
                return f"input {v.name}={value!r} {v.unit} is not a finite number"
            if limit is None:   # no build limit: the contract's range
                problem = v.problem(value)
                if problem is not None:
                    return problem
            elif abs(value) > limit:
                return (f"input {v.name}={value!r} {v.unit} is beyond the model's range "
                        f"|{v.name}| <= {limit:.6g} {v.unit}")
        return None

    def _outputs(self, x, model, variables=None):
        """The output values for state ``x`` (with the inputs of ``variables``, default the
        instance's), or None if any is not finite."""
        s = x.tolist() if hasattr(x, "tolist") else [float(v) for v in x]
        if not all(map(math.isfinite, s)):
            return None
        values = self.output_values(s, model) if variables is None else self.output_values_at(s, model, variables)
        if not all(map(math.isfinite, values.values())):
            return None
        return values

    def _commit(self, x, outputs):
        self._x = x.tolist() if hasattr(x, "tolist") else [float(v) for v in x]
        for name, value in outputs.items():
            setattr(self, name, value)

    # ------------------------------------------------------------------ variable access
    def set_real(self, vrs, values):
        self._init_stale = True
        super().set_real(vrs, values)

    # ------------------------------------------------------------------ FMU state (JSON)
    def _variable_names(self):
        contract = self.CONTRACT
        return [v.name for v in contract.inputs + contract.parameters + contract.outputs]

    def fmu_state(self):
        initialized = self._initialized
        return {
            "format": self.STATE_FORMAT,
            "guid": self.guid if self._info else None,
            "machine": self._machine,
            "initialized": initialized,
            "time": self._time,
            "x": list(self._x) if initialized else None,
            "variables": {name: float(getattr(self, name)) for name in self._variable_names()},
            "fixed": dict(self._fixed) if initialized else None,
            "fault": self._fault,
        }

    def state_identity_problem(self, state):
        if self._table is None:
            return f"this instance cannot take any state: {self._fault}"
        if not isinstance(state, dict) or state.get("format") != self.STATE_FORMAT:
            return (f"not a {self.STATE_FORMAT} state" + (f" ({state['error']})" if isinstance(state, dict)
                                                          and "error" in state else ""))
        if state.get("guid") != self.guid:
            return f"the state belongs to another FMU build (guid {state.get('guid')!r}, this is {self.guid!r})"
        return None

    def restore_fmu_state(self, state):
        problem, restored = self._check_state(state)
        if problem is not None:
            # The instance keeps its state and is in the error state (stepping is refused
            # until a valid state is set or the FMU is reset), so that the host notices.
            return problem
        variables, time, x, fixed, model = restored
        for name, value in variables.items():
            setattr(self, name, value)
        self._time, self._x, self._fixed, self._model = time, x, fixed, model
        self._initialized = state["initialized"]
        self._init_stale = True
        return None

    def _check_state(self, state):
        """(None, (variables, time, x, fixed, model)) for a sealed state of this FMU build
        (:meth:`state_identity_problem`) this instance can be in, else (the reason, None).
        Nothing is assigned."""
        names = self._variable_names()
        variables = state.get("variables")
        if not isinstance(variables, dict) or set(variables) != set(names):
            return "the state's variables do not match this FMU", None
        bad = sorted(k for k, v in variables.items() if isinstance(v, bool) or not isinstance(v, (int, float)))
        if bad:
            return f"the state's variables {bad} are not numbers", None
        machine, initialized, fault = state.get("machine"), state.get("initialized"), state.get("fault")
        if machine not in MACHINE_STATES or not isinstance(initialized, bool):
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
        parameters = {v.name for v in self.CONTRACT.parameters}
        if not (isinstance(x, list) and len(x) == self.N_STATE and all(finite(v) for v in x)
                and isinstance(fixed, dict) and set(fixed) == parameters
                and all(finite(v) for v in fixed.values())):
            return "the state vector or the parameters of the state are malformed", None
        x, fixed = [float(v) for v in x], {k: float(v) for k, v in fixed.items()}
        problem = self.parameter_problem(fixed)
        if problem is not None:
            return f"the state's parameters are invalid: {problem}", None
        changed = sorted(k for k, v in fixed.items() if variables[k] != v)
        if changed:
            return f"the state's parameters {changed} differ from their values at initialization", None
        model = self._model if self._model is not None and self._fixed == fixed else self.prepare_model(fixed)
        outputs = self._outputs(x, model, variables)
        if outputs is None:
            return "the outputs of the state vector are not finite", None
        wrong = sorted(k for k, v in outputs.items() if variables[k] != v)
        if wrong:
            return f"the state's outputs {wrong} do not follow from its state vector", None
        return None, (variables, float(time), x, fixed, model)
