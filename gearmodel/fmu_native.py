"""The native FMU backend: FMI 2.0 co-simulation FMUs compiled from C, no Python in the host.

Builds an FMU from the project's C sources (``fmu_src/native``: the shared FMI glue
``fmi2_glue.c`` and one model unit per FMU, in the way of the Modelica
Reference-FMUs) and the FMU contract (:mod:`gearmodel.fmu_contract`): the contract
gives the generated variable table ``fmu_config.c`` and the ``modelDescription.xml``,
so the native FMU has the variables, value references, units and descriptions of the
pythonfmu one. The shared library is compiled at build time with the C compiler on
``PATH`` (``$CC`` honoured; ``-O3``, baseline x86-64 code, no fused multiply-add so that
it agrees with the numpy reference to round-off) and links libc and libm only. The FMU
carries its C sources (``sources/``, listed in the model description) for other
platforms and importers as one translation unit, ``sources/<model>.c`` (:func:`single_source`,
the file its library is compiled from), and a win64 binary where a MinGW-w64 cross compiler is
installed. Every member of the archive is stored, not deflated.

The gear pair's mesh table travels in ``resources/mesh_table.bin``
(:mod:`gearmodel.native_table`), a little-endian binary that the C code reads with bounds
checks and verifies against its SHA-256, which is compiled into the binary (and so into the
GUID); the Python tools rebuild the table from the same file (no second copy in the FMU).

References
----------
.. [1] Modelica Association, FMI 2.0.4 (2022): 2.2 (modelDescription.xml), 2.2.8
   (ModelStructure), 4.3.1 (CoSimulation attributes, SourceFiles), 2.3 (FMU archive layout).
.. [2] Modelica Association, Reference-FMUs (github.com/modelica/Reference-FMUs): one model
   unit per FMU over shared FMI glue, the layout followed here.
"""
from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

from .fmu_contract import CONTRACTS, INPUT, OUTPUT, PARAMETER, Contract
from .native_table import TABLE_FILE, native_table_bytes

NATIVE_DIR = Path(__file__).resolve().parent.parent / "fmu_src" / "native"
if not NATIVE_DIR.is_dir():  # installed: fmu_src ships as gearmodel.fmu_src
    NATIVE_DIR = Path(__file__).resolve().parent / "fmu_src" / "native"

#: Sources shared by every native FMU.
COMMON_SOURCES = ("fmi2_api.h", "model.h", "fmi2_glue.c", "sha256.h", "sha256.c", "dense.h", "dense.c",
                  "unit_support.h", "unit_support.c")
#: Model unit(s) of each FMU (the inertia-like components share rotor.c).
MODEL_SOURCES = {
    "HelicalGearPair": ("helical_gear_pair.c", "mesh_contact.c", "mesh_contact.h", "gear_table.c", "gear_table.h"),
    "HelicalGearPair3D": ("helical_gear_pair_3d.c",),
    "InductionMotor": ("induction_motor.c", "rotor.c", "rotor.h"),
    "TorsionalSpringDamper": ("torsional_spring_damper.c",),
    "InertiaLoad": ("inertia_load.c", "rotor.c", "rotor.h"),
}
#: The model units that define model_inputs_set (model.h: their state follows the setting of
#: inputs); the generated fmu_config.c gives every other unit the no-op.
INPUTS_SET_UNITS = frozenset({"HelicalGearPair"})
#: Compiler flags: C99, optimised, portable x86-64 (no -march), no FP contraction (no FMA):
#: the C arithmetic then rounds like numpy's, and the library exports only the fmi2 symbols.
#: -fno-trapping-math (no program-visible floating-point traps, which the FMU never enables)
#: lets the compiler form the table lookup's integer part in a floating-point register
#: (roundsd, off the integer round trip) and select with blends: about 10 % less time per
#: sub-step, the same bits (no reassociation, no contraction; tests/test_fmu_native_c.py
#: compares with a build without it).
CFLAGS = ("-std=c99", "-O3", "-ffp-contract=off", "-fno-trapping-math", "-fPIC", "-fvisibility=hidden", "-Wall",
          "-Wextra", "-pedantic")
WARNING_FLAGS = ("-Wall", "-Wextra", "-pedantic")
MINGW = "x86_64-w64-mingw32-gcc"

#: SI units of the contract's unit strings: (kg, m, s, rad) exponents for UnitDefinitions.
BASE_UNITS = {
    "1": {}, "N": {"kg": 1, "m": 1, "s": -2}, "N.m": {"kg": 1, "m": 2, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "N/m": {"kg": 1, "s": -2}, "W": {"kg": 1, "m": 2, "s": -3}, "kg": {"kg": 1}, "kg.m2": {"kg": 1, "m": 2},
    "m": {"m": 1}, "m/s": {"m": 1, "s": -1}, "rad": {"rad": 1}, "rad/s": {"rad": 1, "s": -1}, "s": {"s": 1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1}, "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m.s2/rad2": {"kg": 1, "m": 2, "rad": -2},
}


class CompilerNotFound(RuntimeError):
    """No C compiler on PATH (the native backend cannot be built here)."""


def find_compiler() -> str | None:
    """The C compiler: ``$CC`` if set (must exist), else ``cc``, ``gcc`` or ``clang`` on PATH."""
    cc = os.environ.get("CC")
    if cc:
        return shutil.which(cc.split()[0]) and cc
    for name in ("cc", "gcc", "clang"):
        if shutil.which(name):
            return name
    return None


def platform_folder() -> str:
    import platform
    import sys
    machine = platform.machine().lower()
    bits = "64" if sys.maxsize > 2 ** 32 else "32"
    if sys.platform.startswith("linux"):
        return "linux" + bits
    if sys.platform == "darwin":
        return "darwin" + bits
    if sys.platform.startswith("win"):
        return "win" + bits
    raise RuntimeError(f"unsupported platform {sys.platform}/{machine}")


# ---------------------------------------------------------------------- mesh table
# ---------------------------------------------------------------------- generated sources
def _c_string(text: str) -> str:
    return json.dumps(text)  # a valid C string literal for ASCII text


def _c_double(v: float) -> str:
    if v == float("inf"):
        return "HUGE_VAL"
    if v == float("-inf"):
        return "-HUGE_VAL"
    return repr(float(v))


def config_source(contract: Contract, starts: dict, guid: str, resource_sha256: str = "",
                  ranges: dict | None = None) -> str:
    """``fmu_config.c``: the variable table of ``contract`` with the build's start values."""
    ranges = ranges or {}
    kinds = {INPUT: "VAR_INPUT", PARAMETER: "VAR_PARAMETER", OUTPUT: "VAR_OUTPUT"}
    rows = []
    for v in contract.variables:
        start = 0.0 if v.causality == OUTPUT else float(starts[v.name] if v.name in starts else v.start)
        lo, hi, lo_open, hi_open = ranges.get(v.name, (v.lo, v.hi, v.lo_open, v.hi_open))
        rows.append(f"    {{{_c_string(v.name)}, {_c_string(v.unit)}, {kinds[v.causality]}, {_c_double(start)}, "
                    f"{_c_double(lo)}, {_c_double(hi)}, {int(lo_open)}, {int(hi_open)}, {int(v.type == 'Integer')}}},")
    return "\n".join([
        f"/* Generated by gearmodel.fmu_native from gearmodel/fmu_contract.py ({contract.model_name}); do not edit. */",
        "#include <math.h>", "", '#include "model.h"', "",
        f"const char fmu_model_name[] = {_c_string(contract.model_name)};",
        f"const char fmu_guid[] = {_c_string(guid)};",
        f"const char fmu_resource_sha256[] = {_c_string(resource_sha256)};",
        "const FmuVariable fmu_variables[] = {", *rows, "};",
        f"const size_t fmu_n_variables = {len(contract.variables)};", "",
        *([] if contract.model_name in INPUTS_SET_UNITS else [
            "/* This unit keeps nothing of its inputs in its state (model.h). */",
            "void model_inputs_set(const Model *m, const unsigned int *vr, size_t nvr, double *state) {",
            "    (void)m;", "    (void)vr;", "    (void)nvr;", "    (void)state;", "}", ""])])


def config_header(contract: Contract) -> str:
    """``fmu_config.h``: the value references of ``contract`` as C constants (``VR_<NAME>``,
    the variable's position in the contract), for the model unit."""
    names = [f"    VR_{v.name.upper()} = {i}," for i, v in enumerate(contract.variables)]
    return "\n".join([
        f"/* Generated by gearmodel.fmu_native from gearmodel/fmu_contract.py ({contract.model_name}); do not edit. */",
        "#ifndef GEARMODEL_FMU_CONFIG_H", "#define GEARMODEL_FMU_CONFIG_H", "",
        "/* Value references: the position of each variable in the FMU contract. */",
        "enum {", *names, f"    FMU_N_VARIABLES = {len(contract.variables)}", "};", "", "#endif", ""])


def model_description(contract: Contract, starts: dict, guid: str, description: str, version: str,
                      sources: list, experiment: dict | None = None) -> str:
    """``modelDescription.xml`` of the native FMU from the contract."""
    units = sorted({v.unit for v in contract.variables})
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<fmiModelDescription fmiVersion="2.0" modelName={quoteattr(contract.model_name)} guid={quoteattr(guid)} '
             f'description={quoteattr(description)} version={quoteattr(version)} generationTool="gearmodel native '
             f'backend" variableNamingConvention="structured" numberOfEventIndicators="0">',
             f'  <CoSimulation modelIdentifier={quoteattr(contract.model_name)} needsExecutionTool="false" '
             'canHandleVariableCommunicationStepSize="true" canInterpolateInputs="false" '
             'maxOutputDerivativeOrder="0" canRunAsynchronuously="false" canBeInstantiatedOnlyOncePerProcess="false" '
             'canNotUseMemoryManagementFunctions="false" canGetAndSetFMUstate="true" canSerializeFMUstate="true" '
             'providesDirectionalDerivative="false">',
             '    <SourceFiles>', *[f'      <File name={quoteattr(s)}/>' for s in sources if s.endswith(".c")],
             '    </SourceFiles>', '  </CoSimulation>', '  <UnitDefinitions>']
    for u in units:
        base = BASE_UNITS[u]
        attrs = " ".join(f'{k}="{e}"' for k, e in base.items())
        lines.append(f'    <Unit name={quoteattr(u)}>' + (f'<BaseUnit {attrs}/>' if attrs else '') + '</Unit>')
    lines += ['  </UnitDefinitions>', '  <LogCategories>',
              '    <Category name="logStatusWarning" description="Log messages with fmi2Warning status."/>',
              '    <Category name="logStatusDiscard" description="Log messages with fmi2Discard status."/>',
              '    <Category name="logStatusError" description="Log messages with fmi2Error status."/>',
              '    <Category name="logStatusFatal" description="Log messages with fmi2Fatal status."/>',
              '    <Category name="logAll" description="Log all messages."/>', '  </LogCategories>']
    if experiment:
        lines.append('  <DefaultExperiment ' + " ".join(f'{k}="{float(v)!r}"' for k, v in experiment.items()) + '/>')
    lines.append('  <ModelVariables>')
    index = {}
    for vr, v in enumerate(contract.variables):
        index[v.name] = vr + 1
        if v.causality == OUTPUT and v.type == "Integer":   # discrete: changes at communication points only
            attrs, real = 'causality="output" variability="discrete" initial="calculated"', None
        elif v.causality == OUTPUT:
            attrs, real = 'causality="output" variability="continuous" initial="calculated"', f'unit={quoteattr(v.unit)}'
        else:
            start = float(starts[v.name] if v.name in starts else v.start)
            kind = 'causality="input" variability="continuous"' if v.causality == INPUT else \
                'causality="parameter" variability="fixed" initial="exact"'
            attrs, real = kind, f'start="{start!r}" unit={quoteattr(v.unit)}'
        lines += [f'    <ScalarVariable name={quoteattr(v.name)} valueReference="{vr}" '
                  f'description={quoteattr(v.description)} {attrs}>',
                  '      <Integer/>' if real is None else f'      <Real {real}/>', '    </ScalarVariable>']
    lines += ['  </ModelVariables>', '  <ModelStructure>', '    <Outputs>']
    inputs_and_params = [v.name for v in contract.variables if v.causality != OUTPUT]
    for v in contract.outputs:
        deps = " ".join(str(index[d]) for d in v.depends)
        lines.append(f'      <Unknown index="{index[v.name]}" dependencies="{deps}"/>')
    lines += ['    </Outputs>', '    <InitialUnknowns>']
    for v in contract.outputs:
        deps = " ".join(str(index[d]) for d in inputs_and_params)
        lines.append(f'      <Unknown index="{index[v.name]}" dependencies="{deps}"/>')
    lines += ['    </InitialUnknowns>', '  </ModelStructure>', '</fmiModelDescription>', '']
    return "\n".join(lines)


# ---------------------------------------------------------------------- compile and package
#: A local include of the C sources: ``#include "name.h"``, optionally with a trailing comment.
_LOCAL_INCLUDE = re.compile(r'^\s*#\s*include\s+"([^"/\\]+)"\s*(/\*.*\*/)?\s*$')


def compiled_sources(model_name: str) -> list:
    """The C files of one FMU's library in translation order (shared ones, its unit(s), the
    generated config)."""
    return [f for f in (*COMMON_SOURCES, *MODEL_SOURCES[model_name]) if f.endswith(".c")] + ["fmu_config.c"]


def single_source(model_name: str, src_dir: Path) -> str:
    """The FMU's C sources as one translation unit, shipped as ``sources/<model>.c`` and the one
    file its library is compiled from: each of :func:`compiled_sources` in turn, every local
    header inlined where it is first included (its include guard makes any later inclusion
    empty, so later ones are dropped), each section opened by a banner and a ``#line`` so that
    compiler messages name the original file and line.

    One file, because libcosim unpacks every file of an FMU for each execution (fmpy's
    simulate_fmu for each run): the twelve to sixteen files of the separate sources cost
    libcosim about 1.5 ms per FMU here, a tenth of a 0.4 s drivetrain run-up (docs/drivetrain.md,
    "Examples and benchmarks"). The units must not share a file-scope name: a clash of two
    definitions is a compile error of this file, built strictly at every build (a macro defined
    alike in two units, such as PI, is allowed by C and harmless)."""
    seen: set = set()

    def expand(name: str) -> list:
        out = [f"/* {'=' * 20} {name} {'=' * max(2, 52 - len(name))} */", f'#line 1 "{name}"']
        for number, line in enumerate((src_dir / name).read_text(encoding="utf-8").splitlines(), start=1):
            m = _LOCAL_INCLUDE.match(line)
            if m is None:
                out.append(line)
                continue
            header = m.group(1)
            if header not in seen:
                seen.add(header)
                out += expand(header)
            out.append(f'#line {number + 1} "{name}"')
        return out

    lines = [f"/* {model_name}: the C sources of this FMU in one translation unit, generated by gearmodel.fmu_native",
             " * from fmu_src/native (each file's section below under its name); compile it alone, e.g.",
             f" *     cc -std=c99 -O2 -ffp-contract=off -fPIC -shared {model_name}.c -o {model_name}.so -lm */"]
    for name in compiled_sources(model_name):
        lines += expand(name)
    return "\n".join(lines) + "\n"


def compile_library(model_name: str, source: Path, out: Path, cc: str | None = None, extra_flags=(),
                    target: str = "native") -> Path:
    """Compile the FMU's shared library from its single C source ``source`` into ``out``; return ``out``."""
    if target == "win64":
        cmd = [MINGW, "-shared", *[f for f in CFLAGS if f not in ("-fPIC", "-fvisibility=hidden")],
               "-o", str(out), str(source), "-lm"]
    else:
        cc = cc or find_compiler()
        if cc is None:
            raise CompilerNotFound("no C compiler found (set CC or install cc); build with --backend pythonfmu")
        cmd = [*cc.split(), "-shared", *CFLAGS, *extra_flags, "-o", str(out), str(source), "-lm"]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0 or proc.stderr.strip():
        raise RuntimeError(f"compiling the native {model_name} FMU failed or warned:\n{' '.join(cmd)}\n{proc.stderr}")
    return out


def package_fmu(contract: Contract, starts: dict, guid: str, description: str, version: str, out_dir,
                resources: dict | None = None, resource_sha256: str = "", ranges: dict | None = None,
                experiment: dict | None = None, cc: str | None = None) -> Path:
    """Generate, compile and zip ``<out_dir>/<model>.fmu``; return its path.

    ``resources`` maps file names in ``resources/`` to their bytes.
    """
    name = contract.model_name
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gearmodel_native_") as tmp:
        stage = Path(tmp)
        src = stage / "sources"
        src.mkdir()
        for f in (*COMMON_SOURCES, *MODEL_SOURCES[name]):
            shutil.copyfile(NATIVE_DIR / f, src / f)
        (src / "fmu_config.c").write_text(config_source(contract, starts, guid, resource_sha256, ranges),
                                          encoding="utf-8")
        (src / "fmu_config.h").write_text(config_header(contract), encoding="utf-8")
        source = stage / f"{name}.c"
        source.write_text(single_source(name, src), encoding="utf-8")
        binaries = {f"binaries/{platform_folder()}/{name}.so" if not platform_folder().startswith("win")
                    else f"binaries/{platform_folder()}/{name}.dll": compile_library(name, source, stage / "lib", cc)}
        if shutil.which(MINGW):
            binaries[f"binaries/win64/{name}.dll"] = compile_library(name, source, stage / "lib.dll", target="win64")
        md = model_description(contract, starts, guid, description, version, [source.name], experiment)
        tmp_fmu = out_dir / f".{name}.{os.getpid()}.native.fmu"
        # Every member stored, not deflated: libcosim unpacks the FMU for each execution (into
        # a fresh directory; fmpy's simulate_fmu for each run), and a stored member is a copy
        # where a deflated one is inflated too: libcosim loads the gear FMU in about 10 ms
        # instead of 12, a component in 3 instead of 4 (docs/drivetrain.md, "Examples and
        # benchmarks"). The archives grow from 0.06 to 0.17 MB (components) and by 0.3 MB (gear).
        with zipfile.ZipFile(tmp_fmu, "w", zipfile.ZIP_STORED) as z:
            z.writestr("modelDescription.xml", md)
            for arc, path in binaries.items():
                z.write(path, arc)
            z.write(source, f"sources/{source.name}")
            for f, data in (resources or {}).items():
                z.writestr(f"resources/{f}", data)
        final = out_dir / f"{name}.fmu"
        os.replace(tmp_fmu, final)
    return final


#: The form of the shipped source (:func:`single_source`); enters the GUID with the sources.
SOURCE_LAYOUT = "single translation unit 1"


def source_hash(model_name: str) -> str:
    """SHA-256 over the C sources of one native FMU and the form they are shipped and compiled
    in (enters its GUID)."""
    h = hashlib.sha256(SOURCE_LAYOUT.encode())
    for f in (*COMMON_SOURCES, *MODEL_SOURCES[model_name]):
        h.update(f.encode())
        h.update((NATIVE_DIR / f).read_bytes())
    h.update(" ".join(CFLAGS).encode())
    return h.hexdigest()


def guid_of(*parts) -> str:
    digest = hashlib.sha256(json.dumps(parts, sort_keys=True, default=str).encode()).hexdigest()
    return "{" + str(uuid.UUID(hex=digest[:32])) + "}"


def build_component_fmu(model: str, out_dir, cc: str | None = None) -> Path:
    """A native drivetrain component FMU (contract defaults as start values)."""
    from . import __version__
    contract = CONTRACTS[model]
    guid = guid_of("native", model, source_hash(model), [(v.name, v.start) for v in contract.variables])
    return package_fmu(contract, {}, guid, f"{contract.description} (gearmodel, native)", __version__, out_dir,
                       cc=cc)


def backlash_range(contract, table) -> dict:
    """{"backlash": (lo, hi, lo_open, hi_open)}: the contract's range narrowed to the gear set's
    own bound (table scalar backlash_limit, GearPair.backlash_limit, excluded), or {}."""
    limit = table.scalars.get("backlash_limit")
    variable = next((v for v in contract.parameters if v.name == "backlash"), None)
    if limit is None or variable is None or not float(limit) < variable.hi:
        return {}
    return {"backlash": (variable.lo, float(limit), variable.lo_open, True)}


def build_gear_pair_fmu(config, out_dir="dist", cache_dir=None, table=None, cc: str | None = None) -> Path:
    """The native ``HelicalGearPair.fmu`` of a gear set (same configuration and defaults
    as the pythonfmu build, :func:`gearmodel.fmu_build.build_fmu`)."""
    from . import __version__, dynamics, mesh_table
    from . import fmu_build as fb
    from .fmu_contract import HELICAL_GEAR_PAIR as contract

    config = fb.as_config(config)
    gear = config.gear_pair()
    if table is None:
        table = fb.fmu_table_for(config, cache_dir)
    if find_compiler() is None:
        raise CompilerNotFound("no C compiler found (set CC or install cc); build with --backend pythonfmu")
    parameters, inputs = fb.fmu_defaults((mesh_table, dynamics), table, gear, config)
    data = native_table_bytes(table)
    table_sha = hashlib.sha256(data[:-32]).hexdigest()
    factor = float(config.limits.get("torque_factor", fb.DEFAULT_TORQUE_FACTOR))
    nominal = float(table.scalars["torque_nominal"])
    ratio = float(table.scalars["base_radius2"]) / float(table.scalars["base_radius1"])
    limits = {"T1": factor * nominal, "T2": factor * nominal * ratio}
    experiment = {**fb.DEFAULT_EXPERIMENT, **{k: float(v) for k, v in config.experiment.items()}}
    starts = {**parameters, **inputs}
    guid = guid_of("native", source_hash(contract.model_name), table_sha, starts, limits, experiment)
    info = {"model_name": contract.model_name, "backend": "native", "version": __version__, "guid": guid,
            "table_file": TABLE_FILE, "table_hash": table.content_hash, "native_table_sha256": table_sha,
            "gear": gear.to_dict(), "table_options": table.options, "parameters": parameters, "inputs": inputs,
            "torque_limit": limits}
    return package_fmu(
        contract, starts, guid, fb.gear_description(gear), __version__, out_dir,
        resources={TABLE_FILE: data, fb.BUILD_INFO_FILE: json.dumps(info, indent=1, sort_keys=True).encode()},
        resource_sha256=table_sha, ranges={**{k: (-v, v, False, False) for k, v in limits.items()},
                                           **backlash_range(contract, table)},
        experiment={"startTime": experiment["start_time"], "stopTime": experiment["stop_time"],
                    "stepSize": experiment["step_size"]}, cc=cc)
