"""C-level tests of the native FMUs: conformance under the sanitizers, a plain C host.

* ``tests/native/conformance.c`` is compiled together with each FMU's own sources (from
  the FMU's ``sources/`` folder, so exactly what the FMU ships) under AddressSanitizer and
  UndefinedBehaviorSanitizer with ``-fno-sanitize-recover=all``: it checks the FMI 2.0
  co-simulation state machine, value access (the gear pair's Integer output contact_state
  through fmi2GetInteger too), bad parameters and inputs, step arguments, both flanks and the
  contact state through a reversing torque, bounded work, FMU state rollback and
  (de)serialization (with damaged, forged and former-format blobs),
  tampered resources, reset, independence of instances (also on threads) and logging,
  and exits nonzero at the first failed check or at any sanitizer report. The same
  compile uses ``-Wall -Wextra -pedantic``; the FMU's sources must give no warning.
* ``tests/native/host.c`` is a plain C importer (dlopen, no Python): it runs the paper
  case for 1 s at 1 ms and reports the real-time factor. Where MinGW-w64 and Wine are
  installed it is also built for Windows (LoadLibrary) and runs the FMU's win64 DLL.
* The FMU's shared library must not import any Python symbol (``nm -D``).

Everything is compiled once per session (the FMUs come from the session fixtures of
``conftest.py``); the C runs take well under a second each. Tolerances: the C checks
compare results bit for bit (see conformance.c); the host's outputs must be finite and
physically plausible (below).
"""
from __future__ import annotations

import json
import math
import os
import re
import shlex
import shutil
import subprocess
import zipfile
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from test_native_table import _resealed   # a table file with one field changed and its SHA-256 resealed

from gearmodel import native_table
from gearmodel.fmu_native import NATIVE_DIR, find_compiler

NATIVE_TESTS = Path(__file__).resolve().parent / "native"
CONFORMANCE_C = NATIVE_TESTS / "conformance.c"
HOST_C = NATIVE_TESTS / "host.c"
TABLE_READER_C = NATIVE_TESTS / "table_reader.c"
MODELS = ("HelicalGearPair", "InductionMotor", "TorsionalSpringDamper", "InertiaLoad")
COMPONENTS = MODELS[1:]

#: The sanitizers. GCC does not include float-cast-overflow in -fsanitize=undefined
#: (clang does); it is added because a NaN cast to an index is exactly the kind of bug
#: the bad-input checks look for.
SANITIZE = ("-fsanitize=address,undefined", "-fsanitize=float-cast-overflow", "-fno-sanitize-recover=all",
            "-g", "-O1")
#: The FMU's own language and warning flags (gearmodel.fmu_native.CFLAGS); no FP
#: contraction, as in the shipped binary, so the sanitized build does the same arithmetic.
STRICT = ("-std=c99", "-Wall", "-Wextra", "-pedantic", "-ffp-contract=off")
WARNING = re.compile(r"^(?P<file>[^:\n]+):\d+:(?:\d+:)? warning: ", re.M)

#: Bugs the conformance driver found in the C sources, fixed; `conformance --known-bugs`
#: keeps checking them (regression tests).
FIXED_BUGS = (
    "fmi2_glue.c accepted a forged FMU state whose machine field has two state bits",
    "a refused fmi2DeSerializeFMUstate overwrote the caller's existing FMU state",
    "HelicalGearPair: a diverging step (k_bearing = 1e-300) cast NaN to a table index in lookup()")


def _run(cmd, timeout, env=None):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, env=env)


def _show(proc) -> str:
    return f"exit code {proc.returncode}\n--- stdout\n{proc.stdout[-20000:]}\n--- stderr\n{proc.stderr[-20000:]}"


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def cc() -> list:
    compiler = find_compiler()
    if compiler is None:
        pytest.skip("no C compiler on PATH (set CC or install cc/gcc/clang): the native FMU tests need one")
    return shlex.split(compiler)


@pytest.fixture(scope="session")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("native_c")


@pytest.fixture(scope="session")
def sanitizer_env(cc, work) -> dict:
    """The environment for sanitized runs; skips if the compiler cannot build with the
    sanitizers (e.g. no libasan/libubsan installed)."""
    probe = work / "probe.c"
    probe.write_text("#include <stdlib.h>\nint main(void) { char *p = malloc(8); p[0] = 1; free(p); return 0; }\n")
    exe = work / "probe"
    proc = _run([*cc, *SANITIZE, str(probe), "-o", str(exe)], timeout=120)
    if proc.returncode != 0:
        pytest.skip(f"{' '.join(cc)} cannot build with {' '.join(SANITIZE)}:\n{proc.stderr[-2000:]}")
    env = dict(os.environ)
    env.setdefault("ASAN_OPTIONS", "detect_leaks=1:detect_stack_use_after_return=1:check_initialization_order=1")
    env.setdefault("UBSAN_OPTIONS", "print_stacktrace=1:halt_on_error=1")
    run = _run([exe], timeout=60, env=env)
    if run.returncode != 0 and "LeakSanitizer has encountered a fatal error" in run.stderr:
        # LeakSanitizer cannot run under ptrace (some sandboxes, debuggers); keep ASan/UBSan.
        env["ASAN_OPTIONS"] = env["ASAN_OPTIONS"].replace("detect_leaks=1", "detect_leaks=0")
        run = _run([exe], timeout=60, env=env)
    if run.returncode != 0:
        pytest.skip(f"sanitized programs do not run here:\n{run.stderr[-2000:]}")
    return env


@pytest.fixture(scope="session")
def extracted(cc, work, request) -> dict:
    """{model name: directory of its extracted FMU}."""
    fmus = {"HelicalGearPair": request.getfixturevalue("native_fmu"),
            **request.getfixturevalue("native_components")}
    out = {}
    for name in MODELS:
        d = work / "fmu" / name
        with zipfile.ZipFile(fmus[name]) as z:
            z.extractall(d)
        out[name] = d
    return out


def source_files(fmu_dir: Path) -> list:
    """The C files the FMU lists in modelDescription.xml (CoSimulation/SourceFiles, FMI 2.0
    4.3.1): what an importer compiles, its one translation unit <model>.c (every unit and the
    generated config, gearmodel.fmu_native.single_source)."""
    root = ET.parse(fmu_dir / "modelDescription.xml").getroot()
    files = [f.get("name") for f in root.findall("./CoSimulation/SourceFiles/File")]
    model = root.find("./CoSimulation").get("modelIdentifier")
    assert files == [f"{model}.c"], files
    return files


def _conformance_cmd(cc, fmu_dir: Path, exe: Path) -> list:
    """The driver (its headers from fmu_src/native, the FMU's sources' origin) and the FMU's
    shipped source."""
    src = fmu_dir / "sources"
    return [*cc, *STRICT, *SANITIZE, "-pthread", "-I", str(NATIVE_DIR), str(CONFORMANCE_C),
            *(str(src / f) for f in source_files(fmu_dir)), "-lm", "-o", str(exe)]


@pytest.fixture(scope="session")
def builds(cc, work, extracted, sanitizer_env) -> dict:
    """The conformance driver compiled against each FMU's sources, in parallel:
    {model: (executable, compiler process, sources dir)}."""
    def build(model):
        src = extracted[model] / "sources"
        exe = work / f"conformance_{model}"
        return model, (exe, _run(_conformance_cmd(cc, extracted[model], exe), timeout=300), src)

    with ThreadPoolExecutor(max_workers=max(2, os.cpu_count() or 2)) as pool:
        return dict(pool.map(build, MODELS))


@pytest.fixture(scope="session")
def host(cc, work) -> tuple:
    """The plain C host, compiled strictly (C99, all warnings)."""
    exe = work / "host"
    proc = _run([*cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", "-pthread", str(HOST_C), "-ldl", "-o",
                 str(exe)], timeout=120)
    return exe, proc


def _built(builds, model):
    exe, proc, src = builds[model]
    assert proc.returncode == 0, f"compiling the conformance driver for {model} failed:\n{proc.stderr[-20000:]}"
    return exe


# ---------------------------------------------------------------------- tests
@pytest.mark.parametrize("model", MODELS)
def test_conformance_under_sanitizers(model, builds, extracted, sanitizer_env, tmp_path):
    """Every check of conformance.c passes, with no sanitizer report (exit code 0)."""
    exe = _built(builds, model)
    proc = _run([exe, extracted[model], tmp_path], timeout=120, env=sanitizer_env)
    assert proc.returncode == 0, f"conformance of {model} failed:\n{_show(proc)}"
    assert re.search(r"^all \d+ checks passed", proc.stdout, re.M), _show(proc)
    assert "runtime error" not in proc.stderr and "Sanitizer" not in proc.stderr, _show(proc)


@pytest.mark.parametrize("model", MODELS)
def test_fixed_bugs_stay_fixed(model, builds, extracted, sanitizer_env, tmp_path):
    """`conformance --known-bugs`: the checks of the bugs in FIXED_BUGS."""
    exe = _built(builds, model)
    proc = _run([exe, extracted[model], tmp_path, "--known-bugs"], timeout=120, env=sanitizer_env)
    assert proc.returncode == 0, f"known-bug checks of {model}:\n{_show(proc)}"


@pytest.mark.parametrize("model", MODELS)
def test_no_warnings_from_fmu_sources(model, builds):
    """The strict compile (-std=c99 -Wall -Wextra -pedantic, plus the sanitizers' analysis)
    gives no warning in the FMU's own sources, nor in the driver."""
    _built(builds, model)
    _, proc, src = builds[model]
    warned = {Path(m.group("file")).resolve() for m in WARNING.finditer(proc.stderr)}
    in_fmu = sorted(str(f) for f in warned if f.is_relative_to(src.resolve()))
    assert not in_fmu, f"warnings in the FMU's sources {in_fmu}:\n{proc.stderr}"
    assert not warned, f"warnings in the conformance driver:\n{proc.stderr}"


@pytest.mark.parametrize("model", MODELS)
def test_shared_library_links_no_python(model, extracted):
    """`nm -D --undefined-only`: no Py symbol, only the C library (libc, libm); the library
    exports the fmi2 functions only."""
    nm = shutil.which("nm")
    if nm is None:
        pytest.skip("nm (binutils) is not installed")
    so = extracted[model] / "binaries" / "linux64" / f"{model}.so"
    proc = _run([nm, "-D", "--undefined-only", so], timeout=60)
    assert proc.returncode == 0, _show(proc)
    symbols = [line.split() for line in proc.stdout.splitlines() if line.strip()]
    names = [s[-1] for s in symbols]
    python = [n for n in names if n.split("@")[0].lstrip("_").startswith("Py")]
    assert not python, f"{so.name} imports Python symbols: {python}"
    # Versioned symbols must come from glibc (libc/libm); unversioned ones may only be the
    # toolchain's weak hooks (_ITM_*, __gmon_start__, ...).
    foreign = [" ".join(s) for s in symbols
               if ("@" in s[-1] and not s[-1].split("@")[-1].startswith("GLIBC_"))
               or ("@" not in s[-1] and s[0] != "w")]
    assert not foreign, f"{so.name} imports symbols not from libc/libm: {foreign}"
    readelf = shutil.which("readelf")
    if readelf is not None:
        dyn = _run([readelf, "-d", so], timeout=60).stdout
        needed = set(re.findall(r"\(NEEDED\)\s+Shared library: \[([^\]]+)\]", dyn))
        assert needed <= {"libc.so.6", "libm.so.6"}, f"{so.name} needs {sorted(needed)}"
    exported = _run([nm, "-D", "--defined-only", so], timeout=60).stdout.split()
    functions = [w for w in exported if re.fullmatch(r"[A-Za-z_]\w*", w) and len(w) > 1]
    assert functions and all(f.startswith("fmi2") for f in functions), f"{so.name} exports {functions}"


def test_plain_c_host(host, extracted):
    """The plain C host runs the paper case (1 s at 1 ms, start values) with fmi2OK throughout."""
    exe, proc = host
    assert proc.returncode == 0, f"compiling host.c failed:\n{proc.stderr}"
    assert not WARNING.search(proc.stderr), f"host.c compiled with warnings:\n{proc.stderr}"
    run = _run([exe, extracted["HelicalGearPair"]], timeout=60)
    assert run.returncode == 0, f"host failed:\n{_show(run)}"
    values = dict(re.findall(r"^(theta1|omega1|F_mesh) = (\S+)$", run.stdout, re.M))
    assert set(values) == {"theta1", "omega1", "F_mesh"}, _show(run)
    theta1, omega1, f_mesh = (float(values[k]) for k in ("theta1", "omega1", "F_mesh"))
    assert all(math.isfinite(v) for v in (theta1, omega1, f_mesh)), _show(run)
    # Plausibility of the paper case (the build balances T2 against T1, so the pinion
    # keeps its start speed 31.56 rad/s; the speed ripple is ~0.1 %): 1 % on omega1 and on
    # theta1 / 1 s, and a compressive mesh force.
    assert omega1 == pytest.approx(31.56, rel=0.01) and theta1 == pytest.approx(31.56, rel=0.01), _show(run)
    assert f_mesh > 0.0, _show(run)
    report = json.loads(run.stdout.strip().splitlines()[-1])
    assert report["steps"] == 1000 and report["sim_s"] == 1.0, report
    assert report["rtf"] is None or report["rtf"] > 0.0, report
    print(f"plain C host: real-time factor {report['rtf']} ({report['wall_s']} s wall for 1 s)")


def _host_outputs(exe, fmu_dir, *args) -> dict:
    run = _run([exe, fmu_dir, *args], timeout=60)
    assert run.returncode == 0, f"host failed:\n{_show(run)}"
    values = dict(re.findall(r"^(theta1|omega1|F_mesh) = (\S+)$", run.stdout, re.M))
    assert set(values) == {"theta1", "omega1", "F_mesh"}, _show(run)
    return values


def test_results_do_not_depend_on_the_instruction_set(cc, host, extracted, work):
    """The shipped binary (-O3; its stepper and the products of its matrix exponentials in
    AVX-512F, AVX2 and baseline x86-64 variants, the widest the processor has) and a baseline-only build at -O1 (scalar code,
    GEARMODEL_BASELINE_ONLY) of the FMU's own sources give the same bits after 1 s of the
    paper case (host.c prints %.17g). Exact equality, because the claim is that the
    results do not depend on the processor: no FP contraction, and vector lanes round as
    the scalar operations do. The run amplifies any last-bit difference of a sub-step to
    ~1e-6 relative after 1 s (test_fmu_native.py), so a difference would show."""
    exe, proc = host
    assert proc.returncode == 0, f"compiling host.c failed:\n{proc.stderr}"
    shipped = extracted["HelicalGearPair"]
    baseline = work / "baseline_only" / "HelicalGearPair"
    if baseline.exists():
        shutil.rmtree(baseline)
    (baseline / "binaries" / "linux64").mkdir(parents=True)
    shutil.copytree(shipped / "resources", baseline / "resources")
    shutil.copy(shipped / "modelDescription.xml", baseline)
    src = shipped / "sources"
    build = _run([*cc, "-shared", "-fPIC", "-fvisibility=hidden", "-O1", *STRICT, "-DGEARMODEL_BASELINE_ONLY",
                  "-o", baseline / "binaries" / "linux64" / "HelicalGearPair.so",
                  *(src / f for f in source_files(shipped)), "-lm"], timeout=300)
    assert build.returncode == 0 and not WARNING.search(build.stderr), _show(build)
    assert _host_outputs(exe, baseline) == _host_outputs(exe, shipped)


def _wine() -> str | None:
    """Wine's 64-bit loader (Debian installs it outside PATH), or None."""
    found = shutil.which("wine64") or shutil.which("wine")
    return found or next((p for p in ("/usr/lib/wine/wine64",) if Path(p).is_file()), None)


def test_win64_binary_under_wine_gives_the_linux_binarys_bits(cc, host, extracted, work):
    """The FMU's win64 DLL (built where MinGW-w64 is installed, from the same sources, baseline
    x86-64: no clones outside Linux) run by host.c compiled for Windows (LoadLibrary) under
    Wine gives the same bits after 1 s of the paper case as the Linux binary under the Linux
    host: the same compiler family without FP contraction, MinGW's C99 stdio (the 12-digit
    snap of the sub-step, correctly rounded) and Wine's C runtime. On Windows itself the C
    runtime's cos, sin and atan2 (used once, to prepare the parameters) may differ in the last
    bit, which the neutrally stable rotation amplifies to ~1e-6 of the outputs' range in 1 s
    (the numpy-vs-C tolerance of test_fmu_native.py): exact equality is what Wine shows."""
    mingw, wine = shutil.which("x86_64-w64-mingw32-gcc"), _wine()
    if mingw is None or wine is None:
        pytest.skip("needs MinGW-w64 and Wine (apt-get install gcc-mingw-w64-x86-64 wine64)")
    shipped = extracted["HelicalGearPair"]
    assert (shipped / "binaries" / "win64" / "HelicalGearPair.dll").is_file(), "MinGW present but no win64 binary"
    exe = work / "host.exe"
    build = _run([mingw, "-std=c99", "-O2", "-Wall", "-Wextra", "-pedantic", HOST_C, "-o", exe], timeout=120)
    assert build.returncode == 0 and not WARNING.search(build.stderr), _show(build)
    env = {**os.environ, "WINEDEBUG": "-all", "WINEPREFIX": str(work / "wine_prefix")}
    windows_dir = "Z:" + str(shipped).replace("/", "\\")   # Wine maps / to drive Z:
    run = _run([wine, exe, windows_dir], timeout=300, env=env)
    assert run.returncode == 0, f"host.exe under Wine failed:\n{_show(run)}"
    values = dict(re.findall(r"^(theta1|omega1|F_mesh) = (\S+)\r?$", run.stdout, re.M))
    exe_linux, proc = host
    assert proc.returncode == 0, proc.stderr
    assert values == _host_outputs(exe_linux, shipped)


#: The thread stack of test_plain_c_host_on_a_small_thread_stack [KiB]. The host's own frame
#: takes ~21 KiB (three PATH_MAX buffers), the FMU's deepest call chain ~12 KiB (-fstack-usage of
#: the -O3 build); glibc carves the thread's TLS and guard page from the same size. 64 KiB is
#: half of musl's default thread stack; before make_propagator kept its 77 kB of arrays on the
#: heap, fmi2ExitInitializationMode overflowed it (SIGSEGV).
SMALL_STACK_KIB = 64


def test_plain_c_host_on_a_small_thread_stack(host, extracted):
    """The paper case run on a thread with a SMALL_STACK_KIB stack: no stack overflow, and the
    same bits as on the main thread (the stack does not change the arithmetic)."""
    exe, proc = host
    assert proc.returncode == 0, f"compiling host.c failed:\n{proc.stderr}"
    fmu_dir = extracted["HelicalGearPair"]
    assert (_host_outputs(exe, fmu_dir, "--stack-kib", str(SMALL_STACK_KIB)) == _host_outputs(exe, fmu_dir))


def _table_reader(cc, data: bytes, tmp_path: Path, env: dict):
    """gear_table.c (fmu_src/native, what the FMU's source is made of) on the table file
    ``data``: the driver tests/native/table_reader.c built for that file's SHA-256 (the FMU's
    reader accepts only the table it was built with) under the sanitizers, and run."""
    import hashlib

    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / "mesh_table.bin").write_bytes(data)
    exe = tmp_path / "table_reader"
    build = _run([*cc, *STRICT, *SANITIZE, f'-DTABLE_SHA256="{hashlib.sha256(data[:-32]).hexdigest()}"',
                  "-I", NATIVE_DIR, TABLE_READER_C, NATIVE_DIR / "gear_table.c", NATIVE_DIR / "sha256.c", "-lm",
                  "-o", exe], timeout=120)
    assert build.returncode == 0 and not WARNING.search(build.stderr), _show(build)
    run = _run([exe, tmp_path], timeout=60, env=env)
    assert "runtime error" not in run.stderr and "Sanitizer" not in run.stderr, _show(run)
    return run


@pytest.mark.parametrize("scalar, value", [(None, None), ("z1", math.inf), ("base_radius1", math.inf),
                                           ("path_length", math.nan), ("path_length", 0.0),
                                           ("torque_nominal", -math.inf)])
def test_table_reader_refuses_forged_gear_scalars(scalar, value, cc, extracted, sanitizer_env, tmp_path):
    """gear_table.c on a resealed copy of the shipped mesh_table.bin with one header scalar
    forged (under the sanitizers): refused, naming the gear scalars; the unchanged table (None)
    is accepted. Before the fix an infinite z1 or radius, or a NaN path length, passed the
    range checks."""
    data = (extracted["HelicalGearPair"] / "resources" / "mesh_table.bin").read_bytes()
    if scalar is not None:
        data = _resealed(data, native_table.SCALARS_OFFSET + 8 * native_table.SCALARS.index(scalar), "<d", value)
    run = _table_reader(cc, data, tmp_path, sanitizer_env)
    if scalar is None:
        assert run.returncode == 0 and run.stdout.startswith("accepted"), _show(run)
    else:
        assert run.returncode == 3 and "gear scalars" in run.stdout, _show(run)


def test_table_reader_takes_every_layout_as_the_python_readers_do(cc, sanitizer_env, tmp_path):
    """The C reader on tables of all four layouts (flags 0..3: the coast rows stored or the
    mirror, the no-load errors stored or zero) holds in memory exactly the rows the table has
    (the SHA-256 of its ten rows and grids equals that of the table's own arrays: bit for bit),
    and refuses forged headers (an unknown flag, an oversized JSON header, a flag claiming rows
    the file lacks) naming why, under the sanitizers."""
    import dataclasses
    import hashlib
    import struct

    import numpy as np

    from gearmodel.load_sharing import MeshOptions
    from gearmodel.mesh_table import mesh_stiffness_table

    base = mesh_stiffness_table(options=MeshOptions(n_phase=32, n_slices=16, mu_grid=(0.0, 0.1)))
    ripple = 1e-6 * np.cos(2 * np.pi * base.phase) * np.ones((base.mu.size, 1))
    coast = {"k_mesh_coast": 1.02 * base.k_mesh_coast, "ste_coast": np.array(base.ste_coast),
             "fric_n_coast": 0.9 * base.fric_n_coast, "fric_l1_coast": np.array(base.fric_l1_coast),
             "fric_l2_coast": np.array(base.fric_l2_coast)}
    tables = {0: base, native_table.HAS_NO_LOAD_TE: dataclasses.replace(base, no_load_te=ripple),
              native_table.HAS_COAST_ROWS: dataclasses.replace(base, **coast),
              3: dataclasses.replace(base, no_load_te=ripple, no_load_te_coast=-ripple, **coast)}
    order = ("phase", "mu", "k_mesh", "fric_n", "fric_l1", "fric_l2", "k_mesh_coast", "fric_n_coast",
             "fric_l1_coast", "fric_l2_coast", "no_load_te", "no_load_te_coast")
    for flags, table in tables.items():
        data = native_table.native_table_bytes(table)
        assert struct.unpack_from("<I", data, 16)[0] == flags
        run = _table_reader(cc, data, tmp_path / f"flags{flags}", sanitizer_env)
        expected = hashlib.sha256(b"".join(np.ascontiguousarray(getattr(table, n), dtype="<f8").tobytes()
                                           for n in order)).hexdigest()
        assert run.returncode == 0 and run.stdout.split() == ["accepted", expected], (flags, _show(run))
    data = native_table.native_table_bytes(base)
    for name, forged, message in (
            ("unknown flag", _resealed(data, 16, "<I", 4), "has flags 4"),
            ("oversized header", _resealed(data, 20, "<I", (1 << 20) + 1), "a header of 1048577 bytes"),
            ("claims no-load rows", _resealed(data, 16, "<I", native_table.HAS_NO_LOAD_TE), "expected"),
            ("claims coast rows", _resealed(data, 16, "<I", native_table.HAS_COAST_ROWS), "expected")):
        run = _table_reader(cc, forged, tmp_path / name.replace(" ", "_"), sanitizer_env)
        assert run.returncode == 3 and message in run.stdout, (name, _show(run))


def test_sha256_both_paths_equal_hashlib(cc, work, sanitizer_env):
    """The FMUs' SHA-256 (resource and FMU-state checks), with the x86 SHA extensions where the
    CPU has them and the portable code, against Python's hashlib on the same bytes: lengths
    around the 55/56/64-byte padding boundaries, several blocks and the size of the paper's mesh
    table. Exact (a digest). Built strict and under the sanitizers."""
    import hashlib

    src = NATIVE_DIR
    exe = work / "sha256_check"
    proc = _run([*cc, *STRICT, "-Werror", *SANITIZE, "-I", str(src), str(NATIVE_TESTS / "sha256_check.c"),
                 str(src / "sha256.c"), "-o", str(exe)], timeout=120)
    assert proc.returncode == 0, _show(proc)
    lengths = [0, 1, 3, 55, 56, 57, 63, 64, 65, 119, 120, 127, 128, 129, 1000, 4096, 100001, 1654976]
    run = _run([str(exe), *map(str, lengths)], timeout=120, env=sanitizer_env)
    assert run.returncode == 0, _show(run)
    data, x = bytearray(max(lengths)), 12345
    for i in range(len(data)):
        x = (x * 1103515245 + 12345) & 0xFFFFFFFF
        data[i] = (x >> 16) & 0xFF
    rows = [line.split() for line in run.stdout.splitlines()]
    assert [int(r[0]) for r in rows] == lengths
    for n, fast, portable in rows:
        expected = hashlib.sha256(bytes(data[:int(n)])).hexdigest()
        assert fast == expected and portable == expected, n
