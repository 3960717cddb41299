"""The 3-D gear-pair FMU (HelicalGearPair3D), both backends.

Expected values come from outside the FMU under test: the library's 3-D stepper
(gearmodel.dynamics3d.advance, the numpy reference the C unit ports), the other backend,
the 6-DOF FMU (in the limit mu = 0 with the tilts locked, where the 3-D model reduces to
the paper's), and the FMI 2.0 standard (fmpy's validator, the state machine, fmi2Discard
with the state unchanged). Tolerances: ROUND_OFF = 1e-9 of a signal's range, the bound
tests/test_fmu.py uses for numpy-vs-C agreement (different summation orders in the matrix
exponentials and the products, ~1e-15 per operation, amplified by the lightly damped
modes over the run); the pythonfmu FMU runs the library's own code, so it is compared
bit for bit.
"""
from __future__ import annotations

import hashlib
import json
import shlex
import struct
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
from fmpy.validation import validate_fmu
from test_native_table import _resealed

from gearmodel import dynamics3d as d3, native_table
from gearmodel.dynamics3d.fmu_build import build_native_3d, build_pythonfmu_3d
from gearmodel.dynamics3d import table_file
from gearmodel.dynamics3d.table_file import load_native_table_3d, load_table_3d
from gearmodel.fmu_contract_3d import (BEARING_SPAN, GEAR_PAIR_3D_BEARING_OUTPUTS, GEAR_PAIR_3D_PARAMETERS,
                                       GEAR_PAIR_3D_STATE_OUTPUTS, HELICAL_GEAR_PAIR_3D)
from gearmodel.fmu_native import NATIVE_DIR, find_compiler
from gearmodel.load_sharing import MeshOptions

ROUND_OFF = 1e-9
SMALL = {"n_phase": 64, "n_slices": 16}      # a small table: the tests compare models, not tables
STATES = tuple(GEAR_PAIR_3D_STATE_OUTPUTS)
BEARING_OUTPUTS = tuple(GEAR_PAIR_3D_BEARING_OUTPUTS)
#: The pinion L/4 towards one bearing, the gear overhung beyond the other (span 0.12 m).
OFFSETS = {"bearing_offset1": 0.03, "bearing_offset2": -0.09}


class Fmu:
    """One instance through fmpy's FMU2Slave, log messages collected."""

    def __init__(self, path, name="gp"):
        self.md = read_model_description(str(path))
        self.dir = str(extract(str(path)))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = []
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = fmi2CallbackLoggerTYPE(lambda env, n, st, cat, msg: self.messages.append(msg.decode()))
        self._cb.allocateMemory = defaultCallbacks.allocateMemory
        self._cb.freeMemory = defaultCallbacks.freeMemory
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.dir, modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(callbacks=self._cb, loggingOn=True)

    def info(self) -> dict:
        return json.loads(open(f"{self.dir}/resources/gearpair3d_build.json").read())

    def init(self, **values):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.set(**values)
        self.fmu.exitInitializationMode()
        return self

    def set(self, **values):
        if values:
            self.fmu.setReal([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, names=STATES):
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def run(self, n, h=1e-3, names=STATES):
        rows = [self.get(names)]
        for k in range(n):
            self.fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
            rows.append(self.get(names))
        return np.array(rows)

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.fixture(scope="session")
def cache3d(tmp_path_factory):
    return tmp_path_factory.mktemp("cache3d")


@pytest.fixture(scope="session")
def native3d(tmp_path_factory, cache3d):
    if find_compiler() is None:
        pytest.skip("no C compiler")
    return build_native_3d({"table": SMALL}, tmp_path_factory.mktemp("native3d"), cache3d)


@pytest.fixture(scope="session")
def python3d(tmp_path_factory, cache3d):
    return build_pythonfmu_3d({"table": SMALL}, tmp_path_factory.mktemp("python3d"), cache3d)


def library_states(fmu: Fmu, n: int, h: float = 1e-3, bearing_outputs: bool = False, **overrides) -> np.ndarray:
    """The library's trajectory for the FMU's start values (the documented mapping), with
    the parameters ``overrides`` set at initialization; with ``bearing_outputs`` also the
    bearing loads of :data:`BEARING_OUTPUTS` (gearmodel.dynamics3d.bearing_loads)."""
    info = fmu.info()
    p = {**info["parameters"], **overrides}
    kw = {k: p[k] for k in GEAR_PAIR_3D_PARAMETERS}
    kw["lock_tilt"], kw["omega1"] = p["lock_tilt"] == 1.0, p["omega1_start"]
    table_path = f"{fmu.dir}/resources/{info['table_file']}"   # the native FMU's .bin, the pythonfmu FMU's .npz
    load = load_native_table_3d if table_path.endswith(".bin") else load_table_3d
    model = d3.prepare(load(table_path, info["table_hash"]), d3.Parameters3D(**kw))
    x = d3.static_equilibrium(model, info["inputs"]["T1"], p["omega1_start"])
    rows = [x]
    for _ in range(n):
        x = d3.advance(model, x, h, info["inputs"]["T1"], info["inputs"]["T2"], max_step=p["max_internal_step"])
        rows.append(x)
    xs = np.array(rows)
    out = xs[:, [GEAR_PAIR_3D_STATE_OUTPUTS[k] for k in STATES]]
    if not bearing_outputs:
        return out
    loads = d3.bearing_loads(model, xs)
    return np.hstack([out, np.array([[row[g, c] for g, c in GEAR_PAIR_3D_BEARING_OUTPUTS.values()] for row in loads])])


def _variables(path):
    md = read_model_description(str(path))
    return [(v.name, v.valueReference, v.causality, v.variability, v.unit, v.description, v.start)
            for v in md.modelVariables]


# ---------------------------------------------------------------------------- contract
def test_both_backends_validate_and_carry_the_contract(native3d, python3d):
    assert validate_fmu(str(native3d)) == []
    assert validate_fmu(str(python3d)) == []
    a, b = _variables(native3d), _variables(python3d)
    assert [v[:6] for v in a] == [v[:6] for v in b]
    assert [(v.name, i) for i, v in enumerate(HELICAL_GEAR_PAIR_3D.variables)] == [(v[0], v[1]) for v in a]
    # pythonfmu writes start values with 16 significant digits, the native build with 17
    # (round-trip exact): equal to 1e-15 (as tests/test_fmu_native.py)
    assert all((x[6] is None) == (y[6] is None) and (x[6] is None or abs(float(x[6]) - float(y[6]))
                                                     <= 1e-15 * abs(float(y[6]))) for x, y in zip(a, b))
    with zipfile.ZipFile(native3d) as z:
        assert {"resources/mesh_table_3d.bin", "sources/HelicalGearPair3D.c"} <= set(z.namelist())


# ---------------------------------------------------------------------------- the table file
def test_native_fmu_carries_one_3d_table_and_python_rebuilds_it_bit_for_bit(native3d, python3d, tmp_path):
    """The native FMU's only copy of the table is resources/mesh_table_3d.bin; rebuilt from it,
    the table is the pythonfmu FMU's .npz table array for array, bit for bit, with the build's
    content hash. Its size is the one the layout states, counted here."""
    with zipfile.ZipFile(native3d) as z:
        names = set(z.namelist())
        raw = z.read("resources/mesh_table_3d.bin")
        info = json.loads(z.read("resources/gearpair3d_build.json"))
    assert not [n for n in names if n.endswith(".npz")], sorted(names)
    assert info["table_file"] == "mesh_table_3d.bin"
    back = table_file.table_from_native_bytes_3d(raw, expected_hash=info["table_hash"])
    with zipfile.ZipFile(python3d) as z, z.open("resources/mesh_table_3d.npz") as fh:
        ref_path = tmp_path / "pythonfmu_table.npz"
        ref_path.write_bytes(fh.read())
    ref = load_table_3d(ref_path, info["table_hash"])
    for name in ("phase", "mu", *d3.table3d.GRID_ARRAYS):
        a, b = getattr(back, name), getattr(ref, name)
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), name
    assert (back.scalars, back.gear, back.options) == (ref.scalars, ref.gear, ref.options)
    n_phase, n_mu, header_len = struct.unpack_from("<III", raw, 8)
    assert raw[:8] == b"GMTAB3D2" and (n_phase, n_mu) == (ref.phase.size, ref.mu.size)
    assert len(raw) == 20 + 8 * (7 + n_phase + n_mu + 7 * n_mu * n_phase) + header_len + 32


def test_damaged_or_foreign_3d_tables_are_refused_by_both_readers(native3d, tmp_path):
    """The Python reader refuses every damaged or forged file with a ValueError naming what is
    wrong; the C unit refuses them at fmi2Instantiate (NULL, with a logged reason), never
    reading past the file."""
    with zipfile.ZipFile(native3d) as z:
        raw = z.read("resources/mesh_table_3d.bin")
    flipped = bytearray(raw)
    flipped[len(raw) // 2] ^= 0x10
    at = table_file.NATIVE_SCALARS_OFFSET
    python_cases = [
        (raw[:-1], "expected"),                                       # truncated
        (raw + b"\0", "expected"),                                   # one byte appended
        (bytes(flipped), "does not match its SHA-256"),              # a byte changed, the seal not
        (b"GMTAB3D1" + raw[8:], "not a gearmodel native 3-D mesh table"),   # the former layout
        (_resealed(raw, 8, "<I", 1), "outside the format's ranges"),            # one phase
        (_resealed(raw, 16, "<I", native_table.MAX_HEADER + 1), "outside the format's ranges"),
        (_resealed(raw, 16, "<I", 3), "expected"),                    # another header length
        (_resealed(raw, at, "<d", 32.0), r"binary gear scalars \['z1'\]"),   # not the header's z1
        (_resealed(raw, at + 8 * 9, "<d", 1.0), "corrupt: content hash"),   # an array value
    ]
    # forged headers, the file resealed: fields missing, nesting beyond the JSON parser's depth
    n_phase, n_mu, header_len = struct.unpack_from("<III", raw, 8)
    header = json.loads(raw[-32 - header_len:-32])

    def with_header(meta: bytes) -> bytes:
        body = raw[:-32 - header_len] + meta
        body = body[:16] + struct.pack("<I", len(meta)) + body[20:]
        return body + hashlib.sha256(body).digest()

    python_cases += [
        (with_header(json.dumps({k: v for k, v in header.items() if k != "gear"}).encode()),
         r"corrupt header: \['gear'\] missing or not objects"),
        (with_header(json.dumps({**header, "options": None}).encode()), r"\['options'\] missing or not objects"),
        (with_header(b"[" * 200_000 + b"]" * 200_000), "corrupt header"),
        (with_header(json.dumps({**header, "scalars": {**header["scalars"], "z1": "31"}}).encode()),
         "corrupt: content hash"),
    ]
    for data, message in python_cases:
        with pytest.raises(ValueError, match=message):
            table_file.table_from_native_bytes_3d(data)
    with pytest.raises(ValueError, match="expected 0123456789ab"):
        table_file.table_from_native_bytes_3d(raw, expected_hash="0123456789ab" + "0" * 52)

    md = read_model_description(str(native3d))
    unzip = Path(extract(str(native3d), unzipdir=str(tmp_path / "unzip")))
    table_path = unzip / "resources" / "mesh_table_3d.bin"
    c_cases = [(raw[:-1], "expected"), (bytes(flipped), "SHA-256 this FMU was built with"),
               (b"GMTAB3D1" + raw[8:], "not a gearmodel 3-D mesh table"),
               (_resealed(raw, 16, "<I", (1 << 20) + 1), "a header of 1048577 bytes"),
               (_resealed(raw, 16, "<I", 3), "expected")]
    for data, message in c_cases:
        table_path.write_bytes(data)
        messages = []
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzip), modelIdentifier="HelicalGearPair3D",
                        instanceName="damaged")
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(lambda env, n, st, cat, msg: messages.append(msg.decode()))
        cb.allocateMemory, cb.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
        with pytest.raises(Exception, match="instantiate"):
            fmu.instantiate(callbacks=cb, loggingOn=True)
        assert any(message in m for m in messages), (message, messages)
        fmu.freeLibrary()


# ---------------------------------------------------------------------------- numbers
def test_native_equals_the_library_stepper_to_round_off_and_pythonfmu_bit_for_bit(native3d, python3d):
    """Over the first 20 ms (the window of tests/test_fmu_native.py: the neutrally stable
    rotation amplifies last-bit differences of the step matrices without bound later) the
    native FMU equals numpy to ROUND_OFF of each signal's largest magnitude."""
    c, p = Fmu(native3d, "c"), Fmu(python3d, "py")
    c.init(), p.init()
    a, b = c.run(20), p.run(20)
    ref = library_states(c, 20)
    c.free(), p.free()
    np.testing.assert_array_equal(b, ref)   # the same numpy code
    err = np.abs(a - ref).max(axis=0) / np.abs(ref).max(axis=0)
    assert np.all(err <= ROUND_OFF), dict(zip(STATES, err))
    assert np.ptp(ref[:, STATES.index("x1")]) > 0      # the off-line-of-action motion is excited (mu > 0)


def test_gears_off_mid_span_native_equals_the_library_and_pythonfmu_bit_for_bit(native3d, python3d):
    """The bearing offsets set at initialization (the coupled two-bearing matrices in the
    static equilibrium, the step matrices and the bearing outputs): the window and bounds of
    the test above, for the states and the bearing forces and moments."""
    names = STATES + BEARING_OUTPUTS
    c, p = Fmu(native3d, "c_off"), Fmu(python3d, "py_off")
    c.init(**OFFSETS), p.init(**OFFSETS)
    a, b = c.run(20, names=names), p.run(20, names=names)
    ref = library_states(c, 20, bearing_outputs=True, **OFFSETS)
    mid = library_states(c, 20, bearing_outputs=True)
    c.free(), p.free()
    np.testing.assert_array_equal(b, ref)
    np.testing.assert_array_equal(a[0], ref[0])        # the static equilibrium: the same operations
    err = np.abs(a - ref).max(axis=0) / np.abs(ref).max(axis=0)
    assert np.all(err <= ROUND_OFF), dict(zip(names, err))
    # the offsets matter: the pinion's y motion differs from the mid-span run by far more than round-off
    i = names.index("y1")
    assert np.abs(ref[:, i] - mid[:, i]).max() > 1e-3 * np.abs(mid[:, i]).max()


def test_bearing_offsets_are_appended_with_the_library_span_as_range():
    names = [v.name for v in HELICAL_GEAR_PAIR_3D.variables]
    assert names[-2:] == ["bearing_offset1", "bearing_offset2"]       # earlier value references unchanged
    assert BEARING_SPAN == d3.parameters.DEFAULT_BEARING_SPAN
    v = {x.name: x for x in HELICAL_GEAR_PAIR_3D.variables}["bearing_offset2"]
    assert v.problem(BEARING_SPAN) is None and v.problem(-BEARING_SPAN) is None and v.problem(1.01 * BEARING_SPAN)


def test_zero_mu_and_locked_tilts_agree_with_the_6dof_fmu(tmp_path, cache3d):
    """The limit of issue 12: mu = 0, tilts locked: the 3-D FMU is the paper's 6-DOF FMU."""
    if find_compiler() is None:
        pytest.skip("no C compiler")
    from gearmodel.fmu_native import build_gear_pair_fmu
    from gearmodel.mesh_table import mesh_stiffness_table
    common = {"table": SMALL, "inputs": {"T1": 1000.0}, "parameters": {"mu": 0.0, "max_internal_step": 2e-5}}
    six = build_gear_pair_fmu(common, tmp_path / "six", table=mesh_stiffness_table(options=MeshOptions(**SMALL)))
    cfg3 = json.loads(json.dumps(common))
    cfg3["parameters"]["lock_tilt"] = 1.0
    three = build_native_3d(cfg3, tmp_path / "three", cache3d)
    names = ("y1", "z1", "theta1", "y2", "z2", "theta2", "omega1", "omega2", "F_mesh", "dte", "k_mesh")
    f6, f3 = Fmu(six, "six"), Fmu(three, "three")
    f6.init(), f3.init()
    t2 = f6.get(("T2",))[0]
    f3.set(T2=t2)      # the same load (both defaults are T1 rb2/rb1 at mu = 0, to round-off)
    a, b = f6.run(20, names=names), f3.run(20, names=names)   # the 20 ms window of the test above
    untouched = f3.get(("x1", "psi_x1", "psi_y1", "x2", "psi_x2", "psi_y2"))
    f6.free(), f3.free()
    assert np.all(untouched == 0.0)
    assert np.all(np.ptp(a, axis=0) > 0)   # every compared signal moves
    err = np.abs(a - b).max(axis=0) / np.abs(a).max(axis=0)
    assert np.all(err <= ROUND_OFF), dict(zip(names, err))


# ---------------------------------------------------------------------------- FMI behaviour
@pytest.mark.parametrize("backend", ["native", "pythonfmu"])
def test_bad_input_discards_with_the_state_unchanged_and_rollback_continues(backend, native3d, python3d):
    path = native3d if backend == "native" else python3d
    f = Fmu(path, "bad").init()
    f.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    state, before = f.fmu.getFMUstate(), f.get()
    f.set(T1=float("nan"))
    with pytest.raises(FMICallException):
        f.fmu.doStep(currentCommunicationPoint=1e-3, communicationStepSize=1e-3)
    np.testing.assert_array_equal(f.get(), before)
    assert any("T1" in m for m in f.messages)
    f.fmu.setFMUstate(state)
    f.fmu.doStep(currentCommunicationPoint=1e-3, communicationStepSize=1e-3)
    blob = f.fmu.serializeFMUstate(f.fmu.getFMUstate())
    after = f.get()
    f.free()
    ref = Fmu(path, "ref").init()
    np.testing.assert_array_equal(ref.run(2)[-1], after)
    ref.fmu.setFMUstate(ref.fmu.deSerializeFMUstate(blob))
    np.testing.assert_array_equal(ref.get(), after)
    ref.free()


@pytest.mark.parametrize("backend", ["native", "pythonfmu"])
@pytest.mark.parametrize("name,value", [("mu", 0.31), ("lock_tilt", 0.5), ("k_tilt", 1.0), ("bearing_offset1", 0.2)])
def test_invalid_parameter_fails_initialization_naming_it(backend, name, value, native3d, python3d):
    f = Fmu(native3d if backend == "native" else python3d, "badpar")
    f.fmu.setupExperiment(startTime=0.0)
    f.fmu.enterInitializationMode()
    f.set(**{name: value})
    if backend == "native":           # fmi2Error
        with pytest.raises(FMICallException):
            f.fmu.exitInitializationMode()
    else:   # pythonfmu cannot return fmi2Error safely: an error logged, the error state (SlaveBase)
        f.fmu.exitInitializationMode()
        with pytest.raises(FMICallException):
            f.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    assert any(f"{name}={value:g}" in m or f"{name}={value!r}" in m for m in f.messages), f.messages
    f.fmu.freeInstance()


@pytest.mark.parametrize("backend", ["native", "pythonfmu"])
def test_state_machine_refuses_a_step_before_initialization(backend, native3d, python3d):
    f = Fmu(native3d if backend == "native" else python3d, "early")
    with pytest.raises(FMICallException):
        f.fmu.doStep(currentCommunicationPoint=0.0, communicationStepSize=1e-3)
    assert any("fmi2DoStep" in m for m in f.messages)
    f.fmu.freeInstance()


# ---------------------------------------------------------------------------- C under sanitizers
DRIVER_C = r"""
/* Drives the native 3-D unit through its life cycle: init, 200 steps, an FMU state round
 * trip through serialization, a NaN input (must be fmi2Discard, state unchanged), free.
 * Exit 0 if every status is as expected and the outputs are finite. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "fmi2_api.h"
#include "model.h"
static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c, fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}
int main(int argc, char **argv) {
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c;
    fmi2FMUstate st = NULL, st2 = NULL;
    double v[64], w[64], nan = NAN;
    fmi2ValueReference all[64], t1 = 0;
    size_t i, n = fmu_n_variables, size = 0;
    fmi2Byte *blob;
    int k;
    if (argc < 2 || n > 64) return 2;
    for (i = 0; i < n; i++) all[i] = (fmi2ValueReference)i;
    c = fmi2Instantiate("san", fmi2CoSimulation, fmu_guid, argv[1], &cb, fmi2False, fmi2True);
    if (c == NULL) return 3;
    if (fmi2DoStep(c, 0.0, 1e-3, fmi2False) != fmi2Error) return 4;   /* before initialization */
    fmi2FreeInstance(c);
    c = fmi2Instantiate("san", fmi2CoSimulation, fmu_guid, argv[1], &cb, fmi2False, fmi2True);
    if (fmi2SetupExperiment(c, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK || fmi2EnterInitializationMode(c) != fmi2OK
        || fmi2ExitInitializationMode(c) != fmi2OK) return 5;
    for (k = 0; k < 200; k++) if (fmi2DoStep(c, k * 1e-3, 1e-3, fmi2False) != fmi2OK) return 6;
    if (fmi2GetFMUstate(c, &st) != fmi2OK || fmi2SerializedFMUstateSize(c, st, &size) != fmi2OK) return 7;
    blob = (fmi2Byte *)malloc(size);
    if (fmi2SerializeFMUstate(c, st, blob, size) != fmi2OK || fmi2DeSerializeFMUstate(c, blob, size, &st2) != fmi2OK)
        return 8;
    if (fmi2GetReal(c, all, n, v) != fmi2OK) return 9;
    if (fmi2SetReal(c, &t1, 1, &nan) != fmi2OK || fmi2DoStep(c, 0.2, 1e-3, fmi2False) != fmi2Discard) return 10;
    if (fmi2SetFMUstate(c, st2) != fmi2OK || fmi2GetReal(c, all, n, w) != fmi2OK) return 11;
    for (i = 0; i < n; i++) if (!isfinite(w[i]) || memcmp(&v[i], &w[i], sizeof v[i]) != 0) return 12;
    if (fmi2DoStep(c, 0.2, 1e-3, fmi2False) != fmi2OK) return 13;
    fmi2FreeFMUstate(c, &st);
    fmi2FreeFMUstate(c, &st2);
    free(blob);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    printf("ok\n");
    return 0;
}
"""


@pytest.mark.slow
def test_native_unit_is_clean_under_address_and_undefined_behaviour_sanitizers(native3d, tmp_path):
    cc = find_compiler()
    d = tmp_path / "fmu"
    with zipfile.ZipFile(native3d) as z:
        z.extractall(d)
    src = d / "sources"
    driver = tmp_path / "driver.c"
    driver.write_text(DRIVER_C)
    exe = tmp_path / "driver"
    files = [str(src / "HelicalGearPair3D.c")]   # the FMU's one translation unit
    cmd = [*shlex.split(cc), "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-ffp-contract=off",
           "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-g", "-O1", "-I", str(NATIVE_DIR), str(driver),
           *files, "-lm", "-o", str(exe)]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    if proc.returncode != 0 and "asan" in proc.stderr.lower() and "cannot find" in proc.stderr.lower():
        pytest.skip("no sanitizer runtime")
    assert proc.returncode == 0, proc.stderr[-5000:]
    env = {"ASAN_OPTIONS": "detect_leaks=0", "UBSAN_OPTIONS": "halt_on_error=1", "PATH": "/usr/bin:/bin"}
    run = subprocess.run([str(exe), (d / "resources").as_uri()], capture_output=True, text=True, timeout=120, env=env)
    assert run.returncode == 0 and run.stdout.strip() == "ok", (run.returncode, run.stderr[-5000:])
