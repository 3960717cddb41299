"""HelicalGearPair: FMI 2.0 co-simulation slave of a helical gear pair (pythonfmu 0.7).

The slave is a thin adapter. It owns nothing physical: the mesh-stiffness table and
the 6-DOF bending-torsion-axial dynamics are the library's (``mesh_table.py`` and
``dynamics.py`` of :mod:`gearmodel`). ``build_fmu.py`` bundles them, and this file as
``slave.py``, into the FMU's ``resources/`` as one package whose name is unique to
the build (``gearmodel_rt_<hash>``), with this file's ``gearmodel`` imports rewritten
to bundle-relative ones (``fmu_build.bundle_source``): two FMUs built from different
gear sets or code versions run side by side in one interpreter, and an installed
:mod:`gearmodel` is never imported by an FMU. In place (``gearmodel.fmu_src``) the
module imports the library itself (tests, tools). The FMI life cycle is
:class:`slave_base.SlaveBase`'s. pythonfmu's entry module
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

Shafts (parameters ``k_shaft_in``, ``d_shaft_in``, ``k_shaft_out``, ``d_shaft_out``; all 0: no
shafts, everything as without them). The far ends ``phi_in``, ``w_in``, ``phi_out``, ``w_out`` are
inputs known at the time they were set and moving at their speeds: phi_far(t) = phi_in +
w_in (t - t_set). The age a = t - t_set of the far-end inputs is kept in the library state
vector's x[12] (:data:`FAR_END_AGE`: the speed regulator's integrator, which this FMU never
uses, its load being an input), so that the FMU state holds it and nothing new: an
fmi2SetReal of any far-end input sets a = 0 (and updates ``tau_in``, ``tau_out``: direct
feedthrough); fmi2DoStep over dt starts the library stepper from the far ends at age a
(``dynamics.advance(..., far_ends=...)``, exact for their affine motion) and ends with
a + dt; the outputs ``tau_in``, ``tau_out`` are ``dynamics.shaft_torques`` with the far ends
at age a (after a step: extrapolated to its end; after a set: the values set). The static
equilibrium at initialization twists the input shaft by the far end's start values
(``dynamics.static_equilibrium(..., far_ends=...)``, age 0).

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

from gearmodel import dynamics
from gearmodel.fmu_contract import (GEAR_PAIR_DYNAMIC_PARAMETERS, GEAR_PAIR_FAR_ENDS, GEAR_PAIR_MESH_OUTPUTS,
                                    GEAR_PAIR_STATE_OUTPUTS, HELICAL_GEAR_PAIR)
from gearmodel.mesh_table import load_table
from .fmi_robust import STEP_COMPLETE
from .slave_base import GearPairSlave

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
#: The far-end inputs (phi_in, w_in, phi_out, w_out), in the order of the library's far_ends.
FAR_ENDS = GEAR_PAIR_FAR_ENDS
#: Index in the state vector of the far-end inputs' age [s] (with shafts; module docstring):
#: the library's speed-regulator integrator xi, unused by the FMU (its load torque is an input).
FAR_END_AGE = 12


class HelicalGearPair(GearPairSlave):
    """Helical gear pair with friction-modulated mesh stiffness, 6 DOF (y, z, theta per gear).

    The FMI life cycle is :class:`slave_base.SlaveBase`'s, the resources, initialization,
    step checks and FMU state :class:`slave_base.GearPairSlave`'s; this class names the
    library's table, prepare, static equilibrium, stepper and outputs."""

    CONTRACT = HELICAL_GEAR_PAIR
    BUILD_INFO_FILE = BUILD_INFO_FILE
    STATE_FORMAT = STATE_FORMAT
    N_STATE = dynamics.N_STATE

    def load_mesh_table(self, path, expected_hash):
        return load_table(path, expected_hash=expected_hash)

    def model_parameter_problem(self, values):
        if values["max_internal_step"] <= 0:
            return f"parameter max_internal_step={values['max_internal_step']!r} s must be > 0"
        return None

    def prepare_model(self, values):
        kwargs = {k: values[k] for k in DYNAMIC_PARAMETERS}
        if values["omega1_start"] != 0:
            kwargs["omega1"] = abs(values["omega1_start"])  # nominal speed: sets the internal step limit
        return dynamics.prepare(self._table, dynamics.DynamicParameters(**kwargs))

    def equilibrium(self, model, T1, omega1_start):
        if not model.params.has_shafts:
            return dynamics.static_equilibrium(model, None, T1, omega1_start)
        # the far ends at their start values (age 0: the equilibrium's x[FAR_END_AGE] is 0)
        far = tuple(getattr(self, n) for n in FAR_ENDS)
        return dynamics.static_equilibrium(model, None, T1, omega1_start, far_ends=far)

    def internal_steps(self, model, dt):
        n, h = dynamics.internal_step(model, dt, self.max_internal_step)
        return n, h, dynamics.MAX_SUBSTEPS

    def advance_state(self, model, x, current_time, step_size):
        if not model.params.has_shafts:
            return dynamics.advance(x, current_time, step_size, self.T1, self.T2, model,
                                    max_step=self.max_internal_step)
        x = list(x)
        age, x[FAR_END_AGE] = x[FAR_END_AGE], 0.0   # the library's xi: 0, as without shafts
        x_new = dynamics.advance(x, current_time, step_size, self.T1, self.T2, model, max_step=self.max_internal_step,
                                 far_ends=far_ends_at_age(lambda n: getattr(self, n), age))
        x_new[FAR_END_AGE] = age + step_size
        return x_new

    def output_values(self, s, model):
        return self.output_values_at(s, model, None)

    def output_values_at(self, s, model, variables):
        values = {name: s[i] for name, i in STATE_OUTPUTS.items()}
        values.update(zip(MESH_OUTPUTS, dynamics.mesh_output_values(s, model)))
        if model.params.has_shafts:   # tau_in, tau_out with the far ends at their age
            get = (lambda n: getattr(self, n)) if variables is None else variables.__getitem__
            values["tau_in"], values["tau_out"] = dynamics.shaft_torques(s, model,
                                                                       far_ends_at_age(get, s[FAR_END_AGE]))
        else:
            values["tau_in"] = values["tau_out"] = 0.0
        return values

    def set_real(self, vrs, values):
        machine = self._machine
        super().set_real(vrs, values)
        # a far-end input set after a step: known now (age 0), and the shaft torques follow it
        if (machine == STEP_COMPLETE and self._machine == STEP_COMPLETE and self._x is not None
                and self._model.params.has_shafts and not _FAR_END_VRS.isdisjoint(vrs)):
            self._x[FAR_END_AGE] = 0.0
            self.tau_in, self.tau_out = dynamics.shaft_torques(self._x, self._model,
                                                               tuple(getattr(self, n) for n in FAR_ENDS))


#: Value references of the far-end inputs.
_FAR_END_VRS = frozenset(HELICAL_GEAR_PAIR.value_reference(n) for n in FAR_ENDS)


def far_ends_at_age(get, age):
    """(phi_in + w_in age, w_in, phi_out + w_out age, w_out): the far ends ``get(name)`` extrapolated
    over their age [s]."""
    phi_in, w_in, phi_out, w_out = (get(n) for n in FAR_ENDS)
    return (phi_in + w_in * age, w_in, phi_out + w_out * age, w_out)
