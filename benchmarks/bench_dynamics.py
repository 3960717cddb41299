"""Real-time factor of the numpy stepper (gearmodel.dynamics.advance) on the paper case.

The stepper is the fused third-order exponential Runge-Kutta method (Hochbruck &
Ostermann, c = 0, 1/3, 2/3) at two table intervals. That it equals the textbook form
of the scheme to round-off is a test (tests/test_dynamics.py,
test_fused_stepper_equals_textbook_exprk3, which holds the one textbook implementation);
its comparison with the retired ETD2RK stepper is in docs/theory-dynamics.md (section 8).

Paper case: the project's mesh table of the paper gear set, DynamicParameters()
defaults (mu = 0.05), T1 = 1000 N m, speed-regulated load at 31.56 rad/s, started
from the static equilibrium. Communication intervals dt = T_mesh/32 (the CLI's),
T_mesh/8 and 1e-3 s (the FMU benchmark's), internal step automatic (h_max = two table
intervals at the nominal speed, 50.2 us).

Prints, per configuration, the median / min / max over >= 5 runs of the real-time
factor (simulated seconds per wall-clock second), the DTE error against the DOP853
reference (``--no-accuracy`` skips it; % of the DTE fluctuation RMS over 20
steady-state mesh cycles, as tests/test_dynamics.py), a breakdown of what one call and
one internal step cost (medians of 5), and as its last line a JSON object of the medians.

    python benchmarks/bench_dynamics.py [--repeats 5] [--duration 0.5] [--no-accuracy]
"""
import argparse
import json
import math
import statistics
import time
import timeit

import numpy as np

from gearmodel import dynamics as dy
from gearmodel.mesh_table import mesh_stiffness_table


def run_once(pm, duration, dt, omega, T2, max_step=None):
    x = dy.static_equilibrium(pm)
    n = int(round(duration / dt))
    t0 = time.perf_counter()
    for _ in range(n):
        x = dy.advance(x, 0.0, dt, 1000.0, T2, pm, max_step=max_step, omega_ref=omega)
    return n * dt / (time.perf_counter() - t0)


def dte_error(pm, T2, omega):
    """RMS DTE difference to the DOP853 reference over 20 mesh cycles after 10 cycles
    of settling, in % of the DTE fluctuation RMS (tests/test_dynamics.py's contract)."""
    dt = pm.pitch / omega / 32
    x = dy.static_equilibrium(pm)
    for _ in range(320):
        x = dy.advance(x, 0.0, dt, 1000.0, T2, pm, omega_ref=omega)
    xs = [x]
    for _ in range(640):
        xs.append(dy.advance(xs[-1], 0.0, dt, 1000.0, T2, pm, omega_ref=omega))
    xs = np.array(xs)
    ref = dy.reference_solution(x, np.arange(xs.shape[0]) * dt, 1000.0, T2, pm, omega_ref=omega, rtol=1e-10)
    d, dr = dy.mesh_outputs(xs, pm)["dte"], dy.mesh_outputs(ref, pm)["dte"]
    return 100.0 * float(np.sqrt(np.mean((d - dr) ** 2)) / np.sqrt(np.mean((dr - dr.mean()) ** 2)))


def med_us(fn, number=20000, reps=5):
    return statistics.median(timeit.timeit(fn, number=number) / number * 1e6 for _ in range(reps))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5, help="runs per configuration (>= 5), default 5")
    ap.add_argument("--duration", type=float, default=0.5, help="simulated time per run [s], default 0.5")
    ap.add_argument("--no-accuracy", action="store_true", help="skip the DTE error against the reference")
    a = ap.parse_args(argv)
    reps = max(5, a.repeats)
    table = mesh_stiffness_table()
    p = dy.DynamicParameters()
    pm = dy.prepare(table, p)
    T2 = dy.mean_load_torque(pm, p.T1)
    t_mesh = pm.pitch / p.omega1
    result = {"h_max_us": round(pm.h_max * 1e6, 3)}
    print(f"paper case: mu={p.mu}, T1={p.T1} N m, omega1={p.omega1:.4g} rad/s, mesh {1 / t_mesh:.2f} Hz, "
          f"table {table.n_phase} phases (interval {t_mesh / table.n_phase * 1e6:.2f} us), "
          f"f_max {pm.f_max:.0f} Hz (1/omega_max {1e6 / (2 * math.pi * pm.f_max):.1f} us), "
          f"h_max {pm.h_max * 1e6:.2f} us; median of {reps} runs of {a.duration:g} s simulated")
    if not a.no_accuracy:
        err = dte_error(pm, T2, p.omega1)
        result["dte_error_percent"] = round(err, 5)
        print(f"\nDTE error vs DOP853 reference (20 steady-state mesh cycles): {err:.4f} % of the DTE "
              f"fluctuation RMS (h = {pm.h_max * 1e6:.2f} us)")
    configs = [("dt = T_mesh/32 (CLI)", "mesh_32", t_mesh / 32), ("dt = T_mesh/8", "mesh_8", t_mesh / 8),
               ("dt = 1e-3 s (FMU bench)", "1ms", 1e-3)]
    print(f"\n{'configuration':26s} {'h [us]':>7s} {'RTF median':>11s} {'min':>7s} {'max':>7s} {'us/call':>8s}")
    for name, key, dt in configs:
        h = dt / dy.internal_step(pm, dt)[0]
        run_once(pm, 0.02, dt, p.omega1, T2)  # warm the propagator cache
        rtf = [run_once(pm, a.duration, dt, p.omega1, T2) for _ in range(reps)]
        med = statistics.median(rtf)
        result[f"rtf_{key}"] = round(med, 2)
        print(f"{name:26s} {h * 1e6:7.2f} {med:11.2f} {min(rtf):7.2f} {max(rtf):7.2f} {dt / med * 1e6:8.2f}")
    # what limits the fused stepper: per-call overhead + n x per-step cost
    x = dy.static_equilibrium(pm)
    dt = t_mesh / 32
    n, h = dy.internal_step(pm, dt)
    prop = pm.propagator(h, True)
    call = med_us(lambda: dy.advance(x, 0.0, dt, 1000.0, T2, pm, omega_ref=p.omega1), number=2000)
    call32 = med_us(lambda: dy.advance(x, 0.0, 32 * dt, 1000.0, T2, pm, omega_ref=p.omega1), number=100)
    per_step = (call32 - call) / (32 * n - n)
    f = pm.mesh_inputs()
    buf = np.zeros(dy._N_OUT)
    out = np.zeros(dy._N_OUT)
    mv = memoryview(buf)
    src = buf[:dy._N_BUF]

    def io():
        mv[13] = 1.0; mv[14] = 1.0; mv[15] = 1.0; mv[16] = 1.0
        mv[17] = 1.0; mv[18] = 1.0; mv[19] = 1.0; mv[20] = 1.0
        return mv[24], mv[25], mv[26], mv[28], mv[29], mv[30], mv[32], mv[33], mv[34]
    items = [(f"one advance call, dt = T_mesh/32 ({n} sub-steps)", "call_us", call),
             ("  per-call overhead (checks, buffers, init matvec)", "overhead_us", call - n * per_step),
             (f"  one internal step of {h * 1e6:.1f} us (from {n} vs {32 * n} sub-steps)", "step_us", per_step),
             (f"    fused {dy._N_OUT}x{dy._N_BUF} matvec np.dot(out=)", "matvec_us",
              med_us(lambda: np.dot(prop.step, src, out=out))),
             ("    mesh evaluation (as a call; inlined 3x in advance)", "mesh_eval_us",
              med_us(lambda: f(1.7e-5, 1e-4, 3.0, 31.56))),
             ("    buffer I/O via memoryview (8 writes, 9 reads)", "buffer_io_us", med_us(io))]
    print(f"\n{'cost of the fused ExpRK3 stepper (median of 5)':60s} {'us':>8s}")
    for name, key, v in items:
        result[key] = round(v, 3)
        print(f"{name:60s} {v:8.3f}")
    print("\nPer ExpRK3 step: 1 matvec + 3 inlined mesh evaluations (phase index, 4 interpolations,\n"
          "force, contact check) + 36 multiply-adds for the stage outputs (3 + 3 outputs x 4 + 8\n"
          "inputs) + 17 memoryview accesses, all CPython interpreter overhead; 20 000 steps per\n"
          "simulated second at two table intervals (256 phases x 155.7 Hz / 2).")
    print(json.dumps(result, sort_keys=True))


if __name__ == "__main__":
    main()
