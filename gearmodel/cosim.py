"""Assemblies of FMUs and a fixed-step co-simulation master on fmpy's ``FMU2Slave`` API.

:class:`Assembly`: instances of FMUs (:class:`Instance`) with start values and
output-to-input connections. :func:`simulate` runs one with a fixed communication step;
:func:`initial_outputs` reads an FMU's outputs right after its initialization, and
:func:`structured_result` builds the structured result arrays (also used by
:mod:`gearmodel.ssp` for its runners). The drivetrain assemblies are built in
:mod:`gearmodel.drivetrain`.

Coupling order of the master (:func:`simulate`)
-----------------------------------------------
Fixed communication step h, communication points t_n = t_0 + n h.

* ``"jacobi"`` (default): at t_n every input holds the value of its source output at
  t_n; all instances step [t_n, t_n + h] (in the listed order, which does not matter);
  then all outputs are read and copied to the inputs. This is the scheme of libcosim's
  fixed-step algorithm and of ``fmpy.ssp.simulate_ssp``. A spring-damper's torque read
  after its step is the torque of the angles at t_n, so the coupled inertias see it one
  step late and hold it over their next step: a lag of 3h/2 on average, a negative damping
  of about 1.5 k h on a shaft of stiffness k (a delayed spring force
  k x(t - tau) ~ k x - k tau x'; Benedikt, Watzenig & Hofer, Math. Comput. Model. Dyn. Syst.
  19 (2013) 451-470; exact bound: docs/drivetrain.md, "Stability of the coupling").
  :class:`gearmodel.drivetrain.DrivetrainParameters` therefore requires the shaft
  damping d >= 2 k h.
* ``"jacobi-feedthrough"``: Jacobi with the direct feedthrough resolved at every
  communication point (FMI 2.0, section 4.2.1: a master may set inputs and get the
  outputs that depend on them directly at the same communication point): after all
  instances stepped, the outputs of the instances without feedthrough (the rotors) are
  read, the direct-feedthrough instances (the spring-dampers, as declared in their
  ModelStructure) get their inputs and are read in dependency order, and then the other
  instances get theirs. Every input held over [t_n, t_n + h] is then the value at t_n: the
  delay of the torque is the zero-order hold's h/2 instead of 3h/2. The same FMI calls as
  ``"jacobi"`` per step, in another order; stable for d > k h / 2 and, for the paper
  drivetrain, not limited by the mesh mode (docs/drivetrain.md, "Stability of the
  coupling"; benchmarks/study_coupling.py). Not available in libcosim.
* ``"gauss-seidel"``: the instances step one after the other in the listed order; each
  takes its inputs from the latest outputs (already at t_n + h for instances stepped
  before it in this communication step).

The stepping loop calls the FMUs' ``fmi2DoStep`` / ``fmi2GetReal`` / ``fmi2SetReal``
directly with arguments prepared once (:class:`_Wires`): per step of the five-FMU
drivetrain about 10-20 us of master overhead (docs/drivetrain.md).
:func:`gearmodel.ssp.simulate_libcosim` runs an assembly with libcosim instead (Jacobi only).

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

import atexit
import io
import math
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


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


_UNZIPPED = {}                  # SHA-256 of an FMU's bytes, and (path, size, mtime) -> (model description, directory)
_DESCRIPTIONS = {}              # (path, size, mtime) -> model description (read from the archive)
_UNZIP_LOCK = threading.Lock()
_UNZIP_ROOT = []                # the process's private extraction directory, made on first use


def _remove_unzip_root():
    for root in _UNZIP_ROOT:
        shutil.rmtree(root, ignore_errors=True)


def unzipped(fmu) -> tuple:
    """``(model description, directory)`` of an FMU, extracted once per process: only what
    running it needs (``modelDescription.xml``, ``binaries/<this platform>/``,
    ``resources/``), into a private temporary directory (``tempfile.mkdtemp``, mode 0700)
    removed when the process exits. Keyed by the SHA-256 of the FMU's bytes (remembered for
    the file's path, size and modification time), so a rebuilt FMU at the same path is
    extracted afresh; repeated runs (benchmarks, parameter studies) do not pay for the
    extraction again."""
    import hashlib
    import zipfile

    from fmpy import platform, read_model_description

    path = Path(fmu).resolve()
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)   # a file rewritten in place gets a new mtime
    with _UNZIP_LOCK:
        if key in _UNZIPPED:
            return _UNZIPPED[key]
        data = path.read_bytes()
        digest = hashlib.sha256(data).hexdigest()
        if digest in _UNZIPPED:
            _UNZIPPED[key] = _UNZIPPED[digest]
            return _UNZIPPED[key]
        if not _UNZIP_ROOT:
            _UNZIP_ROOT.append(tempfile.mkdtemp(prefix="gm_master_"))
            atexit.register(_remove_unzip_root)
        folder = os.path.join(_UNZIP_ROOT[0], digest[:16])
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            keep = [m for m in zf.namelist() if m == "modelDescription.xml" or m.startswith("resources/")
                    or m.startswith(f"binaries/{platform}/")]
            for member in keep:
                if member.startswith("/") or ".." in Path(member).parts:
                    raise ValueError(f"{fmu}: archive member {member!r} points outside the FMU's directory")
            zf.extractall(folder, members=keep)
        _UNZIPPED[digest] = _UNZIPPED[key] = (read_model_description(os.path.join(folder, "modelDescription.xml")),
                                              folder)
        return _UNZIPPED[key]


def model_description(fmu):
    """The fmpy model description of an FMU archive, read once per process (keyed by the file's
    path, size and modification time, so that a rebuilt FMU is read afresh); only
    ``modelDescription.xml`` is read, nothing is extracted."""
    from fmpy import read_model_description

    path = Path(fmu).resolve()
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    with _UNZIP_LOCK:
        if key not in _DESCRIPTIONS:
            _DESCRIPTIONS[key] = read_model_description(str(path))
        return _DESCRIPTIONS[key]


class _Instances:
    """The instantiated FMUs of an assembly (context manager: frees them)."""

    def __init__(self, assembly: Assembly, start_time: float):
        from fmpy.fmi2 import FMU2Slave

        self.messages = _Log()
        self._callbacks = _callbacks(self.messages)
        self.slaves, self.vr, self.outputs, self.inputs, self.feedthrough = {}, {}, {}, {}, {}
        try:
            for inst in assembly.instances:
                md, unzip = unzipped(inst.fmu)
                variables = {v.name: v for v in md.modelVariables}
                for key in inst.start:
                    if key not in variables or variables[key].causality not in ("parameter", "input"):
                        raise ValueError(f"start value {inst.name}.{key}: {Path(inst.fmu).name} has no "
                                         "parameter or input of that name")
                self.vr[inst.name] = {n: v.valueReference for n, v in variables.items()}
                # the master couples and records Real variables (an Integer output such as the
                # gear pair's contact_state is neither connected nor recorded)
                self.outputs[inst.name] = [n for n, v in variables.items()
                                           if v.causality == "output" and v.type == "Real"]
                self.inputs[inst.name] = [n for n, v in variables.items() if v.causality == "input" and v.type == "Real"]
                # direct feedthrough (ModelStructure): the inputs some output depends on; no
                # dependency list means "depends on all"
                through = set()
                for u in md.outputs:
                    through |= set(self.inputs[inst.name]) if u.dependencies is None else \
                        {d.name for d in u.dependencies if d.causality == "input"}
                self.feedthrough[inst.name] = through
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

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


#: How the master sets the connected inputs for the first step (module docstring).
INITIAL_INPUTS = ("outputs", "zero")
#: Coupling orders of :func:`simulate` (module docstring).
COUPLINGS = ("jacobi", "jacobi-feedthrough", "gauss-seidel")


def _feedthrough_order(assembly: Assembly, fmus: _Instances) -> list:
    """The direct-feedthrough instances in an order in which each one's feedthrough sources
    come before it; ``ValueError`` for an algebraic loop (a cycle of feedthrough instances)."""
    # an instance is a feedthrough instance of this assembly if a connected input of it reaches
    # an output directly (the gear pair's tau_in from phi_in is, its T1 is not)
    connected = {d for _, d in assembly.connections}
    ft = [i.name for i in assembly.instances
          if any(f"{i.name}.{u}" in connected for u in fmus.feedthrough[i.name])]
    # n comes after the feedthrough instances that feed one of its feedthrough inputs
    after = {n: {s.partition(".")[0] for s, d in assembly.connections
                 if d.partition(".")[0] == n and d.partition(".")[2] in fmus.feedthrough[n]
                 and s.partition(".")[0] in ft} for n in ft}
    done = []
    while len(done) < len(ft):
        ready = [n for n in ft if n not in done and after[n] <= set(done)]
        if not ready:
            raise ValueError(f"instances {sorted(set(ft) - set(done))} form an algebraic loop of direct "
                             "feedthrough: coupling='jacobi-feedthrough' cannot order them")
        done += ready
    return done


class _Wires:
    """The master's connected and recorded values in one buffer of doubles, and the FMI
    calls of the stepping loop on it, through the FMUs' own functions (``dll[name]``, all
    arguments but the times built once as ctypes objects) rather than fmpy's per-call list
    conversions and logging: the same calls with the same values as :class:`_Instances`'
    methods. :meth:`schedule` returns one communication step as a list of such calls."""

    def __init__(self, fmus: _Instances, order, needed, feeds, values):
        import ctypes

        names = [f"{n}.{v}" for n in order for v in needed[n]]
        self.slot = {c: i for i, c in enumerate(names)}
        self._buf = (ctypes.c_double * max(1, len(names)))(*[values[c] for c in names])
        self.values = np.frombuffer(self._buf, dtype=np.float64)
        self._messages = fmus.messages
        self._calls = {}
        self.time = (ctypes.c_double(), ctypes.c_double())   # t_n and h of the step being taken
        offset = 0
        for n in order:
            dll = fmus.slaves[n].dll
            comp = ctypes.c_void_p(fmus.slaves[n].component)
            # new function objects (fmpy's own are left as they are), no argtypes: every
            # argument is passed as a ready ctypes object, the times as the shared self.time
            do_step, get, put = dll["fmi2DoStep"], dll["fmi2GetReal"], dll["fmi2SetReal"]
            do_step.restype = get.restype = put.restype = ctypes.c_int
            n_out = len(needed[n])
            out_vr = (ctypes.c_uint32 * max(1, n_out))(*[fmus.vr[n][v] for v in needed[n]])
            out = ctypes.c_void_p(ctypes.addressof(self._buf) + 8 * offset)
            offset += n_out
            in_vars = [v for _, v in feeds[n]]
            in_vr = (ctypes.c_uint32 * max(1, len(in_vars)))(*[fmus.vr[n][v] for v in in_vars])
            in_val = (ctypes.c_double * max(1, len(in_vars)))()
            gather = [(j, self.slot[s]) for j, (s, _) in enumerate(feeds[n])]
            self._calls[n] = {"step": self._step(n, do_step, comp),
                              "read": self._transfer(n, get, comp, out_vr, n_out, out, None),
                              "write": self._transfer(n, put, comp, in_vr, len(in_vars), in_val, gather)}

    def _fail(self, status, name, what):
        why = self._messages[-1] if self._messages else "no message"
        raise RuntimeError(f"instance {name}: {what} failed (status {status}): {why}")

    def _step(self, name, do_step, comp):
        import ctypes

        t_c, h_c = self.time
        true = ctypes.c_int(1)   # noSetFMUStatePriorToCurrentPoint

        def step(t, h):
            status = do_step(comp, t_c, h_c, true)
            if status > 1:   # fmi2Discard, fmi2Error, fmi2Fatal (fmi2Warning passes, as in fmpy)
                self._fail(status, name, f"fmi2DoStep at t={t!r} s")
        return step

    def _transfer(self, name, call, comp, vr, n, buffer, gather):
        import ctypes

        if not n:
            return None
        size = ctypes.c_size_t(n)
        what = "fmi2SetReal" if gather else "fmi2GetReal"
        source = self._buf

        def transfer(t, h):
            if gather is not None:   # a loop over ctypes items: faster than numpy for a few values
                for j, i in gather:
                    buffer[j] = source[i]
            status = call(comp, vr, size, buffer)
            if status > 1:
                self._fail(status, name, what)
        return transfer

    def schedule(self, coupling: str, order, feedthrough) -> list:
        """One communication step as a list of calls ``f(t, h)`` (module docstring)."""
        def calls(pairs):
            return [self._calls[n][kind] for kind, n in pairs if self._calls[n][kind] is not None]

        t_c, h_c = self.time

        def set_time(t, h):
            t_c.value, h_c.value = t, h

        if coupling == "gauss-seidel":
            return [set_time] + calls((kind, n) for n in order for kind in ("write", "step", "read"))
        steps = [("step", n) for n in order]
        if coupling == "jacobi":
            return [set_time] + calls(steps + [("read", n) for n in order] + [("write", n) for n in order])
        rest = [n for n in order if n not in feedthrough]
        return [set_time] + calls(steps + [("read", n) for n in rest]
                                  + [(kind, n) for n in feedthrough for kind in ("write", "read")]
                                  + [("write", n) for n in rest])


def simulate(assembly: Assembly, stop_time: float, step: float, start_time: float = 0.0,
             coupling: str = "jacobi", initial_inputs: str = "outputs", record=None,
             progress: bool = False) -> np.ndarray:
    """Run ``assembly`` from ``start_time`` to ``stop_time`` [s] with the fixed
    communication step ``step`` [s] (coupling order: module docstring).

    Returns a structured array with ``time`` [s] and one column ``'inst.var'`` per recorded
    output (default: every Real output of every instance), one row per communication point
    t_0 ... t_N, N = round((stop_time - start_time) / step).
    """
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ValueError(f"step={step!r} s must be finite and > 0")
    if not (math.isfinite(stop_time) and stop_time > start_time):
        raise ValueError(f"stop_time={stop_time!r} s must be finite and > start_time={start_time!r} s")
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling={coupling!r}; allowed: {', '.join(COUPLINGS)}")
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
        for name in order:
            values.update({f"{name}.{v}": x for v, x in zip(needed[name], fmus.get(name, needed[name]))})
        if initial_inputs == "zero":
            for name in order:
                fmus.set(name, [v for _, v in feeds[name]], [0.0] * len(feeds[name]))
        else:
            propagate(fmus, values)
            for name in order:
                values.update({f"{name}.{v}": x for v, x in zip(needed[name], fmus.get(name, needed[name]))})
        wires = _Wires(fmus, order, needed, feeds, values)
        schedule = wires.schedule(coupling, order, _feedthrough_order(assembly, fmus)
                                  if coupling == "jacobi-feedthrough" else [])
        # every value after every step (one vector copy), the recorded columns picked at the end
        store = np.empty((n_steps + 1, wires.values.size))
        store[0] = wires.values
        values = wires.values
        bar = _progress(n_steps, progress, f"co-simulation of {assembly.name}")
        try:
            for k in range(n_steps):
                t = start_time + k * step
                for call in schedule:
                    call(t, step)
                store[k + 1] = values
                if bar is not None and (k + 1) % 100 == 0:
                    bar.update(100)
        finally:
            if bar is not None:
                bar.close()
        rows = np.empty((n_steps + 1, len(columns) + 1))
        rows[:, 0] = start_time + np.arange(n_steps + 1) * step
        rows[:, 1:] = store[:, [wires.slot[c] for c in columns]]
    return structured_result(["time"] + columns, rows)


def structured_result(names, rows) -> np.ndarray:
    """A structured array with one float column per name of ``names`` from the 2-D array
    ``rows`` (one column of ``rows`` per name, in order): the result format of
    :func:`simulate` and of the runners of :mod:`gearmodel.ssp`."""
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


def initial_outputs(fmu, start: dict) -> dict:
    """Outputs of an FMU right after initialization with the start values ``start``."""
    inst = Instance("probe", fmu, start)
    with _Instances(Assembly((inst,), (), name="probe"), 0.0) as fmus:
        names = fmus.outputs["probe"]
        return dict(zip(names, fmus.get("probe", names)))
