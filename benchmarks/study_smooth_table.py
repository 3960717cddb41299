"""Study: how many sub-steps per ms does the fixed-step stepper ``dynamics.advance`` need when
the FMU's table is SMOOTHED, and how much does the smoothing change the physics?

Background (study_internal_step.py, study_table_resolution.py): with the library's 256-phase
table (linear interpolation) n = 60 sub-steps per 1 ms grid step is the smallest count that
keeps the DTE error <= 0.1 % at all tested speeds; for n >= 26 the error comes from the slope
jumps of the piecewise-linear k(phase) at the table nodes, folded by the sub-step rate onto the
mesh mode. Finer computed tables (512, 1024 phases) are worse (fine-scale roughness, likely from
the 64-slice face-width discretisation). A 256-phase table resampled to 4096 phases by a
periodic cubic spline reached 0.03-0.07 % at n = 26-32 at the nominal speed only.

Variants of the FMU table (stepper interpolates linearly in all of them):
  orig256     the library's table, ``mesh_stiffness_table(GearPair())`` (256 phases, 64 slices);
              baseline, reproduces the earlier n = 60 finding;
  spline2048, spline4096
              orig256 resampled onto N_fine phases: ``scipy.interpolate.CubicSpline(...,
              bc_type="periodic")`` over the phase on every mu row of k_mesh, ste, fric_n,
              fric_l1, fric_l2 and on contact_length; a MeshTable with the resampled arrays and
              the same scalars / gear / options;
  slices256   a second smoothing: ``MeshOptions(n_slices=256)`` (256 phases, linear).

Setting (as in the earlier studies): the paper's gear set, ``DynamicParameters.from_gear``
(mu = 0.05, omega1 = run speed), static equilibrium at T1 = 1000 N m and pinion speed w,
PRESCRIBED load torque T2 = ``mean_load_torque`` (no speed regulation), communication grid 1 ms,
``advance(x, t, 1e-3, T1, T2, pm, max_step=1 ms / n)`` once per grid point; the step cap is
lifted (``dataclasses.replace(pm, h_max=1.0)``), every tested h stays below 1 / (2 pi f_max).
Speeds: nominal 31.56 rad/s (1 s) and s x nominal, s = 0.90, 0.92, ..., 1.10 and 1 -+ 0.34 %
(0.3 s each).

Reference: DOP853 (``scipy.integrate.solve_ivp``) of the SAME model (the variant's table) with
the library's right-hand side (``dynamics._rhs_scalar``, as ``reference_solution`` does), rtol
1e-10 and the library's atol. ``reference_solution`` has no max_step argument and would use one
interval of the fine table (1.6 us for 4096 phases); here max_step = one interval of the
ORIGINAL 256-phase table at the run's speed (25 us at nominal), which is exactly the library's
choice for orig256 / slices256 and is safe for the smooth tables (their kinks are 8-16x
smaller and 8-16x denser). Check: at the nominal speed (0.3 s, spline4096 and spline2048) the
reference is recomputed with max_step / 4 and rtol 1e-11, and (orig256, 20 ms) the own reference
is compared with ``dynamics.reference_solution``.

Metric: max over the grid of |DTE - DTE_ref| / RMS(DTE_ref - mean) in %. Robust n: worst error
over all 13 speeds <= 0.1 % for n AND for every larger tested n. Floor run n = 320 (nominal).

Physics of the smoothing (mu = 0.05 row, as ``prepare`` uses it): mean k, STE peak-to-peak,
mean fric_n / fric_l1 / fric_l2, mean contact length, T2 = mean_load_torque, quasi-static DTE
at phase 0 (``static_equilibrium`` at theta1 = 0), and the dynamic DTE mean / RMS of the nominal
reference; all relative to orig256. Also the largest change of the per-row mean k over all mu.

Runtime about 3-4 minutes on 2 cores. Last line of output: one JSON object with the results.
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
from study_common import DT, T1, err_pct, grid_of, run_grid  # noqa: E402,F401
from gearmodel.geometry import GearPair  # noqa: E402
from gearmodel.load_sharing import MeshOptions  # noqa: E402
from gearmodel.mesh_table import MeshTable, mesh_stiffness_table, resample_table  # noqa: E402,F401

OMEGA1 = 31.56
HORIZON = 1.0           # s, nominal speed
HORIZON_SPEED = 0.3     # s, other speeds
HORIZON_CHECK = 0.3     # s, reference check
THRESHOLD = 0.1         # %
VARIANTS = ("orig256", "spline2048", "spline4096", "slices256")
CANDIDATES = (20, 22, 24, 26, 28, 30, 32, 36, 40)
EXTRA = (48, 60)        # beyond the candidates: the unsmoothed tables need them
N_SUB = CANDIDATES + EXTRA
FLOOR = 320
SPEEDS = tuple(round(0.90 + 0.02 * i, 2) for i in range(11) if i != 5) + (0.9966, 1.0034)
ALL_SPEEDS = (1.0,) + SPEEDS
MU_ROW = 0.05
ATOL = np.array([1e-13, 1e-13, 1e-12, 1e-13, 1e-13, 1e-12,
                 1e-9, 1e-9, 1e-8, 1e-9, 1e-9, 1e-8, 1e-12])  # = reference_solution's default
ORIG_N = 256

_TABLES = {}


def table(variant: str) -> MeshTable:
    if variant not in _TABLES:
        if variant == "orig256":
            t = mesh_stiffness_table(GearPair())
        elif variant.startswith("spline"):
            t = resample_table(table("orig256"), int(variant[6:]))
        elif variant == "slices256":
            t = mesh_stiffness_table(GearPair(), MeshOptions(n_slices=256))
        else:
            raise ValueError(variant)
        _TABLES[variant] = t
    return _TABLES[variant]


def model(variant, speed):
    w = OMEGA1 * speed
    p = dy.DynamicParameters.from_gear(GearPair(), omega1=w)
    pm = dy.prepare(table(variant), p)
    pm_free = dataclasses.replace(pm, h_max=1.0, _cache={})
    x0 = dy.static_equilibrium(pm, None, T1=T1, omega1=w)
    return pm, pm_free, x0, dy.mean_load_torque(pm, T1)


def ref_max_step(pm, speed):
    """One interval of the ORIGINAL 256-phase table at the run's speed [s]."""
    return pm.pitch / (OMEGA1 * speed) / ORIG_N


def reference(pm, x0, t_eval, T2, max_step, rtol=1e-10):
    """DOP853 of the same model as dynamics.reference_solution, with a chosen max_step."""
    from scipy.integrate import solve_ivp
    T1f, T2f = float(T1), float(T2)
    sol = solve_ivp(lambda t, x: dy._rhs_scalar(pm, x.tolist(), T1f, T2f, 0.0, False),
                    (t_eval[0], t_eval[-1]), np.asarray(x0, dtype=float), method="DOP853",
                    t_eval=t_eval, rtol=rtol, atol=ATOL, max_step=max_step)
    if not sol.success:
        raise RuntimeError(sol.message)
    return dy.mesh_outputs(sol.y.T, pm)["dte"]


def task(args):
    """Worker: reference + all stepper runs for one (variant, speed)."""
    variant, speed, horizon = args
    pm, pm_free, x0, T2 = model(variant, speed)
    cap = 1.0 / (2.0 * math.pi * pm.f_max)
    grid = grid_of(horizon)
    t0 = time.perf_counter()
    dr = reference(pm, x0, grid, T2, ref_max_step(pm, speed))
    t_ref = time.perf_counter() - t0
    res = {}
    for n in N_SUB + ((FLOOR,) if speed == 1.0 else ()):
        assert DT / n <= cap, (n, DT / n, cap)
        res[n] = err_pct(run_grid(pm_free, x0, T2, n, horizon), dr)
    extra = {}
    if speed == 1.0:
        extra = {"dte_mean_nm": float(dr.mean()) * 1e9,
                 "dte_rms_nm": float(math.sqrt(np.mean((dr - dr.mean()) ** 2))) * 1e9,
                 "dte_ref": dr}
    return variant, speed, res, t_ref, extra


def check_task(args):
    """Worker: reference accuracy checks."""
    kind, variant = args
    pm, _, x0, T2 = model(variant, 1.0)
    ms = ref_max_step(pm, 1.0)
    if kind == "tight":
        g = grid_of(HORIZON_CHECK)
        t0 = time.perf_counter()
        a = reference(pm, x0, g, T2, ms)
        b = reference(pm, x0, g, T2, ms / 4.0, rtol=1e-11)
        return kind, variant, err_pct(a, b), time.perf_counter() - t0
    g = grid_of(0.02)  # own reference == library reference_solution (orig256: same max_step)
    a = reference(pm, x0, g, T2, ms)
    b = dy.mesh_outputs(dy.reference_solution(x0, g, T1, T2, pm), pm)["dte"]
    return kind, variant, float(np.abs(a - b).max() / max(np.abs(b - b.mean()).max(), 1e-30) * 100), 0.0


def physics():
    """Table / quasi-static quantities per variant (mu = 0.05 row) and changes vs orig256."""
    out = {}
    for v in VARIANTS:
        tab = table(v)
        pm, _, x0, T2 = model(v, 1.0)
        w = tab.mu_weights(MU_ROW)
        rows = {n: np.asarray(tab.row(n, w), dtype=float) for n in ("k_mesh", "ste", "fric_n", "fric_l1", "fric_l2")}
        d = {"n_phase": tab.n_phase,
             "k_mean": float(rows["k_mesh"].mean()),
             "k_pp": float(np.ptp(rows["k_mesh"])),
             "ste_pp": float(np.ptp(rows["ste"])),
             "ste_mean": float(rows["ste"].mean()),
             "fric_n_mean": float(rows["fric_n"].mean()),
             "fric_l1_mean": float(rows["fric_l1"].mean()),
             "fric_l2_mean": float(rows["fric_l2"].mean()),
             "contact_length_mean": float(np.mean(tab.contact_length)),
             "T2": float(T2),
             "qs_dte_phase0": float(dy.mesh_outputs(x0, pm)["dte"]),
             "k_mean_by_mu": [float(np.mean(r)) for r in tab.k_mesh]}
        k = rows["k_mesh"]
        slope = np.diff(np.r_[k, k[0]]) * tab.n_phase
        d["slope_jump_max_per_k0"] = float(np.abs(slope - np.roll(slope, 1)).max() / k.mean())
        out[v] = d
    base = out["orig256"]
    for v in VARIANTS:
        d = out[v]
        ch = {}
        for key in ("k_mean", "k_pp", "ste_pp", "ste_mean", "fric_n_mean", "fric_l1_mean", "fric_l2_mean",
                    "contact_length_mean", "T2", "qs_dte_phase0"):
            ch[key] = (d[key] / base[key] - 1.0) * 100.0
        ch["k_mean_max_over_mu"] = float(max(abs(a / b - 1.0) for a, b in zip(d["k_mean_by_mu"],
                                                                             base["k_mean_by_mu"])) * 100.0)
        d["change_vs_orig256_pct"] = ch
    return out


def main():
    t_start = time.perf_counter()
    phys = physics()

    tasks = [(v, 1.0, HORIZON) for v in VARIANTS] + [(v, s, HORIZON_SPEED) for v in VARIANTS for s in SPEEDS]
    checks = [("tight", "spline4096"), ("tight", "spline2048"), ("lib", "orig256")]
    results, ref_time, extra = {}, {}, {}
    checks_out = {}
    with ProcessPoolExecutor(max_workers=2) as pool:
        fut_c = [pool.submit(check_task, c) for c in checks]
        fut_t = [pool.submit(task, t) for t in tasks]  # nominal (1 s) tasks first
        for f in fut_t:
            v, s, res, tr, ex = f.result()
            results[(v, s)], ref_time[(v, s)] = res, tr
            if ex:
                extra[v] = ex
        for f in fut_c:
            kind, v, val, sec = f.result()
            checks_out[f"{kind}:{v}"] = {"pct": val, "seconds": sec}

    # dynamic DTE vs orig256 (nominal reference, on the common grid)
    d0 = extra["orig256"]["dte_ref"]
    for v in VARIANTS:
        e = extra[v]
        phys[v]["dyn_dte_mean_nm"] = e["dte_mean_nm"]
        phys[v]["dyn_dte_rms_nm"] = e["dte_rms_nm"]
        ch = phys[v]["change_vs_orig256_pct"]
        ch["dyn_dte_mean"] = (e["dte_mean_nm"] / extra["orig256"]["dte_mean_nm"] - 1) * 100
        ch["dyn_dte_rms"] = (e["dte_rms_nm"] / extra["orig256"]["dte_rms_nm"] - 1) * 100
        ch["dyn_dte_max_diff_per_rms"] = err_pct(e["dte_ref"], d0)

    pm0, _, _, _ = model("orig256", 1.0)
    t_mesh = pm0.pitch / OMEGA1
    f_mesh = 1.0 / t_mesh
    f_max = pm0.f_max
    mode = float(dy.natural_frequencies(pm0)[-1])

    print(f"paper case, prescribed load T2 = mean_load_torque, T1 = {T1} N m, omega1 = {OMEGA1} rad/s "
          f"(T_mesh {t_mesh * 1e3:.4f} ms, f_mesh {f_mesh:.2f} Hz, f_max {f_max:.1f} Hz, mesh mode {mode:.1f} Hz), "
          f"grid {DT * 1e3:g} ms; nominal {HORIZON} s, other speeds {HORIZON_SPEED} s "
          f"(s = {', '.join(f'{s:g}' for s in SPEEDS)})")
    print("metric: max |DTE - DTE_ref| / RMS(DTE_ref - mean) [%]; own DOP853 reference per table "
          "(rtol 1e-10, max_step = one 256-table interval); stepper cap h_max lifted")

    print("\n1. physics of the tables (mu = 0.05 row), change vs orig256 in %")
    keys = (("k_mean", "mean k"), ("k_pp", "k p-p"), ("ste_pp", "STE p-p"), ("fric_n_mean", "fric_n"),
            ("fric_l1_mean", "fric_l1"), ("fric_l2_mean", "fric_l2"), ("contact_length_mean", "cont.len"),
            ("T2", "T2"), ("qs_dte_phase0", "qsDTE ph0"), ("k_mean_max_over_mu", "k all mu"),
            ("dyn_dte_mean", "dynDTE mean"), ("dyn_dte_rms", "dynDTE rms"))
    print(f"{'variant':>11} " + " ".join(f"{lab:>11}" for _, lab in keys) + f" {'kink max':>9}")
    for v in VARIANTS:
        ch = phys[v]["change_vs_orig256_pct"]
        print(f"{v:>11} " + " ".join(f"{ch[k]:11.2e}" for k, _ in keys) + f" {phys[v]['slope_jump_max_per_k0']:9.3f}")
    b = phys["orig256"]
    print(f"   orig256 absolute: mean k {b['k_mean']:.6e} N/m, STE p-p {b['ste_pp'] * 1e6:.5f} um, "
          f"fric_n {b['fric_n_mean']:.6f}, fric_l1 {b['fric_l1_mean']:.6e} m, fric_l2 {b['fric_l2_mean']:.6e} m, "
          f"T2 {b['T2']:.4f} N m, quasi-static DTE(phase 0) {b['qs_dte_phase0'] * 1e6:.5f} um, "
          f"dyn DTE mean {b['dyn_dte_mean_nm']:.2f} nm, rms {b['dyn_dte_rms_nm']:.3f} nm")
    print("   (kink max = largest slope jump of k(phase) at a node, k0 per unit phase; dynamic max diff of the "
          "nominal reference DTE vs orig256, % of its RMS: "
          + ", ".join(f"{v} {phys[v]['change_vs_orig256_pct']['dyn_dte_max_diff_per_rms']:.3f}" for v in VARIANTS[1:])
          + ")")

    print("\n2. reference checks: " + "; ".join(
        (f"{k.split(':')[1]}: max_step/4 + rtol 1e-11 vs used, {HORIZON_CHECK} s nominal: {c['pct']:.2e} %"
         if k.startswith("tight") else
         f"own vs dynamics.reference_solution (orig256, 20 ms): {c['pct']:.1e} % of max |DTE fluct.|")
        for k, c in checks_out.items()))
    print("   reference time (1 s nominal): " + ", ".join(f"{v} {ref_time[(v, 1.0)]:.1f} s" for v in VARIANTS))

    print("\n3. error % : nominal (1 s) | worst over all 13 speeds @ s")
    print(f"{'n':>4} {'h [us]':>7} {'T_m/h':>6} " + " ".join(f"{v + ' nom':>15} {'worst':>7} {'@ s':>6}" for v in VARIANTS))
    summary = {v: {} for v in VARIANTS}
    for n in N_SUB:
        line = f"{n:>4} {DT / n * 1e6:7.2f} {t_mesh / (DT / n):6.1f} "
        for v in VARIANTS:
            vals = {s: results[(v, s)][n] for s in ALL_SPEEDS}
            s_w = max(vals, key=vals.get)
            wv = vals[s_w]
            summary[v][n] = {"nominal_pct": vals[1.0], "worst_pct": wv, "worst_at_speed": s_w,
                             "n_above": sum(x > THRESHOLD for x in vals.values()),
                             "by_speed": {f"{s:g}": x for s, x in vals.items()}}
            mark = "!" if wv > THRESHOLD else " "
            line += f"{vals[1.0]:15.4f} {wv:7.4f}{mark}{s_w:6g} "
        print(line)
    print(f"floor n = {FLOOR} (nominal): " + ", ".join(f"{v} {results[(v, 1.0)][FLOOR]:.5f} %" for v in VARIANTS))
    print("(! = worst > 0.1 %; T_m/h = sub-steps per mesh period at the nominal speed)")

    robust = {}
    per_speed = {v: {} for v in VARIANTS}
    for v in VARIANTS:
        robust[v] = next((n for n in N_SUB if all(summary[v][m]["worst_pct"] <= THRESHOLD
                                                   for m in N_SUB if m >= n)), None)
        for s in ALL_SPEEDS:
            per_speed[v][s] = next((n for n in N_SUB if all(results[(v, s)][m] <= THRESHOLD
                                                           for m in N_SUB if m >= n)), None)
    print("\n4. smallest robust n (worst over all 13 speeds <= 0.1 % for n and every larger tested n):")
    rec = {}
    for v in VARIANTS:
        r = robust[v]
        if r is None:
            print(f"   {v}: none of the tested n")
            continue
        h = DT / r
        rec[v] = {"n_per_ms": r, "h_us": h * 1e6, "T_mesh_over_h": t_mesh / h, "h_times_f_max": h * f_max,
                  "worst_pct": summary[v][r]["worst_pct"], "worst_at_speed": summary[v][r]["worst_at_speed"]}
        print(f"   {v}: n = {r} (h = {h * 1e6:.2f} us = T_mesh / {t_mesh / h:.1f} = 1 / ({1 / (h * f_max):.2f} f_max)), "
              f"worst {summary[v][r]['worst_pct']:.4f} % at s = {summary[v][r]['worst_at_speed']:g}")
    print("   smallest passing n per speed (n and every larger tested n <= 0.1 % at that speed):")
    for v in VARIANTS:
        print(f"   {v:>11}: " + ", ".join(f"{s:g}:{per_speed[v][s]}" for s in sorted(ALL_SPEEDS)))

    wall = time.perf_counter() - t_start
    print(f"wall time {wall:.0f} s")
    for v in VARIANTS:
        phys[v].pop("k_mean_by_mu", None)
    out = {"setting": {"T1": T1, "omega1": OMEGA1, "dt": DT, "horizon_nominal": HORIZON,
                       "horizon_speeds": HORIZON_SPEED, "speeds": list(SPEEDS), "threshold_pct": THRESHOLD,
                       "t_mesh_s": t_mesh, "f_mesh_hz": f_mesh, "f_max_hz": f_max, "mesh_mode_hz": mode,
                       "metric": "max |dte - dte_ref| on the 1 ms grid / rms(dte_ref - mean) * 100",
                       "reference": "DOP853 rtol 1e-10, library atol, max_step one 256-table interval at run speed"},
           "physics": phys, "reference_checks": checks_out,
           "ref_seconds": {f"{v}@{s:g}": x for (v, s), x in ref_time.items()},
           "errors": {v: {str(n): summary[v][n] for n in N_SUB} for v in VARIANTS},
           "floor_pct": {v: results[(v, 1.0)][FLOOR] for v in VARIANTS},
           "smallest_robust_n": {v: robust[v] for v in VARIANTS},
           "smallest_passing_n_per_speed": {v: {f"{s:g}": per_speed[v][s] for s in ALL_SPEEDS} for v in VARIANTS},
           "robust_rule": rec, "wall_time_s": wall}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
