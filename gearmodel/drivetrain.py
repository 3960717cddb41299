"""Drivetrain co-simulation: component FMUs, assemblies of FMUs and a fixed-step master.

Three layers:

1. **Component FMUs** (``fmu_src/components/``): :func:`build_component_fmus` builds the
   ``InductionMotor``, ``TorsionalSpringDamper`` and ``InertiaLoad`` FMUs (pythonfmu),
   each bundled as a package named after the hash of its sources, like the gear FMU
   (:mod:`gearmodel.fmu_build`, whose entry-module work-around for pythonfmu 0.7 is reused).
2. **Assemblies and the master** (:class:`Assembly`, :func:`simulate`): instances of FMUs
   with start values and output-to-input connections, run by a fixed-step master on
   fmpy's ``FMU2Slave`` API.
3. **The drivetrain** (:class:`DrivetrainParameters`, :func:`drivetrain_assembly`,
   :func:`two_stage_assembly`, :func:`steady_state`): motor -> input shaft -> gear FMU
   -> output shaft -> load, started at its predicted operating point, and the steady-state
   checks (speed ratio, power balance with the mesh friction loss).

Causality (Modelica Standard Library FMU adaptors, ``GeneralTorqueToAngleAdaptor`` /
``GeneralAngleToTorqueAdaptor``): inertia-like blocks (motor, gear pair, load) take
torques and give angles and speeds; spring-dampers (shafts) take angles and speeds and
give torques::

    motor.phi,w ──> shaft_in.phi_a,w_a      shaft_in.tau ──> motor.tau, gear.T1
    gear.theta1,omega1 ──> shaft_in.phi_b,w_b
    gear.theta2,omega2 ──> shaft_out.phi_a,w_a   shaft_out.tau ──> gear.T2, load.tau
    load.phi,w ──> shaft_out.phi_b,w_b

Coupling order of the master (:func:`simulate`)
-----------------------------------------------
Fixed communication step h, communication points t_n = t_0 + n h.

* ``"jacobi"`` (default): at t_n every input holds the value of its source output at
  t_n; all instances step [t_n, t_n + h] (in the listed order, which does not matter);
  then all outputs are read and copied to the inputs. This is the scheme of libcosim's
  fixed-step algorithm and of ``fmpy.ssp.simulate_ssp``. A spring-damper's torque read
  after its step is the torque of the angles at t_n, so the coupled inertias see it one
  step late: the coupling adds a negative damping of about k h to a shaft of stiffness
  k (a delayed spring force k x(t - h) ~ k x - k h x'; Benedikt, Watzenig & Hofer,
  Math. Comput. Model. Dyn. Syst. 19 (2013) 451-470). :class:`DrivetrainParameters`
  therefore requires the shaft damping d >= 2 k h.
* ``"gauss-seidel"``: the instances step one after the other in the listed order; each
  takes its inputs from the latest outputs (already at t_n + h for instances stepped
  before it in this communication step).

Initial inputs (``initial_inputs``):

* ``"outputs"`` (default): after every instance has left initialization mode, every input
  is set from its source output, repeated until the direct-feedthrough chains (shaft
  torques) have propagated: the first step starts from the initialized outputs.
* ``"zero"``: every connected input is 0 during the first step, which is what
  ``fmpy.ssp.simulate_ssp`` does (its connector values start at 0.0); with it the master
  reproduces that run exactly.

libcosim propagates values already in initialization mode, where the gear FMU still shows
zeros (it computes its static equilibrium at fmi2ExitInitializationMode); its first step
therefore starts from slightly different inputs (see :mod:`gearmodel.ssp`).
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import shutil
import sys
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

import gearmodel
from gearmodel import fmu_build, fmu_contract

COMPONENT_DIR = next((p for p in (Path(gearmodel.__file__).resolve().parent / "fmu_src" / "components",
                                  fmu_build.REPO_ROOT / "fmu_src" / "components") if p.is_dir()),
                     fmu_build.REPO_ROOT / "fmu_src" / "components")
#: model name -> source file of the component slave (in fmu_src/components/).
COMPONENTS = {
    "InductionMotor": "induction_motor.py",
    "TorsionalSpringDamper": "torsional_spring_damper.py",
    "InertiaLoad": "inertia_load.py",
}
COMMON_SOURCE = "fmi_common.py"


# ============================================================================ component FMUs
def build_component_fmu(model: str, out_dir) -> Path:
    """Build ``<out_dir>/<model>.fmu`` for a model of :data:`COMPONENTS`; return its path.

    The slave, :mod:`fmi_common` and the shared ``fmu_src/fmi_robust.py`` are bundled as the
    package ``gmcomp_<tag>`` (tag: 12
    hex digits of the SHA-256 of the sources and the pythonfmu version), with
    ``gearmodel.fmu_build.ENTRY_MODULE`` as pythonfmu's entry module.
    """
    from pythonfmu import FmuBuilder
    from pythonfmu import __version__ as pythonfmu_version

    if model not in COMPONENTS:
        raise ValueError(f"model={model!r} is not a component; allowed: {', '.join(COMPONENTS)}")
    slave = (COMPONENT_DIR / COMPONENTS[model]).read_text(encoding="utf-8")
    common = (COMPONENT_DIR / COMMON_SOURCE).read_text(encoding="utf-8")
    robust = fmu_build.ROBUST_SOURCE.read_text(encoding="utf-8")
    contract = Path(fmu_contract.__file__).read_text(encoding="utf-8")
    tag = hashlib.sha256(json.dumps([model, slave, common, robust, contract, pythonfmu_version]).encode()
                         ).hexdigest()[:12]
    package, entry = f"gmcomp_{tag}", f"{model.lower()}_{tag}"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gm_component_") as tmp:
        stage = Path(tmp)
        pkg = stage / package
        pkg.mkdir()
        (pkg / "__init__.py").write_text(f'"""gearmodel drivetrain component {model}, build {tag}."""\n')
        (pkg / "fmi_common.py").write_text(common, encoding="utf-8")
        (pkg / "fmi_robust.py").write_text(robust, encoding="utf-8")
        (pkg / "fmu_contract.py").write_text(contract, encoding="utf-8")
        (pkg / "slave.py").write_text(slave, encoding="utf-8")
        script = stage / f"{entry}.py"
        script.write_text(fmu_build.ENTRY_MODULE.format(model=model, tag=tag, package=package), encoding="utf-8")
        tmp_fmu = out_dir / f".{model}.{os.getpid()}.fmu"
        saved_path = list(sys.path)
        try:
            FmuBuilder.build_FMU(script, dest=tmp_fmu, project_files=[pkg],
                                 needsExecutionTool=True, canHandleVariableCommunicationStepSize=True,
                                 canInterpolateInputs=False, canBeInstantiatedOnlyOncePerProcess=False,
                                 canGetAndSetFMUstate=True, canSerializeFMUstate=True)
        finally:
            sys.path[:] = saved_path
            for name in [n for n in sys.modules if n in (entry, package) or n.startswith(package + ".")]:
                del sys.modules[name]
        final = out_dir / f"{model}.fmu"
        os.replace(tmp_fmu, final)
    return final


def build_component_fmus(out_dir, backend: str = "auto") -> dict:
    """Build all component FMUs into ``out_dir``: ``{model: path}``.

    ``backend`` as for :func:`gearmodel.fmu_build.build_fmu`: ``native`` (C, from
    :mod:`gearmodel.fmu_native`), ``pythonfmu`` or ``auto`` (native where a C compiler is
    found). Both have the variables of :mod:`gearmodel.fmu_contract` and agree bit for bit.
    """
    if fmu_build.resolve_backend(backend) == "native":
        from gearmodel.fmu_native import build_component_fmu as build_native
        return {model: build_native(model, out_dir) for model in COMPONENTS}
    return {model: build_component_fmu(model, out_dir) for model in COMPONENTS}


# ============================================================================ assemblies
def _check_name(what, name):
    if not (isinstance(name, str) and name.isidentifier()):
        raise ValueError(f"{what}={name!r} must be an identifier (letters, digits, underscores)")


@dataclass(frozen=True)
class Instance:
    """One FMU instance of an assembly: ``name``, the ``.fmu`` path and start values
    (``{variable: value}``, SI units, set before initialization)."""

    name: str
    fmu: str
    start: dict = field(default_factory=dict)

    def __post_init__(self):
        _check_name("instance name", self.name)
        object.__setattr__(self, "fmu", str(self.fmu))
        object.__setattr__(self, "start", {str(k): float(v) for k, v in dict(self.start).items()})
        for key, value in self.start.items():
            if not math.isfinite(value):
                raise ValueError(f"start value {self.name}.{key}={value!r} must be finite")


@dataclass(frozen=True)
class Assembly:
    """FMU instances and connections ``(source 'inst.output', target 'inst.input')``.

    Every input is the target of at most one connection. No instance name may be the
    prefix of another (``fmpy.ssp`` assigns parameters by name prefix).
    """

    instances: tuple
    connections: tuple
    name: str = "assembly"

    def __post_init__(self):
        object.__setattr__(self, "instances", tuple(self.instances))
        object.__setattr__(self, "connections", tuple((str(a), str(b)) for a, b in self.connections))
        _check_name("assembly name", self.name)
        names = [i.name for i in self.instances]
        if len(set(names)) != len(names):
            raise ValueError(f"instance names {names} are not unique")
        for a in names:
            for b in names:
                if a != b and b.startswith(a):
                    raise ValueError(f"instance name {a!r} is a prefix of {b!r} (not allowed, see Assembly)")
        targets = set()
        for src, dst in self.connections:
            for end in (src, dst):
                inst, _, var = end.partition(".")
                if inst not in names or not var:
                    raise ValueError(f"connection end {end!r} must be 'instance.variable' of a known instance")
            if dst in targets:
                raise ValueError(f"input {dst!r} is the target of more than one connection")
            targets.add(dst)

    def instance(self, name) -> Instance:
        return next(i for i in self.instances if i.name == name)


class _Log(list):
    """The FMUs' log lines ("instance: message"), and the instances that logged an error."""

    def __init__(self):
        super().__init__()
        self.errors = []


def _callbacks(messages):
    from fmpy.fmi2 import defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    def log(env, name, status, category, message):
        messages.append(f"{name.decode(errors='replace')}: {message.decode(errors='replace')}")
        if status >= 3:   # fmi2Error or fmi2Fatal: remembered per instance (see _Instances)
            messages.errors.append(name.decode(errors="replace"))

    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(log)
    cb.allocateMemory = defaultCallbacks.allocateMemory
    cb.freeMemory = defaultCallbacks.freeMemory
    return cb


class _Instances:
    """The instantiated FMUs of an assembly (context manager: frees them and their files)."""

    def __init__(self, assembly: Assembly, start_time: float):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        self.messages = _Log()
        self._callbacks = _callbacks(self.messages)
        self._tmp = tempfile.mkdtemp(prefix="gm_master_")
        self.slaves, self.vr, self.outputs, self.inputs = {}, {}, {}, {}
        unzipped = {}
        try:
            for inst in assembly.instances:
                if inst.fmu not in unzipped:
                    md = read_model_description(inst.fmu)
                    unzipped[inst.fmu] = (md, extract(inst.fmu, unzipdir=os.path.join(self._tmp, inst.name)))
                md, unzip = unzipped[inst.fmu]
                variables = {v.name: v for v in md.modelVariables}
                for key in inst.start:
                    if key not in variables or variables[key].causality not in ("parameter", "input"):
                        raise ValueError(f"start value {inst.name}.{key}: {Path(inst.fmu).name} has no "
                                         "parameter or input of that name")
                self.vr[inst.name] = {n: v.valueReference for n, v in variables.items()}
                self.outputs[inst.name] = [n for n, v in variables.items() if v.causality == "output"]
                self.inputs[inst.name] = [n for n, v in variables.items() if v.causality == "input"]
                slave = FMU2Slave(guid=md.guid, unzipDirectory=unzip,
                                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=inst.name)
                slave.instantiate(callbacks=self._callbacks, loggingOn=True)
                self.slaves[inst.name] = slave
                slave.setupExperiment(startTime=start_time)
                if inst.start:
                    slave.setReal([self.vr[inst.name][k] for k in inst.start], list(inst.start.values()))
                slave.enterInitializationMode()
            for src, dst in assembly.connections:
                for end, kinds in ((src, self.outputs), (dst, self.inputs)):
                    inst, _, var = end.partition(".")
                    if var not in kinds[inst]:
                        raise ValueError(f"connection end {end!r}: {inst} has no "
                                         f"{'output' if kinds is self.outputs else 'input'} {var!r}")
            from fmpy.fmi1 import FMICallException
            for name, slave in self.slaves.items():
                try:
                    slave.exitInitializationMode()
                except FMICallException as exc:   # a native FMU refuses invalid parameters here
                    why = self.messages[-1] if self.messages else "no message"
                    raise RuntimeError(f"instance {name}: fmi2ExitInitializationMode failed ({exc}): {why}") from None
                if name in self.messages.errors:    # a pythonfmu FMU can only log it (it returns OK)
                    why = next(m for m in reversed(self.messages) if m.startswith(f"{name}: "))
                    raise RuntimeError(f"instance {name}: initialization failed: {why}")
        except Exception:
            self.close()
            raise

    def get(self, name, variables):
        return self.slaves[name].getReal([self.vr[name][v] for v in variables])

    def set(self, name, variables, values):
        if variables:
            self.slaves[name].setReal([self.vr[name][v] for v in variables], list(values))

    def step(self, name, t, h):
        from fmpy.fmi1 import FMICallException

        try:
            self.slaves[name].doStep(currentCommunicationPoint=t, communicationStepSize=h)
        except FMICallException as exc:
            why = self.messages[-1] if self.messages else "no message"
            raise RuntimeError(f"instance {name}: fmi2DoStep at t={t!r} s failed ({exc}): {why}") from None

    def close(self):
        for slave in self.slaves.values():
            # separately: an instance in the error state refuses fmi2Terminate (FMI 2.0) but
            # must still be freed
            for call in (slave.terminate, slave.freeInstance):
                try:
                    call()
                except Exception:  # noqa: BLE001 - best effort clean-up
                    pass
        self.slaves = {}
        shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


#: How the master sets the connected inputs for the first step (module docstring).
INITIAL_INPUTS = ("outputs", "zero")


def simulate(assembly: Assembly, stop_time: float, step: float, start_time: float = 0.0,
             coupling: str = "jacobi", initial_inputs: str = "outputs", record=None,
             progress: bool = False) -> np.ndarray:
    """Run ``assembly`` from ``start_time`` to ``stop_time`` [s] with the fixed
    communication step ``step`` [s] (coupling order: module docstring).

    Returns a structured array with ``time`` [s] and one column ``'inst.var'`` per recorded
    output (default: every output of every instance), one row per communication point
    t_0 ... t_N, N = round((stop_time - start_time) / step).
    """
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ValueError(f"step={step!r} s must be finite and > 0")
    if not (math.isfinite(stop_time) and stop_time > start_time):
        raise ValueError(f"stop_time={stop_time!r} s must be finite and > start_time={start_time!r} s")
    if coupling not in ("jacobi", "gauss-seidel"):
        raise ValueError(f"coupling={coupling!r}; allowed: jacobi, gauss-seidel")
    if initial_inputs not in INITIAL_INPUTS:
        raise ValueError(f"initial_inputs={initial_inputs!r}; allowed: {', '.join(INITIAL_INPUTS)}")
    n_steps = int(round((stop_time - start_time) / step))
    order = [i.name for i in assembly.instances]
    feeds = {n: [(s, d.partition(".")[2]) for s, d in assembly.connections if d.partition(".")[0] == n]
             for n in order}
    sources = {n: sorted({s.partition(".")[2] for s, _ in assembly.connections if s.partition(".")[0] == n})
               for n in order}

    def propagate(fmus, values):
        """Copy outputs to inputs until the outputs no longer change (direct feedthrough)."""
        def read_all():
            for name in order:
                values.update({f"{name}.{v}": x for v, x in zip(sources[name], fmus.get(name, sources[name]))})

        read_all()
        for _ in range(len(order) + 1):
            for name in order:
                if feeds[name]:
                    fmus.set(name, [v for _, v in feeds[name]], [values[s] for s, _ in feeds[name]])
            before = dict(values)
            read_all()
            if values == before:
                break

    with _Instances(assembly, start_time) as fmus:
        columns = list(record) if record is not None else [f"{n}.{v}" for n in order for v in fmus.outputs[n]]
        for col in columns:
            inst, _, var = col.partition(".")
            if inst not in fmus.outputs or var not in fmus.outputs[inst]:
                raise ValueError(f"record {col!r} is not an output of the assembly")
        # what to read from each instance after its step: recorded and connected outputs
        needed = {n: sorted({c.partition(".")[2] for c in columns if c.partition(".")[0] == n}
                            | {s.partition(".")[2] for s, _ in assembly.connections if s.partition(".")[0] == n})
                  for n in order}
        values = {}

        def read(name):
            values.update({f"{name}.{v}": x for v, x in zip(needed[name], fmus.get(name, needed[name]))})

        def write(name, zero=False):
            if feeds[name]:
                fmus.set(name, [v for _, v in feeds[name]], [0.0 if zero else values[s] for s, _ in feeds[name]])

        for name in order:
            read(name)
        if initial_inputs == "zero":
            for name in order:
                write(name, zero=True)
        else:
            propagate(fmus, values)
            for name in order:
                read(name)
        rows = np.empty((n_steps + 1, len(columns) + 1))
        rows[0] = [start_time] + [values[c] for c in columns]
        bar = _progress(n_steps, progress, f"co-simulation of {assembly.name}")
        try:
            for k in range(n_steps):
                t = start_time + k * step
                if coupling == "jacobi":
                    for name in order:
                        fmus.step(name, t, step)
                    for name in order:
                        read(name)
                    for name in order:
                        write(name)
                else:
                    for name in order:
                        write(name)
                        fmus.step(name, t, step)
                        read(name)
                rows[k + 1, 0] = start_time + (k + 1) * step
                rows[k + 1, 1:] = [values[c] for c in columns]
                if bar is not None and (k + 1) % 100 == 0:
                    bar.update(100)
        finally:
            if bar is not None:
                bar.close()
    return _structured(["time"] + columns, rows)


def _structured(names, rows) -> np.ndarray:
    out = np.empty(rows.shape[0], dtype=[(n, float) for n in names])
    for i, n in enumerate(names):
        out[n] = rows[:, i]
    return out


def _progress(total, enabled, desc):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is in the plots/test extras
        return None
    return tqdm(total=total, desc=desc, unit="step", mininterval=0.5)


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
    table (``resources/mesh_table.npz``, checked against the build's hash) and the
    library's :func:`gearmodel.dynamics.prepare` for the FMU's parameters updated by
    ``parameters`` - the same call the slave makes at initialization."""
    import zipfile

    from fmpy import read_model_description

    from gearmodel import dynamics
    from gearmodel.mesh_table import load_table

    md = read_model_description(str(fmu))
    start = {v.name: float(v.start) for v in md.modelVariables if v.start is not None}
    unknown = sorted(set(parameters or {}) - set(start))
    if unknown:
        raise ValueError(f"gear parameter(s) {unknown} are not parameters or inputs of {Path(fmu).name}")
    start.update({k: float(v) for k, v in (parameters or {}).items()})
    with zipfile.ZipFile(fmu) as zf, tempfile.TemporaryDirectory(prefix="gm_gear_") as tmp:
        info = json.loads(zf.read(f"resources/{fmu_build.BUILD_INFO_FILE}"))
        table_file = info.get("table_file") if isinstance(info, dict) else None
        # as the slave: a plain file name inside resources/ (no directory part, no ..)
        if not (isinstance(table_file, str) and table_file not in ("", ".", "..")
                and not any(c in table_file for c in "/\\\0")):
            raise ValueError(f"{Path(fmu).name}: table_file={table_file!r} in resources/{fmu_build.BUILD_INFO_FILE} "
                             "is not a plain file name inside resources/")
        path = Path(tmp) / "table.npz"
        path.write_bytes(zf.read(f"resources/{table_file}"))
        table = load_table(path, expected_hash=info["table_hash"])
    kwargs = {k: start[k] for k in fmu_build.DYNAMIC_PARAMETERS}
    if start["omega1_start"] > 0:
        kwargs["omega1"] = start["omega1_start"]
    model = dynamics.prepare(table, dynamics.DynamicParameters(**kwargs))
    return GearInfo(str(fmu), start, model, model.rb2 / model.rb1)


def initial_outputs(fmu, start: dict) -> dict:
    """Outputs of an FMU right after initialization with the start values ``start``."""
    inst = Instance("probe", fmu, start)
    with _Instances(Assembly((inst,), (), name="probe"), 0.0) as fmus:
        names = fmus.outputs["probe"]
        return dict(zip(names, fmus.get("probe", names)))


# ============================================================================ drivetrain parameters
#: Largest communication step times the highest natural frequency of a coupled gear FMU.
#: Measured with the default drivetrain (paper gear set, f_max = 2576 Hz): stable at
#: step = 7e-5 s (0.18), unstable (growing mesh-mode vibration, contact loss) at 8.5e-5 s
#: (0.22); 0.13 keeps a factor 1.4 on the step. The default step 5e-5 s gives 0.129.
MAX_STEP_FREQUENCY = 0.13


def _check_step(gear: GearInfo, step: float, what: str) -> None:
    f = gear.model.f_max
    if step * f > MAX_STEP_FREQUENCY:
        raise ValueError(f"step={step!r} s is too long for {what} (highest natural frequency {f:.6g} Hz): "
                         f"step * f_max = {step * f:.3g} must be <= {MAX_STEP_FREQUENCY} "
                         f"(use step <= {MAX_STEP_FREQUENCY / f:.3g} s)")

def _positive(obj, name, lo=0.0, hi=math.inf, unit="", lo_open=True):
    value = getattr(obj, name)
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name}={value!r} must be a number")
    ok = math.isfinite(value) and (value > lo if lo_open else value >= lo) and value < hi
    if not ok:
        raise ValueError(f"{name}={value!r} {unit} is outside the allowed range "
                         f"{'(' if lo_open else '['}{lo}, {hi})".replace("  ", " "))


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
    shaft (2e5 N m/rad, 100 N m s/rad); both satisfy d >= 2 k h (module docstring). The
    assemblies also require step * f_max <= :data:`MAX_STEP_FREQUENCY` for every gear FMU
    (f_max its highest natural frequency): the pinion's speed, an input of the shaft, carries
    the mesh mode, and a damper torque fed back one step late excites it.
    """

    omega1: float = 31.56
    torque: float = 1000.0
    motor: MotorParameters = MotorParameters()
    input_shaft: ShaftParameters = ShaftParameters(2e4, 10.0)
    output_shaft: ShaftParameters = ShaftParameters(2e5, 100.0)
    load: LoadParameters = LoadParameters()
    gear: dict = field(default_factory=dict)
    step: float = 5e-5

    def __post_init__(self):
        _positive(self, "omega1", hi=1e4, unit="rad/s")
        _positive(self, "torque", hi=1e7, unit="N m")
        _positive(self, "step", hi=1.0, unit="s")
        for name, kind in (("motor", MotorParameters), ("input_shaft", ShaftParameters),
                           ("output_shaft", ShaftParameters), ("load", LoadParameters)):
            if not isinstance(getattr(self, name), kind):
                raise ValueError(f"{name} must be a {kind.__name__}, not {type(getattr(self, name)).__name__}")
        for name in ("input_shaft", "output_shaft"):
            s = getattr(self, name)
            if s.d < 2.0 * s.k * self.step:
                raise ValueError(f"{name}.d={s.d!r} N m s/rad is below 2 k h = {2.0 * s.k * self.step:.6g} "
                                 f"N m s/rad: the explicit coupling at step={self.step!r} s would be unstable "
                                 "(reduce step or k, or raise d)")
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
            "max_internal_step": p.step / 4}


def _shaft_start(s: ShaftParameters) -> dict:
    return {"k": s.k, "d": s.d, "phi_rel0": 0.0}


def _load_start(p: DrivetrainParameters, op: dict, phi0: float, w0: float) -> dict:
    return {"J": p.load.J, "k_v": op["k_v"], "k_q": op["k_q"], "phi_start": phi0, "w_start": w0,
            "max_internal_step": p.step / 4}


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
    gear = gear_info(gear_fmu, {**params.gear, "omega1_start": params.omega1})
    _check_step(gear, params.step, "the gear FMU")
    op = params.operating_point(gear)
    from gearmodel import dynamics

    if start == "rest":
        t1 = params.motor.starting_torque
        w1, wl = 0.0, 0.0
        t2 = dynamics.mean_load_torque(gear.model, t1)
    else:
        t1, t2, w1, wl = op["T1"], op["T2"], op["omega1"], op["omega_load"]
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
    if intermediate_shaft.d < 2.0 * intermediate_shaft.k * params.step:
        raise ValueError(f"intermediate_shaft.d={intermediate_shaft.d!r} N m s/rad is below "
                         f"2 k h = {2.0 * intermediate_shaft.k * params.step:.6g} N m s/rad")
    g1 = gear_info(gear_fmu_1, {**params.gear, "omega1_start": params.omega1})
    t_mid = dynamics.mean_load_torque(g1.model, params.torque)
    w_mid = params.omega1 / g1.ratio
    g2 = gear_info(gear_fmu_2, {**(gear_2 or {}), "omega1_start": w_mid})
    _check_step(g1, params.step, "gear stage 1")
    _check_step(g2, params.step, "gear stage 2")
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
    """
    t = res["time"]
    if not (0 < window <= 0.5 * (t[-1] - t[0])):
        raise ValueError(f"window={window!r} s must be in (0, {0.5 * (t[-1] - t[0]):.4g}] s: at most half of "
                         "the simulated time, so that the run-up before it has settled")
    sel = t >= t[-1] - window - 1e-12
    w = res[sel]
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
    out["dE_dt"] = e / dur
    out["residual"] = out["P_em"] - out["P_load"] - out["P_friction"] - out["P_shaft_damping"] - out["dE_dt"]
    out["residual_rel_friction"] = out["residual"] / out["P_friction"]
    out["efficiency"] = out["P_load"] / out["P_em"]
    return out
