"""What the FMU benchmarks share: the fmpy ``FMU2Slave`` loop a user writes around an FMU
(benchmarks/bench_fmu_backends.py, bench_fmu_3d.py, bench_native_stepper.py)."""
from __future__ import annotations

import time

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
