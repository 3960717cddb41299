"""Build the HelicalGearPair FMI 2.0 co-simulation FMU (native C or pythonfmu) for a gear set.

:func:`build_fmu` computes the friction-modulated mesh-stiffness table of the gear set
(or reuses a cached one) and writes ``<out_dir>/HelicalGearPair.fmu``: with the native
backend through :mod:`gearmodel.fmu_native` (the C library compiled here, the table in
``resources/``), with the pythonfmu backend by bundling the table with the runtime code
and the slave ``fmu_src/helical_gear_pair.py`` as described below.

Runtime isolation
-----------------
pythonfmu runs every FMU in the host's one Python interpreter, with one
``sys.modules``. The build therefore copies the runtime modules (RUNTIME_MODULES:
``mesh_table.py``, ``fmu_contract.py`` and the runtime part of the ``dynamics`` package;
numpy-only at import) into the FMU's resources as the package ``gearmodel_rt_<hash>``
and the slave as the module ``helicalgearpair_<hash>``, where ``<hash>`` is the build
hash (table content, code, defaults). Absolute imports of ``gearmodel`` in the copies
are rewritten to relative ones (relative imports inside a subpackage stay as they are),
and the build refuses a module-level import of anything but the standard library, numpy
and the bundle. Of ``gearmodel.dynamics`` the bundle holds parameters, propagator,
mesh_law, stepper and statics, with the package's ``__init__.py`` less its imports of
the other submodules (:func:`bundle_package_init`): ``dynamics/analysis.py`` (scipy
reference, modal analysis, energy balance) is neither bundled nor part of the code hash,
so editing it leaves every FMU's GUID unchanged. Two FMUs of different gear sets or code
versions thus never share a module, and an installed ``gearmodel`` is never imported by
the FMU.

Configuration file
------------------
The build configuration (schema, parsing, type and range checks) is
:mod:`gearmodel.fmu_config`: :class:`FmuConfig`, :class:`FmuConfigError` and
:func:`as_config`, re-exported here.
"""
from __future__ import annotations

import ast
import importlib
import json
import math
import os
import sys
import tempfile
import uuid
from pathlib import Path

import gearmodel
from gearmodel.fmu_config import (DEFAULT_EXPERIMENT, DEFAULT_TORQUE_FACTOR,  # noqa: F401 (re-exported)
                                  FMU_PARAMETERS, SECTIONS, FmuConfig, FmuConfigError,
                                  _check_number, _check_table, as_config)
from gearmodel.fmu_contract import GEAR_PAIR_DYNAMIC_PARAMETERS, HELICAL_GEAR_PAIR  # noqa: F401
from gearmodel.geometry import GearPair
from gearmodel.table_cache import (FMU_TABLE_PHASES, TABLE_MODULES, canonical, default_cache_dir,  # noqa: F401
                                   fmu_table_for, library_fingerprint, mesh_table_for, private_directory,
                                   sha256_hex)
from gearmodel.mesh_table import MeshTable, load_table, save_table

REPO_ROOT = Path(__file__).resolve().parent.parent


def fmu_source(name: str) -> Path:
    """A file of ``fmu_src/``: of a source checkout, or the copy an install ships as
    ``gearmodel/fmu_src/`` (pyproject maps the folder there)."""
    for candidate in (REPO_ROOT / "fmu_src" / name, Path(__file__).resolve().parent / "fmu_src" / name):
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"fmu_src/{name} is missing from this installation")


SLAVE_SOURCE = fmu_source("helical_gear_pair.py")
#: What every gearmodel slave shares (units, robust access), bundled beside the slave.
ROBUST_SOURCE = fmu_source("fmi_robust.py")
#: The FMI life cycle every gearmodel slave shares (fmu_src/slave_base.py), bundled beside it.
SLAVE_BASE_SOURCE = fmu_source("slave_base.py")
#: The bundled modules every slave needs besides its own runtime (fmi_robust, slave_base).
SLAVE_SUPPORT_MODULES = ("fmi_robust", "slave_base")
MODEL_NAME = "HelicalGearPair"
#: Modules bundled into the FMU (numpy-only at import), by their dotted name in the bundle
#: (= in gearmodel). ``dynamics`` is a package: its ``__init__.py`` goes in less the imports
#: of submodules not listed here (``dynamics.analysis``), see :func:`bundle_package_init`.
RUNTIME_MODULES = ("mesh_table", "fmu_contract", "fmu_contract_3d", "dynamics", "dynamics.parameters", "dynamics.propagator",
                   "dynamics.mesh_law", "dynamics.stepper", "dynamics.statics")
BUILD_INFO_FILE = "gearpair_build.json"
TABLE_FILE = "mesh_table.npz"
#: FMU parameters handed to gearmodel.dynamics.DynamicParameters.
DYNAMIC_PARAMETERS = GEAR_PAIR_DYNAMIC_PARAMETERS
#: pythonfmu's entry module (resources/helicalgearpair_<tag>.py, named in slavemodule.txt).
ENTRY_MODULE = '''"""pythonfmu entry point of the {model} FMU, build {tag}: the slave is {package}.slave.

pythonfmu 0.7's fmi2Instantiate (findClass in its C++ wrapper) re-executes this file in
this module's namespace, keeps a reference to every class it finds in it and then releases
one reference to the namespace that it never took (a Py_DECREF of the borrowed
PyModule_GetDict). Hence: one import only (no class is created per instantiation), and
each execution stores one more reference to the namespace, which would otherwise be
freed under the live module (a crash of the host).
"""
globals().setdefault("_namespace_refs", []).append(globals())
from {package}.slave import {model}  # noqa: E402,F401
'''


# ---------------------------------------------------------------------- runtime bundle
def _is_stdlib(name: str) -> bool:
    return name.split(".")[0] in sys.stdlib_module_names


def _is_package(name: str, modules=RUNTIME_MODULES) -> bool:
    """True if the bundled module ``name`` is a package (other modules lie inside it)."""
    return any(m.startswith(name + ".") for m in modules)


def _module_file(root: Path, parts, package: bool) -> Path:
    """The file of the module ``parts`` (dotted name split) below ``root``."""
    parts = list(parts)
    return root.joinpath(*parts, "__init__.py") if package else root.joinpath(*parts[:-1], parts[-1] + ".py")


def _display_name(name: str, package: bool) -> str:
    return name.replace(".", "/") + ("/__init__.py" if package else ".py")


def runtime_source_files(runtime_sources: dict | None = None) -> dict:
    """``{name: source file}`` of RUNTIME_MODULES: this package's files, or those of
    ``runtime_sources``, a dict keyed by RUNTIME_MODULES names whose values are files, or
    for a package (``dynamics``) its ``__init__.py`` or its directory (then every bundled
    module of the package is read from there; an explicit ``dynamics.<module>`` key wins)."""
    given = {name: Path(path) for name, path in (runtime_sources or {}).items()}
    unknown = sorted(set(given) - set(RUNTIME_MODULES))
    if unknown:
        raise ValueError(f"runtime_sources: {', '.join(map(repr, unknown))} not bundled into the FMU; "
                         f"the bundled modules are {', '.join(RUNTIME_MODULES)}")
    root = Path(gearmodel.__file__).resolve().parent
    files = {name: _module_file(root, name.split("."), _is_package(name)) for name in RUNTIME_MODULES}
    for name, path in sorted(given.items(), key=lambda item: item[0].count(".")):   # packages first
        if path.is_dir():
            if not _is_package(name):
                raise ValueError(f"runtime_sources[{name!r}]={str(path)!r}: a directory is accepted for a "
                                 "package only")
            depth = name.count(".") + 1
            for sub in RUNTIME_MODULES:
                if sub == name or sub.startswith(name + "."):
                    files[sub] = _module_file(path, sub.split(".")[depth:], _is_package(sub))
        else:
            files[name] = path
    return files


def bundle_package_init(source: str, name: str, bundled=RUNTIME_MODULES) -> str:
    """The ``__init__.py`` of package ``name`` for the bundle: ``source`` less its top-level
    imports from submodules that are not bundled (each replaced by a comment line naming
    it); everything else verbatim. A statement importing from a bundled and an unbundled
    submodule at once, or sharing its lines with other code, is refused."""
    tree = ast.parse(source, filename=_display_name(name, True))
    lines = source.splitlines(keepends=True)
    drop = []
    for node in tree.body:
        if not (isinstance(node, ast.ImportFrom) and node.level == 1):
            continue
        targets = [f"{name}.{node.module}"] if node.module else [f"{name}.{a.name}" for a in node.names]
        missing = [t for t in targets if t not in bundled]
        if not missing:
            continue
        where = f"{_display_name(name, True)} line {node.lineno}"
        if len(missing) != len(targets):
            raise ValueError(f"{where}: split the import of bundled and unbundled submodules")
        first, last = lines[node.lineno - 1], lines[node.end_lineno - 1]
        if first[:node.col_offset].strip() or last[node.end_col_offset:].split("#", 1)[0].strip():
            raise ValueError(f"{where}: the import of an unbundled submodule must stand on lines of its own")
        drop.append((node, missing))
    for node, missing in reversed(drop):
        note = f"# (not bundled into the FMU: the import from {', '.join(m[len(name) + 1:] for m in missing)})\n"
        lines[node.lineno - 1:node.end_lineno] = [note]
    return "".join(lines)


def bundle_source(source: str, name: str, bundled=RUNTIME_MODULES, allowed=("numpy",)) -> str:
    """Rewrite ``gearmodel`` imports of module ``name`` to bundle-relative imports and check
    that its module-level imports are the standard library, ``allowed`` or the bundle only.

    ``name`` is the module's dotted name in the bundle (``dynamics.stepper``); a name with
    modules inside it in ``bundled`` is a package (``source`` is its ``__init__.py``).
    Relative imports stay as they are and are resolved against the module's position for
    the check; ``gearmodel.x.y`` becomes ``x.y`` relative to the bundle's root.
    """
    package = _is_package(name, bundled)
    where = _display_name(name, package)
    pkg_parts = name.split(".") if package else name.split(".")[:-1]   # the package __package__ names
    root_level = len(pkg_parts) + 1                                    # dots from here to the bundle root
    tree = ast.parse(source, filename=where)
    module_level = set()
    for node in tree.body:
        for sub in ast.walk(node):
            if isinstance(sub, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
                break
            if isinstance(sub, (ast.Import, ast.ImportFrom)):
                module_level.add(id(sub))
    edits = []
    for node in ast.walk(tree):
        targets = []      # the bundle modules a module-level import needs (dotted, from the root)
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
            if any(n == "gearmodel" for n in names):
                raise ValueError(f"{where}: 'import gearmodel' cannot be bundled; import its modules")
            if any(n.startswith("gearmodel.") for n in names):
                if len(names) != 1:
                    raise ValueError(f"{where} line {node.lineno}: split the gearmodel import")
                alias = node.names[0]
                rest = alias.name.split(".")[1:]
                new = ast.ImportFrom(module=".".join(rest[:-1]) or None,
                                     names=[ast.alias(rest[-1], alias.asname)], level=root_level)
                edits.append((node, new))
                targets = [".".join(rest)]
            else:
                for n in names:
                    if id(node) in module_level and not (_is_stdlib(n) or n.split(".")[0] in allowed):
                        raise ValueError(f"{where} line {node.lineno}: module-level import of {n!r} "
                                         "(the FMU runtime may import only the standard library and numpy)")
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level == 0 and (mod == "gearmodel" or mod.startswith("gearmodel.")):
                rest = mod[len("gearmodel."):] if mod != "gearmodel" else None
                edits.append((node, ast.ImportFrom(module=rest, names=node.names, level=root_level)))
                base = []
            elif node.level:
                if node.level - 1 > len(pkg_parts):
                    raise ValueError(f"{where} line {node.lineno}: relative import beyond the bundle's root")
                base = pkg_parts[:len(pkg_parts) - (node.level - 1)]
                rest = mod or None
            else:
                rest = base = None
                if id(node) in module_level and not (
                        _is_stdlib(mod) or mod.split(".")[0] in allowed or mod == "__future__"):
                    raise ValueError(f"{where} line {node.lineno}: module-level import from {mod!r} "
                                     "(the FMU runtime may import only the standard library and numpy)")
            if base is not None:
                targets = ([".".join(base + rest.split("."))] if rest
                           else [".".join(base + [a.name]) for a in node.names])
        if id(node) in module_level:
            for t in targets:
                if t not in bundled:
                    raise ValueError(f"{where} line {node.lineno}: module-level import of "
                                     f"gearmodel.{t}, which is not bundled into the FMU")
    lines = source.splitlines(keepends=True)
    for node, new in sorted(edits, key=lambda e: (e[0].lineno, e[0].col_offset), reverse=True):
        if node.lineno != node.end_lineno:
            first, last = lines[node.lineno - 1], lines[node.end_lineno - 1]
            lines[node.lineno - 1:node.end_lineno] = [first[:node.col_offset] + ast.unparse(new)
                                                      + last[node.end_col_offset:]]
        else:
            line = lines[node.lineno - 1]
            lines[node.lineno - 1] = line[:node.col_offset] + ast.unparse(new) + line[node.end_col_offset:]
    return "".join(lines)


def bundle_runtime(runtime_sources: dict | None = None) -> dict:
    """``{name: bundled source}`` of RUNTIME_MODULES (see :func:`runtime_source_files`):
    each module through :func:`bundle_source`, a package's ``__init__.py`` through
    :func:`bundle_package_init` first. Only these texts enter the FMU's code hash."""
    out = {}
    for name, path in runtime_source_files(runtime_sources).items():
        text = path.read_text(encoding="utf-8")
        if _is_package(name):
            text = bundle_package_init(text, name)
        out[name] = bundle_source(text, name)
    return out


def write_bundle(pkg_dir: Path, modules: dict) -> None:
    """Write ``{dotted name: text}`` into the package directory ``pkg_dir`` (subpackages as
    directories; the caller writes ``pkg_dir/__init__.py``)."""
    names = tuple(modules)
    for name, text in modules.items():
        path = _module_file(pkg_dir, name.split("."), _is_package(name, names))
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text, encoding="utf-8")


def _load_bundle(pkg_dir: Path, package: str):
    """Import the bundled package from ``pkg_dir`` under ``package`` (for defaults at build time):
    its ``mesh_table`` module and ``dynamics`` package."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(package, pkg_dir / "__init__.py",
                                                  submodule_search_locations=[str(pkg_dir)])
    module = importlib.util.module_from_spec(spec)
    sys.modules[package] = module
    spec.loader.exec_module(module)
    return importlib.import_module(package + ".mesh_table"), importlib.import_module(package + ".dynamics")


def _forget_modules(*prefixes: str) -> None:
    for name in [n for n in sys.modules if any(n == p or n.startswith(p + ".") for p in prefixes)]:
        del sys.modules[name]


def slave_support_sources() -> dict:
    """``{name: bundled source}`` of :data:`SLAVE_SUPPORT_MODULES` (``fmi_robust``,
    ``slave_base``), checked like the runtime modules (standard library and pythonfmu only)."""
    robust = bundle_source(ROBUST_SOURCE.read_text(encoding="utf-8"), "fmi_robust", bundled=(),
                           allowed=("pythonfmu",))
    base = bundle_source(SLAVE_BASE_SOURCE.read_text(encoding="utf-8"), "slave_base", bundled=("fmi_robust",),
                         allowed=("pythonfmu",))
    return {"fmi_robust": robust, "slave_base": base}


def build_with_pythonfmu(script: Path, model: str, out_dir: Path, project_files, modules) -> Path:
    """Run pythonfmu's FmuBuilder on the entry ``script`` with the capability flags of every
    gearmodel slave, into a temporary file of ``out_dir`` that then replaces
    ``<out_dir>/<model>.fmu`` (returned). pythonfmu imports the slave (and so the bundle)
    into this process and extends sys.path: both are undone (``modules``: the entry module
    and the bundle package, forgotten with their submodules); the FMU loads its own copies
    from its resources."""
    from pythonfmu import FmuBuilder

    tmp_fmu = out_dir / f".{model}.{os.getpid()}.fmu"
    saved_path = list(sys.path)
    try:
        FmuBuilder.build_FMU(
            script, dest=tmp_fmu, project_files=list(project_files),
            needsExecutionTool=True,  # the host's Python interpreter with numpy
            canHandleVariableCommunicationStepSize=True,
            canInterpolateInputs=False,
            canBeInstantiatedOnlyOncePerProcess=False,
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
    finally:
        sys.path[:] = saved_path
        _forget_modules(*modules)
    final = out_dir / f"{model}.fmu"
    os.replace(tmp_fmu, final)
    return final


def fmu_defaults(runtime, table, gear: GearPair, config: FmuConfig) -> tuple[dict, dict]:
    """Start values of the parameters and inputs: the bundled library's defaults, then the config.

    ``runtime``: the ``(mesh_table, dynamics)`` modules that compute them (the pythonfmu
    bundle's copies, or the installed ones); ``table``: a MeshTable of that ``mesh_table``, or
    the path of a table file it loads (a bundle's MeshTable is its own class).

    J1, J2 from the gear blanks (``DynamicParameters.from_gear``); max_internal_step the
    library's accurate FMU step for these parameters (``dynamics.fmu_internal_step``); T1 the table's
    nominal torque and T2 the library's phase-averaged quasi-static load torque for it
    (``mean_load_torque``), so that the defaults run at a steady operating point.
    """
    mesh_table, dynamics = runtime
    if not isinstance(table, mesh_table.MeshTable):
        table = mesh_table.load_table(table)
    given = {k: float(v) for k, v in config.parameters.items()}
    omega1 = given.get("omega1_start", float(dynamics.DynamicParameters().omega1))
    kwargs = {k: given[k] for k in DYNAMIC_PARAMETERS if k in given}
    if omega1 > 0:
        kwargs["omega1"] = omega1
    try:
        params = dynamics.DynamicParameters.from_gear(gear, **kwargs)
        model = dynamics.prepare(table, params)
    except ValueError as exc:
        raise FmuConfigError(f"{config.source}: [parameters] {exc}") from None
    values = {name: float(getattr(params, name)) for name in DYNAMIC_PARAMETERS}
    values["omega1_start"] = omega1
    values["max_internal_step"] = float(dynamics.fmu_internal_step(model))
    values.update(given)
    t1 = float(config.inputs.get("T1", table.scalars["torque_nominal"]))
    inputs = {"T1": t1, "T2": float(config.inputs.get("T2", dynamics.mean_load_torque(model, t1)))}
    # The slave discards every step with inputs beyond these limits (either sign: a negative T1
    # starts on the coast flanks): refuse such start values here, naming the key.
    factor = float(config.limits.get("torque_factor", DEFAULT_TORQUE_FACTOR))
    nominal = float(table.scalars["torque_nominal"])
    ratio = float(table.scalars["base_radius2"]) / float(table.scalars["base_radius1"])
    for key, hi in (("T1", factor * nominal), ("T2", factor * nominal * ratio)):
        if not -hi <= inputs[key] <= hi:
            raise FmuConfigError(f"{config.source}: [inputs] {key}={inputs[key]!r} N.m is outside the allowed "
                                 f"range [{-hi:.6g}, {hi:.6g}] N.m (limits.torque_factor={factor:g} times the "
                                 "table's nominal torque)")
    return values, inputs


# ---------------------------------------------------------------------- build
def gear_description(gear: GearPair) -> str:
    """The FMU's description of a gear set (both backends)."""
    return (f"Helical gear pair z1={gear.z1}/z2={gear.z2}, m_n={gear.normal_module:g} m, "
            f"beta={math.degrees(gear.helix_angle):.4g} deg: 6-DOF bending-torsion-axial "
            "dynamics with friction-modulated mesh stiffness (gearmodel)")


BACKENDS = ("auto", "native", "pythonfmu")
#: The gear-pair models an FMU can be built of (gearmodel.dynamics, gearmodel.dynamics3d).
MODELS = ("paper-6dof", "3d")


def resolve_backend(backend: str) -> str:
    """``native`` or ``pythonfmu``: ``auto`` is native where a C compiler is found."""
    from .fmu_native import find_compiler

    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r} is not one of {', '.join(BACKENDS)}")
    if backend == "auto":
        return "native" if find_compiler() else "pythonfmu"
    return backend


def build_fmu(config=None, out_dir="dist", cache_dir=None, table: MeshTable | None = None,
              runtime_sources: dict | None = None, backend: str = "auto", model: str = "paper-6dof") -> Path:
    """Build ``<out_dir>/HelicalGearPair.fmu`` and return its path.

    ``model``: ``paper-6dof`` (the paper's model, this FMU) or ``3d`` (the 3-D lumped model,
    ``HelicalGearPair3D.fmu``, :mod:`gearmodel.dynamics3d.fmu_build`; ``table`` then a
    MeshTable3D): a structural choice, the two FMUs' variables differ.

    ``backend``: ``native`` (C, :mod:`gearmodel.fmu_native`: no Python in the host),
    ``pythonfmu`` (the slave runs in the host's Python with numpy) or ``auto`` (native
    where a C compiler is found, else pythonfmu). Both have the same variables, value
    references, units, descriptions and start values (:mod:`gearmodel.fmu_contract`).

    Parameters
    ----------
    config : None (the paper case), a path to a TOML/JSON file, a dict of sections, or
        an :class:`FmuConfig`.
    out_dir : directory of the FMU (created if needed).
    cache_dir : mesh-table cache, default :func:`default_cache_dir`.
    table : a precomputed table to bundle instead of building/caching one.
    runtime_sources : ``{name: path}`` to bundle other versions of the runtime modules
        (default: this package's), keyed by RUNTIME_MODULES names: ``"mesh_table"``,
        ``"dynamics.mesh_law"``, ... a file each; ``"dynamics"`` the package's ``__init__.py``
        or its directory (see :func:`runtime_source_files`).
    """
    if model not in MODELS:
        raise ValueError(f"model={model!r} is not one of {', '.join(MODELS)}")
    if model == "3d":
        if runtime_sources:
            raise ValueError("runtime_sources apply to the paper-6dof model only")
        from .dynamics3d.fmu_build import build_fmu_3d
        return build_fmu_3d(config, out_dir, cache_dir, table, backend)
    if resolve_backend(backend) == "native":
        if runtime_sources:
            raise ValueError("runtime_sources apply to the pythonfmu backend only")
        from .fmu_native import build_gear_pair_fmu
        return build_gear_pair_fmu(config, out_dir, cache_dir, table)
    from pythonfmu import __version__ as pythonfmu_version

    config = as_config(config)
    gear = config.gear_pair()
    if table is None:
        table = fmu_table_for(config, cache_dir)
    elif table.gear and GearPair.from_dict(table.gear) != gear:
        raise ValueError("the given table was built for another gear set than the configuration's")

    bundled = bundle_runtime(runtime_sources)
    support = slave_support_sources()
    slave_source = bundle_source(SLAVE_SOURCE.read_text(encoding="utf-8"), "slave",
                                 bundled=RUNTIME_MODULES + SLAVE_SUPPORT_MODULES, allowed=("numpy", "pythonfmu"))
    code_hash = sha256_hex(canonical({"slave": slave_source, **support, "runtime": bundled,
                                    "pythonfmu": pythonfmu_version}))
    table_hash = table.content_hash
    limit_factor = float(config.limits.get("torque_factor", DEFAULT_TORQUE_FACTOR))
    torque_nominal = float(table.scalars["torque_nominal"])
    ratio = float(table.scalars["base_radius2"]) / float(table.scalars["base_radius1"])
    experiment = {**DEFAULT_EXPERIMENT, **{k: float(v) for k, v in config.experiment.items()}}

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gearpair_fmu_") as tmp:
        stage = Path(tmp)
        # A provisional package name, only to read the bundled library's defaults.
        probe = f"gearmodel_rt_probe_{code_hash[:12]}"
        probe_dir = stage / "probe" / probe
        probe_dir.mkdir(parents=True)
        write_bundle(probe_dir, bundled)
        (probe_dir / "__init__.py").write_text('"""Build-time probe of the FMU runtime."""\n')
        save_table(table, stage / "probe" / TABLE_FILE)
        try:
            parameters, inputs = fmu_defaults(_load_bundle(probe_dir, probe), stage / "probe" / TABLE_FILE,
                                               gear, config)
        finally:
            _forget_modules(probe)

        build_hash = sha256_hex(canonical({"code": code_hash, "table": table_hash, "parameters": parameters,
                                         "inputs": inputs, "experiment": experiment,
                                         "torque_factor": limit_factor}))
        tag = build_hash[:12]
        package, slave_module = f"gearmodel_rt_{tag}", f"helicalgearpair_{tag}"
        info = {
            "model_name": MODEL_NAME,
            "description": gear_description(gear),
            "version": gearmodel.__version__,
            "guid": "{" + str(uuid.UUID(hex=build_hash[:32])) + "}",
            "build_hash": build_hash,
            "code_hash": code_hash,
            "package": package,
            "slave_module": slave_module,
            "table_file": TABLE_FILE,
            "table_hash": table_hash,
            "gear": gear.to_dict(),
            "table_options": table.options,
            "parameters": parameters,
            "inputs": inputs,
            "torque_limit": {"T1": limit_factor * torque_nominal, "T2": limit_factor * torque_nominal * ratio},
            "default_experiment": {"startTime": experiment["start_time"], "stopTime": experiment["stop_time"],
                                   "stepSize": experiment["step_size"]},
        }
        res = stage  # the entry script and the package side by side, as in resources/
        pkg_dir = res / package
        pkg_dir.mkdir(parents=True)
        write_bundle(pkg_dir, {**bundled, **support, "slave": slave_source})
        (pkg_dir / "__init__.py").write_text(
            f'"""gearmodel {gearmodel.__version__} runtime of the HelicalGearPair FMU, build {tag}."""\n',
            encoding="utf-8")
        save_table(table, res / TABLE_FILE)
        (res / BUILD_INFO_FILE).write_text(json.dumps(info, indent=1, sort_keys=True), encoding="utf-8")
        script = stage / f"{slave_module}.py"
        script.write_text(ENTRY_MODULE.format(model=MODEL_NAME, tag=tag, package=package), encoding="utf-8")

        return build_with_pythonfmu(script, MODEL_NAME, out_dir,
                                    [pkg_dir, res / TABLE_FILE, res / BUILD_INFO_FILE], (slave_module, package))


def add_backend_option(parser) -> None:
    """The ``--backend`` option of every command that builds the gear-pair FMU."""
    parser.add_argument("--backend", choices=BACKENDS, default="auto",
                        help="FMU backend: native (C, compiled here with $CC or cc; no Python needed in the "
                             "host, >100x real time), pythonfmu (runs in the host's Python with numpy), or auto "
                             "(default: native where a C compiler is found, else pythonfmu)")


def add_model_option(parser) -> None:
    """The ``--model`` option of the commands that build the gear-pair FMU."""
    parser.add_argument("--model", choices=MODELS, default="paper-6dof",
                        help="paper-6dof (default: the paper's 6-DOF model, HelicalGearPair.fmu) or 3d (6 DOF per "
                             "gear with tilts and bearing forces and moments, HelicalGearPair3D.fmu)")


def main(argv=None) -> int:
    """``build_fmu.py`` / ``gearmodel build-fmu`` command line; returns the exit code."""
    import argparse

    parser = argparse.ArgumentParser(
        prog="build_fmu.py",
        description=(f"Build the {MODEL_NAME} FMI 2.0 co-simulation FMU (native C or pythonfmu, see --backend). Computes the "
                     "friction-modulated mesh-stiffness table of the gear set (or reuses a cached one), "
                     "bundles it with the runtime code and writes DIR/HelicalGearPair.fmu. "
                     "Inputs: T1, T2 [N m]. Outputs: y1, z1, y2, z2 [m], theta1, theta2 [rad], "
                     "omega1, omega2 [rad/s], F_mesh [N], dte [m], k_mesh [N/m], y1_dot, z1_dot, y2_dot, "
                     "z2_dot [m/s], friction_power [W]."),
        epilog=("Config sections (TOML or JSON, SI units, all optional): [gear] GearPair fields "
                "(default: the paper's z=31/102, m_n=4.5e-3 m, beta=28.34 deg, b=0.04 m); [table] torque "
                "(nominal T1, default 1000 N m) and MeshOptions fields; [parameters] mu, c_mesh [N s/m], "
                "k_bearing [N/m], c_bearing [N s/m], m1, m2 [kg], J1, J2 [kg m2], omega1_start "
                "(default 31.56 rad/s = P/T1), max_internal_step [s] (default: one interval of the computed table grid at omega1_start, 2/3 of one for a table not resampled); [inputs] T1, T2 [N m]; "
                "[experiment] start_time, stop_time, step_size [s] (default 0, 0.1, 1e-3); "
                f"[limits] torque_factor (default {DEFAULT_TORQUE_FACTOR:g}). See README.md, \"The FMU\"."))
    parser.add_argument("--config", metavar="FILE", help="TOML or JSON gear-set configuration (default: the paper case)")
    parser.add_argument("--out", metavar="DIR", default="dist", help="output directory (default: dist)")
    parser.add_argument("--cache", metavar="DIR", default=None,
                        help="mesh-table cache directory (default: $GEARMODEL_CACHE or ~/.cache/gearmodel)")
    add_backend_option(parser)
    add_model_option(parser)
    args = parser.parse_args(argv)
    from .fmu_native import CompilerNotFound
    try:
        path = build_fmu(config=args.config, out_dir=args.out, cache_dir=args.cache, backend=args.backend,
                         model=args.model)
    except (FmuConfigError, ValueError, OSError, CompilerNotFound) as exc:
        msg = " ".join(str(exc).split())
        print(f"build_fmu: error: {msg}", file=sys.stderr)
        return 2
    print(path)
    return 0
