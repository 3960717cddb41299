"""Study: accuracy of the fixed-step stepper ``dynamics.advance`` against its internal step h.

Setting (the FMU's): the paper's gear set and table (256 phases per mesh cycle), the paper's
dynamic parameters (``DynamicParameters.from_gear``, mu = 0.05), start from the static
equilibrium at T1 = 1000 N m, omega1 = 31.56 rad/s, PRESCRIBED load torque
T2 = ``mean_load_torque`` (omega_ref=None, no speed regulation), communication grid 1 ms,
``advance(x, t, 1e-3, T1, T2, pm, max_step=h)`` once per grid point. At a 1 ms grid the
sub-step is always h = 1 ms / n with n = ceil(1 ms / max_step): only n matters.

Reference: ``dynamics.reference_solution`` (DOP853, rtol 1e-10) on the same grid.

Metric (per run): max over the grid of |DTE - DTE_ref| divided by the RMS of the reference
DTE's fluctuation about its mean (over the full run), in %. "2nd half" is the same maximum
over t >= T/2 only (same denominator). The project's test (test_stepper_matches_reference_
in_steady_state) uses the RMS of the error instead of its maximum; that number is printed
too ("rms %"). DTE = ``mesh_outputs(x, pm)["dte"]``.

Parts:
1. the requested candidates n = 16 ... 80 and the max_step values 50e-6, 50.17e-6, 47.6e-6,
   25e-6 s (which fall onto n = 20, 20, 22, 40 at a 1 ms grid);
2. a fine scan n = 16 ... 100 (every integer), with an alias indicator (below);
3. an off-grid probe: communication step = h itself (one sub-step per call), 0.2 s, so that
   h can change by 0.3 % (50 vs 50.17 us) - not possible at a 1 ms grid;
4. robustness: the same runs at pinion speeds 0.90, 0.91, ..., 1.10 x nominal and
   1 -+ 0.34 % (0.3 s each, own static equilibrium and reference); a 0.34 % speed change
   shifts h / (table interval) as much as 50 -> 50.17 us does, and moves the folded
   harmonics (below) by more than the mesh mode's bandwidth;
5. a smoother table: the 256-phase rows resampled to 4096 phases by a periodic cubic
   spline (same k(phase) to < 0.1 %, 16x smaller slope jumps at the table nodes).

n < 20 exceeds the library's own limit pm.h_max (50.17 us; advance would silently use
n = 20): those rows are run with the cap lifted (dataclasses.replace(pm, h_max=1.0)) and
marked "*". The cap is lifted for all stepper runs; for n >= 20 it changes nothing.

Alias indicator: the stepper samples k_e(phase(t)) at its stage times, so a harmonic q of
the (piecewise-linear) table at q f_mesh is folded onto |q f_mesh - l f_h| (f_h = 1/h);
I = sqrt(sum_{q, l} (|c_q| H(|q f_mesh - l f_h|))^2) over the harmonics not resolved by
the step (q f_mesh > 0.3 f_h), H the magnification of the mesh mode (f, zeta from
``natural_frequencies`` / ``modal_damping_ratios``). Its rank correlation with the
measured error tests the explanation.

Runtime about 2 minutes on 2 cores. Last line of output: one JSON object with the results.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from gearmodel import dynamics as dy  # noqa: E402
from study_common import DT, T1, dte_errors as errors, run_grid  # noqa: E402,F401
from gearmodel.geometry import GearPair  # noqa: E402
from gearmodel.mesh_table import MeshTable, mesh_stiffness_table  # noqa: E402

OMEGA1 = 31.56
HORIZON = 1.0           # s, main runs
HORIZON_SPEED = 0.3     # s, robustness runs at other speeds
HORIZON_PROBE = 0.2     # s, off-grid probe
THRESHOLD = 0.1         # % of the DTE fluctuation RMS
CANDIDATES = (16, 18, 20, 22, 24, 26, 28, 30, 32, 36, 40, 48, 60, 80)
OFF_VALUES = (50e-6, 50.17e-6, 47.6e-6, 25e-6)
FINE = tuple(range(16, 101))
FLOOR = (160, 320)
SPEEDS = tuple(round(0.90 + 0.01 * i, 2) for i in range(21) if i != 10) + (0.9966, 1.0034)
SPEED_N = (20, 24, 28, 32, 36, 40, 44, 48, 52, 56, 60, 64, 68, 72, 76, 80, 96)
SMOOTH_FACTOR = 16
SMOOTH_N = (20, 21, 22, 24, 26, 28, 30, 32, 36, 40, 44, 46, 48, 60, 80, 320)


# ----------------------------------------------------------------------------- models
_TABLES = {}


def table(smooth: bool) -> MeshTable:
    key = bool(smooth)
    if key not in _TABLES:
        tab = mesh_stiffness_table(GearPair())
        if smooth:
            from scipy.interpolate import CubicSpline
            n2 = tab.n_phase * SMOOTH_FACTOR
            ph2 = np.arange(n2) / n2

            def rs(a):
                a = np.asarray(a, dtype=float)
                ax = a.ndim - 1
                cs = CubicSpline(np.r_[tab.phase, 1.0], np.concatenate([a, a[..., :1]], axis=ax),
                                 bc_type="periodic", axis=ax)
                return cs(ph2)

            tab = MeshTable(phase=ph2, mu=tab.mu, k_mesh=rs(tab.k_mesh), ste=rs(tab.ste),
                            fric_n=rs(tab.fric_n), fric_l1=rs(tab.fric_l1), fric_l2=rs(tab.fric_l2),
                            contact_length=rs(tab.contact_length), scalars=tab.scalars, gear=tab.gear)
        _TABLES[key] = tab
    return _TABLES[key]


def model(speed: float = 1.0, smooth: bool = False):
    """(pm for the reference, pm for the stepper with the h_max cap lifted, x0, T2).

    params.omega1 enters only h_max and the reference's max_step (one table interval at
    omega1); for the 4096-phase table it is set 16x lower so that the reference keeps the
    max_step of the 256-phase case (25 us) instead of 1.6 us (DOP853 still controls its error).
    """
    w = OMEGA1 * speed
    p = dy.DynamicParameters.from_gear(GearPair(), omega1=w / (SMOOTH_FACTOR if smooth else 1))
    pm = dy.prepare(table(smooth), p)
    pm_free = dataclasses.replace(pm, h_max=1.0, _cache={})
    x0 = dy.static_equilibrium(pm, None, T1=T1, omega1=w)
    return pm, pm_free, x0, dy.mean_load_torque(pm, T1)


def reference(task):
    """Worker: reference DTE on the requested time grid."""
    name, speed, smooth, t_eval = task
    pm, _, x0, T2 = model(speed, smooth)
    t0 = time.perf_counter()
    ref = dy.reference_solution(x0, t_eval, T1, T2, pm)  # DOP853, rtol 1e-10
    return name, dy.mesh_outputs(ref, pm)["dte"], time.perf_counter() - t0


def alias_indicator(pm, n, speed=1.0, oversample=64):
    """Harmonics of the table's k_e folded by the sub-step rate onto the mesh mode (see doc)."""
    nn = pm.n_phase * oversample
    kf = np.interp(np.arange(nn) / nn, pm.phase, pm.k_row, period=1.0)
    c = np.abs(np.fft.rfft(kf)) / nn * 2.0
    q = np.arange(c.size)
    fn = dy.natural_frequencies(pm)
    zr = dy.modal_damping_ratios(pm)
    fr, z = float(fn[-1]), float(zr[-1])  # the mesh mode: the highest one
    fm = OMEGA1 * speed / pm.pitch
    fh = n / DT
    tot = 0.0
    for l in range(1, 12):
        fa = np.abs(q * fm - l * fh)
        r = fa / fr
        hmag = 1.0 / np.sqrt((1 - r ** 2) ** 2 + (2 * z * r) ** 2)
        m = q * fm > 0.3 * fh
        tot += float(np.sum((c * hmag)[m] ** 2))
    return math.sqrt(tot)


def spearman(a, b):
    ra = np.argsort(np.argsort(a)).astype(float)
    rb = np.argsort(np.argsort(b)).astype(float)
    return float(np.corrcoef(ra, rb)[0, 1])


def band_share(err, h, lo=1500.0, hi=3500.0):
    """Share of the error's (steady part's) RMS in [lo, hi) Hz."""
    e = err[err.size // 2:]
    e = e - e.mean()
    spec = np.abs(np.fft.rfft(e * np.hanning(e.size))) ** 2
    f = np.fft.rfftfreq(e.size, h)
    m = (f >= lo) & (f < hi)
    return float(math.sqrt(spec[m].sum() / spec.sum()))


# ----------------------------------------------------------------------------- main
def main():
    t_start = time.perf_counter()
    pm, pm_free, x0, T2 = model()
    interval = pm.pitch / OMEGA1 / pm.n_phase  # one table interval at 31.56 rad/s [s]
    grid = np.arange(int(round(HORIZON / DT)) + 1) * DT
    grid_speed = np.arange(int(round(HORIZON_SPEED / DT)) + 1) * DT
    probe_grids = {h: np.arange(int(HORIZON_PROBE / h) + 1) * h for h in OFF_VALUES}
    probe_union = np.unique(np.concatenate(list(probe_grids.values())))

    tasks = [("main", 1.0, False, grid), ("smooth", 1.0, True, grid), ("probe", 1.0, False, probe_union)]
    tasks += [(f"speed{s}", s, False, grid_speed) for s in SPEEDS]
    refs, ref_time = {}, {}
    with ProcessPoolExecutor(max_workers=2) as pool:
        futs = [pool.submit(reference, t) for t in tasks]

        # stepper runs meanwhile (cheap: ~3 us per sub-step)
        d_main = {n: run_grid(pm_free, x0, T2, n, HORIZON) for n in sorted(set(FINE + CANDIDATES + FLOOR))}
        d_probe = {}
        for h, tg in probe_grids.items():
            x, xs = x0, [x0]
            for i in range(tg.size - 1):
                x = dy.advance(x, tg[i], h, T1, T2, pm, max_step=h)  # one sub-step per call
                xs.append(x)
            d_probe[h] = dy.mesh_outputs(np.array(xs), pm)["dte"]
        d_speed = {}
        for s in SPEEDS:
            _, pmf_s, x0_s, T2_s = model(s)
            d_speed[s] = {n: run_grid(pmf_s, x0_s, T2_s, n, HORIZON_SPEED) for n in SPEED_N}
        _, pmf_sm, x0_sm, T2_sm = model(1.0, smooth=True)
        d_smooth = {n: run_grid(pmf_sm, x0_sm, T2_sm, n, HORIZON) for n in SMOOTH_N}
        for f in futs:
            name, dte, sec = f.result()
            refs[name], ref_time[name] = dte, sec

    dr = refs["main"]
    res_main = {n: errors(d, dr) for n, d in d_main.items()}
    ind = {n: alias_indicator(pm, n) for n in FINE if n >= 20}

    # ---------------------------------------------------------------- 1. requested table
    print(f"paper case, prescribed load T2 = {T2:.3f} N m, T1 = {T1} N m, omega1 = {OMEGA1} rad/s, "
          f"grid {DT * 1e3:g} ms, horizon {HORIZON} s")
    print(f"table interval at omega1: {interval * 1e6:.3f} us; library h_max = {pm.h_max * 1e6:.3f} us "
          f"(n = {dy.internal_step(pm, DT)[0]} per ms); mesh mode {dy.natural_frequencies(pm)[-1]:.0f} Hz, "
          f"zeta {dy.modal_damping_ratios(pm)[-1]:.4f}; DTE fluctuation RMS "
          f"{math.sqrt(np.mean((dr - dr.mean()) ** 2)) * 1e9:.1f} nm")
    print("metric: max |DTE - DTE_ref| over the 1 ms grid / RMS(DTE_ref - mean) [%]; rms % = RMS error "
          "instead of max (the test's form); * = beyond the library's h_max cap (cap lifted)")
    hdr = f"{'n':>4} {'h [us]':>8} {'h/dTab':>7} {'full %':>8} {'2nd half %':>10} {'rms %':>7}"
    print("\n1. candidates\n" + hdr)
    rows = []
    for n in CANDIDATES:
        h = DT / n
        a, b, r = res_main[n]
        mark = " *" if h > pm.h_max * (1 + 1e-12) else ""
        print(f"{n:>4} {h * 1e6:8.3f} {h / interval:7.4f} {a:8.4f} {b:10.4f} {r:7.4f}{mark}")
        rows.append({"n": n, "h_us": h * 1e6, "h_over_interval": h / interval, "err_full_pct": a,
                     "err_second_half_pct": b, "rms_err_pct": r, "beyond_library_cap": bool(mark)})
    print("max_step values at the 1 ms grid (n = ceil(1 ms / min(max_step, h_max))):")
    off_rows = []
    for ms in OFF_VALUES:
        n, h = dy.internal_step(pm, DT, ms)
        a, b, r = res_main[n]
        print(f"  max_step {ms * 1e6:6.2f} us -> n = {n:>3}, h = {h * 1e6:7.3f} us: {a:.4f} % full, "
              f"{b:.4f} % 2nd half, rms {r:.4f} %")
        off_rows.append({"max_step_us": ms * 1e6, "n": n, "h_us": h * 1e6, "err_full_pct": a,
                         "err_second_half_pct": b, "rms_err_pct": r})
    for n in FLOOR:
        a, b, r = res_main[n]
        print(f"  floor (reference accuracy): n = {n}: {a:.4f} % full, {b:.4f} % 2nd half")

    # ---------------------------------------------------------------- 2. fine scan
    print("\n2. fine scan, every n (alias indicator I in arbitrary units)")
    print(f"{'n':>4} {'h [us]':>8} {'h/dTab':>7} {'full %':>8} {'2nd half %':>10} {'rms %':>7} {'I':>7}")
    fine_rows = []
    for n in FINE:
        h = DT / n
        a, b, r = res_main[n]
        i = ind.get(n)
        mark = " *" if h > pm.h_max * (1 + 1e-12) else ""
        flag = "  > 0.1 %" if a > THRESHOLD else ""
        print(f"{n:>4} {h * 1e6:8.3f} {h / interval:7.4f} {a:8.4f} {b:10.4f} {r:7.4f} "
              f"{(i / 1e5 if i else float('nan')):7.3f}{mark}{flag}")
        fine_rows.append({"n": n, "err_full_pct": a, "err_second_half_pct": b, "rms_err_pct": r,
                          "alias_indicator": i})
    ns_i = sorted(ind)
    rho = spearman([ind[n] for n in ns_i], [res_main[n][0] for n in ns_i])
    half_over_full = float(np.median([res_main[n][1] / res_main[n][0] for n in FINE]))
    print(f"Spearman rank correlation (alias indicator, error), n = 20..100: {rho:.3f}; "
          f"median (2nd half / full) = {half_over_full:.3f}")

    # ---------------------------------------------------------------- 3. off-grid probe
    print(f"\n3. off-grid probe: communication step = h (one sub-step per call), {HORIZON_PROBE} s, "
          "error over all sub-steps")
    print(f"{'h [us]':>8} {'h/dTab':>7} {'max %':>8} {'rms %':>7} {'1.5-3.5 kHz share':>18}")
    dpr = refs["probe"]
    probe_rows = []
    for h, tg in probe_grids.items():
        idx = np.searchsorted(probe_union, tg)
        ref_h = dpr[idx]
        ac = math.sqrt(np.mean((ref_h - ref_h.mean()) ** 2))
        e = d_probe[h] - ref_h
        mx, rm = float(np.abs(e).max() / ac * 100), float(math.sqrt(np.mean(e ** 2)) / ac * 100)
        bs = band_share(e, h)
        print(f"{h * 1e6:8.2f} {h / interval:7.4f} {mx:8.4f} {rm:7.4f} {bs:18.3f}")
        probe_rows.append({"h_us": h * 1e6, "h_over_interval": h / interval, "max_err_pct": mx,
                           "rms_err_pct": rm, "band_share_1p5_3p5kHz": bs})

    # ---------------------------------------------------------------- 4. speeds
    print(f"\n4. robustness: max error % over {HORIZON_SPEED} s (1 ms grid, same n) at {len(SPEEDS)} pinion "
          f"speeds s x {OMEGA1} rad/s, s = {min(SPEEDS)} ... {max(SPEEDS)}, plus the nominal run (1 s)")
    print(f"{'n':>4} {'h [us]':>8} {'h/dTab':>7} {'nominal':>8} {'worst':>7} {'at s':>7} {'median':>7} "
          f"{'# > 0.1 %':>10}")
    speed_rows = []
    for n in SPEED_N:
        by = {s: errors(d_speed[s][n], refs[f"speed{s}"])[0] for s in SPEEDS}
        vals = [res_main[n][0]] + list(by.values())
        s_w = max(by, key=by.get)
        wv = max(vals)
        at = "1.0" if wv == res_main[n][0] else f"{s_w:g}"
        nbad = sum(v > THRESHOLD for v in vals)
        print(f"{n:>4} {DT / n * 1e6:8.3f} {DT / n / interval:7.4f} {res_main[n][0]:8.4f} {wv:7.4f} {at:>7} "
              f"{float(np.median(vals)):7.4f} {nbad:>5}/{len(vals)}")
        speed_rows.append({"n": n, "err_pct_nominal": res_main[n][0],
                           "err_pct_by_speed": {f"{s:g}": v for s, v in by.items()},
                           "worst_pct": wv, "median_pct": float(np.median(vals)), "n_above_threshold": nbad})
    worst = {r["n"]: r["worst_pct"] for r in speed_rows}

    # ---------------------------------------------------------------- 5. smooth table
    print(f"\n5. smoother table ({table(False).n_phase} -> {table(True).n_phase} phases, periodic cubic "
          "spline), nominal speed, own reference")
    print(f"{'n':>4} {'h/dTab':>7} {'full %':>8} {'2nd half %':>10} {'(256-phase table, full %)':>26}")
    smooth_rows = []
    for n in SMOOTH_N:
        a, b, r = errors(d_smooth[n], refs["smooth"])
        print(f"{n:>4} {DT / n / interval:7.4f} {a:8.4f} {b:10.4f} {res_main[n][0]:26.4f}")
        smooth_rows.append({"n": n, "err_full_pct": a, "err_second_half_pct": b, "err_256_table_pct": res_main[n][0]})

    # ---------------------------------------------------------------- recommendation
    # robust: n passes at every tested speed, and every n' >= n - 1 passes at the nominal
    # speed (no jump above the threshold for the next coarser step either), fewest n
    fine_pass = {n: res_main[n][0] <= THRESHOLD for n in FINE}
    rec = None
    for n in SPEED_N:
        if all(fine_pass[m] for m in FINE if m >= n - 1) and all(worst[m] <= THRESHOLD for m in SPEED_N if m >= n):
            rec = n
            break
    first_fine = next(n for n in FINE if all(fine_pass[m] for m in FINE if m >= n))
    out = {"setting": {"T1": T1, "T2": T2, "omega1": OMEGA1, "dt": DT, "horizon": HORIZON,
                       "table_interval_us": interval * 1e6, "library_h_max_us": pm.h_max * 1e6,
                       "metric": "max |dte - dte_ref| on the 1 ms grid / rms(dte_ref - mean(dte_ref)) * 100",
                       "threshold_pct": THRESHOLD, "reference": "DOP853 rtol 1e-10",
                       "reference_seconds": ref_time},
           "candidates": rows, "max_step_values": off_rows, "fine_scan": fine_rows,
           "floor_pct": {n: res_main[n][0] for n in FLOOR},
           "alias_spearman": rho, "median_second_half_over_full": half_over_full,
           "offgrid_probe": probe_rows, "speeds": speed_rows, "smooth_table": smooth_rows,
           "smallest_n_all_larger_pass_nominal": first_fine}
    if rec is not None:
        h = DT / rec
        k = interval / h
        out["recommendation"] = {"n_per_ms": rec, "h_us": h * 1e6, "h_over_interval": h / interval,
                                 "rule": f"h_max = table interval / {k:.2f} at the nominal speed",
                                 "worst_err_pct_over_speeds": worst[rec]}
        print(f"\nrecommendation: n = {rec} sub-steps per ms, h = {h * 1e6:.3f} us = table interval / {k:.3f}; "
              f"worst error over the tested speeds {worst[rec]:.4f} %; smallest n with every n' >= n "
              f"<= {THRESHOLD} % at the nominal speed: {first_fine}")
    print(f"wall time {time.perf_counter() - t_start:.0f} s")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
