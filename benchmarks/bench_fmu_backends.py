"""Speed of the two HelicalGearPair FMU backends side by side: native (C) and pythonfmu.

    python benchmarks/bench_fmu_backends.py [--stop-time 1.0] [--step 1e-3] [--rounds 5]

Builds both FMUs of the paper case, then measures in interleaved rounds (every round
runs every case once, so a change of the shared machine's load hits all cases alike)
and reports the median wall time and real-time factor (simulated / wall time) of:

* ``FMU2Slave loop``  fmpy's FMU2Slave: one doStep and one getReal of all Real outputs per step
                      (the loop is timed; instantiation and initialization are not);
* ``simulate_fmu``    fmpy.simulate_fmu (extraction, instantiation and recording included);
* ``libcosim``        libcosimpy's execution stepping the FMU (step in integer nanoseconds;
                      the stepping is timed, not the execution's set-up), libcosim's default
                      worker pool;
* ``libcosim, 0 workers``  the same without worker threads, as gearmodel runs libcosim
                      (``gearmodel.ssp.libcosim_execution``);
* ``C host``          tests/native/host.c: dlopen of the native binary from a plain C program
                      (native backend only; no Python in the process; its stepping loop as it
                      times it; only for the default 1 s at 1 ms).

Both FMUs use their default internal step (``gearmodel.dynamics.fmu_internal_step``: one
interval of the computed table grid at 31.56 rad/s for the FMUs' resampled table, 40 sub-steps
per millisecond). The last line is one JSON object with the headline figures.
"""
from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402

from bench_common import c_host, compile_c_host, fmpy_loop, interleaved_medians  # noqa: E402
from gearmodel.fmu_build import build_fmu  # noqa: E402
from gearmodel.fmu_native import find_compiler  # noqa: E402


def libcosim_run(path, n, h):
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    ex = CosimExecution.from_step_size(step_size=int(round(h * 1e9)))
    ex.add_local_slave(CosimLocalSlave(fmu_path=str(path), instance_name="gears"))
    t0 = time.perf_counter()   # stepping only: the execution's set-up (FMU unpacking) is not timed
    if not ex.step(n):
        raise RuntimeError("libcosim run failed")
    return time.perf_counter() - t0


def libcosim_no_workers_run(path, n, h):
    """libcosim as this project runs it (gearmodel.ssp.libcosim_execution: its fixed step without
    worker threads), stepping timed."""
    from gearmodel.ssp import libcosim_execution

    h_ns = int(round(h * 1e9))
    ex, _, _ = libcosim_execution([("gears", str(path), {})], [], h_ns, n * h)
    t0 = time.perf_counter()
    if not ex.step(n):
        raise RuntimeError("libcosim run failed")
    return time.perf_counter() - t0


def timed(fn):
    """Wall time of fn(), or the time fn reports itself (the part that steps)."""
    t0 = time.perf_counter()
    reported = fn()
    return reported if isinstance(reported, float) else time.perf_counter() - t0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--stop-time", type=float, default=1.0, help="simulated time [s] (default 1.0)")
    parser.add_argument("--step", type=float, default=1e-3, help="communication step [s] (default 1e-3)")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds, medians reported (>= 5)")
    args = parser.parse_args(argv)
    if args.rounds < 5:
        parser.error("--rounds must be >= 5")
    n = int(round(args.stop_time / args.step))
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fmus = {b: build_fmu(out_dir=tmp / b, cache_dir=tmp / "cache", backend=b) for b in ("native", "pythonfmu")}
        cases = {}
        for b, path in fmus.items():
            md = read_model_description(str(path))
            unzip = extract(str(path), unzipdir=str(tmp / f"unzip_{b}"))
            cases[(b, "FMU2Slave loop")] = lambda m=md, u=unzip: fmpy_loop(m, u, n, args.step)
            cases[(b, "simulate_fmu")] = lambda p=path: simulate_fmu(str(p), stop_time=args.stop_time,
                                                                     output_interval=args.step)
            try:
                import libcosimpy  # noqa: F401
                cases[(b, "libcosim")] = lambda p=path: libcosim_run(p, n, args.step)
                cases[(b, "libcosim, 0 workers")] = lambda p=path: libcosim_no_workers_run(p, n, args.step)
            except ImportError:
                pass
        cc = find_compiler()
        if cc and args.stop_time == 1.0 and args.step == 1e-3:   # host.c's run
            exe = compile_c_host(cc, tmp / "host")
            unzip = tmp / "unzip_native"
            cases[("native", "C host")] = lambda: c_host(exe, unzip)[0]
        med = interleaved_medians(cases, args.rounds, timed)
        shutil.rmtree(tmp / "cache", ignore_errors=True)
    print(f"HelicalGearPair FMU, paper case: {args.stop_time:g} s at a communication step of {args.step:g} s, "
          f"median of {args.rounds} interleaved rounds")
    print(f"{'backend':<10} {'host':<20} {'wall [s]':>10} {'real-time factor':>17}")
    for (b, host), t in med.items():
        print(f"{b:<10} {host:<20} {t:>10.4f} {args.stop_time / t:>16.1f}x")
    rtf = {f"rtf_{b}_{host.replace(', 0 workers', '_no_workers').replace(' ', '_').replace('FMU2Slave_loop', 'fmpy_loop')}":
           round(args.stop_time / t, 2)
           for (b, host), t in med.items()}
    if ("native", "C host") in med and ("native", "FMU2Slave loop") in med:
        # what fmpy's Python and ctypes add to each step (the same FMU, the same calls, in C)
        own = (med[("native", "FMU2Slave loop")] - med[("native", "C host")]) / n
        ceiling = f"cannot run faster than {args.step / own:.0f}x" if own > 0 else "has no measurable ceiling"
        print(f"fmpy's own cost per step (FMU2Slave loop minus C host): {1e6 * own:.1f} us; an FMU2Slave loop "
              f"with these calls {ceiling} real time on this machine")
        rtf["fmpy_own_us_per_step"] = round(1e6 * own, 2)
    print(json.dumps(rtf, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
