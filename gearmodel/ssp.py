"""SSP (System Structure and Parameterization 1.0) archives of FMU assemblies, their two
runners, and libcosim as the fast master of an assembly.

:func:`write_ssp` writes an :class:`gearmodel.cosim.Assembly` as an ``.ssp`` archive:
``SystemStructure.ssd`` (components, their connectors with units, connections, the unit
definitions, the default experiment) and the FMUs under ``resources/``. Every instance's
start values are an inline parameter set (``ssd:ParameterBindings/ssd:ParameterValues/
ssv:ParameterSet``), written with ``repr`` so that they round-trip exactly.
Modelica Association, "System Structure and Parameterization", version 1.0 (2019).

Two independent importers run the archive:

* :func:`run_fmpy` - ``fmpy.ssp.simulation.simulate_ssp`` (fmpy 0.3). What it does and
  does not do (read from its source): it validates the SSD against the SSP 1.0 schema,
  instantiates every component with fmpy's ``FMU2Slave`` and steps them with a fixed step
  in Jacobi order (all step, then all connections are copied). It **does not apply the
  SSD's ParameterBindings**: only a ``parameter_set`` argument is applied, by name prefix
  ``component.variable``. :func:`run_fmpy` therefore reads the bindings with fmpy's own
  ``read_ssd`` and passes them as that argument. Its connector values start at 0.0, so
  every connected input is 0 during the first step (the FMUs' initial outputs are never
  transferred); ``gearmodel.cosim.simulate(..., initial_inputs="zero")`` reproduces
  this. Its result rows carry the time at the *start* of each step with the values at its
  end; :func:`run_fmpy` returns them at the end time. It accumulates ``time += step``, so
  the stop time is passed half a step early to get exactly N steps.
* :func:`run_libcosim` - libcosim (Open Simulation Platform) through libcosimpy
  (``CosimExecution.from_ssp_file``), which reads the ``.ssp`` archive itself, applies the
  parameter bindings as initial values, propagates outputs to inputs already in
  initialization mode and steps with its fixed-step (Jacobi) algorithm; time is counted
  in integer ns. The gear FMU shows zero outputs until fmi2ExitInitializationMode, so
  only a start from rest is consistent there (``gearmodel.drivetrain.drivetrain_assembly``);
  its first step then differs from this package's master only by the gear's initial
  theta2 seen by the output shaft.

:func:`simulate_libcosim` runs an :class:`gearmodel.cosim.Assembly` with libcosim as the fast
master: :func:`libcosim_execution` writes a minimal ``SystemStructure.ssd`` of it (the FMUs by
``file:`` URI, no archive) into a private temporary directory, with libcosim's OSP annotation
``osp:FixedStepAlgorithm numWorkerThreads="0"``, and loads it with libcosim's SSP loader. The
slaves then step on the calling thread: libcosim's worker pool hands each slave's step to a
thread that waits by spinning (``utility::thread_pool``), which for FMUs whose step takes
microseconds costs more than the steps (the three-FMU drivetrain: 55-80 us per communication
step across cores, 25-31 us with the workers on one core, 12-15 us without workers). The
coupling is the same Jacobi step, so the results are bit for bit those of :func:`run_libcosim`
on the assembly's archive, and those of libcosim's default pool. Both record with libcosim's
time-series observer over one ``simulate_until`` call (:func:`libcosim_run`).

:func:`run_libcosim` runs an archive by its own algorithm when that has the step asked for (the
archives of :func:`write_ssp` carry the same annotation, no worker threads); at another step
libcosim's default algorithm has worker threads, and the run is inside
:func:`libcosim_on_one_core` (unless ``one_core=False``): it confines them to the calling
thread's core, where their spinning hand-off costs least.
"""
from __future__ import annotations

import contextlib
import math
import os
import zipfile
import zlib
from pathlib import Path
from xml.etree.ElementTree import Element, ParseError, SubElement, fromstring, tostring

import numpy as np

from gearmodel.cosim import Assembly, structured_result

#: The OSP annotation namespace of libcosim's SSP loader (its fixed-step algorithm settings).
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"
NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}


def _q(prefix, tag):
    return f"{prefix}:{tag}"


def _fmu_variables(path):
    from fmpy import read_model_description

    md = read_model_description(str(path))
    units = {}
    for u in md.unitDefinitions:
        units[u.name] = {k: getattr(u.baseUnit, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                         if u.baseUnit is not None and getattr(u.baseUnit, k)} if u.baseUnit else {}
    return {v.name: v for v in md.modelVariables}, units


def write_ssp(assembly: Assembly, path, stop_time: float, step: float, description: str = "") -> Path:
    """Write ``assembly`` as the SSP archive ``path`` (``.ssp``) and return its path.

    Connectors: every connected input and every Real output of each component (fmpy records
    the output connectors; the assemblies couple Real variables only). Each FMU file is stored once under ``resources/``.
    The default experiment carries libcosim's OSP annotation (its fixed step ``step`` without
    worker threads, :func:`libcosim_ssd`; for a step of whole nanoseconds), which libcosim uses
    when no step is given to it (e.g. ``cosim run``); other importers ignore it.
    """
    path = Path(path)
    if path.suffix != ".ssp":
        raise ValueError(f"path={str(path)!r} must end in .ssp")
    if not (math.isfinite(stop_time) and stop_time > 0 and math.isfinite(step) and 0 < step < stop_time):
        raise ValueError(f"stop_time={stop_time!r} s and step={step!r} s must satisfy 0 < step < stop_time")
    sources, info = {}, {}
    for inst in assembly.instances:
        if inst.fmu not in sources:
            name = Path(inst.fmu).name
            if name in {Path(s).name for s in sources.values()}:
                name = f"{inst.name}_{name}"
            sources[inst.fmu] = f"resources/{name}"
            info[inst.fmu] = _fmu_variables(inst.fmu)
    connected_inputs = {dst for _, dst in assembly.connections}

    root = Element(_q("ssd", "SystemStructureDescription"),
                   {"xmlns:ssd": NS["ssd"], "xmlns:ssc": NS["ssc"], "xmlns:ssv": NS["ssv"], "xmlns:osp": OSP_NS,
                    "version": "1.0", "name": assembly.name})
    system = SubElement(root, _q("ssd", "System"), name=assembly.name,
                        description=description or f"{assembly.name} (gearmodel)")
    elements = SubElement(system, _q("ssd", "Elements"))
    used_units = {}
    for inst in assembly.instances:
        variables, units = info[inst.fmu]
        comp = SubElement(elements, _q("ssd", "Component"), name=inst.name,
                          type="application/x-fmu-sharedlibrary", source=sources[inst.fmu])
        connectors = SubElement(comp, _q("ssd", "Connectors"))
        for name, var in variables.items():
            if var.type == "Real" and (var.causality == "output"
                                       or (var.causality == "input" and f"{inst.name}.{name}" in connected_inputs)):
                c = SubElement(connectors, _q("ssd", "Connector"), name=name, kind=var.causality,
                               **({"description": var.description} if var.description else {}))
                SubElement(c, _q("ssc", "Real"), **({"unit": var.unit} if var.unit else {}))
                if var.unit:
                    used_units[var.unit] = units.get(var.unit, {})
        _start_values(comp, inst.name, inst.start, {k: variables[k].unit for k in inst.start})
    _connections(system, assembly.connections)
    units_el = SubElement(root, _q("ssd", "Units"))
    for name, base in sorted(used_units.items()):
        u = SubElement(units_el, _q("ssc", "Unit"), name=name)
        SubElement(u, _q("ssc", "BaseUnit"), {k: str(v) for k, v in base.items()})
    experiment = SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(float(stop_time)))
    try:   # a step libcosim can take (whole nanoseconds)
        _osp_fixed_step(experiment, libcosim_steps(stop_time, step)[1])
    except ValueError:
        pass

    xml = b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".ssp.part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("SystemStructure.ssd", xml)
        for fmu, arc in sources.items():
            zf.write(fmu, arc)
    tmp.replace(path)
    return path


def read_bindings(ssp) -> dict:
    """The start values of the archive's inline parameter bindings, read with fmpy's
    ``read_ssd`` (which validates the SSD): ``{'component.variable': value}``."""
    from fmpy.ssp.ssd import find_components, read_ssd

    ssd = read_ssd(str(ssp))
    out = {}
    for comp in find_components(ssd.system):
        for binding in comp.parameterBindings:
            for pset in binding.parameterValues:
                for p in pset.parameters:
                    out[f"{comp.name}.{p.name}"] = float(p.value)
    return out


def run_fmpy(ssp, stop_time: float, step: float) -> np.ndarray:
    """Run the archive with ``fmpy.ssp.simulation.simulate_ssp`` (module docstring).

    Returns a structured array with ``time`` (the end of each step, t_1 ... t_N) and a
    column per connector ``'component.connector'``.
    """
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import Parameter, ParameterSet

    n = int(round(stop_time / step))
    pset = ParameterSet(name="bindings")
    for name, value in read_bindings(ssp).items():
        pset.parameters.append(Parameter(name=name, type="Real", value=repr(value)))
    res = simulate_ssp(str(ssp), start_time=0.0, stop_time=(n - 0.5) * step, step_size=step,
                       parameter_set=pset)
    names = [nm for nm in res.dtype.names if nm != "time"]
    rows = np.column_stack([np.arange(1, len(res) + 1) * step] + [res[nm] for nm in names])
    return structured_result(["time"] + names, rows)


#: The ``type`` of the SSD annotation libcosim reads its algorithm from.
OSP_ANNOTATION = "com.opensimulationplatform"


def archive_fixed_step(ssp) -> tuple | None:
    """``(base step in ns, worker threads)`` of the libcosim algorithm an SSP archive (or its
    unpacked folder) names where libcosim's SSP parser reads it: ``ssd:DefaultExperiment /
    ssd:Annotations / ssc:Annotation[type="com.opensimulationplatform"] / osp:Algorithm /
    osp:FixedStepAlgorithm`` (the last one), the ``osp`` prefix literal as libcosim matches it,
    the seconds truncated to whole nanoseconds as libcosim reads them; None if it names none
    there, or the archive or the annotation cannot be read (libcosimpy crashes the process when
    asked to run an archive by an annotation libcosim does not find)."""
    path = Path(ssp)
    try:
        if path.is_dir():
            ssd = (path / "SystemStructure.ssd").read_bytes()
        else:
            with zipfile.ZipFile(path) as z:
                ssd = z.read("SystemStructure.ssd")
        root = fromstring(ssd)
    except (OSError, KeyError, EOFError, RuntimeError, NotImplementedError, ValueError, zlib.error,
            zipfile.BadZipFile, ParseError, RecursionError):
        return None
    if b"<osp:FixedStepAlgorithm" not in ssd:   # libcosim matches the prefixed name
        return None
    ns = {"ssd": NS["ssd"], "ssc": NS["ssc"], "osp": OSP_NS}
    found = None
    for experiment in root.findall("ssd:DefaultExperiment", ns):
        for annotation in experiment.findall("ssd:Annotations/ssc:Annotation", ns):
            if annotation.get("type") == OSP_ANNOTATION:
                found = annotation.findall("osp:Algorithm/osp:FixedStepAlgorithm", ns)[-1:] or found
    if not found:
        return None
    try:
        ns_step = float(found[0].get("baseStepSize", "")) * 1e9
        workers = int(found[0].get("numWorkerThreads", "-1"))
    except ValueError:
        return None
    return (int(ns_step), workers) if 1.0 <= ns_step < 2.0 ** 63 else None


def libcosim_ssp_execution(ssp, h_ns: int):
    """``(execution, worker_free)``: libcosimpy's ``CosimExecution`` of an SSP archive with the
    fixed step ``h_ns`` ns. If the archive's own algorithm (:func:`archive_fixed_step`) has this
    step, libcosim is left to take it (its annotation's worker threads: none in the archives of
    :func:`write_ssp`, ``worker_free``); otherwise the step is passed explicitly and libcosim
    runs its default worker pool. RuntimeError with libcosim's reason if it cannot load the
    archive."""
    return _ssp_execution(ssp, h_ns, archive_fixed_step(ssp))


def _ssp_execution(ssp, h_ns: int, own: tuple | None):
    """:func:`libcosim_ssp_execution` with the archive's algorithm ``own`` already read."""
    from libcosimpy.CosimExecution import CosimExecution

    path = str(Path(ssp).resolve())
    try:
        if own is not None and own[0] == h_ns:
            return CosimExecution.from_ssp_file(path), own[1] == 0
        return CosimExecution.from_ssp_file(path, step_size=h_ns), False
    except AssertionError:
        raise RuntimeError(f"libcosim could not load {ssp}: {_libcosim_error()}") from None


def run_libcosim(ssp, stop_time: float, step: float, record=None, one_core: bool = True) -> np.ndarray:
    """Run the archive with libcosim (libcosimpy ``CosimExecution.from_ssp_file``) with the
    fixed step ``step`` [s] (rounded to integer nanoseconds): by the archive's own algorithm
    when it has this step (the archives of :func:`write_ssp`: no worker threads), else by
    libcosim's default one (:func:`libcosim_ssp_execution`).

    Returns a structured array with ``time`` t_1 ... t_N and a column per recorded output
    ``'component.variable'`` (default: every Real output of every component), recorded by a
    time-series observer over one ``simulate_until`` call (:func:`libcosim_run`). ``one_core``:
    an execution with worker threads runs in :func:`libcosim_on_one_core` (pass False for runs
    in parallel).
    """
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)
    n, h_ns = libcosim_steps(stop_time, step)
    own = archive_fixed_step(ssp)
    # the archive's own algorithm has no worker threads exactly when _ssp_execution says worker_free
    with libcosim_on_one_core(one_core and own != (h_ns, 0)):
        execution, _ = _ssp_execution(ssp, h_ns, own)
        return _run_ssp_execution(execution, n, h_ns, record)


def _run_ssp_execution(execution, n: int, h_ns: int, record) -> np.ndarray:
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType

    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    refs = {}
    for name, idx in index.items():
        for v in execution.slave_variables(idx):
            if v.type == CosimVariableType.REAL.value and v.causality == CosimVariableCausality.OUTPUT.value:
                refs[f"{name}.{v.name.decode()}"] = (idx, v.reference)
    columns = list(record) if record is not None else sorted(refs)
    for c in columns:
        if c not in refs:
            raise ValueError(f"record {c!r} is not an output of the archive's components")
    return libcosim_run(execution, n, h_ns, {c: refs[c] for c in columns})


def simulate_libcosim(assembly: Assembly, stop_time: float, step: float, record=None,
                      timings: dict | None = None) -> np.ndarray:
    """Run ``assembly`` with libcosim's fixed-step algorithm (libcosimpy), the fast master:
    the execution of :func:`libcosim_execution` (its instances, start values and connections,
    libcosim's fixed step without worker threads), the whole run one ``simulate_until`` call,
    the outputs recorded by libcosim's time-series observer.

    The coupling is libcosim's: Jacobi, with values propagated already in initialization
    mode, which for the drivetrain assemblies started from rest is this module's
    ``simulate(..., coupling="jacobi")`` (module docstring). ``step`` must be a whole number
    of nanoseconds (libcosim's time unit). Returns a structured array with ``time``
    t_1 ... t_N (the end of each step) and a column per recorded output (default: every Real
    output of every instance). A ``timings`` dict gets ``run_s``, the wall-clock seconds of the
    ``simulate_until`` call alone (initialization and the steps: what libcosim's own real-time
    factor measures), the rest being the loading of the FMUs and the recording. Runs in
    parallel threads or processes need nothing more: the execution has no threads of its own.
    """
    n, h_ns = libcosim_steps(stop_time, step)
    execution, index, variables = libcosim_execution(
        [(inst.name, inst.fmu, inst.start) for inst in assembly.instances], assembly.connections, h_ns,
        n * h_ns * 1e-9, assembly.name)
    outputs = {f"{name}.{v.name}": (index[name], v.valueReference) for name, vs in variables.items()
               for v in vs.values() if v.type == "Real" and v.causality == "output"}
    columns = list(record) if record is not None else list(outputs)
    for c in columns:
        if c not in outputs:
            raise ValueError(f"record {c!r} is not an output of the assembly")
    return libcosim_run(execution, n, h_ns, {c: outputs[c] for c in columns}, timings)


def libcosim_ssd(instances, connections, h_ns: int, stop_time: float, name: str = "assembly") -> bytes:
    """The ``SystemStructure.ssd`` from which :func:`libcosim_execution` builds its execution:
    the instances ``(name, FMU path, start values)`` with their FMUs by absolute ``file:`` URI,
    the connectors of the ``connections`` (``("a.output", "b.input")``), every start value as an
    inline parameter set (``repr``: exact), and, in the default experiment, libcosim's OSP
    annotation ``osp:FixedStepAlgorithm`` with the base step h_ns and ``numWorkerThreads="0"``: the slaves are stepped on the calling thread, one after the
    other, with no hand-off to worker threads (libcosim ``utility::thread_pool`` runs a task at
    once when it has no threads); the coupling is the same Jacobi step."""
    root = Element(_q("ssd", "SystemStructureDescription"),
                   {"xmlns:ssd": NS["ssd"], "xmlns:ssc": NS["ssc"], "xmlns:ssv": NS["ssv"], "xmlns:osp": OSP_NS,
                    "version": "1.0", "name": name})
    system = SubElement(root, _q("ssd", "System"), name=name)
    elements = SubElement(system, _q("ssd", "Elements"))
    ends = {}
    for src, dst in connections:
        ends.setdefault(src.partition(".")[0], []).append((src.partition(".")[2], "output"))
        ends.setdefault(dst.partition(".")[0], []).append((dst.partition(".")[2], "input"))
    for inst_name, fmu, start in instances:
        comp = SubElement(elements, _q("ssd", "Component"), name=inst_name,
                          type="application/x-fmu-sharedlibrary", source=Path(fmu).resolve().as_uri())
        connectors = SubElement(comp, _q("ssd", "Connectors"))
        for var, kind in dict.fromkeys(ends.get(inst_name, [])):   # an output feeding several inputs: one connector
            SubElement(SubElement(connectors, _q("ssd", "Connector"), name=var, kind=kind), _q("ssc", "Real"))
        _start_values(comp, inst_name, start)
    _connections(system, connections)
    experiment = SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=repr(float(stop_time)))
    _osp_fixed_step(experiment, h_ns)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="utf-8")


def _start_values(component, name: str, start: dict, units: dict | None = None) -> None:
    """A component's start values as its inline parameter set ``<name>_start`` (``repr``:
    exact), each with its unit where ``units`` gives one."""
    if not start:
        return
    binding = SubElement(SubElement(component, _q("ssd", "ParameterBindings")), _q("ssd", "ParameterBinding"))
    pset = SubElement(SubElement(binding, _q("ssd", "ParameterValues")), _q("ssv", "ParameterSet"), version="1.0",
                      name=f"{name}_start")
    params = SubElement(pset, _q("ssv", "Parameters"))
    for key, value in start.items():
        unit = (units or {}).get(key)
        SubElement(SubElement(params, _q("ssv", "Parameter"), name=key), _q("ssv", "Real"), value=repr(float(value)),
                   **({"unit": unit} if unit else {}))


def _connections(system, connections) -> None:
    """The system's ``ssd:Connections`` of ``("a.output", "b.input")`` pairs."""
    links = SubElement(system, _q("ssd", "Connections"))
    for src, dst in connections:
        (a, _, x), (b, _, y) = src.partition("."), dst.partition(".")
        SubElement(links, _q("ssd", "Connection"), startElement=a, startConnector=x, endElement=b, endConnector=y)


def _osp_fixed_step(experiment, h_ns: int) -> None:
    """libcosim's OSP annotation of a default experiment: its fixed-step algorithm with the base
    step of ``h_ns`` ns, written as seconds half a nanosecond above (libcosim's ``to_duration``
    truncates the seconds to whole nanoseconds), and no worker threads (:func:`libcosim_ssd`);
    other importers ignore it."""
    annotation = SubElement(SubElement(experiment, _q("ssd", "Annotations")), _q("ssc", "Annotation"),
                            type=OSP_ANNOTATION)
    SubElement(SubElement(annotation, _q("osp", "Algorithm")), _q("osp", "FixedStepAlgorithm"),
               baseStepSize=repr((h_ns + 0.5) * 1e-9), numWorkerThreads="0")


def _libcosim_error() -> str:
    """libcosimc's message of its last error (libcosimpy's own exception does not carry it)."""
    try:
        from libcosimpy._internal import get_last_error_message
        return get_last_error_message() or "no message"
    except (ImportError, AttributeError, OSError, UnicodeDecodeError):
        return "no message"


def libcosim_execution(instances, connections, h_ns: int, stop_time: float, name: str = "assembly",
                       descriptions: dict | None = None):
    """A libcosimpy ``CosimExecution`` of the FMU instances ``(name, FMU path, start values)``
    coupled by ``connections`` (``("a.output", "b.input")``), with libcosim's fixed step of
    ``h_ns`` ns and no worker threads (:func:`libcosim_ssd`), loaded by libcosim's SSP loader
    from a private temporary directory (removed once loaded); returns ``(execution, {instance:
    slave index}, {instance: {variable name: fmpy ScalarVariable}})``. ``descriptions``: the FMUs'
    fmpy model descriptions by instance where the caller has them (else read once per process,
    :func:`gearmodel.cosim.model_description`). Two instances may share an FMU file; two files
    with one GUID are refused (libcosim's importer would run one of them for both).

    Checked before libcosim loads anything, each with a ``ValueError`` naming it: every start
    value is a Real parameter or input of its FMU, every connection goes from a Real output to a
    Real input. Why no worker threads: libcosim's pool hands every slave's step to a worker
    thread that waits by spinning, which for FMUs whose step takes microseconds costs more than
    the steps (the three-FMU drivetrain: 25-31 us per step on one core, 55-80 us across cores,
    12-15 us without workers; docs/drivetrain.md)."""
    import tempfile

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    from gearmodel.cosim import model_description

    variables, guids = {}, {}
    for inst_name, fmu, start in instances:
        md = (descriptions or {}).get(inst_name) or model_description(fmu)
        variables[inst_name] = {v.name: v for v in md.modelVariables}
        # libcosim's SSP loader imports every FMU through one importer, which keeps one FMU per
        # GUID: a second file with the same GUID would run the first one's code
        other = guids.setdefault(md.guid, Path(fmu).resolve())
        if other != Path(fmu).resolve():
            raise ValueError(f"instance {inst_name}: {fmu} has the GUID {md.guid} of {other}; libcosim would run the "
                             "one FMU for both (give the FMUs their own GUIDs)")
        for key in start:
            v = variables[inst_name].get(key)
            if v is None or v.type != "Real" or v.causality not in ("parameter", "input"):
                raise ValueError(f"start value {inst_name}.{key}: {Path(fmu).name} has no parameter or input "
                                 "of that name")
    for src, dst in connections:
        (a, _, x), (b, _, y) = src.partition("."), dst.partition(".")
        out, into = variables.get(a, {}).get(x), variables.get(b, {}).get(y)
        if out is None or into is None or (out.type, out.causality) != ("Real", "output") \
                or (into.type, into.causality) != ("Real", "input"):
            raise ValueError(f"connection {src} -> {dst} is not from an output to an input")
    log_output_level(CosimLogLevel.ERROR)
    with tempfile.TemporaryDirectory(prefix="gm_libcosim_") as folder:   # mode 0700, this process's
        ssd = Path(folder) / "SystemStructure.ssd"
        ssd.write_bytes(libcosim_ssd(instances, connections, h_ns, stop_time, name))
        try:
            execution = CosimExecution.from_ssp_file(folder)
        except AssertionError:
            raise RuntimeError(f"libcosim could not load the assembly {name!r}: {_libcosim_error()}") from None
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    if sorted(index) != sorted(inst_name for inst_name, _, _ in instances):
        raise RuntimeError(f"libcosim loaded the instances {sorted(index)}, not those of the assembly {name!r}")
    return execution, index, variables


def libcosim_steps(stop_time: float, step: float) -> tuple:
    """``(N, step in ns)`` for a libcosim run of N = round(stop_time / step) steps;
    ``ValueError`` unless the step is a whole number of nanoseconds."""
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ValueError(f"step={step!r} s must be finite and > 0")
    if not (math.isfinite(stop_time) and stop_time >= step):
        raise ValueError(f"stop_time={stop_time!r} s must be finite and >= step={step!r} s")
    h_ns = int(round(step * 1e9))
    if h_ns <= 0 or abs(h_ns * 1e-9 - step) > 1e-12 * step + 1e-15:
        raise ValueError(f"step={step!r} s is not a whole number of nanoseconds (libcosim's time unit)")
    return int(round(stop_time / step)), h_ns


def _current_cpu() -> int | None:
    """The CPU the calling thread runs on (Linux ``/proc/thread-self/stat``, field 39), or None."""
    try:
        with open("/proc/thread-self/stat", encoding="ascii") as f:
            return int(f.read().rsplit(")", 1)[1].split()[36])
    except (OSError, ValueError, IndexError):
        return None


@contextlib.contextmanager
def libcosim_on_one_core(enabled: bool = True):
    """Confine the calling thread, and so the worker threads libcosim starts from it, to the
    core it runs on (where the OS lets a process set its CPU affinity: Linux); the calling
    thread's affinity is restored on exit. A no-op if ``enabled`` is false, elsewhere, or if
    the current core cannot be read or the affinity not set. Runs in parallel (processes or
    threads) should pass ``enabled=False``: the current core is a snapshot, and two runs that
    read the same one would share it."""
    setaffinity = getattr(os, "sched_setaffinity", None)
    saved = os.sched_getaffinity(0) if (enabled and setaffinity is not None) else None
    cpu = _current_cpu() if saved else None
    pinned = False
    if saved and len(saved) > 1 and cpu in saved:
        try:
            setaffinity(0, {cpu})
            pinned = True
        except OSError:
            pass
    try:
        yield
    finally:
        if pinned:
            try:
                setaffinity(0, saved)
            except OSError:   # never hide the run's own exception; the thread stays on its core
                pass


def libcosim_run(execution, n: int, h_ns: int, columns: dict, timings: dict | None = None) -> np.ndarray:
    """Run a libcosimpy ``CosimExecution`` for ``n`` steps of ``h_ns`` ns in one
    ``simulate_until`` call, recording ``columns`` (``{name: (slave index, value
    reference)}``) with a time-series observer; the result as :func:`simulate_libcosim`'s
    (``timings`` as there)."""
    import time

    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    observer = CosimObserver.create_time_series(buffer_size=n + 1)   # unbuffered it keeps only 10000 samples
    execution.add_observer(observer)
    for idx, ref in columns.values():
        if not observer.start_time_series(idx, ref, CosimVariableType.REAL):
            raise RuntimeError(f"libcosim could not observe slave {idx} variable {ref}")
    start = time.perf_counter()
    if not execution.simulate_until(n * h_ns):
        raise RuntimeError(f"libcosim failed before t={n * h_ns * 1e-9!r} s: {execution.status()}")
    if timings is not None:
        timings["run_s"] = time.perf_counter() - start
    rows = np.empty((n, len(columns) + 1))
    rows[:, 0] = np.arange(1, n + 1) * h_ns * 1e-9
    read = real_samples_reader(observer)
    for j, (name, (idx, ref)) in enumerate(columns.items()):
        steps, times, values = read(idx, ref, n)
        if len(values) != n or list(steps[:1]) != [1] or steps[-1] != n:
            raise RuntimeError(f"libcosim recorded {len(values)} of {n} samples of {name}")
        if times[0] != h_ns or times[-1] != n * h_ns:
            raise RuntimeError(f"libcosim recorded {name} at {times[0]} ... {times[-1]} ns, not on the grid of "
                               f"{h_ns} ns from 0 ({h_ns} ... {n * h_ns} ns)")
        rows[:, j + 1] = values
    return structured_result(["time"] + list(columns), rows)


def real_samples_reader(observer, direct: bool = True):
    """``read(slave index, value reference, n) -> (steps, times [ns], values)``: the first ``n``
    samples (from step 1) of a Real variable of libcosimpy's time-series ``observer``, as numpy
    arrays.

    Direct (the default where libcosimpy's observer gives its libcosimc pointer, ``ptr()``, as
    in libcosimpy 0.0.x): one call of libcosimc's ``cosim_observer_slave_get_real_samples`` per
    column into numpy buffers, through a function object of its own (libcosimpy's is left as
    it is). libcosimpy's ``time_series_real_samples`` builds a new ctypes array type and
    function signature per call and converts the samples to lists: about 0.15 ms per column
    of a 400-step run, 4 ms for a drivetrain's 26 outputs, a tenth of its 0.4 s run-up. Where
    the pointer is not found (another libcosimpy), or ``direct`` is False, libcosimpy's method
    (the same samples; tests/test_drivetrain.py compares both). ``read.direct`` says which."""
    import ctypes

    ptr = getattr(observer, "ptr", None) if direct else None   # libcosimpy's accessor for other libcosimc calls
    pointer = ptr() if callable(ptr) else None
    function = None
    if pointer is not None:
        try:
            from libcosimpy._internal import libcosimc
            function = libcosimc()["cosim_observer_slave_get_real_samples"]   # a new function object
        except (ImportError, AttributeError, OSError):
            function = None
    if function is None:
        def read(idx, ref, n):
            times, steps, values = observer.time_series_real_samples(idx, ref, from_step=1, sample_count=n)
            return np.asarray(steps, dtype=np.int64), np.asarray(times, dtype=np.int64), np.asarray(values, dtype=float)
        read.direct = False
        return read
    function.restype = ctypes.c_int64
    function.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64, ctypes.c_size_t,
                         ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    address = ctypes.cast(pointer, ctypes.c_void_p)

    def read(idx, ref, n, _observer=observer):   # holds the observer: its pointer lives while it does
        values, steps, times = np.empty(n), np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
        got = function(address, idx, ref, 1, n, values.ctypes.data, steps.ctypes.data, times.ctypes.data)
        if not 0 <= got <= n:
            raise RuntimeError(f"libcosim could not return the samples of slave {idx} variable {ref} (status {got})")
        return steps[:got], times[:got], values[:got]
    read.direct = True
    return read
