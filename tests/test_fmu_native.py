"""The native (C) FMU backend through fmpy: contract, agreement with the numpy reference, jitter.

The C conformance and bad-input checks under AddressSanitizer, and the plain C host, are
in tests/test_fmu_native_c.py; the other hosts (libcosim, ecos) in
tests/test_fmu_native_hosts.py.

Tolerances. The C stepper performs the numpy reference's operations in the same order
except two: the matrix exponentials (LU with partial pivoting here, LAPACK there) and the
36x24 matrix-vector product of each sub-step (BLAS there), so the propagators agree to
about 1e-14 relative and every sub-step differs in the last bits. The paper case with a
prescribed load torque is a neutrally stable rotation driven by the phase-dependent mesh
forces, and it amplifies such differences: perturbing the numpy step matrix by half an
ulp (1e-16 relative) already moves omega1 by 3e-6 of its range after 1 s. Hence:

* over the first 20 ms the native FMU equals the numpy stepper to 1e-9 of each signal's
  largest magnitude over the run (the round-off tolerance of tests/test_fmu.py);
* over 1 s its deviation from numpy is compared with numpy's own deviation under a
  perturbation of its step matrix of the size of the two propagators' difference
  (1e-14 relative): it must not exceed five times that floor (and 1e-4 of the range).
"""
from __future__ import annotations

import dataclasses
import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from test_fmu import OUTPUTS, ROUND_OFF, STATE_INDEX, Built, Instance, _built, library_model

from gearmodel import dynamics
from gearmodel.fmu_contract import CONTRACTS, HELICAL_GEAR_PAIR
from gearmodel.fmu_native import build_gear_pair_fmu

#: Deviation allowed over 1 s, as a multiple of numpy's own round-off floor (module docstring).
FLOOR_FACTOR = 5.0


@pytest.fixture(scope="session")
def native(native_fmu, tmp_path_factory) -> Built:
    return _built(native_fmu, None, tmp_path_factory.mktemp("native_cache"), tmp_path_factory.mktemp("native_unzip"))


@pytest.fixture(scope="session")
def pythonfmu_paper(tmp_path_factory):
    from gearmodel.fmu_build import build_fmu
    return build_fmu(out_dir=tmp_path_factory.mktemp("pythonfmu_paper"), backend="pythonfmu")


def _variables(path):
    md = read_model_description(str(path))
    return [(v.name, v.valueReference, v.causality, v.variability, v.unit, v.description,
             None if v.start is None else float(v.start)) for v in md.modelVariables]


# ---------------------------------------------------------------------------- contract
def test_validate_fmu_reports_no_problem(native_fmu, native_components):
    assert validate_fmu(str(native_fmu)) == []
    for path in native_components.values():
        assert validate_fmu(str(path)) == []


def test_same_variables_as_the_pythonfmu_backend(native_fmu, pythonfmu_paper):
    """Names, value references, causality, variability, units, descriptions and start
    values: identical (both come from gearmodel.fmu_contract and the same build defaults)."""
    a, b = _variables(native_fmu), _variables(pythonfmu_paper)
    assert [v[:6] for v in a] == [v[:6] for v in b]
    # pythonfmu writes start values with 16 significant digits, the native build with 17
    # (round-trip exact): equal to 1e-15.
    assert all((x[6] is None) == (y[6] is None) and (x[6] is None or abs(x[6] - y[6]) <= 1e-15 * abs(y[6]))
               for x, y in zip(a, b))
    assert [v[0] for v in _variables(native_fmu)] == [v.name for v in HELICAL_GEAR_PAIR.variables]


def test_components_have_the_contracts_variables(native_components):
    for name, path in native_components.items():
        assert [v[:3] for v in _variables(path)] == [
            (v.name, i, v.causality) for i, v in enumerate(CONTRACTS[name].variables)]


def test_fmu_carries_its_sources_and_a_checked_table(native_fmu):
    with zipfile.ZipFile(native_fmu) as zf:
        names = set(zf.namelist())
        md = zf.read("modelDescription.xml").decode()
        source = zf.read("sources/HelicalGearPair.c").decode()
    assert {n for n in names if n.startswith("sources/")} == {"sources/HelicalGearPair.c"}
    for f in ("resources/mesh_table.bin", "binaries/linux64/HelicalGearPair.so"):
        assert f in names
    assert '<File name="HelicalGearPair.c"/>' in md and 'needsExecutionTool="false"' in md
    # the one translation unit holds every unit and header of the build, each once, in order
    units = ["fmi2_glue.c", "sha256.c", "dense.c", "unit_support.c", "helical_gear_pair.c", "mesh_contact.c",
             "gear_table.c", "fmu_config.c"]
    at = [source.index(f'#line 1 "{u}"') for u in units]
    assert at == sorted(at)
    for f in ("fmi2_api.h", "model.h", "sha256.h", "dense.h", "gear_table.h", "mesh_contact.h", "fmu_config.h"):
        assert source.count(f'#line 1 "{f}"') == 1, f
    assert '#include "' not in source


def test_guid_tracks_the_table_and_is_reproducible(native_fmu, tmp_path):
    guid = read_model_description(str(native_fmu)).guid
    assert read_model_description(str(build_gear_pair_fmu(None, tmp_path / "again"))).guid == guid
    other = build_gear_pair_fmu({"table": {"n_phase": 128}}, tmp_path / "other")
    assert read_model_description(str(other)).guid != guid


# ---------------------------------------------------------------------------- numpy reference
def _library_states(built: Built, n_steps: int, h: float = 1e-3, perturb: float = 0.0) -> np.ndarray:
    """The numpy stepper on the FMU's grid with its start values; optionally with the step
    matrix perturbed by ``perturb`` (relative, normal, fixed seed) to measure the round-off floor."""
    model, p = library_model(built)
    T1, T2 = built.info["inputs"]["T1"], built.info["inputs"]["T2"]
    if perturb:
        _perturb_steps(model, dynamics.internal_step(model, h, p["max_internal_step"])[1], perturb)
    x = dynamics.static_equilibrium(model, None, T1, p["omega1_start"])
    rows = [_output_row(x, model)]
    for _ in range(n_steps):
        x = dynamics.advance(x, 0.0, h, T1, T2, model, max_step=p["max_internal_step"])
        rows.append(_output_row(x, model))
    return np.array(rows)


def _perturb_steps(model, sub: float, perturb: float) -> None:
    """Replace the cached fused step matrices of internal step ``sub`` (every contact state and
    ladder level; the drive state's first) by copies perturbed by ``perturb`` relative
    (normal, fixed seed)."""
    rng = np.random.default_rng(1)
    props = model.propagators(sub, False)
    perturbed = {}
    for state, ladder in props.items():
        steps = []
        for prop in ladder:
            step = prop.step * (1.0 + perturb * rng.standard_normal(prop.step.shape))
            step.flags.writeable = False
            steps.append(dataclasses.replace(prop, step=step))
        perturbed[state] = tuple(steps)
    model._cache[(float(sub), False)] = perturbed


def _output_row(x, model) -> list:
    mesh = dynamics.mesh_outputs(x, model)
    return [float(x[STATE_INDEX[n]]) if n in STATE_INDEX else float(mesh[n]) for n in OUTPUTS]


def _fmu_run(built: Built, n_steps: int, h: float = 1e-3) -> np.ndarray:
    inst = Instance(built).init()
    times = np.arange(n_steps + 1) * h
    rows = inst.run(times)
    inst.free()
    return rows


@pytest.fixture(scope="module")
def one_second(native):
    return _fmu_run(native, 1000), _library_states(native, 1000)


def test_first_20_ms_equal_the_numpy_stepper_to_round_off(native, one_second):
    fmu, ref = one_second
    scale = np.abs(ref).max(axis=0) + 1e-300
    err = np.abs(fmu[:21] - ref[:21]).max(axis=0) / scale
    assert np.all(err <= ROUND_OFF), dict(zip(OUTPUTS, err))
    assert np.all(ref[:, OUTPUTS.index("F_mesh")] > 0)   # loaded and meshing: not vacuous


def test_one_second_agrees_with_numpy_within_its_round_off_floor(native, one_second):
    fmu, ref = one_second
    floor = np.abs(_library_states(native, 1000, perturb=1e-14) - ref).max(axis=0)
    dev = np.abs(fmu - ref).max(axis=0)
    span = np.ptp(ref, axis=0) + 1e-300
    assert np.all(dev <= FLOOR_FACTOR * floor + 1e-300), dict(zip(OUTPUTS, dev / (floor + 1e-300)))
    assert np.all(dev / span <= 1e-4), dict(zip(OUTPUTS, dev / span))


def test_pythonfmu_and_native_fmus_agree(native, pythonfmu_paper):
    """The two backends of one contract, same importer (fmpy simulate_fmu), 20 ms."""
    a = simulate_fmu(str(native.path), stop_time=0.02, output_interval=1e-3, output=list(OUTPUTS))
    b = simulate_fmu(str(pythonfmu_paper), stop_time=0.02, output_interval=1e-3, output=list(OUTPUTS))
    for name in OUTPUTS:
        scale = np.abs(b[name]).max() + 1e-300
        assert np.abs(a[name] - b[name]).max() / scale <= ROUND_OFF, name


def test_last_bit_jitter_of_the_communication_step_changes_nothing(native):
    """Importers send step sizes that differ in the last bits (fmpy's t_{n+1} - t_n); the
    native stepper reuses its propagator for sub-steps equal to 1e-12 relative, so the
    outputs are bit-identical to those of exact steps."""
    exact = _fmu_run(native, 50)
    inst = Instance(native, "jitter").init()
    rows, t = [inst.get()], 0.0
    for k in range(50):
        h = 1e-3 * (1.0 + (k % 5 - 2) * 2.2e-16)
        inst.step(t, h)
        t += h
        rows.append(inst.get())
    inst.free()
    np.testing.assert_array_equal(np.array(rows), exact)


def test_second_gear_set_runs_and_agrees(tmp_path):
    from test_fmu import OTHER_CONFIG
    path = build_gear_pair_fmu(OTHER_CONFIG, tmp_path / "dist", cache_dir=tmp_path / "cache")
    built = _built(path, OTHER_CONFIG, tmp_path / "cache", tmp_path)
    fmu, ref = _fmu_run(built, 20), _library_states(built, 20)
    scale = np.abs(ref).max(axis=0) + 1e-300
    assert np.all(np.abs(fmu - ref).max(axis=0) / scale <= ROUND_OFF)


def _tip_relief_config() -> dict:
    """The paper's spur equivalent with a linear long tip relief of 15 um on both gears (about
    the loaded deflection at 1000 N m, tests/test_micro_geometry.py), a coarse table."""
    from gearmodel import micro_geometry as mg
    from gearmodel.geometry import GearPair
    spur = GearPair().spur_equivalent()
    relief = {"tip_relief": 15e-6, "tip_relief_length": mg.long_relief_length(spur)}
    return {"gear": {**spur.to_dict(), "micro_geometry": {"pinion": relief, "gear": relief}},
            "table": {"n_slices": 32, "n_phase": 128}}


@pytest.fixture(scope="module")
def tip_relief(tmp_path_factory) -> Built:
    config, tmp = _tip_relief_config(), tmp_path_factory.mktemp("tip_relief")
    path = build_gear_pair_fmu(config, tmp / "dist", cache_dir=tmp / "cache")
    return _built(path, config, tmp / "cache", tmp)


def test_tip_relief_gear_set_agrees_with_numpy(tip_relief):
    """A modified gear set: the no-load error rows travel in the table (not zero: the test is
    not vacuous) and the FMU equals the numpy stepper to ROUND_OFF over 20 ms (as the second
    gear set), forward on the drive flanks and backward on the coast flanks (40 ms, as
    test_backward_drive_on_the_coast_flanks_equals_numpy)."""
    assert np.ptp(tip_relief.table.no_load_te) > 5e-6 and np.ptp(tip_relief.table.no_load_te_coast) > 5e-6
    fmu, ref = _fmu_run(tip_relief, 20), _library_states(tip_relief, 20)
    scale = np.abs(ref).max(axis=0) + 1e-300
    assert np.all(np.abs(fmu - ref).max(axis=0) / scale <= ROUND_OFF), dict(zip(OUTPUTS, np.abs(fmu - ref).max(axis=0) / scale))
    assert np.all(ref[:, OUTPUTS.index("F_mesh")] > 0)
    T2 = tip_relief.info["inputs"]["T2"]
    fmu, ref = _contact_runs(tip_relief, [-1000.0] * 40, [-T2] * 40, 1e-3, {"T1": -1000.0, "omega1_start": -31.56})
    assert np.all(ref[:, -1] == -1) and np.all(fmu[:, -1] == -1)
    err = _rel_err(fmu, ref)
    assert np.all(err <= ROUND_OFF), dict(zip(CONTACT_OUTPUTS, err))


def test_asymmetric_teeth_carry_their_coast_rows_and_agree_with_numpy(tip_relief, tmp_path):
    """Teeth whose coast flanks are not the mirror of the drive flanks (the tip-relief table
    with its coast stiffness 3 % higher and its coast friction factors 10 % lower): the native
    table stores the coast rows (flags: both; the C reader's other path) and the FMU driven
    backward on the coast flanks equals the numpy stepper to ROUND_OFF over 40 ms; the Python
    readers rebuild the same table from the FMU."""
    import json
    import struct

    from fmpy import extract

    from gearmodel import native_table
    from gearmodel.drivetrain import gear_info

    t = tip_relief.table
    table = dataclasses.replace(t, k_mesh_coast=1.03 * t.k_mesh_coast, fric_n_coast=0.9 * t.fric_n_coast,
                                fric_l1_coast=0.9 * t.fric_l1_coast, fric_l2_coast=0.9 * t.fric_l2_coast,
                                ste_coast=np.array(t.ste_coast), no_load_te_coast=np.array(t.no_load_te_coast))
    path = build_gear_pair_fmu(_tip_relief_config(), tmp_path / "dist", table=table)
    with zipfile.ZipFile(path) as zf:
        raw = zf.read("resources/mesh_table.bin")
        info = json.loads(zf.read("resources/gearpair_build.json"))
    assert struct.unpack_from("<I", raw, 16)[0] == native_table.HAS_NO_LOAD_TE | native_table.HAS_COAST_ROWS
    assert gear_info(path).model is not None and info["table_hash"] == table.content_hash
    built = Built(path, extract(str(path), unzipdir=str(tmp_path / "unzip")), read_model_description(str(path)),
                  info, table)
    T2 = built.info["inputs"]["T2"]
    fmu, ref = _contact_runs(built, [-1000.0] * 40, [-T2] * 40, 1e-3, {"T1": -1000.0, "omega1_start": -31.56})
    assert np.all(ref[:, -1] == -1) and np.all(fmu[:, -1] == -1)
    err = _rel_err(fmu, ref)
    assert np.all(err <= ROUND_OFF), dict(zip(CONTACT_OUTPUTS, err))


# ---------------------------------------------------------------------------- components
def test_components_equal_the_pythonfmu_components(native_components, tmp_path):
    """Same RK4 arithmetic in the same order: bit-identical outputs."""
    from gearmodel import drivetrain as dt
    py = dt.build_component_fmus(tmp_path)
    starts = {"TorsionalSpringDamper": {"phi_a": 0.3, "w_a": 2.0, "phi_b": 0.1, "w_b": 1.5}}
    for name, path in native_components.items():
        a = simulate_fmu(str(path), stop_time=0.05, output_interval=1e-3, start_values=starts.get(name, {}))
        b = simulate_fmu(str(py[name]), stop_time=0.05, output_interval=1e-3, start_values=starts.get(name, {}))
        for col in a.dtype.names:
            np.testing.assert_array_equal(a[col], b[col], err_msg=f"{name}.{col}")


# ---------------------------------------------------------------------------- statuses via fmpy
def test_bad_input_discards_and_rollback_continues_bit_identically(native):
    from fmpy.fmi1 import FMICallException

    inst = Instance(native, "bad").init()
    inst.step(0.0, 1e-3)
    state = inst.fmu.getFMUstate()
    before = inst.get()
    inst.set(T1=float("nan"))
    with pytest.raises(FMICallException):
        inst.step(1e-3, 1e-3)              # fmi2Discard: fmpy raises on any status above warning
    np.testing.assert_array_equal(inst.get(), before)
    assert any("T1=nan" in m and "outside the allowed range" in m for _, m in inst.messages)
    inst.fmu.setFMUstate(state)            # the rollback the standard prescribes after a discard
    inst.step(1e-3, 1e-3)
    blob = inst.fmu.serializeFMUstate(inst.fmu.getFMUstate())
    after = inst.get()
    inst.free()
    ref = _fmu_run(native, 2)
    np.testing.assert_array_equal(after, ref[-1])
    fresh = Instance(native, "fresh")
    fresh.fmu.setupExperiment(startTime=0.0)
    fresh.fmu.setFMUstate(fresh.fmu.deSerializeFMUstate(blob))
    np.testing.assert_array_equal(fresh.get(), after)
    fresh.free()


def test_invalid_parameter_fails_initialization_with_an_error(native):
    from fmpy.fmi1 import FMICallException

    inst = Instance(native, "badpar")
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set(mu=0.31)
    with pytest.raises(FMICallException):
        inst.fmu.exitInitializationMode()
    assert any("mu=0.31" in m for _, m in inst.messages)
    inst.fmu.freeInstance()


def test_win64_binary_where_mingw_is_installed(native_fmu, tmp_path):
    """With x86_64-w64-mingw32-gcc on PATH the FMU also carries a win64 DLL (compiled without
    warnings, as every native build) that exports the FMI functions and imports only the
    Windows C runtime and kernel."""
    import shutil
    import subprocess
    if not shutil.which("x86_64-w64-mingw32-gcc") or not shutil.which("x86_64-w64-mingw32-objdump"):
        pytest.skip("no MinGW-w64 cross compiler installed (apt-get install gcc-mingw-w64-x86-64)")
    with zipfile.ZipFile(native_fmu) as zf:
        dll = tmp_path / "HelicalGearPair.dll"
        dll.write_bytes(zf.read("binaries/win64/HelicalGearPair.dll"))
    dump = subprocess.run(["x86_64-w64-mingw32-objdump", "-p", str(dll)], capture_output=True, text=True,
                          check=True).stdout
    imports = {line.split(":")[1].strip().lower() for line in dump.splitlines() if "DLL Name" in line}
    assert imports <= {"kernel32.dll", "msvcrt.dll"}, imports
    for name in ("fmi2Instantiate", "fmi2DoStep", "fmi2SerializeFMUstate", "fmi2GetReal"):
        assert name in dump


def test_readme_variable_table_follows_the_contract():
    """The README's table of the FMU's variables gives the contract's value references."""
    from pathlib import Path
    text = (Path(__file__).resolve().parent.parent / "README.md").read_text(encoding="utf-8")
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    table = {}
    for row in rows:
        cells = [c.strip() for c in row.strip("|").split("|")]
        if len(cells) == 6 and cells[2] in ("input", "parameter", "output"):
            names = [n.strip().strip("`") for n in cells[0].split(",")]
            table.update(zip(names, (int(r) for r in cells[1].split(","))))
    expected = {v.name: i for i, v in enumerate(HELICAL_GEAR_PAIR.variables)}
    assert table == expected


@pytest.mark.slow
@pytest.mark.parametrize("shafts, step", [("fmus", 5e-5), ("in-gear", 1e-3)])
def test_drivetrain_of_native_fmus_equals_the_pythonfmu_drivetrain(native_fmu, native_components, pythonfmu_paper,
                                                                   tmp_path, shafts, step):
    """Motor - shaft - gear pair - shaft - load on the library's fmpy master, once with the
    pythonfmu FMUs and once with the native ones, 0.1 s of the run-up at the drivetrain's
    step: the same trajectories to 1e-8 of each signal's range (measured 6e-10: the stiff
    coupled run-up damps the stepper's round-off instead of accumulating it). Also with the
    shafts in the gear FMU at 1e-3 s, where the rotors extrapolate their torque input (the C
    and Python rotors' affine-input RK4) and the gear integrates the shafts."""
    from gearmodel import drivetrain as dt
    params = dt.DrivetrainParameters(step=step, shafts=shafts)
    runs = {}
    for label, comps, gear in (("python", dt.build_component_fmus(tmp_path, backend="pythonfmu"), pythonfmu_paper),
                               ("native", native_components, native_fmu)):
        assembly, _, _ = dt.drivetrain_assembly(comps, gear, params)
        runs[label] = dt.simulate(assembly, 0.1, params.step)
    a, b = runs["python"], runs["native"]
    for name in a.dtype.names:
        span = max(float(np.ptp(a[name])), 1e-300)
        assert np.max(np.abs(a[name] - b[name])) / span <= 1e-8, name


@pytest.mark.slow
def test_default_internal_step_meets_the_accuracy_contract(native):
    """Issue 9's accuracy criterion in the FMU's own setting (prescribed load torque, 1 ms
    grid, default internal step): the DTE error of the native FMU against the DOP853
    reference (rtol 1e-10) of the same model and table is at most 0.1 % of the DTE
    fluctuation RMS (maximum over the grid; measured 0.011 % over 1 s at this speed,
    0.046 % worst within +-10 % of it: benchmarks/study_smooth_table.py). 0.3 s here."""
    model, p = library_model(native)
    T1, T2 = native.info["inputs"]["T1"], native.info["inputs"]["T2"]
    x0 = dynamics.static_equilibrium(model, None, T1, p["omega1_start"])
    times = np.arange(301) * 1e-3
    ref = dynamics.reference_solution(x0, times, T1, T2, model)
    dte_ref = dynamics.mesh_outputs(ref, model)["dte"]
    dte = _fmu_run(native, 300)[:, OUTPUTS.index("dte")]
    rms = np.sqrt(np.mean((dte_ref - dte_ref.mean()) ** 2))
    assert np.max(np.abs(dte - dte_ref)) <= 1e-3 * rms


@pytest.mark.parametrize("backend", ["native", "pythonfmu"])
def test_drivetrain_names_a_component_that_fails_initialization(backend, tmp_path):
    """Both backends: the master stops at initialization naming the instance and the
    parameter (the native FMU returns fmi2Error, the pythonfmu one can only log it)."""
    from gearmodel import drivetrain as dt
    comps = dt.build_component_fmus(tmp_path, backend=backend)
    asm = dt.Assembly((dt.Instance("load", comps["InertiaLoad"], {"k_q": -1.0}),), ())
    with pytest.raises(RuntimeError, match=r"instance load: .*k_q"):
        dt.simulate(asm, 1e-3, 1e-4)


def test_no_compiler_is_one_line_naming_the_pythonfmu_backend(tmp_path):
    """`--backend native` without a C compiler: exit code 2, one line on stderr that says what
    to do; `--backend auto` then falls back to the pythonfmu backend."""
    import os
    import subprocess
    import sys
    from pathlib import Path
    repo = Path(__file__).resolve().parent.parent
    env = {**os.environ, "CC": "no-such-compiler-anywhere"}
    out = subprocess.run([sys.executable, str(repo / "build_fmu.py"), "--backend", "native", "--out", str(tmp_path)],
                         capture_output=True, text=True, env=env)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "no C compiler" in lines[0] and "--backend pythonfmu" in lines[0], out.stderr
    from gearmodel.fmu_build import resolve_backend
    os.environ["CC"], saved = "no-such-compiler-anywhere", os.environ.get("CC")
    try:
        assert resolve_backend("auto") == "pythonfmu"
    finally:
        if saved is None:
            del os.environ["CC"]
        else:
            os.environ["CC"] = saved


# ---------------------------------------------------------------------------- contact changes (issue 10)
# The scenarios of tests/test_backlash.py through the native FMU, against the numpy stepper
# (gearmodel.dynamics.advance with its located contact changes) on the same grid from the same
# start. Tolerance: ROUND_OFF (1e-9 of each signal's largest magnitude) where the run stays in
# one contact state; through impacts, the round-off floor of numpy itself (module docstring),
# measured here by perturbing numpy's step matrices by 1e-14 relative.
CONTACT_OUTPUTS = OUTPUTS + ("contact_state",)


def _contact_model(built: Built, **override):
    """The library's prepared model of the FMU's parameters (backlash included) with the
    nominal speed |omega1_start| (the FMU's internal step limit, as the pythonfmu slave)."""
    from gearmodel.fmu_contract import GEAR_PAIR_DYNAMIC_PARAMETERS
    p = {**built.info["parameters"], **override}
    kwargs = {n: p[n] for n in GEAR_PAIR_DYNAMIC_PARAMETERS}
    if p["omega1_start"] != 0:
        kwargs["omega1"] = abs(p["omega1_start"])
    return dynamics.prepare(built.table, dynamics.DynamicParameters(**kwargs)), p


def _contact_row(x, model) -> list:
    f, dte, k, power, state = dynamics.mesh_output_values(x, model)
    mesh = {"F_mesh": f, "dte": dte, "k_mesh": k, "friction_power": power, "contact_state": state}
    return [float(x[STATE_INDEX[n]]) if n in STATE_INDEX else float(mesh[n]) for n in CONTACT_OUTPUTS]


def _contact_runs(built: Built, T1, T2, dt: float, start: dict, perturb: float = 0.0):
    """(FMU rows, numpy rows) of CONTACT_OUTPUTS on the grid k dt, inputs T1[k], T2[k] over
    interval k, the FMU initialised with ``start`` (T1, omega1_start, parameters); numpy's
    step matrices optionally perturbed by ``perturb`` (relative, fixed seed)."""
    inst = Instance(built, "contact").init(**start)
    cs = built.vr["contact_state"]

    def row():
        return list(inst.get()) + [float(inst.fmu.getInteger([cs])[0])]

    fmu = [row()]
    for k in range(len(T1)):
        inst.set(T1=T1[k], T2=T2[k])
        inst.step(k * dt, dt)
        fmu.append(row())
    inst.free()
    params = {n: v for n, v in start.items() if n not in ("T1", "T2")}
    model, p = _contact_model(built, **params)
    if perturb:
        _perturb_steps(model, dynamics.internal_step(model, dt, p["max_internal_step"])[1], perturb)
    x = dynamics.static_equilibrium(model, None, start.get("T1", built.info["inputs"]["T1"]), p["omega1_start"])
    ref = [_contact_row(x, model)]
    for k in range(len(T1)):
        x = dynamics.advance(x, k * dt, dt, T1[k], T2[k], model, max_step=p["max_internal_step"])
        ref.append(_contact_row(x, model))
    return np.array(fmu), np.array(ref)


def _rel_err(a, b):
    return np.abs(a - b).max(axis=0) / (np.abs(b).max(axis=0) + 1e-300)


def test_backward_drive_on_the_coast_flanks_equals_numpy(native):
    """T1, T2 and omega1 reversed: the pair runs backward on the coast flanks (contact_state
    -1 throughout, F_mesh < 0), equal to the numpy stepper to ROUND_OFF over 40 ms."""
    T2 = native.info["inputs"]["T2"]
    n = 40
    fmu, ref = _contact_runs(native, [-1000.0] * n, [-T2] * n, 1e-3, {"T1": -1000.0, "omega1_start": -31.56})
    assert np.all(ref[:, -1] == -1) and np.all(fmu[:, -1] == -1)
    assert np.all(fmu[:, CONTACT_OUTPUTS.index("F_mesh")] < 0)
    err = _rel_err(fmu, ref)
    assert np.all(err <= ROUND_OFF), dict(zip(CONTACT_OUTPUTS, err))


def test_free_flight_equals_numpy_and_the_analytic_motion(native):
    """Started unloaded (T1 = 0: d = 0), then T1 = -500 N m and a gear torque that gives the
    gear the pinion's rim deceleration less 1e-5 of it: the gap opens slowly (0.1 mm of the
    0.24 mm backlash after 0.1 s) and both bodies move freely (contact_state 0). The FMU
    equals numpy to ROUND_OFF and the analytic rigid rotation under constant torque to 1e-6
    relative (issue 10's bound), both at the default internal step."""
    model, p = _contact_model(native)
    T1 = -500.0
    T2 = -T1 * model.rb1 * model.J2 / (model.rb2 * model.J1) * (1.0 - 1e-5)
    n = 100
    fmu, ref = _contact_runs(native, [T1] * n, [T2] * n, 1e-3, {"T1": 0.0})
    assert np.all(fmu[:, -1] == 0) and np.all(ref[:, -1] == 0)
    err = _rel_err(fmu, ref)
    assert np.all(err <= ROUND_OFF), dict(zip(CONTACT_OUTPUTS, err))
    t = n * 1e-3
    w1, w2 = p["omega1_start"], p["omega1_start"] * model.rb1 / model.rb2
    th2_0 = fmu[0, OUTPUTS.index("theta2")]
    a1, a2 = T1 / model.J1, -T2 / model.J2
    last = dict(zip(CONTACT_OUTPUTS, fmu[-1]))
    assert last["theta1"] == pytest.approx(w1 * t + a1 * t * t / 2, rel=1e-6)
    assert last["omega1"] == pytest.approx(w1 + a1 * t, rel=1e-6)
    assert last["theta2"] == pytest.approx(th2_0 + w2 * t + a2 * t * t / 2, rel=1e-6)
    assert last["omega2"] == pytest.approx(w2 + a2 * t, rel=1e-6)


@pytest.mark.parametrize("backlash", [None, 0.0])
def test_reversing_torque_through_impacts_agrees_with_numpy(native, backlash):
    """Issue 10's T1 = 1000 + 3000 sin(2 pi 10 t) N m at 0.1 ms steps for 0.12 s (the
    scenario of tests/test_backlash.py): drive, free flight and coast contact with impacts on
    both flanks (and, without backlash, flank changes without free flight). Up to the first
    loss of contact (49 ms) the FMU equals numpy to ROUND_OFF; over the whole run its deviation
    stays within FLOOR_FACTOR times numpy's own round-off floor (1e-14 relative perturbation of
    its step matrices; measured: the C deviation is 0.01 to 1.2 times that floor) and within
    1e-5 of each signal's range (the impacts amplify round-off: the floor itself reaches 1e-6
    of the range of the friction power and 6e-7 of F_mesh's, measured), and the contact states
    agree at every communication point."""
    dt, n = 1e-4, 1200
    T1 = [1000.0 + 3000.0 * np.sin(2 * np.pi * 10.0 * k * dt) for k in range(n)]
    T2 = [native.info["inputs"]["T2"]] * n
    start = {} if backlash is None else {"backlash": backlash}
    fmu, ref = _contact_runs(native, T1, T2, dt, start)
    # impacts on both flanks; without backlash no free flight between them
    assert set(ref[:, -1].astype(int).tolist()) == ({-1, 0, 1} if backlash is None else {-1, 1})
    np.testing.assert_array_equal(fmu[:, -1], ref[:, -1])
    first_loss = int(np.argmax(ref[:, -1] != 1))
    assert first_loss > 100
    err = _rel_err(fmu[:first_loss], ref[:first_loss])
    assert np.all(err <= ROUND_OFF), dict(zip(CONTACT_OUTPUTS, err))
    _, perturbed = _contact_runs(native, T1, T2, dt, start, perturb=1e-14)
    floor = np.abs(perturbed - ref).max(axis=0)
    dev = np.abs(fmu - ref).max(axis=0)
    span = np.ptp(ref, axis=0) + 1e-300
    real = slice(0, len(OUTPUTS))
    assert np.all(dev[real] <= FLOOR_FACTOR * floor[real] + 1e-300), dict(zip(OUTPUTS, dev / (floor + 1e-300)))
    assert np.all(dev[real] / span[real] <= 1e-5), dict(zip(OUTPUTS, dev / span))


# ---------------------------------------------------------------------------- shafts (issue 15)
# The gear pair carrying its shafts: the native FMU against the numpy stepper
# (gearmodel.dynamics.advance with far_ends) on the same grid from the same static equilibrium.
# The far ends' affine motion over each step is integrated exactly by both (the C port forms the
# same matrices: shaftless bit-identity is the existing tests'), so where the run stays in one
# contact state they agree to ROUND_OFF, as the shaftless FMU; through impacts within numpy's own
# round-off floor (CONTACT tests above).
#: The drivetrain's shafts (gearmodel.drivetrain.DrivetrainParameters: an elastic coupling on the
#: motor side, a stiffer output shaft).
SHAFTS = {"k_shaft_in": 2e4, "d_shaft_in": 10.0, "k_shaft_out": 2e5, "d_shaft_out": 100.0}
SHAFT_OUTPUTS = CONTACT_OUTPUTS + ("tau_in", "tau_out")


def _shaft_model(built: Built):
    """(model, params, far ends at the start): the library's model of the FMU's parameters with
    SHAFTS, and the far ends of the operating point: the input shaft twisted by the start T1
    (phi_in = T1 / k_in at omega1_start), the output shaft by the start T2 against the gear's
    static equilibrium (phi_out = theta2 - T2 / k_out at omega2); T1 = T2 = 0 as inputs."""
    model, p = _contact_model(built, **SHAFTS)
    T1, T2 = built.info["inputs"]["T1"], built.info["inputs"]["T2"]
    w1 = p["omega1_start"]
    w2 = w1 * model.rb1 / model.rb2
    phi_in = T1 / SHAFTS["k_shaft_in"]
    theta2 = dynamics.static_equilibrium(model, None, 0.0, w1, far_ends=(phi_in, w1, 0.0, w2))[5]
    return model, p, (phi_in, w1, theta2 - T2 / SHAFTS["k_shaft_out"], w2)


def _shaft_runs(built: Built, n: int, dt: float = 1e-3, speed_in: float = 1.0, hold: bool = False,
                perturb: float = 0.0):
    """(FMU rows, numpy rows) of SHAFT_OUTPUTS on the grid k dt from the operating point of
    _shaft_model, the input shaft's far end turning at speed_in times omega1_start (1: steady)
    and the output shaft's at omega2. The host sets the far ends at every step (phi + w t_k),
    or with ``hold`` never after initialization (the FMU extrapolates them by their age); numpy
    takes them at t_k either way, its tau_in, tau_out (dynamics.shaft_torques) with them at
    t_{k+1}. numpy's step matrices optionally perturbed by ``perturb`` (relative, fixed seed)."""
    from gearmodel.dynamics.statics import shaft_torques
    model, p, (phi_in, w1, phi_out, w2) = _shaft_model(built)
    w_in = speed_in * w1
    start = {"T1": 0.0, "T2": 0.0, **SHAFTS, "phi_in": phi_in, "w_in": w_in, "phi_out": phi_out, "w_out": w2}
    inst = Instance(built, "shafts").init(**start)
    cs = built.vr["contact_state"]
    names = OUTPUTS + ("tau_in", "tau_out")

    def row():
        r = list(inst.get(names))
        return r[:len(OUTPUTS)] + [float(inst.fmu.getInteger([cs])[0])] + r[len(OUTPUTS):]

    fmu = [row()]
    for k in range(n):
        if not hold:
            inst.set(phi_in=phi_in + w_in * (k * dt), w_in=w_in, phi_out=phi_out + w2 * (k * dt), w_out=w2)
        inst.step(k * dt, dt)
        fmu.append(row())
    inst.free()
    if perturb:
        _perturb_steps(model, dynamics.internal_step(model, dt, p["max_internal_step"])[1], perturb)
    far = (phi_in, w_in, phi_out, w2)
    x = dynamics.static_equilibrium(model, None, 0.0, p["omega1_start"], far_ends=far)
    ref = [_contact_row(x, model) + list(shaft_torques(x, model, far))]
    for k in range(n):
        t = k * dt
        far = (phi_in + w_in * t, w_in, phi_out + w2 * t, w2)
        x = dynamics.advance(x, t, dt, 0.0, 0.0, model, max_step=p["max_internal_step"], far_ends=far)
        end = (far[0] + w_in * dt, w_in, far[2] + w2 * dt, w2)
        ref.append(_contact_row(x, model) + list(shaft_torques(x, model, end)))
    return np.array(fmu), np.array(ref)


@pytest.mark.parametrize("hold", [False, True], ids=["set-every-step", "held"])
def test_shafts_at_the_operating_point_equal_numpy(native, hold):
    """Both shafts at the drivetrain's stiffness and damping, their far ends turning at the
    operating speeds (omega1, omega2) for 20 ms, set by the host at every step or held (the FMU
    then extrapolates them by their age): every output, tau_in and tau_out too, equals the numpy
    stepper to ROUND_OFF (measured: 1.7e-10 and 1.1e-10 at most, z1_dot; tau_in, tau_out 6e-13).
    Not vacuous: the pair stays loaded on the drive flanks, the shafts carry the operating torques
    (the start T1 and T2 within 0.1 %: measured tau_in 999.46 to 1000.72 N m, tau_out within 0.03 %)
    and the far ends move 0.63 rad."""
    fmu, ref = _shaft_runs(native, 20, hold=hold)
    err = _rel_err(fmu, ref)
    assert np.all(err <= ROUND_OFF), dict(zip(SHAFT_OUTPUTS, err))
    assert np.all(ref[:, SHAFT_OUTPUTS.index("contact_state")] == 1)
    tau_in = ref[:, SHAFT_OUTPUTS.index("tau_in")]
    assert np.all(np.abs(tau_in - native.info["inputs"]["T1"]) <= 1e-3 * native.info["inputs"]["T1"]), tau_in
    tau_out = ref[:, SHAFT_OUTPUTS.index("tau_out")]
    assert np.all(np.abs(tau_out - native.info["inputs"]["T2"]) <= 1e-3 * native.info["inputs"]["T2"]), tau_out


def test_shafts_through_contact_changes_agree_with_numpy(native):
    """The input shaft's far end at 0.8 omega1 (a motor falling behind): the input shaft unwinds,
    the mesh unloads after 15 ms and the output shaft drives the gear into free flight and onto
    the coast flanks (tau_in reverses: down to -1375 N m). Up to the first loss of contact the FMU
    equals numpy to ROUND_OFF (measured 1.7e-11); over the 40 ms its deviation stays within
    FLOOR_FACTOR times numpy's own round-off floor (1e-14 relative perturbation of its step
    matrices, as the contact-change tests above; measured 0.01 to 0.47 times the floor) and within
    1e-5 of each signal's range (measured 1e-9), and the contact states agree at every point."""
    fmu, ref = _shaft_runs(native, 40, speed_in=0.8)
    state = ref[:, SHAFT_OUTPUTS.index("contact_state")]
    assert set(state.astype(int).tolist()) == {-1, 0, 1}
    np.testing.assert_array_equal(fmu[:, SHAFT_OUTPUTS.index("contact_state")], state)
    first_loss = int(np.argmax(state != 1))
    assert first_loss > 10
    err = _rel_err(fmu[:first_loss], ref[:first_loss])
    assert np.all(err <= ROUND_OFF), dict(zip(SHAFT_OUTPUTS, err))
    _, perturbed = _shaft_runs(native, 40, speed_in=0.8, perturb=1e-14)
    floor = np.abs(perturbed - ref).max(axis=0)
    dev = np.abs(fmu - ref).max(axis=0)
    span = np.ptp(ref, axis=0) + 1e-300
    real = [i for i, name in enumerate(SHAFT_OUTPUTS) if name != "contact_state"]
    assert np.all(dev[real] <= FLOOR_FACTOR * floor[real] + 1e-300), dict(zip(SHAFT_OUTPUTS, dev / (floor + 1e-300)))
    assert np.all(dev[real] / span[real] <= 1e-5), dict(zip(SHAFT_OUTPUTS, dev / span))
