"""The HelicalGearPair FMU: standards, library agreement, isolation, state, robustness.

The FMUs are built once per session (the mesh table is cached between the builds).
Tolerances: the FMU calls the very library functions the reference loop here calls,
with the same arguments, so trajectories agree to round-off. Where communication
times are formed differently (fmpy's start + n*h against a sum of steps, libcosim's
integer nanoseconds) they may differ in the last bit, and the stated tolerances are
round-off tolerances: 1e-9 of the signal's largest magnitude over these short runs
(the differences observed are 1e-12 of it or less).
"""
from __future__ import annotations

import gc
import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
import time
import tracemalloc
import zipfile
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                       fmi2Discard, fmi2Error)
from fmpy.validation import validate_fmu

from gearmodel import dynamics
from gearmodel.fmu_build import FmuConfig, build_fmu, fmu_table_for

REPO = Path(__file__).resolve().parent.parent
OUTPUTS = ("y1", "z1", "theta1", "y2", "z2", "theta2", "omega1", "omega2", "F_mesh", "dte", "k_mesh",
           "y1_dot", "z1_dot", "y2_dot", "z2_dot", "friction_power")
STATE_INDEX = {"y1": 0, "z1": 1, "theta1": 2, "y2": 3, "z2": 4, "theta2": 5, "omega1": 8, "omega2": 11,
               "y1_dot": 6, "z1_dot": 7, "y2_dot": 9, "z2_dot": 10}
#: A second gear set (another table and another build hash) for the side-by-side tests.
OTHER_CONFIG = {"gear": {"z1": 27, "z2": 90, "helix_angle": 0.3},
                "table": {"n_slices": 32, "n_phase": 128}}
ROUND_OFF = 1e-9   # relative to a signal's range, see the module docstring


@dataclass(frozen=True)
class Built:
    path: Path
    unzip: str
    md: object
    info: dict
    table: object       # the library's MeshTable, identical in content to the bundled one

    @property
    def vr(self) -> dict:
        return {v.name: v.valueReference for v in self.md.modelVariables}


def _built(path: Path, config, cache, tmp: Path) -> Built:
    unzip = extract(str(path), unzipdir=str(tmp / "unzip"))
    info = json.loads((Path(unzip) / "resources" / "gearpair_build.json").read_text())
    table = fmu_table_for(FmuConfig.from_dict(config or {}), cache)
    assert table.content_hash == info["table_hash"]
    return Built(path, unzip, read_model_description(str(path)), info, table)


@pytest.fixture(scope="session")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("mesh_table_cache")


@pytest.fixture(scope="session")
def paper(tmp_path_factory, cache) -> Built:
    tmp = tmp_path_factory.mktemp("fmu_paper")
    return _built(build_fmu(out_dir=tmp / "dist", cache_dir=cache, backend="pythonfmu"), None, cache, tmp)


@pytest.fixture(scope="session")
def other(tmp_path_factory, cache) -> Built:
    """Built through the command line from a JSON config (also the CLI's test)."""
    tmp = tmp_path_factory.mktemp("fmu_other")
    cfg = tmp / "other.json"
    cfg.write_text(json.dumps(OTHER_CONFIG))
    run = subprocess.run([sys.executable, str(REPO / "build_fmu.py"), "--config", str(cfg),
                          "--out", str(tmp / "dist"), "--cache", str(cache), "--backend", "pythonfmu"],
                         capture_output=True, text=True, cwd=tmp)
    assert run.returncode == 0, run.stderr
    path = Path(run.stdout.strip())
    assert path == tmp / "dist" / "HelicalGearPair.fmu"
    return _built(path, OTHER_CONFIG, cache, tmp)


class Instance:
    """One FMU instance through fmpy's FMU2Slave, with the log messages collected."""

    def __init__(self, built: Built, name: str = "gp"):
        self.built, self.vr, self.messages = built, built.vr, []
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._log)
        self._callbacks.allocateMemory = defaultCallbacks.allocateMemory
        self._callbacks.freeMemory = defaultCallbacks.freeMemory
        self.fmu = FMU2Slave(guid=built.md.guid, unzipDirectory=built.unzip,
                             modelIdentifier="HelicalGearPair", instanceName=name)
        # pythonfmu passes log messages on only with logging on
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)

    def _log(self, env, name, status, category, message):
        self.messages.append((status, message.decode()))

    def init(self, t0: float = 0.0, **values) -> "Instance":
        self.fmu.setupExperiment(startTime=t0)
        self.fmu.enterInitializationMode()
        self.set(**values)
        self.fmu.exitInitializationMode()
        return self

    def set(self, **values) -> None:
        if values:
            self.fmu.setReal([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, names=OUTPUTS) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[k] for k in names]))

    def step(self, t: float, h: float) -> None:
        self.fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def run(self, times, T1=None, T2=None) -> np.ndarray:
        """Outputs at ``times`` (the first is the current time); inputs per interval."""
        rows = [self.get()]
        for k in range(len(times) - 1):
            if T1 is not None:
                self.set(T1=T1[k], T2=T2[k])
            self.step(times[k], times[k + 1] - times[k])
            rows.append(self.get())
        return np.array(rows)

    def free(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


DYNAMIC_PARAMETERS = ("mu", "c_mesh", "k_bearing", "c_bearing", "m1", "m2", "J1", "J2")


def library_model(built: Built, **override):
    """The library's prepared model for the FMU's parameter values (the documented mapping:
    the FMU parameters of DynamicParameters, and omega1 = omega1_start as nominal speed)."""
    p = {**built.info["parameters"], **override}
    kwargs = {n: p[n] for n in DYNAMIC_PARAMETERS}
    if p["omega1_start"] > 0:
        kwargs["omega1"] = p["omega1_start"]
    return dynamics.prepare(built.table, dynamics.DynamicParameters(**kwargs)), p


def library_run(built: Built, times, T1, T2, **override) -> np.ndarray:
    """The library's own simulation on the same communication grid, same inputs."""
    model, p = library_model(built, **override)
    x = dynamics.static_equilibrium(model, None, built.info["inputs"]["T1"], p["omega1_start"])
    rows = [_outputs(x, model)]
    for k in range(len(times) - 1):
        x = dynamics.advance(x, times[k], times[k + 1] - times[k], T1[k], T2[k], model,
                             max_step=p["max_internal_step"])
        rows.append(_outputs(x, model))
    return np.array(rows)


def _outputs(x, model) -> list:
    mesh = dynamics.mesh_outputs(x, model)
    return [float(x[STATE_INDEX[n]]) if n in STATE_INDEX else float(mesh[n]) for n in OUTPUTS]


def assert_same_trajectory(a, b, rtol=ROUND_OFF):
    """Equal within ``rtol`` of each output's largest magnitude over the run (module docstring)."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    scale = np.abs(b).max(axis=0) + 1e-300
    err = np.abs(a - b).max(axis=0) / scale
    assert np.all(err <= rtol), dict(zip(OUTPUTS, err))


def torque_steps(built: Built, times):
    """Inputs per interval: nominal load, T1 +10 % after 5 ms, T2 +10 % after 12 ms."""
    T1n, T2n = built.info["inputs"]["T1"], built.info["inputs"]["T2"]
    t = np.asarray(times[:-1])
    return np.where(t >= 0.005, 1.1 * T1n, T1n), np.where(t >= 0.012, 1.1 * T2n, T2n)


# ---------------------------------------------------------------------------- model description
def test_validate_fmu_reports_no_problem(paper, other):
    assert validate_fmu(str(paper.path)) == []
    assert validate_fmu(str(other.path)) == []


def test_model_description_units_descriptions_structure(paper):
    with zipfile.ZipFile(paper.path) as zf:
        root = ElementTree.fromstring(zf.read("modelDescription.xml"))
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    variables = root.find("ModelVariables")
    expected_units = {"T1": "N.m", "T2": "N.m", "y1": "m", "theta1": "rad", "omega2": "rad/s",
                      "F_mesh": "N", "dte": "m", "k_mesh": "N/m", "mu": "1", "c_mesh": "N.s/m",
                      "J1": "kg.m2", "m2": "kg", "max_internal_step": "s", "omega1_start": "rad/s",
                      "y1_dot": "m/s", "z2_dot": "m/s", "friction_power": "W"}
    for sv in variables:
        assert sv.get("description"), sv.get("name")
        if sv.get("name") == "contact_state":     # the one Integer output (FMI 2.0: no unit, discrete)
            assert sv.find("Integer") is not None and sv.get("variability") == "discrete"
            continue
        assert sv.find("Real").get("unit") in units, sv.get("name")
        if sv.get("name") in expected_units:
            assert sv.find("Real").get("unit") == expected_units[sv.get("name")]
    names = [sv.get("name") for sv in variables]
    by_causality = {c: [sv.get("name") for sv in variables if sv.get("causality") == c]
                    for c in ("input", "output", "parameter")}
    assert by_causality == {"input": ["T1", "T2", "phi_in", "w_in", "phi_out", "w_out"],
                            "output": list(OUTPUTS) + ["contact_state", "tau_in", "tau_out"],
                            "parameter": ["mu", "c_mesh", "k_bearing", "c_bearing", "m1", "m2", "J1", "J2",
                                          "omega1_start", "max_internal_step", "backlash",
                                          "k_shaft_in", "d_shaft_in", "k_shaft_out", "d_shaft_out"]}
    structure = root.find("ModelStructure")
    outputs = [names[int(u.get("index")) - 1] for u in structure.find("Outputs")]
    initial = [names[int(u.get("index")) - 1] for u in structure.find("InitialUnknowns")]
    assert outputs == list(OUTPUTS) + ["contact_state", "tau_in", "tau_out"] and initial == outputs
    exp = root.find("DefaultExperiment")
    assert float(exp.get("stepSize")) == 1e-3 and float(exp.get("stopTime")) > 0
    cs = root.find("CoSimulation").attrib
    assert cs["canHandleVariableCommunicationStepSize"] == "true"
    assert cs["canGetAndSetFMUstate"] == "true" and cs["canSerializeFMUstate"] == "true"
    assert cs["canInterpolateInputs"] == "false" and cs["canBeInstantiatedOnlyOncePerProcess"] == "false"
    # Not implemented, so not claimed (absent means false).
    for flag in ("providesDirectionalDerivative", "canRunAsynchronuously", "canDiscardFMUstate"):
        assert cs.get(flag, "false") == "false"
    assert "maxOutputDerivativeOrder" not in cs


def test_guid_tracks_table_and_code(paper, cache, tmp_path):
    guid = paper.md.guid
    again = build_fmu(out_dir=tmp_path / "same", cache_dir=cache, backend="pythonfmu")
    assert read_model_description(str(again)).guid == guid          # reproducible
    changed = tmp_path / "dynamics.py"
    changed.write_text(Path(dynamics.__file__).read_text() + "\n# a code change\n")
    code = build_fmu(out_dir=tmp_path / "code", cache_dir=cache, runtime_sources={"dynamics": changed},
                     backend="pythonfmu")
    assert read_model_description(str(code)).guid != guid
    table = build_fmu({"table": {"n_phase": 128}}, out_dir=tmp_path / "table", cache_dir=cache,
                      backend="pythonfmu")
    assert read_model_description(str(table)).guid not in (guid, read_model_description(str(code)).guid)


# ---------------------------------------------------------------------------- against the library
def test_simulate_fmu_with_inputs_equals_library(paper):
    """fmpy's simulate_fmu with torque steps (an input event off the grid adds a communication
    point: a variable step) against the library loop on the same grid and inputs."""
    T1n, T2n = paper.info["inputs"]["T1"], paper.info["inputs"]["T2"]
    signal = np.array([(0.0, T1n, T2n), (0.0055, T1n, T2n), (0.0055, 1.2 * T1n, T2n), (0.02, 1.2 * T1n, T2n)],
                      dtype=[("time", float), ("T1", float), ("T2", float)])
    res = simulate_fmu(str(paper.path), stop_time=0.02, output_interval=1e-3, input=signal, output=list(OUTPUTS))
    times = res["time"]
    assert 0.0055 in times and len(times) == 22          # 21 regular points and the event
    T1 = np.where(times[:-1] >= 0.0055, 1.2 * T1n, T1n)
    ref = library_run(paper, times, T1, np.full(len(times) - 1, T2n))
    assert_same_trajectory(np.column_stack([res[n] for n in OUTPUTS]), ref)
    # The pair is loaded and turning: a sanity check that the comparison is not vacuous.
    assert np.all(res["F_mesh"] > 0) and np.all(res["omega1"] > 0)


def test_communication_steps_give_one_trajectory(paper):
    """Steps of 1e-4 s, 1e-3 s and a variable sequence, compared at the common times.

    Every step here is a multiple of 1e-4 s and the library splits each into equal internal
    steps of at most max_internal_step (5.02e-5 s, two table intervals): 2 per 1e-4 s, so all
    three runs take the same internal steps of 5e-5 s and agree to round-off (ROUND_OFF).
    A fourth run with communication steps that are not multiples of the internal step
    (0.37 ms, 0.61 ms, ...) takes other internal steps; it agrees at the common times to the
    integrator's accuracy: the largest DTE difference within 0.5 % of the DTE's peak-to-peak
    (the stepper's accuracy contract against the reference is 0.5 % RMS,
    tests/test_dynamics.py; observed here 0.06 %)."""
    t_end = 0.02
    fine = np.linspace(0.0, t_end, 201)
    coarse = fine[::10]
    variable = np.unique(np.concatenate([coarse, [0.0003, 0.0009, 0.0042, 0.0131, 0.0132, 0.0177]]))
    runs = {}
    for name, times in (("fine", fine), ("coarse", coarse), ("variable", variable)):
        T1, T2 = torque_steps(paper, times)
        inst = Instance(paper).init()
        runs[name] = (times, inst.run(times, T1, T2))
        inst.free()
    ref_t, ref = runs["coarse"]
    for name in ("fine", "variable"):
        times, out = runs[name]
        idx = [int(np.argmin(np.abs(times - t))) for t in ref_t]
        assert np.allclose(times[idx], ref_t, rtol=0, atol=1e-15)
        assert_same_trajectory(out[idx], ref)
    unaligned = np.unique(np.concatenate([coarse, np.cumsum(np.tile([3.7e-4, 6.1e-4, 1.9e-4], 20))]))
    unaligned = unaligned[unaligned <= t_end + 1e-15]
    T1, T2 = torque_steps(paper, unaligned)
    inst = Instance(paper).init()
    out = inst.run(unaligned, T1, T2)
    inst.free()
    idx = [int(np.argmin(np.abs(unaligned - t))) for t in ref_t]
    j = OUTPUTS.index("dte")
    fluct = np.ptp(ref[:, j])
    assert np.max(np.abs(out[idx, j] - ref[:, j])) < 5e-3 * fluct


# ---------------------------------------------------------------------------- independence, isolation
def test_two_instances_are_independent(paper):
    times = np.linspace(0.0, 0.01, 11)
    T1n, T2n = paper.info["inputs"]["T1"], paper.info["inputs"]["T2"]
    solo = {}
    for name, scale in (("a", 1.0), ("b", 1.3)):
        inst = Instance(paper, name).init(omega1_start=20.0 * scale)
        solo[name] = inst.run(times, np.full(10, T1n * scale), np.full(10, T2n * scale))
        inst.free()
    a = Instance(paper, "a").init(omega1_start=20.0)
    b = Instance(paper, "b").init(omega1_start=26.0)
    rows = {"a": [a.get()], "b": [b.get()]}
    for k in range(10):           # interleaved stepping, different inputs
        a.set(T1=T1n, T2=T2n)
        b.set(T1=1.3 * T1n, T2=1.3 * T2n)
        a.step(times[k], times[k + 1] - times[k])
        b.step(times[k], times[k + 1] - times[k])
        rows["a"].append(a.get())
        rows["b"].append(b.get())
    a.free()
    b.free()
    np.testing.assert_array_equal(np.array(rows["a"]), solo["a"])   # same calls: bit-identical
    np.testing.assert_array_equal(np.array(rows["b"]), solo["b"])
    assert not np.array_equal(solo["a"], solo["b"])


def test_two_different_fmus_side_by_side(paper, other):
    """Two FMUs of different gear sets in one process: each uses its own table and code."""
    assert paper.info["package"] != other.info["package"]
    assert paper.info["table_hash"] != other.info["table_hash"]
    times = np.linspace(0.0, 0.01, 11)
    p, o = Instance(paper, "p").init(), Instance(other, "o").init()
    rows_p, rows_o = [p.get()], [o.get()]
    for k in range(10):
        p.step(times[k], times[k + 1] - times[k])
        o.step(times[k], times[k + 1] - times[k])
        rows_p.append(p.get())
        rows_o.append(o.get())
    p.free()
    o.free()
    for built, rows in ((paper, rows_p), (other, rows_o)):
        T1, T2 = [np.full(10, built.info["inputs"][k]) for k in ("T1", "T2")]
        assert_same_trajectory(rows, library_run(built, times, T1, T2))
    loaded = [m for m in sys.modules if m.startswith("gearmodel_rt_")]
    assert {paper.info["package"], other.info["package"]} <= set(loaded)


HOST_SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    from fmpy import simulate_fmu
    fmus = sys.argv[1:]
    out = {}
    for k, path in enumerate(fmus + fmus[:1]):     # the first FMU again, after the second
        res = simulate_fmu(path, stop_time=0.005, output_interval=1e-3, output=["theta1", "F_mesh", "k_mesh"])
        out[f"{k}"] = [res[n].tolist() for n in ("theta1", "F_mesh", "k_mesh")]
    out["gearmodel_modules"] = sorted(m for m in sys.modules if m == "gearmodel" or m.startswith("gearmodel."))
    out["fake_used"] = bool(getattr(sys.modules.get("gearmodel"), "USED", False))
    print(json.dumps(out))
""")

FAKE_GEARMODEL = {
    "__init__.py": "USED = False\n",
    "mesh_table.py": ("import gearmodel\ngearmodel.USED = True\n"
                      "raise ImportError('the FMU must not import an installed gearmodel')\n"),
    "dynamics.py": ("import gearmodel\ngearmodel.USED = True\n"
                    "def advance(*a, **k):\n    raise RuntimeError('installed gearmodel used')\n"),
}


def _run_host(tmp_path, fmus, fake: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    script = tmp_path / "host.py"
    if fake:
        pkg = tmp_path / "site" / "gearmodel"
        pkg.mkdir(parents=True)
        for name, text in FAKE_GEARMODEL.items():
            (pkg / name).write_text(text)
        script.write_text("import sys; sys.path.insert(0, %r)\nimport gearmodel\n" % str(pkg.parent)
                          + HOST_SCRIPT)
    else:
        script.write_text(HOST_SCRIPT)
    run = subprocess.run([sys.executable, str(script), *map(str, fmus)], capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=300)
    assert run.returncode == 0, run.stderr[-2000:]
    return json.loads(run.stdout.strip().splitlines()[-1])


def test_runtime_needs_no_gearmodel_and_ignores_an_installed_one(paper, other, tmp_path):
    """A host without gearmodel on its path, and a host that imported a different ('installed')
    gearmodel whose modules refuse to work: both FMUs give the same numbers in both hosts,
    and the second FMU does not disturb the first."""
    (tmp_path / "clean").mkdir()
    (tmp_path / "fake").mkdir()
    clean = _run_host(tmp_path / "clean", [paper.path, other.path], fake=False)
    fake = _run_host(tmp_path / "fake", [paper.path, other.path], fake=True)
    assert clean["gearmodel_modules"] == []
    assert fake["gearmodel_modules"] == ["gearmodel"] and fake["fake_used"] is False
    for k in ("0", "1", "2"):
        assert clean[k] == fake[k]
    assert clean["0"] == clean["2"]          # the paper FMU after the other one: unchanged
    assert clean["0"][2] != clean["1"][2]    # two different tables


# ---------------------------------------------------------------------------- state
def test_state_rollback_is_bit_identical(paper):
    inst = Instance(paper).init()
    t = 0.0
    for _ in range(7):
        inst.step(t, 1e-3)
        t += 1e-3
    state = inst.fmu.getFMUstate()
    first = [inst.get()]
    for k in range(3):
        inst.step(t + k * 1e-3, 1e-3)
        first.append(inst.get())
    inst.set(T1=2000.0)                     # the inputs are part of the state too
    inst.fmu.setFMUstate(state)
    second = [inst.get()]
    for k in range(3):
        inst.step(t + k * 1e-3, 1e-3)
        second.append(inst.get())
    inst.fmu.freeFMUstate(state)
    inst.free()
    np.testing.assert_array_equal(np.array(first), np.array(second))


def test_serialized_state_continues_identically_in_a_fresh_instance(paper):
    a = Instance(paper, "a").init(mu=0.1, c_mesh=500.0)
    t = 0.0
    for _ in range(5):
        a.step(t, 1e-3)
        t += 1e-3
    state = a.fmu.getFMUstate()
    blob = a.fmu.serializeFMUstate(state)
    a.fmu.freeFMUstate(state)
    doc = json.loads(blob.decode())      # plain JSON, no pickle
    assert doc["variables"]["mu"] == 0.1 and doc["time"] == pytest.approx(0.005, abs=1e-15)
    cont_a = [a.get()]
    for k in range(4):
        a.step(t + k * 1e-3, 1e-3)
        cont_a.append(a.get())
    a.free()
    b = Instance(paper, "b").init()           # default parameters: all replaced by the state
    restored = b.fmu.deSerializeFMUstate(blob)
    b.fmu.setFMUstate(restored)
    b.fmu.freeFMUstate(restored)
    cont_b = [b.get()]
    for k in range(4):
        b.step(t + k * 1e-3, 1e-3)
        cont_b.append(b.get())
    assert b.get(["mu", "c_mesh"]).tolist() == [0.1, 500.0]
    b.free()
    np.testing.assert_array_equal(np.array(cont_a), np.array(cont_b))


@pytest.mark.parametrize("source", ["other build", "garbage"])
def test_a_foreign_or_garbage_state_is_refused(paper, other, source):
    """pythonfmu 0.7 cannot return an error from fmi2SetFMUstate without corrupting the host
    (see the slave's docstring): the refusal is logged, the instance keeps its state and
    discards steps until a valid state is set."""
    if source == "other build":
        a = Instance(other, "a").init()
        blob = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
        a.free()
        words = "another FMU build"
    else:
        blob, words = b"\x00 not json {", "not a JSON state"
    b = Instance(paper, "b").init()
    own = b.fmu.getFMUstate()
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
    assert any(status == fmi2Error and words in m for status, m in b.messages), b.messages
    assert "refused" in _discarded(b, 0.0, 1e-3)
    b.fmu.setFMUstate(own)                 # a valid state makes it usable again
    b.step(0.0, 1e-3)
    b.free()


def _seal(state: dict) -> bytes:
    """A serialized state with its checksum recomputed as the slave computes it (SHA-256
    of the canonical JSON without ``sha256``): an edit that passes the integrity check."""
    import hashlib

    body = {k: v for k, v in state.items() if k != "sha256"}
    digest = hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    return json.dumps({**body, "sha256": digest}).encode()


def _edited(state: dict, path, value) -> dict:
    state = json.loads(json.dumps(state))
    target = state
    for key in path[:-1]:
        target = target[key]
    target[path[-1]] = value
    return state


@pytest.mark.parametrize("path, value, words", [
    (("variables", "T1"), "abc", "are not numbers"),
    (("fixed", "max_internal_step"), "abc", "malformed"),
    (("x",), [0.0] * 5, "malformed"),
    (("time",), None, "time is malformed"),
    (("machine",), "running", "state-machine fields are malformed"),
    (("initialized",), False, "initialization flag does not match"),
    (("fault",), "an error", "fault field is malformed"),
    (("fixed", "mu"), 0.2, "differ from their values at initialization"),
    (("variables", "omega1"), 31.0, "['omega1'] do not follow from its state vector"),
    (("variables", "F_mesh"), math.nan, "['F_mesh'] do not follow from its state vector"),
    (("x", 8), 31.0, "do not follow from its state vector"),
    (("x", 2), math.inf, "malformed"),
])
def test_a_malformed_state_of_this_build_is_refused(paper, path, value, words):
    """Right format, GUID and checksum, wrong content: refused with a logged error, never a
    Python exception (which pythonfmu 0.7 turns into fmi2Fatal). A state is restored only
    if its outputs follow from its state vector and its values are finite."""
    b = Instance(paper, "b").init()
    b.step(0.0, 1e-3)
    state = json.loads(bytes(b.fmu.serializeFMUstate(b.fmu.getFMUstate())).decode())
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(_seal(_edited(state, path, value))))
    assert any(status == fmi2Error and words in m for status, m in b.messages), b.messages
    assert "refused" in _discarded(b, 1e-3, 1e-3)
    b.free()


def test_a_corrupted_serialized_state_fails_its_checksum(paper):
    """One changed digit of omega1 in the serialized state (without the checksum recomputed)
    is refused, and the instance keeps its own state."""
    b = Instance(paper, "b").init()
    b.step(0.0, 1e-3)
    blob = bytes(b.fmu.serializeFMUstate(b.fmu.getFMUstate()))
    state = json.loads(blob.decode())
    assert state["sha256"] and state["machine"] == "stepComplete" and state["initialized"] is True
    omega = repr(state["variables"]["omega1"])
    digit = next(i for i in range(6, len(omega)) if omega[i].isdigit() and omega[i] != "9")  # 1e-4 or less
    changed = omega[:digit] + str(int(omega[digit]) + 1) + omega[digit + 1:]
    assert float(changed) != float(omega)
    key = f'"omega1": {omega}'.encode()       # the output (the state vector holds it too)
    assert blob.count(key) == 1
    own = b.get()
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob.replace(key, f'"omega1": {changed}'.encode())))
    assert any(status == fmi2Error and "checksum does not match" in m for status, m in b.messages), b.messages
    np.testing.assert_array_equal(b.get(), own)
    assert "refused" in _discarded(b, 1e-3, 1e-3)
    b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))    # the intact blob is accepted
    b.step(1e-3, 1e-3)
    b.free()


def test_zero_and_negative_drive_torque(paper):
    """T1 = 0 initializes unloaded (F_mesh = 0); a negative T1 loads the coast flanks: no
    warning, the teeth cross the backlash and F_mesh turns negative (contact_state -1); a
    negative T1 at the start initializes on the coast flanks."""
    inst = Instance(paper).init(T1=0.0, T2=0.0)
    assert inst.get(["F_mesh"])[0] == 0.0
    inst.step(0.0, 1e-3)
    inst.set(T1=-200.0)
    t, states = 1e-3, set()
    for _ in range(20):
        inst.step(t, 1e-3)
        t += 1e-3
        states.add(inst.fmu.getInteger([inst.vr["contact_state"]])[0])
    assert -1 in states and not any("coast" in m or status == fmi2Error for status, m in inst.messages)
    inst.free()
    back = Instance(paper, "back").init(T1=-100.0, T2=-300.0)
    assert back.get(["F_mesh"])[0] < 0 and back.fmu.getInteger([back.vr["contact_state"]])[0] == -1
    back.free()


# ---------------------------------------------------------------------------- misuse
def _discarded(inst: Instance, t, h, **inputs) -> str:
    before = inst.get()
    inst.set(**inputs)
    with pytest.raises(FMICallException) as exc:
        inst.step(t, h)
    assert exc.value.status == fmi2Discard
    np.testing.assert_array_equal(inst.get(), before)     # nothing changed
    return inst.messages[-1][1]


@pytest.mark.parametrize("name,value,words", [
    ("T1", math.nan, "not a finite"), ("T1", math.inf, "not a finite"), ("T2", -math.inf, "not a finite"),
    ("T1", 1e9, "beyond the model's range"), ("T2", -1e9, "beyond the model's range"),
])
def test_bad_torque_input_discards_the_step(paper, name, value, words):
    """A discarded step leaves the instance in stepFailed (FMI 2.0): another fmi2DoStep is
    refused; the rollback the standard prescribes (fmi2SetFMUstate) continues unchanged."""
    ref = Instance(paper, "ref").init()
    expected = ref.run([0.0, 1e-3, 2e-3])
    ref.free()
    inst = Instance(paper).init()
    inst.step(0.0, 1e-3)
    state = inst.fmu.getFMUstate()
    msg = _discarded(inst, 1e-3, 1e-3, **{name: value})
    assert f"input {name}=" in msg and words in msg
    assert "not allowed in state stepFailed" in _discarded(inst, 1e-3, 1e-3)
    inst.fmu.setFMUstate(state)          # the rollback (inputs included): the run goes on unchanged
    inst.fmu.freeFMUstate(state)
    inst.step(1e-3, 1e-3)
    np.testing.assert_array_equal(inst.get(), expected[-1])
    inst.free()


@pytest.mark.parametrize("t,h,words", [
    (0.0, 0.0, "step size"), (0.0, -1e-3, "step size"), (0.0, math.nan, "step size"),
    (0.002, 1e-3, "skipped or repeated"), (-0.001, 1e-3, "skipped or repeated"),
])
def test_bad_communication_step_discards(paper, t, h, words):
    inst = Instance(paper).init()
    state = inst.fmu.getFMUstate()
    msg = _discarded(inst, t, h)
    assert words in msg
    inst.fmu.setFMUstate(state)          # after the rollback a correct step works
    inst.step(0.0, 1e-3)
    inst.free()


def test_changing_a_fixed_parameter_after_initialization_discards(paper):
    inst = Instance(paper).init()
    msg = _discarded(inst, 0.0, 1e-3, mu=0.2)
    assert "parameter mu" in msg
    inst.free()


@pytest.mark.parametrize("name,value", [
    ("mu", -0.1), ("mu", 0.9), ("m1", 0.0), ("J2", -1.0), ("k_bearing", math.nan),
    ("max_internal_step", 0.0), ("omega1_start", math.inf), ("T1", math.nan),
    ("backlash", 0.02),   # inside the contract's [0, 0.1] m, beyond the paper set's tooth space (16.06 mm)
])
def test_invalid_parameter_is_logged_at_initialization_and_steps_are_discarded(paper, name, value):
    inst = Instance(paper)
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    inst.set(**{name: value})
    inst.fmu.exitInitializationMode()      # an exception here would corrupt pythonfmu 0.7
    assert any(status == fmi2Error and name in m for status, m in inst.messages), inst.messages
    assert np.all(np.isnan(inst.get()))    # undefined outputs read NaN (not 0 or a former value)
    msg = _discarded(inst, 0.0, 1e-3)
    assert "initialization failed" in msg and name in msg
    inst.free()


def test_unknown_value_references_are_logged_not_fatal(paper):
    """pythonfmu 0.7 cannot return fmi2Error from fmi2GetReal/SetReal (module docstring of
    the slave): an unknown value reference is a logged error, NaN is read, and the instance
    is in the error state, so that the next fmi2DoStep is discarded naming the error; a
    reset makes it usable again."""
    inst = Instance(paper).init()
    assert math.isnan(inst.fmu.getReal([999])[0])
    inst.fmu.setReal([999], [1.0])
    assert inst.fmu.getInteger([0]) == [0]
    statuses = [status for status, _ in inst.messages]
    assert statuses.count(fmi2Error) == 3
    msg = _discarded(inst, 0.0, 1e-3)
    assert "not allowed in state error" in msg and "no Real variable has value reference 999" in msg
    inst.fmu.reset()
    inst.init()
    inst.step(0.0, 1e-3)
    inst.free()


@pytest.mark.parametrize("misuse, words", [
    ("terminate", "fmi2DoStep is not allowed in state terminated"),
    ("set_output", "fmi2SetReal: omega1 is an output and cannot be set"),
    ("step_in_initialization_mode", "fmi2DoStep is not allowed in state initializationMode"),
    ("exit_twice", "fmi2ExitInitializationMode is not allowed in state stepComplete"),
    ("get_before_initialization", "fmi2GetReal is not allowed in state instantiated"),
    ("integer", "fmi2GetInteger: this FMU has no Integer variables"),
])
def test_misuse_is_an_error_and_later_steps_are_discarded(paper, misuse, words):
    """The FMI 2.0 state machine and the variables' causality, as the native backend enforces
    them with fmi2Error. pythonfmu 0.7 lets only fmi2DoStep return a status other than fmi2OK
    (module docstring of the slave), so the misused call returns fmi2OK with a logged error,
    changes nothing, and the instance is in the error state: every fmi2DoStep returns
    fmi2Discard naming the error and nothing advances (formerly: fmi2OK and a step)."""
    inst = Instance(paper)
    if misuse == "get_before_initialization":
        inst.get(["mu"])
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    if misuse != "step_in_initialization_mode":
        inst.fmu.exitInitializationMode()
    before = inst.get()
    if misuse == "terminate":
        inst.fmu.terminate()
    elif misuse == "set_output":
        inst.fmu.setReal([inst.vr["omega1"]], [1e3])
    elif misuse == "exit_twice":
        inst.fmu.exitInitializationMode()
    elif misuse == "integer":
        inst.fmu.getInteger([0])
    np.testing.assert_array_equal(inst.get(), before)      # nothing changed (omega1 not set)
    for _ in range(2):
        assert words in _discarded(inst, 0.0, 1e-3)
    assert any(status == fmi2Error and words in m for status, m in inst.messages), inst.messages
    inst.fmu.freeInstance()


# ---------------------------------------------------------------------------- bounded work
@pytest.mark.parametrize("start, h", [
    ({}, 1000.0), ({}, 1e5), ({"max_internal_step": 1e-8}, 1e-2),
])
def test_a_step_needing_too_many_sub_steps_is_discarded_at_once(paper, start, h):
    """One fmi2DoStep takes at most dynamics.MAX_SUBSTEPS internal steps (under a second of
    CPython); a step needing more (a long step, a tiny max_internal_step or a tiny inertia
    with its high natural frequency) is discarded at once, naming the step and the limit
    (formerly 97 s and 353 MB for h = 1000 s, MemoryError for 1e5 s, 36-120 s for 1 ms)."""
    inst = Instance(paper).init(**start)
    t0 = time.perf_counter()
    msg = _discarded(inst, 0.0, h)
    assert time.perf_counter() - t0 < 1.0
    assert f"dt={h!r} s" in msg and f"limit of {dynamics.MAX_SUBSTEPS}" in msg, msg
    inst.free()


@pytest.mark.parametrize("name, value", [("J2", 1e-12), ("max_internal_step", 1e-11), ("max_internal_step", 1e-15)])
def test_unphysically_small_inertia_or_internal_step_is_refused_at_initialization(paper, name, value):
    """Below the contract's bounds (J >= 1e-8 kg m2, max_internal_step >= 1e-8 s) the FMU
    refuses to initialise, naming the parameter (formerly such steps hung for 36-120 s)."""
    inst = Instance(paper).init(**{name: value})
    assert any(f"{name}={value!r}" in m and "outside the allowed range" in m for _, m in inst.messages)
    inst.free()


# ---------------------------------------------------------------------------- damaged resources
DAMAGED_HOST = textwrap.dedent("""
    import json, math, sys
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE
    guid, vr, dirs = sys.argv[1], int(sys.argv[2]), sys.argv[3:]
    messages = []
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, name, status, cat, msg: messages.append(msg.decode()))
    callbacks.allocateMemory, callbacks.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
    out = {}
    for unzip in dirs:
        messages.clear()
        result = []
        for run in range(10):
            slave = FMU2Slave(guid=guid, unzipDirectory=unzip, modelIdentifier="HelicalGearPair",
                              instanceName=f"run{run}")
            slave.instantiate(callbacks=callbacks, loggingOn=True)
            if run % 2:          # freed at once: no message may be left for the freed logger
                slave.freeInstance()
                continue
            slave.setupExperiment(startTime=0.0)
            slave.enterInitializationMode()
            slave.exitInitializationMode()
            value = slave.getReal([vr])[0]
            try:
                slave.doStep(0.0, 1e-3)
                status = 0
            except FMICallException as exc:
                status = exc.status
            slave.terminate()
            slave.freeInstance()
            result.append([math.isnan(value), status])
        out[unzip] = {"runs": result, "messages": list(messages)}
    print(json.dumps(out))
""")


@pytest.mark.parametrize("key, value, words", [
    (("parameters", "mu"), "abc", "parameters.mu='abc' is not a number"),
    (("inputs", "T1"), None, "inputs.T1=None is not a number"),
    (("torque_limit",), None, "TypeError"),
    (("table_file",), "../gearpair_build.json", "is not a plain file name inside resources/"),
    (("table_file",), "../../../etc/passwd", "is not a plain file name inside resources/"),
    (("table_file",), "/etc/hostname", "is not a plain file name inside resources/"),
    (("table_file",), "sub/mesh_table.npz", "is not a plain file name inside resources/"),
    (("table_file",), "..", "is not a plain file name inside resources/"),
    (("table_file",), "missing.npz", "cannot be read"),
    (("table_hash",), "0" * 64, "hash"),
    (None, "{ not json", "JSONDecodeError"),
])
def test_damaged_build_info_is_reported_and_never_crashes_the_host(paper, tmp_path, key, value, words):
    """A bad resources/gearpair_build.json (formerly: a start value that is no number made
    fmi2Instantiate raise, SIGABRT in 3 of 10 runs) or a table_file outside resources/: every
    read of the resources is inside the slave's error handling. Ten instantiations in a
    fresh host (half of them freed at once): no crash, the problem is logged naming it,
    initialization fails, the outputs read NaN and every step is discarded."""
    unzip = tmp_path / "unzip"
    shutil.copytree(paper.unzip, unzip)
    info_file = unzip / "resources" / "gearpair_build.json"
    if key is None:
        info_file.write_text(value)
    else:
        info = json.loads(info_file.read_text())
        target = info
        for k in key[:-1]:
            target = target[k]
        target[key[-1]] = value
        info_file.write_text(json.dumps(info))
    run = subprocess.run([sys.executable, "-c", DAMAGED_HOST, paper.md.guid, str(paper.vr["theta1"]), str(unzip)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, (run.returncode, run.stderr[-3000:])
    result = json.loads(run.stdout.strip().splitlines()[-1])[str(unzip)]
    assert result["runs"] == [[True, fmi2Discard]] * 5
    assert all("resources are damaged" in m and words in m for m in result["messages"][:1]), result["messages"]
    assert any("initialization failed" in m or "not allowed in state error" in m for m in result["messages"])


def test_intact_resources_in_the_damaged_host_step(paper, tmp_path):
    run = subprocess.run([sys.executable, "-c", DAMAGED_HOST, paper.md.guid, str(paper.vr["theta1"]),
                          str(paper.unzip)], capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert run.returncode == 0, run.stderr[-3000:]
    result = json.loads(run.stdout.strip().splitlines()[-1])[str(paper.unzip)]
    assert result["runs"] == [[False, 0]] * 5 and result["messages"] == []


def test_outputs_in_initialization_mode_show_the_equilibrium(paper):
    # Importers that propagate outputs before fmi2ExitInitializationMode (libcosim) see the
    # static equilibrium of the start values, the same values as after initialization.
    inst = Instance(paper)
    inst.fmu.setupExperiment(startTime=0.0)
    inst.fmu.enterInitializationMode()
    during = inst.get()
    inst.fmu.exitInitializationMode()
    after = inst.get()
    inst.free()
    np.testing.assert_array_equal(during, after)
    model, p = library_model(paper)
    x0 = dynamics.static_equilibrium(model, None, paper.info["inputs"]["T1"], p["omega1_start"])
    np.testing.assert_allclose(after, _outputs(x0, model), rtol=1e-12, atol=1e-18)
    assert after[OUTPUTS.index("F_mesh")] > 0 and after[OUTPUTS.index("friction_power")] > 0


def test_reset_restarts_from_the_initial_state(paper):
    inst = Instance(paper).init()
    first = inst.run([0.0, 1e-3, 2e-3])
    inst.fmu.reset()
    inst.init(T1=1500.0)
    inst.fmu.reset()                     # a reset undoes the changed start value too
    inst.init()
    again = inst.run([0.0, 1e-3, 2e-3])
    inst.free()
    np.testing.assert_array_equal(again, first)


@pytest.mark.slow
def test_instantiate_and_free_100_times_does_not_grow_memory(paper):
    """Python memory after 100 instantiate/initialize/step/free cycles stays below the
    footprint of one live instance (a leak of every instance would be 100 times that)."""
    def cycle():
        inst = Instance(paper).init()
        inst.step(0.0, 1e-3)
        inst.free()

    for _ in range(5):
        cycle()
    gc.collect()
    path_len, n_modules = len(sys.path), len(sys.modules)
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        live = Instance(paper).init()
        footprint = tracemalloc.get_traced_memory()[0] - base
        live.free()
        del live
        gc.collect()
        base = tracemalloc.get_traced_memory()[0]
        for _ in range(100):
            cycle()
        gc.collect()
        growth = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert footprint > 50_000         # the table alone is larger: the measurement sees instances
    assert growth < footprint, (growth, footprint)
    # what is left is pythonfmu 0.7's fmi2Instantiate (its findClass keeps the repr of every
    # class in the entry module's MRO, about 1.1 kB) and fmpy's: nothing of the slave
    assert growth < 100 * 2_500, growth / 100
    assert (len(sys.path), len(sys.modules)) == (path_len, n_modules)


@pytest.mark.slow
def test_reset_100_times_does_not_grow_memory(paper):
    """fmi2Reset creates the slave anew (pythonfmu 0.7); the former instance is released
    at once. Measured after freeing the instance, so that its last table counts as freed."""
    for _ in range(3):
        Instance(paper).init().free()
    gc.collect()
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        inst = Instance(paper).init()
        for _ in range(100):
            inst.fmu.reset()
            inst.init()
            inst.step(0.0, 1e-3)
        inst.free()
        del inst
        gc.collect()
        growth = tracemalloc.get_traced_memory()[0] - base
    finally:
        tracemalloc.stop()
    assert growth < 100 * 1_000, growth / 100   # measured 0.3 kB (fmpy); formerly 8 kB of RSS per reset


def test_instantiation_without_setup_experiment_leaves_sys_path_alone(paper):
    """pythonfmu 0.7 prepends resources/ to sys.path at every fmi2Instantiate; the slave
    removes it in __init__ (formerly only in fmi2SetupExperiment: one entry more per
    instantiation that never set up an experiment)."""
    path_len = len(sys.path)
    for k in range(20):
        inst = Instance(paper, f"i{k}")
        inst.fmu.freeInstance()
    assert len(sys.path) == path_len
    assert not [p for p in sys.path if p.startswith(str(paper.unzip))]


def test_freed_and_reset_instances_are_released_at_once(paper):
    """pythonfmu's default accessors (lambdas holding the slave) made every instance a
    reference cycle: freed and reset instances, each with its mesh table, waited for the
    cyclic garbage collector. The slaves' accessors hold weak references."""
    def alive():
        return sum(1 for o in gc.get_objects() if type(o).__name__ == "HelicalGearPair")

    gc.collect()
    gc.disable()
    try:
        base = alive()
        for k in range(5):
            Instance(paper, f"i{k}").init().free()
        assert alive() == base
        inst = Instance(paper).init()
        for _ in range(5):
            inst.fmu.reset()
            inst.init()
            inst.step(0.0, 1e-3)
        assert alive() == base + 1
        inst.free()
        assert alive() == base
    finally:
        gc.enable()


# ---------------------------------------------------------------------------- a second importer
def test_libcosim_runs_the_fmu_like_fmpy(paper):
    """libcosim (Open Simulation Platform, via libcosimpy wheels) loads the FMU with its own
    FMI library and stepping; a torque step is applied through its override manipulator."""
    try:
        from libcosimpy.CosimEnums import CosimVariableType
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimManipulator import CosimManipulator
        from libcosimpy.CosimObserver import CosimObserver
        from libcosimpy.CosimSlave import CosimLocalSlave
    except ImportError as exc:  # pragma: no cover - installed here and in CI
        pytest.skip(f"libcosimpy is not importable: {exc}")
    log_output_level(CosimLogLevel.WARNING)
    vr, T1n = paper.vr, paper.info["inputs"]["T1"]
    n1, n2, h_ns = 8, 12, 1_000_000           # libcosim counts time in integer nanoseconds
    execution = CosimExecution.from_step_size(step_size=h_ns)
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(paper.path), instance_name="gp"))
    observer = CosimObserver.create_time_series()
    execution.add_observer(observer)
    last = CosimObserver.create_last_value()
    execution.add_observer(last)
    manipulator = CosimManipulator.create_override()
    execution.add_manipulator(manipulator)
    for name in OUTPUTS:
        observer.start_time_series(index, vr[name], CosimVariableType.REAL)
    assert execution.step(n1)
    manipulator.slave_real_values(index, [vr["T1"]], [1.2 * T1n])
    assert execution.step(n2)
    cosim = {}
    for name in OUTPUTS:
        # (time points [ns], step numbers, values); libcosimpy trims the lists by counting zero
        # step numbers, so the last sample or two may be missing: the final values come below.
        t_ns, _, values = observer.time_series_real_samples(index, vr[name], from_step=0,
                                                            sample_count=n1 + n2 + 1)
        cosim[name] = dict(zip(t_ns, values))
    final = dict(zip(OUTPUTS, last.last_real_values(index, [vr[n] for n in OUTPUTS])))

    signal = np.array([(0.0, T1n), (0.008, T1n), (0.008, 1.2 * T1n), (0.02, 1.2 * T1n)],
                      dtype=[("time", float), ("T1", float)])
    res = simulate_fmu(str(paper.path), stop_time=0.02, output_interval=1e-3, input=signal, output=list(OUTPUTS))
    fmpy_rows = {round(t * 1e9): k for k, t in enumerate(res["time"])}
    common = sorted(set(cosim["theta1"]) & set(fmpy_rows))
    assert len(common) >= n1 + n2 - 1 and common[0] == 0
    a = np.array([[cosim[n][t] for n in OUTPUTS] for t in common])
    b = np.array([[res[n][fmpy_rows[t]] for n in OUTPUTS] for t in common])
    assert_same_trajectory(a, b)
    assert_same_trajectory([[final[n] for n in OUTPUTS]], [[res[n][-1] for n in OUTPUTS]])
