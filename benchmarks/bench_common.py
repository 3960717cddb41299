"""What the FMU benchmarks share: the fmpy ``FMU2Slave`` loop a user writes around an FMU, the
plain C host tests/native/host.c, the interleaved medians, and FMUs built by a base revision
for side-by-side comparisons (benchmarks/bench_fmu_backends.py, bench_fmu_3d.py,
bench_native_stepper.py, bench_fmu_packaging.py)."""
from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

from fmpy.fmi2 import FMU2Slave


def fmpy_loop(md, unzip: str, n: int, h: float, value_references=None) -> float:
    """Wall time [s] of n steps of h [s] in an fmpy ``FMU2Slave`` loop over the extracted FMU
    ``unzip`` (model description ``md``): one doStep and one getReal per step, of
    ``value_references`` (default: every Real output). Instantiation and initialization are not
    timed (the native gear FMU reads and checks its table there)."""
    refs = value_references if value_references is not None else [
        v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    t0 = time.perf_counter()
    for k in range(n):
        fmu.doStep(currentCommunicationPoint=k * h, communicationStepSize=h)
        fmu.getReal(refs)
    wall = time.perf_counter() - t0
    fmu.terminate()
    fmu.freeInstance()
    fmu.freeLibrary()
    return wall


def interleaved_medians(cases: dict, rounds: int, measure=lambda fn: fn()) -> dict:
    """``{key: median}`` of ``measure(fn)`` [s] over ``rounds`` interleaved rounds of ``cases``
    (``{key: fn}``): every round runs every case once, so that a change of the shared
    machine's load hits all cases alike."""
    import statistics

    times = {key: [] for key in cases}
    for _ in range(rounds):
        for key, fn in cases.items():
            times[key].append(measure(fn))
    return {key: statistics.median(v) for key, v in times.items()}


REPO = Path(__file__).resolve().parent.parent


def compile_c_host(cc: str, exe: Path) -> Path:
    """tests/native/host.c compiled with the C compiler ``cc`` (no Python in it) to ``exe``."""
    subprocess.run([*cc.split(), "-std=c99", "-O2", "-pthread", str(REPO / "tests" / "native" / "host.c"),
                    "-o", str(exe), "-ldl", "-lm"], check=True)
    return exe


def c_host(exe: Path, unzip) -> tuple:
    """``(wall time [s] of the host's stepping loop as it reports it, its printed output)`` of one
    run of :func:`compile_c_host`'s program over the extracted FMU ``unzip``."""
    out = subprocess.run([str(exe), str(unzip)], capture_output=True, text=True, check=True).stdout
    return float(json.loads(out.strip().splitlines()[-1])["wall_s"]), out


def run_in_worktree(rev: str, tmp: Path, script: str, *args: str) -> str:
    """The standard output of the Python ``script`` run by this interpreter in a temporary git
    worktree of revision ``rev`` (under ``tmp``; removed afterwards), with ``sys.argv[1:]`` the
    worktree and ``args``: an earlier revision's code building what a benchmark compares."""
    tree = tmp / "base_tree"
    subprocess.run(["git", "-C", str(REPO), "worktree", "add", "--detach", "-f", str(tree), rev], check=True,
                   capture_output=True)
    try:
        return subprocess.run([sys.executable, "-c", script, str(tree), *args], check=True, cwd=tree,
                              stdout=subprocess.PIPE, text=True).stdout
    finally:
        subprocess.run(["git", "-C", str(REPO), "worktree", "remove", "--force", str(tree)], capture_output=True)
