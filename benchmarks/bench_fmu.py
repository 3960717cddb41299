"""Speed of the HelicalGearPair FMU in fmpy against the library stepper alone.

    python benchmarks/bench_fmu.py [--stop-time 1.0] [--step 1e-3] [--runs 5]

Builds the paper-case FMU (mesh table cached), then times, each as the median of
``--runs`` runs (wall clock, time.perf_counter):

* ``library``     gearmodel.dynamics.advance on the same communication grid (prepared model);
* ``fmpy loop``   the FMU through fmpy's FMU2Slave, one doStep + getReal per step;
* ``simulate_fmu`` fmpy.simulate_fmu (extraction, instantiation, recording included).

The real-time factor is simulated time / wall time (> 1: faster than real time; the
target is >= 10). The overhead is the FMU's extra wall time relative to the library.
It also reports the largest deviation of fmpy's outputs from the library's and from
libcosim's (relative to each output's largest magnitude).
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402

from gearmodel import dynamics  # noqa: E402
from gearmodel.fmu_build import FmuConfig, build_fmu, fmu_table_for  # noqa: E402

from gearmodel.fmu_contract import (GEAR_PAIR_DYNAMIC_PARAMETERS as DYNAMIC_PARAMETERS,  # noqa: E402
                                    GEAR_PAIR_STATE_OUTPUTS as STATE_INDEX)

#: The outputs compared with the library: the state outputs and the mesh force, DTE and stiffness.
OUTPUTS = ("y1", "z1", "theta1", "y2", "z2", "theta2", "omega1", "omega2", "F_mesh", "dte", "k_mesh")


def median_time(fn, runs: int) -> tuple[float, object]:
    times, result = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def library_run(info, table, times):
    p = info["parameters"]
    kwargs = {n: p[n] for n in DYNAMIC_PARAMETERS}
    kwargs["omega1"] = p["omega1_start"]
    model = dynamics.prepare(table, dynamics.DynamicParameters(**kwargs))
    T1, T2 = info["inputs"]["T1"], info["inputs"]["T2"]
    x = dynamics.static_equilibrium(model, None, T1, p["omega1_start"])
    rows = [_outputs(x, model)]
    for k in range(len(times) - 1):
        x = dynamics.advance(x, times[k], times[k + 1] - times[k], T1, T2, model, max_step=p["max_internal_step"])
        rows.append(_outputs(x, model))
    return np.array(rows)


def _outputs(x, model):
    # the same scalar output path as the FMU's (dynamics.mesh_output_values)
    mesh = dict(zip(("F_mesh", "dte", "k_mesh"), dynamics.mesh_output_values(x, model)))
    return [float(x[STATE_INDEX[n]]) if n in STATE_INDEX else float(mesh[n]) for n in OUTPUTS]


def fmpy_loop(path, md, unzip, times):
    vr = {v.name: v.valueReference for v in md.modelVariables}
    refs = [vr[n] for n in OUTPUTS]
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier="HelicalGearPair", instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=times[0])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    rows = [fmu.getReal(refs)]
    for k in range(len(times) - 1):
        fmu.doStep(currentCommunicationPoint=times[k], communicationStepSize=times[k + 1] - times[k])
        rows.append(fmu.getReal(refs))
    fmu.terminate()
    fmu.freeInstance()
    return np.array(rows)


def libcosim_run(path, vr, n_steps, h):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.WARNING)
    execution = CosimExecution.from_step_size(step_size=round(h * 1e9))
    index = execution.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name="gp"))
    last = CosimObserver.create_last_value()
    execution.add_observer(last)
    execution.step(n_steps)
    return np.array(last.last_real_values(index, [vr[n] for n in OUTPUTS]))


def deviation(a, b) -> float:
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    return float(np.max(np.abs(a - b).max(axis=0) / (np.abs(b).max(axis=0) + 1e-300)))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stop-time", type=float, default=1.0, help="simulated time [s] (default 1.0)")
    parser.add_argument("--step", type=float, default=1e-3, help="communication step [s] (default 1e-3)")
    parser.add_argument("--runs", type=int, default=5, help="runs per measurement, median reported (>= 5)")
    args = parser.parse_args(argv)
    if args.runs < 5:
        parser.error("--runs must be >= 5")
    with tempfile.TemporaryDirectory() as tmp:
        path = build_fmu(out_dir=Path(tmp) / "dist", cache_dir=Path(tmp) / "cache", backend="pythonfmu")
        md = read_model_description(str(path))
        unzip = extract(str(path), unzipdir=str(Path(tmp) / "unzip"))
        import json
        info = json.loads((Path(unzip) / "resources" / "gearpair_build.json").read_text())
        table = fmu_table_for(FmuConfig(), Path(tmp) / "cache")
        n = int(round(args.stop_time / args.step))
        times = np.array([k * args.step for k in range(n + 1)])   # fmpy's grid: start + k h

        t_lib, lib = median_time(lambda: library_run(info, table, times), args.runs)
        t_loop, loop = median_time(lambda: fmpy_loop(path, md, unzip, times), args.runs)
        t_sim, sim = median_time(lambda: simulate_fmu(str(path), stop_time=args.stop_time,
                                                      output_interval=args.step, output=list(OUTPUTS)),
                                 args.runs)
        sim_rows = np.column_stack([sim[k] for k in OUTPUTS])
        vr = {v.name: v.valueReference for v in md.modelVariables}
        try:
            cosim_final = libcosim_run(path, vr, n, args.step)
            dev_cosim = f"{deviation(sim_rows[-1], cosim_final):.2e}"
        except ImportError:
            dev_cosim = "libcosimpy not installed"

    sim_t = args.stop_time
    print(f"HelicalGearPair FMU, paper case, {sim_t:g} s simulated at a communication step of {args.step:g} s "
          f"({n} steps); median of {args.runs} runs")
    print(f"{'run':<14} {'wall [s]':>10} {'real-time factor':>17} {'overhead vs library':>20}")
    for name, t in (("library", t_lib), ("fmpy loop", t_loop), ("simulate_fmu", t_sim)):
        over = "-" if name == "library" else f"{(t - t_lib) / t_lib * 100:+.1f} %"
        print(f"{name:<14} {t:>10.4f} {sim_t / t:>16.2f}x {over:>20}")
    print(f"largest deviation (relative to each output's magnitude): fmpy loop vs library "
          f"{deviation(loop, lib):.2e}, simulate_fmu vs library {deviation(sim_rows, lib):.2e}, "
          f"libcosim vs simulate_fmu (final values) {dev_cosim}")
    print(f"target: real-time factor >= 10 in fmpy: {'met' if sim_t / t_sim >= 10 else 'NOT met'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
