"""Build the 3-D gear-pair FMU (``HelicalGearPair3D.fmu``, contract
:data:`gearmodel.fmu_contract_3d.HELICAL_GEAR_PAIR_3D`) with either backend.

The configuration is the 6-DOF FMU's (:mod:`gearmodel.fmu_config`: [gear], [table],
[inputs], [experiment], [limits]) with the [parameters] of the 3-D contract. The build
computes the 3-D mesh table of the gear set (:func:`gearmodel.dynamics3d.mesh_table_3d`,
cached like the 6-DOF table, at its computed phase resolution: the 3-D model's step limit
follows the table's interval), resolves the library's defaults (the bearing values per
direction, the tilting ones from ``bearing_span``, the inertias of the blanks, the
internal step limit ``h_max`` of :func:`gearmodel.dynamics3d.prepare`, T2 the mean
quasi-static load torque) into start values, and packages

* native: ``fmu_src/native/helical_gear_pair_3d.c`` over the shared glue
  (:func:`gearmodel.fmu_native.package_fmu`), the table as ``mesh_table_3d.bin`` alone (its
  only copy, :func:`gearmodel.dynamics3d.table_file.table_from_native_bytes_3d` rebuilds it);
* pythonfmu: ``fmu_src/helical_gear_pair_3d.py`` over ``slave_base.py`` with the runtime
  modules of both models (:data:`RUNTIME_MODULES_3D`) bundled as ``gearmodel_rt_<hash>``
  (the isolation scheme of :mod:`gearmodel.fmu_build`), the table as ``mesh_table_3d.npz``.
"""
from __future__ import annotations

import hashlib
import json
import math
import tempfile
import uuid
from pathlib import Path

import gearmodel

from ..fmu_contract_3d import GEAR_PAIR_3D_PARAMETERS, HELICAL_GEAR_PAIR_3D
from .table3d import MeshTable3D
from .table_file import load_table_3d, native_table_bytes_3d, save_table_3d, table_hash

MODEL_NAME = HELICAL_GEAR_PAIR_3D.model_name
BUILD_INFO_FILE = "gearpair3d_build.json"
TABLE_FILE = "mesh_table_3d.npz"
NATIVE_TABLE_FILE = "mesh_table_3d.bin"
#: Bundled into the pythonfmu FMU besides the 6-DOF runtime (dynamics3d's expm is gearmodel.dynamics').
DYNAMICS3D_MODULES = ("dynamics3d", "dynamics3d.parameters", "dynamics3d.table3d", "dynamics3d.model",
                      "dynamics3d.integrator", "dynamics3d.analysis", "dynamics3d.table_file")


def runtime_modules_3d() -> tuple:
    from ..fmu_build import RUNTIME_MODULES
    return RUNTIME_MODULES + DYNAMICS3D_MODULES


# ---------------------------------------------------------------------- configuration
def _raw_config(config) -> tuple:
    """(sections dict, source) of ``config`` (None, a TOML/JSON path, a dict or an FmuConfig)."""
    import os

    from ..fmu_config import FmuConfig, FmuConfigError
    if config is None:
        return {}, "<defaults>"
    if isinstance(config, FmuConfig):
        return config.to_dict(), config.source
    if isinstance(config, dict):
        return dict(config), "<dict>"
    if isinstance(config, (str, os.PathLike)):
        path = Path(config)
        try:
            raw = path.read_bytes()
        except OSError as exc:
            raise FmuConfigError(f"{path}: cannot be read: {exc.strerror}") from None
        try:
            if path.suffix.lower() == ".toml":
                import tomllib
                return tomllib.loads(raw.decode("utf-8")), str(path)
            return json.loads(raw.decode("utf-8")), str(path)
        except (UnicodeDecodeError, ValueError, RecursionError) as exc:
            raise FmuConfigError(f"{path}: not valid {'TOML' if path.suffix.lower() == '.toml' else 'JSON'}: "
                                 f"{exc}") from None
    raise TypeError(f"config must be None, a path, a dict or an FmuConfig, not {type(config).__name__}")


def config_3d(config) -> tuple:
    """(FmuConfig without [parameters], the [parameters] dict checked against the 3-D contract)."""
    from ..fmu_config import FmuConfig, FmuConfigError, _check_number
    data, source = _raw_config(config)
    if not isinstance(data, dict):
        raise FmuConfigError(f"{source}: the configuration must be a table/object of sections")
    params = data.get("parameters", {})
    if not isinstance(params, dict):
        raise FmuConfigError(f"{source}: key parameters must be a section (table/object)")
    base = FmuConfig.from_dict({k: v for k, v in data.items() if k != "parameters"}, source=source)
    variables = {v.name: v for v in HELICAL_GEAR_PAIR_3D.parameters}
    for key, value in params.items():
        if key not in variables:
            raise FmuConfigError(f"{source}: unknown key parameters.{key}; allowed: {', '.join(variables)}")
        _check_number(f"parameters.{key}", value, source)
        problem = variables[key].problem(value)
        if problem:
            raise FmuConfigError(f"{source}: parameters.{key}={value!r} is outside the allowed range "
                                 f"{variables[key].range_text()} (the FMU could not initialise)")
    if "lock_tilt" in params and params["lock_tilt"] not in (0, 1):
        raise FmuConfigError(f"{source}: parameters.lock_tilt={params['lock_tilt']!r} must be 0 or 1")
    return base, {k: float(v) for k, v in params.items()}


def fmu_table_3d(config, cache_dir=None) -> MeshTable3D:
    """The 3-D mesh table of ``config`` (an FmuConfig), from ``cache_dir`` when an identical
    build is cached there (the rules of :func:`gearmodel.table_cache.mesh_table_for`)."""
    from ..load_sharing import MeshOptions
    from ..table_cache import canonical, default_cache_dir, library_fingerprint, private_directory, sha256_hex
    from .table3d import mesh_table_3d

    cache_dir = Path(default_cache_dir() if cache_dir is None else cache_dir)
    gear = config.gear_pair()
    options = MeshOptions(**{k: v for k, v in config.table.items() if k != "torque"})
    torque = float(config.table.get("torque", 1000.0))
    code = hashlib.sha256((Path(__file__).parent / "table3d.py").read_bytes()).hexdigest()
    key = sha256_hex(canonical({"gear": gear.to_dict(), "table": config.table, "library": library_fingerprint(),
                                "table3d": code}))[:24]
    path = cache_dir / f"mesh_table_3d_{key}.npz"
    private = private_directory(cache_dir)
    if private and path.is_file():
        try:
            cached = load_table_3d(path)
            if cached.gear == gear.to_dict() and float(cached.scalars["torque_nominal"]) == torque:
                return cached
        except ValueError:
            pass   # corrupt or stale: rebuild
    table = mesh_table_3d(gear, options, torque)
    if private:
        save_table_3d(table, path)
    return table


def fmu_defaults_3d(table: MeshTable3D, gear, config, given: dict) -> tuple:
    """(parameters, inputs): start values from the library's defaults (Parameters3D with the
    blanks' inertias, the resolved bearing and tilting values, max_internal_step = h_max of
    prepare), then the config's; T1 the table's nominal torque, T2 its mean load torque."""
    from ..fmu_config import DEFAULT_TORQUE_FACTOR, FmuConfigError
    from . import Parameters3D, mean_load_torque, prepare, resolve_inertias

    omega1 = given.get("omega1_start", Parameters3D().omega1)
    kwargs = {k: given[k] for k in GEAR_PAIR_3D_PARAMETERS if k in given}
    if "lock_tilt" in kwargs:
        kwargs["lock_tilt"] = bool(kwargs["lock_tilt"])
    if omega1 > 0:
        kwargs["omega1"] = omega1
    try:
        params = Parameters3D(**kwargs)
        j1, j2, jd1, jd2 = resolve_inertias(params, gear)
        params = params.replace(J1=j1, J2=j2, Jd1=jd1, Jd2=jd2)
        kb, cb = params.bearing_stiffness(), params.bearing_damping()
        params = params.replace(k_bearing_x=float(kb[0]), k_bearing_z=float(kb[2]), k_tilt=float(kb[3]),
                                c_bearing_x=float(cb[0]), c_bearing_z=float(cb[2]), c_tilt=float(cb[3]))
        model = prepare(table, params)
    except ValueError as exc:
        raise FmuConfigError(f"{config.source}: [parameters] {exc}") from None
    values = {name: float(getattr(params, name)) for name in GEAR_PAIR_3D_PARAMETERS}
    values["omega1_start"] = float(omega1)
    values["max_internal_step"] = float(model.h_max)
    values.update(given)
    t1 = float(config.inputs.get("T1", table.scalars["torque_nominal"]))
    inputs = {"T1": t1, "T2": float(config.inputs.get("T2", mean_load_torque(model, t1)))}
    factor = float(config.limits.get("torque_factor", DEFAULT_TORQUE_FACTOR))
    nominal = float(table.scalars["torque_nominal"])
    ratio = float(table.scalars["base_radius2"]) / float(table.scalars["base_radius1"])
    for key, lo, hi in (("T1", 0.0, factor * nominal), ("T2", -factor * nominal * ratio, factor * nominal * ratio)):
        if not lo <= inputs[key] <= hi:
            raise FmuConfigError(f"{config.source}: [inputs] {key}={inputs[key]!r} N.m is outside the allowed "
                                 f"range [{lo:.6g}, {hi:.6g}] N.m (limits.torque_factor={factor:g} times the "
                                 "table's nominal torque; T1 >= 0)")
    return values, inputs, {"T1": factor * nominal, "T2": factor * nominal * ratio}


def gear_description_3d(gear) -> str:
    return (f"Helical gear pair z1={gear.z1}/z2={gear.z2}, m_n={gear.normal_module:g} m, "
            f"beta={math.degrees(gear.helix_angle):.4g} deg: 3-D lumped model, 6 DOF per gear (off-line-of-action, "
            "line-of-action, axial, two tilts, spin), friction normal to the plane of action, bearing forces and "
            "moments (gearmodel)")


def _prepared(config, cache_dir, table):
    base, given = config_3d(config)
    gear = base.gear_pair()
    if table is None:
        table = fmu_table_3d(base, cache_dir)
    elif not isinstance(table, MeshTable3D):
        raise ValueError(f"table must be a MeshTable3D, got {type(table).__name__}")
    elif table.gear and table.gear != gear.to_dict():
        raise ValueError("the given table was built for another gear set than the configuration's")
    if "mu" in given and given["mu"] > table.mu_max:
        raise ValueError(f"parameters.mu={given['mu']!r} is outside the mesh table's range [0, {table.mu_max}]")
    parameters, inputs, limits = fmu_defaults_3d(table, gear, base, given)
    from ..fmu_config import DEFAULT_EXPERIMENT
    experiment = {**DEFAULT_EXPERIMENT, **{k: float(v) for k, v in base.experiment.items()}}
    return base, gear, table, parameters, inputs, limits, experiment


# ---------------------------------------------------------------------- native
def build_native_3d(config=None, out_dir="dist", cache_dir=None, table=None, cc=None) -> Path:
    """``<out_dir>/HelicalGearPair3D.fmu`` compiled from C (no Python in the host)."""
    from .. import fmu_native as fn
    _, gear, table, parameters, inputs, limits, experiment = _prepared(config, cache_dir, table)
    if fn.find_compiler() is None:
        raise fn.CompilerNotFound("no C compiler found (set CC or install cc); build with --backend pythonfmu")
    data = native_table_bytes_3d(table)
    table_sha = hashlib.sha256(data[:-32]).hexdigest()
    starts = {**parameters, **inputs}
    guid = fn.guid_of("native", MODEL_NAME, fn.source_hash(MODEL_NAME), table_sha, starts, limits, experiment)
    info = {"model_name": MODEL_NAME, "backend": "native", "version": gearmodel.__version__, "guid": guid,
            "table_file": NATIVE_TABLE_FILE, "table_hash": table_hash(table), "native_table_sha256": table_sha, "gear": gear.to_dict(), "table_options": table.options,
            "parameters": parameters, "inputs": inputs, "torque_limit": limits}
    return fn.package_fmu(
        HELICAL_GEAR_PAIR_3D, starts, guid, gear_description_3d(gear), gearmodel.__version__, out_dir,
        resources={NATIVE_TABLE_FILE: data, BUILD_INFO_FILE: json.dumps(info, indent=1, sort_keys=True).encode()},
        resource_sha256=table_sha, ranges={k: (-v, v, False, False) for k, v in limits.items()},
        experiment={"startTime": experiment["start_time"], "stopTime": experiment["stop_time"],
                    "stepSize": experiment["step_size"]}, cc=cc)


# ---------------------------------------------------------------------- pythonfmu
def bundle_runtime_3d() -> dict:
    """``{name: bundled source}`` of :func:`runtime_modules_3d` (the checks of fmu_build.bundle_source)."""
    from ..fmu_build import _is_package, _module_file, bundle_package_init, bundle_source
    modules = runtime_modules_3d()
    root = Path(gearmodel.__file__).resolve().parent
    out = {}
    for name in modules:
        package = _is_package(name, modules)
        text = _module_file(root, name.split("."), package).read_text(encoding="utf-8")
        if package:
            text = bundle_package_init(text, name, bundled=modules)
        out[name] = bundle_source(text, name, bundled=modules)
    return out


def build_pythonfmu_3d(config=None, out_dir="dist", cache_dir=None, table=None) -> Path:
    """``<out_dir>/HelicalGearPair3D.fmu`` running in the host's Python (pythonfmu)."""
    from pythonfmu import __version__ as pythonfmu_version

    from .. import fmu_build as fb
    from ..table_cache import canonical, sha256_hex
    _, gear, table, parameters, inputs, limits, experiment = _prepared(config, cache_dir, table)
    modules = runtime_modules_3d()
    bundled = bundle_runtime_3d()
    support = fb.slave_support_sources()
    slave_source = fb.bundle_source(fb.fmu_source("helical_gear_pair_3d.py").read_text(encoding="utf-8"), "slave",
                                    bundled=modules + fb.SLAVE_SUPPORT_MODULES, allowed=("numpy", "pythonfmu"))
    code_hash = sha256_hex(canonical({"slave": slave_source, **support, "runtime": bundled,
                                      "pythonfmu": pythonfmu_version}))
    digest = table_hash(table)
    build_hash = sha256_hex(canonical({"code": code_hash, "table": digest, "parameters": parameters,
                                       "inputs": inputs, "experiment": experiment, "limits": limits}))
    tag = build_hash[:12]
    package, slave_module = f"gearmodel_rt_{tag}", f"helicalgearpair3d_{tag}"
    info = {"model_name": MODEL_NAME, "description": gear_description_3d(gear), "version": gearmodel.__version__,
            "guid": "{" + str(uuid.UUID(hex=build_hash[:32])) + "}", "build_hash": build_hash,
            "code_hash": code_hash, "package": package, "slave_module": slave_module, "table_file": TABLE_FILE,
            "table_hash": digest, "gear": gear.to_dict(), "table_options": table.options,
            "parameters": parameters, "inputs": inputs, "torque_limit": limits,
            "default_experiment": {"startTime": experiment["start_time"], "stopTime": experiment["stop_time"],
                                   "stepSize": experiment["step_size"]}}
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="gearpair3d_fmu_") as tmp:
        res = Path(tmp)
        pkg_dir = res / package
        pkg_dir.mkdir(parents=True)
        fb.write_bundle(pkg_dir, {**bundled, **support, "slave": slave_source})
        (pkg_dir / "__init__.py").write_text(
            f'"""gearmodel {gearmodel.__version__} runtime of the {MODEL_NAME} FMU, build {tag}."""\n',
            encoding="utf-8")
        save_table_3d(table, res / TABLE_FILE)
        (res / BUILD_INFO_FILE).write_text(json.dumps(info, indent=1, sort_keys=True), encoding="utf-8")
        script = res / f"{slave_module}.py"
        script.write_text(fb.ENTRY_MODULE.format(model=MODEL_NAME, tag=tag, package=package), encoding="utf-8")
        return fb.build_with_pythonfmu(script, MODEL_NAME, out_dir, [pkg_dir, res / TABLE_FILE, res / BUILD_INFO_FILE],
                                       (slave_module, package))


def build_fmu_3d(config=None, out_dir="dist", cache_dir=None, table=None, backend: str = "auto") -> Path:
    """``<out_dir>/HelicalGearPair3D.fmu`` with ``backend`` native, pythonfmu or auto
    (:func:`gearmodel.fmu_build.resolve_backend`)."""
    from ..fmu_build import resolve_backend
    if resolve_backend(backend) == "native":
        return build_native_3d(config, out_dir, cache_dir, table)
    return build_pythonfmu_3d(config, out_dir, cache_dir, table)
