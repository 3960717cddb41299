"""Study: does a finer mesh table (more phases from the load-sharing model) reduce the sub-steps
per ms the fixed-step stepper ``dynamics.advance`` needs in the FMU setting?

Background: ``study_internal_step.py`` found that with the 256-phase table the stepper needs
n = 60 sub-steps per 1 ms grid step (h = 2/3 table interval) to keep the DTE error <= 0.1 % at
all speeds within +-10 % of nominal; for n >= 26 the error comes from the slope jumps of the
piecewise-linear k(phase) at the table nodes, folded by the sub-step rate onto the mesh mode.

Here the table itself is computed at a finer phase resolution by the library,
``mesh_stiffness_table(GearPair(), MeshOptions(n_phase=N))`` for N in {256, 512, 1024}, and
interpolated linearly exactly as today (no resampling).

Setting (as in study_internal_step.py): the paper's gear set, ``DynamicParameters.from_gear``
(mu = 0.05), static equilibrium at T1 = 1000 N m and pinion speed w, PRESCRIBED load torque
T2 = ``mean_load_torque`` (no speed regulation), communication grid 1 ms, ``advance(x, t, 1e-3,
T1, T2, pm, max_step=1 ms / n)`` once per grid point.

Step cap: ``prepare()`` sets pm.h_max = min(two table intervals, 1 / (2 pi f_max)), which
shrinks with N (12.5 us at N = 1024, i.e. it would force n >= 80). The cap is lifted
(``dataclasses.replace(pm, h_max=1.0)``) for all stepper runs; the script checks that every
tested h stays below the other part of the cap, 1 / (2 pi pm.f_max) (~61.8 us).

Reference: ``dynamics.reference_solution`` (DOP853, rtol 1e-10, max_step = one table interval
of the table used, at the run's speed) on the same grid; 1 s at the nominal speed
(31.56 rad/s), 0.3 s at the other speeds s x nominal, s = 0.90, 0.92, ..., 1.10 and
1 -+ 0.34 %. Each reference belongs to its own table (the error measured is the stepper's,
not the table's).

Metric: max over the grid of |DTE - DTE_ref| / RMS(DTE_ref - mean) in %.
Robust n: worst error over all speeds (nominal + 12 others) <= 0.1 % for n AND for every
larger tested n. A floor run n = 320 at the nominal speed shows the reference's accuracy.

Also: table build time (median of 3) for N = 256 ... 2048, and the table's convergence in N
(mean stiffness k0 and STE peak-to-peak of the mu = 0.05 row, node values, kinks).

Runtime: a few minutes on 2 cores (workers: one reference + all stepper runs per task).
Last line of output: one JSON object with the results.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from gearmodel import dynamics as dy  # noqa: E402
from study_common import DT, T1, err_pct, run_grid  # noqa: E402,F401
from gearmodel.geometry import GearPair  # noqa: E402
from gearmodel.load_sharing import MeshOptions  # noqa: E402
from gearmodel.mesh_table import mesh_stiffness_table  # noqa: E402

OMEGA1 = 31.56
HORIZON = 1.0           # s, nominal speed
HORIZON_SPEED = 0.3     # s, other speeds
THRESHOLD = 0.1         # %
N_PHASES = (256, 512, 1024)
BUILD_PHASES = (256, 512, 1024, 2048)
N_SUB = (20, 24, 26, 28, 30, 32, 36, 40, 48, 60)
FLOOR = 320
SPEEDS = tuple(round(0.90 + 0.02 * i, 2) for i in range(11) if i != 5) + (0.9966, 1.0034)
MU_ROW = 0.05
BANDS = ((64, 128), (128, 256), (256, 512), (512, 1024))  # harmonics q of the mesh frequency
SLICE_DIAG = ((256, 256), (1024, 256))  # (n_phase, n_slices): table diagnostics only, no dynamics

_TABLES = {}


def table(n_phase):
    if n_phase not in _TABLES:
        _TABLES[n_phase] = mesh_stiffness_table(GearPair(), MeshOptions(n_phase=n_phase))
    return _TABLES[n_phase]


def model(n_phase, speed):
    w = OMEGA1 * speed
    p = dy.DynamicParameters.from_gear(GearPair(), omega1=w)
    pm = dy.prepare(table(n_phase), p)
    pm_free = dataclasses.replace(pm, h_max=1.0, _cache={})
    x0 = dy.static_equilibrium(pm, None, T1=T1, omega1=w)
    return pm, pm_free, x0, dy.mean_load_torque(pm, T1)


def task(args):
    """Worker: reference + all stepper runs for one (n_phase, speed)."""
    n_phase, speed, horizon = args
    pm, pm_free, x0, T2 = model(n_phase, speed)
    cap = 1.0 / (2.0 * math.pi * pm.f_max)
    grid = np.arange(int(round(horizon / DT)) + 1) * DT
    t0 = time.perf_counter()
    dr = dy.mesh_outputs(dy.reference_solution(x0, grid, T1, T2, pm), pm)["dte"]
    t_ref = time.perf_counter() - t0
    ns = N_SUB + ((FLOOR,) if speed == 1.0 else ())
    res = {}
    for n in ns:
        assert DT / n <= cap, (n, DT / n, cap)
        res[n] = err_pct(run_grid(pm_free, x0, T2, n, horizon), dr)
    rms = math.sqrt(np.mean((dr - dr.mean()) ** 2))
    return n_phase, speed, res, t_ref, {"h_max_lib_us": pm.h_max * 1e6, "f_max": pm.f_max,
                                        "cap_us": cap * 1e6, "dte_rms_nm": rms * 1e9,
                                        "ref_max_step_us": pm.pitch / pm.params.omega1 / pm.n_phase * 1e6}


def harmonic_bands(k, oversample_to=1 << 15):
    """RMS (% of mean) of the harmonics q of the linearly interpolated row, per band in BANDS.
    At 31.56 rad/s f_mesh = 155.7 Hz: sub-step rate n kHz folds q ~ (1000 n +- 2579 Hz) / f_mesh
    onto the mesh mode (n = 30: q ~ 176-209; n = 60: q ~ 369-402, and 2x for l = 2)."""
    N = k.size
    kf = np.interp(np.arange(oversample_to) / oversample_to, np.arange(N) / N, k, period=1.0)
    c = np.abs(np.fft.rfft(kf)) / oversample_to * 2.0 / k.mean()
    return {f"{lo}-{hi}": float(np.sqrt(np.sum(c[lo:hi] ** 2)) * 100) for lo, hi in BANDS}


def table_stats():
    build = {}
    for N in BUILD_PHASES:
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            tab = mesh_stiffness_table(GearPair(), MeshOptions(n_phase=N))
            ts.append(time.perf_counter() - t0)
        build[N] = statistics.median(ts)
        _TABLES[N] = tab
    rows = {}
    for N in BUILD_PHASES:
        tab = _TABLES[N]
        w = tab.mu_weights(MU_ROW)
        k = np.asarray(tab.row("k_mesh", w), dtype=float)
        ste = np.asarray(tab.row("ste", w), dtype=float)
        k0 = float(k.mean())
        d = 1.0 / N
        slope = np.diff(np.r_[k, k[0]]) / d             # dk/dphase on each interval
        jump = np.abs(slope - np.roll(slope, 1))         # slope jump at each node
        rows[N] = {"k": k, "ste": ste, "k0": k0, "ste_pp": float(np.ptp(ste)), "k_pp": float(np.ptp(k)),
                   "jump_max": float(jump.max() / k0), "jump_rms": float(math.sqrt(np.mean(jump ** 2)) / k0),
                   "bands": harmonic_bands(k)}
    ref = rows[1024]
    conv = {}
    for N in BUILD_PHASES:
        r = rows[N]
        step = 1024 // N if N <= 1024 else None
        out = {"k0": r["k0"], "ste_pp_um": r["ste_pp"] * 1e6, "k_pp": r["k_pp"],
               "k0_change_vs_1024_pct": (r["k0"] / ref["k0"] - 1) * 100,
               "ste_pp_change_vs_1024_pct": (r["ste_pp"] / ref["ste_pp"] - 1) * 100,
               "slope_jump_max_per_k0": r["jump_max"], "slope_jump_rms_per_k0": r["jump_rms"],
               "harmonic_band_rms_pct": r["bands"]}
        if step:  # shared nodes + linear-interpolation error against the 1024 table
            out["node_diff_vs_1024_pct_of_k0"] = float(np.abs(r["k"] - ref["k"][::step]).max() / ref["k0"] * 100)
            ki = np.interp(np.arange(1024) / 1024, np.arange(N) / N, r["k"], period=1.0)
            out["interp_err_vs_1024_pct_of_k0"] = float(np.abs(ki - ref["k"]).max() / ref["k0"] * 100)
        else:  # 2048: every 2nd node is a 1024 node
            out["node_diff_vs_1024_pct_of_k0"] = float(np.abs(r["k"][::2] - ref["k"]).max() / ref["k0"] * 100)
        conv[N] = out
    diag = {}
    for N, S in SLICE_DIAG:
        tab = mesh_stiffness_table(GearPair(), MeshOptions(n_phase=N, n_slices=S))
        k = np.asarray(tab.row("k_mesh", tab.mu_weights(MU_ROW)), dtype=float)
        diag[f"{N}x{S}"] = {"n_phase": N, "n_slices": S, "k0": float(k.mean()),
                            "k0_change_vs_64_slices_pct": (k.mean() / rows[N]["k0"] - 1) * 100,
                            "harmonic_band_rms_pct": harmonic_bands(k)}
    return build, conv, diag


def main():
    t_start = time.perf_counter()
    build, conv, diag = table_stats()

    tasks = [(N, 1.0, HORIZON) for N in N_PHASES] + [(N, s, HORIZON_SPEED) for N in N_PHASES for s in SPEEDS]
    tasks.sort(key=lambda a: -a[0] * a[2])  # longest first
    results, ref_time, info = {}, {}, {}
    with ProcessPoolExecutor(max_workers=2) as pool:
        for N, s, res, tr, inf in pool.map(task, tasks):
            results[(N, s)] = res
            ref_time[(N, s)] = tr
            if s == 1.0:
                info[N] = inf

    print(f"paper case, prescribed load T2 = mean_load_torque, T1 = {T1} N m, omega1 = {OMEGA1} rad/s, "
          f"grid {DT * 1e3:g} ms; nominal {HORIZON} s, other speeds {HORIZON_SPEED} s "
          f"(s = {', '.join(f'{s:g}' for s in SPEEDS)})")
    print("metric: max |DTE - DTE_ref| / RMS(DTE_ref - mean) [%], own DOP853 reference per table; "
          "stepper cap h_max lifted")

    print("\n1. tables (mu = 0.05 row): build time median of 3, convergence in n_phase")
    print(f"{'N':>5} {'build s':>8} {'k0 [N/m]':>12} {'dk0 vs1024':>11} {'STE pp um':>10} {'dpp vs1024':>11} "
          f"{'node diff':>10} {'interp err':>11} {'max kink':>9} {'rms kink':>9}")
    for N in BUILD_PHASES:
        c = conv[N]
        ie = c.get("interp_err_vs_1024_pct_of_k0")
        print(f"{N:>5} {build[N]:8.3f} {c['k0']:12.5e} {c['k0_change_vs_1024_pct']:10.4f}% {c['ste_pp_um']:10.5f} "
              f"{c['ste_pp_change_vs_1024_pct']:10.4f}% {c['node_diff_vs_1024_pct_of_k0']:9.2e}% "
              f"{(f'{ie:10.4f}%' if ie is not None else '         -')} {c['slope_jump_max_per_k0']:9.4f} "
              f"{c['slope_jump_rms_per_k0']:9.4f}")
    print("(node diff / interp err: max |k_N - k_1024| at shared nodes / of the linear interpolant on the 1024 "
          "nodes, % of k0; kink = |slope jump of k(phase)| at a node, in k0 per unit phase)")

    print("   harmonic content of the linearly interpolated k row, RMS of harmonics q (% of k0), by band of q:")
    print(f"   {'table':>16} " + " ".join(f"{f'q {lo}-{hi}':>11}" for lo, hi in BANDS))
    for N in BUILD_PHASES:
        b = conv[N]["harmonic_band_rms_pct"]
        print(f"   {f'{N} x 64 slices':>16} " + " ".join(f"{b[f'{lo}-{hi}']:11.4f}" for lo, hi in BANDS))
    for key, d in diag.items():
        b = d["harmonic_band_rms_pct"]
        lab = f"{d['n_phase']} x {d['n_slices']} slices"
        print(f"   {lab:>16} "
              + " ".join(f"{b[f'{lo}-{hi}']:11.4f}" for lo, hi in BANDS)
              + f"   (diagnostic, k0 {d['k0_change_vs_64_slices_pct']:+.4f} % vs 64 slices)")
    print("   (n = 30 folds q ~ 176-209 onto the mesh mode, n = 60 q ~ 369-402)")
    print("\n   per table:", "; ".join(
        f"N={N}: library h_max {info[N]['h_max_lib_us']:.2f} us, 1/(2 pi f_max) {info[N]['cap_us']:.2f} us "
        f"(f_max {info[N]['f_max']:.1f} Hz), ref max_step {info[N]['ref_max_step_us']:.2f} us, "
        f"ref time 1 s {ref_time[(N, 1.0)]:.1f} s" for N in N_PHASES))

    print("\n2. error % (nominal 1 s | worst over all 13 speeds, at s)")
    hdr = f"{'n':>4} {'h [us]':>7} " + " ".join(f"{f'N={N} nom':>10} {'worst':>7} {'at s':>6}" for N in N_PHASES)
    print(hdr)
    summary = {N: {} for N in N_PHASES}
    for n in N_SUB:
        line = f"{n:>4} {DT / n * 1e6:7.2f} "
        for N in N_PHASES:
            vals = {1.0: results[(N, 1.0)][n]}
            vals.update({s: results[(N, s)][n] for s in SPEEDS})
            s_w = max(vals, key=vals.get)
            wv = vals[s_w]
            nbad = sum(v > THRESHOLD for v in vals.values())
            summary[N][n] = {"nominal_pct": vals[1.0], "worst_pct": wv, "worst_at_speed": s_w,
                             "median_pct": float(np.median(list(vals.values()))), "n_above": nbad,
                             "by_speed": {f"{s:g}": v for s, v in vals.items()}}
            mark = "!" if wv > THRESHOLD else " "
            line += f"{vals[1.0]:10.4f} {wv:7.4f}{mark}{s_w:6g} "
        print(line)
    print(f"floor n = {FLOOR} (nominal): " + ", ".join(f"N={N}: {results[(N, 1.0)][FLOOR]:.5f} %" for N in N_PHASES))
    print("(! = worst > 0.1 %)")

    robust = {}
    for N in N_PHASES:
        r = None
        for n in N_SUB:
            if all(summary[N][m]["worst_pct"] <= THRESHOLD for m in N_SUB if m >= n):
                r = n
                break
        robust[N] = r
    print("\n3. smallest robust n (worst over speeds <= 0.1 % for n and every larger tested n):")
    for N in N_PHASES:
        r = robust[N]
        if r is None:
            print(f"   N={N}: none of the tested n")
        else:
            print(f"   N={N}: n = {r} (h = {DT / r * 1e6:.2f} us = {DT / r / (info[N]['ref_max_step_us'] * 1e-6):.2f} "
                  f"table intervals), worst {summary[N][r]['worst_pct']:.4f} % at s = {summary[N][r]['worst_at_speed']:g}")
    wall = time.perf_counter() - t_start
    print(f"wall time {wall:.0f} s")
    out = {"setting": {"T1": T1, "omega1": OMEGA1, "dt": DT, "horizon_nominal": HORIZON,
                       "horizon_speeds": HORIZON_SPEED, "speeds": list(SPEEDS), "threshold_pct": THRESHOLD,
                       "metric": "max |dte - dte_ref| on the 1 ms grid / rms(dte_ref - mean) * 100",
                       "reference": "DOP853 rtol 1e-10, max_step one table interval", "mu_row": MU_ROW},
           "build_time_s": {str(N): build[N] for N in BUILD_PHASES},
           "table_convergence": {str(N): conv[N] for N in BUILD_PHASES},
           "slice_diagnostic": diag,
           "per_table": {str(N): info[N] for N in N_PHASES},
           "ref_seconds": {f"{N}@{s:g}": v for (N, s), v in ref_time.items()},
           "errors": {str(N): {str(n): summary[N][n] for n in N_SUB} for N in N_PHASES},
           "floor_pct": {str(N): results[(N, 1.0)][FLOOR] for N in N_PHASES},
           "smallest_robust_n": {str(N): robust[N] for N in N_PHASES},
           "wall_time_s": wall}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
