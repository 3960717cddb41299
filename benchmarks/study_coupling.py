"""Study: the stability limit of the drivetrain's explicit torque/speed coupling, predicted
and measured, for each coupling order of the master.

    python benchmarks/study_coupling.py [--quick]

Setting: the single-stage drivetrain (motor -> input shaft -> HelicalGearPair FMU -> output
shaft -> load, paper gear set, native FMUs), started at its designed operating point with
the motor 1 % faster (which excites the shaft modes; the mesh mode is excited by the mesh
stiffness variation). Two shaft settings: the default (input shaft k = 2e4 N m/rad,
d = 10 N m s/rad) and a lightly damped input shaft (d = 1 N m s/rad), whose torsional mode,
not the mesh mode, then sets the limit.

Prediction (docs/drivetrain.md, "Stability of the coupling"): the drivetrain linearised about
the operating point - motor J_m w' = tau_em(w) - tau with the Kloss slope, the gear pair's
6-DOF (M, C, K) of ``gearmodel.dynamics.linear_matrices`` (mean mesh stiffness), load
J_L w' = tau - (k_v + 2 k_q w) w, the shafts' tau = k (phi_a - phi_b) + d (w_a - w_b) -
each subsystem advanced exactly over a communication step with its input torque held
(zero-order hold; the FMUs' integrators are exact or RK4 for these linear parts), the
torques taken as each coupling order takes them. The discrete map's spectral radius
(without the rigid-body rotation's eigenvalue 1) is 1 at the predicted limit h*, found by
bisection. Closed form for the shaft mode alone (two inertias J_a, J_b on the shaft,
J = J_a J_b / (J_a + J_b), a = k h^2 / J, b = d h / J; Jury's criterion for the
characteristic polynomial): "jacobi" (torque one step stale) is stable, for b < 1 + 3 a / 2,
iff b - 3 a / 2 > (b - a / 2)^2 (to first order d > 1.5 k h); "jacobi-feedthrough" iff
a / 2 < b < 2 (k h / 2 < d < 2 J / h). The closed form leaves out the rotors' own damping
(the motor's Kloss slope), which the full model has.

Measurement: the FMU drivetrain with :func:`gearmodel.cosim.simulate` at step h for 0.08 s;
unstable if a step fails (contact loss, non-finite values) or the oscillation of the shaft
torques and the mesh force about their means grows (its largest amplitude over the last
quarter of the run exceeds 1.3 times that over the second quarter); h* by bisection between
a stable and an unstable step to 2 %. With the shafts in the gear FMU ("gear-carries-shafts":
``DrivetrainParameters(shafts="in-gear")``, motor, gear and load, plain Jacobi; the rotors
extrapolate their torque input linearly from its last two values, as that assembly sets them,
and the prediction advances them exactly for that affine input; "gear-carries-shafts-held":
the same with the torque held) the run is
IN_GEAR_STEPS steps long and the oscillation watched is that of the gear FMU's shaft torques
tau_in, tau_out and its mesh force.

Prints a table (setting, coupling, predicted h*, closed-form shaft-mode h*, measured
interval) and, as its last line, one JSON object.
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path

import numpy as np
from scipy.linalg import expm

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gearmodel import drivetrain as dt, dynamics  # noqa: E402
from gearmodel.fmu_build import build_fmu  # noqa: E402

SCHEMES = ("jacobi", "jacobi-feedthrough", "gear-carries-shafts", "gear-carries-shafts-held")
RUN_TIME = 0.08      # s of simulated time per measured step (>= 10 periods of the slowest shaft mode)
#: Steps per measured run with the shafts in the gear FMU: near its limit (~6e-3 s) RUN_TIME would
#: be only 13 steps, too few to see a growth of the step map's slowest-decaying mode.
IN_GEAR_STEPS = 120


# ---------------------------------------------------------------------------- linear prediction
def linear_drivetrain(params: dt.DrivetrainParameters, gear: dt.GearInfo, op: dict) -> dict:
    """The linearised subsystems: first-order (A, B) with torque inputs, and the shafts."""
    pm = gear.model
    m = params.motor
    s = op["slip"]
    # Kloss curve tau = 2 T_b s s_b / (s^2 + s_b^2): d tau / d s = 2 T_b s_b (s_b^2 - s^2) / (s^2 + s_b^2)^2,
    # s = (w_sync - w) / w_sync, so the motor's own damping is c_m = -d tau / d w = (d tau / d s) / w_sync
    c_m = 2 * m.T_breakdown * m.s_breakdown * (m.s_breakdown ** 2 - s * s) / (s * s + m.s_breakdown ** 2) ** 2 \
        / op["omega_sync"]
    c_l = op["k_v"] + 2.0 * op["k_q"] * op["omega_load"]   # d/dw (k_v w + k_q w |w|)
    M, C, K = dynamics.linear_matrices(pm)
    minv = np.linalg.inv(M)
    a_g = np.block([[np.zeros((6, 6)), np.eye(6)], [-minv @ K, -minv @ C]])
    b_g = np.zeros((12, 2))
    b_g[6:, 0] = minv[:, 2]      # +T1 on theta1
    b_g[6:, 1] = -minv[:, 5]     # -T2 on theta2 (the gear's load torque)
    rotor = lambda J, c, sign: (np.array([[0.0, 1.0], [0.0, -c / J]]), np.array([[0.0], [sign / J]]))  # noqa: E731
    return {"motor": rotor(m.J, c_m, -1.0), "gear": (a_g, b_g), "load": rotor(params.load.J, c_l, 1.0),
            "k_in": params.input_shaft.k, "d_in": params.input_shaft.d,
            "k_out": params.output_shaft.k, "d_out": params.output_shaft.d, "J1": pm.J1, "J2": pm.J2}


def _zoh(a, b, h):
    """Exact advance over h with the input held: x+ = Phi x + Gamma u (Van Loan's block exponential)."""
    n, m = b.shape
    e = expm(np.block([[a, b], [np.zeros((m, n + m))]]) * h)
    return e[:n, :n], e[:n, n:]


def _affine(a, b, h):
    """Exact advance with the input affine over h, u(t) = u0 + u1 (t - t_n): (Phi, Gamma0, Gamma1)."""
    n, m = b.shape
    big = np.zeros((n + 2 * m, n + 2 * m))
    big[:n, :n], big[:n, n:n + m], big[n:n + m, n + m:] = a, b, np.eye(m)
    e = expm(big * h)
    return e[:n, :n], e[:n, n:n + m], e[:n, n + m:]


def coupling_map(lin: dict, h: float, scheme: str) -> np.ndarray:
    """The discrete map of one communication step of the linearised drivetrain under ``scheme``.

    State x = (phi_m, w_m | q, q_dot of the gear | phi_L, w_L); outputs y = (phi_m, w_m,
    theta1, omega1, theta2, omega2, phi_L, w_L); torques u = (motor, T1, T2, load) = S y."""
    (am, bm), (ag, bg), (al, bl) = lin["motor"], lin["gear"], lin["load"]
    ki, di, ko, do = lin["k_in"], lin["d_in"], lin["k_out"], lin["d_out"]
    if scheme in ("jacobi", "jacobi-feedthrough"):
        a = np.zeros((16, 16))
        b = np.zeros((16, 4))
        a[:2, :2], a[2:14, 2:14], a[14:, 14:] = am, ag, al
        b[:2, :1], b[2:14, 1:3], b[14:, 3:] = bm, bg, bl
        c = np.zeros((8, 16))
        for row, col in enumerate((0, 1, 4, 10, 7, 13, 14, 15)):
            c[row, col] = 1.0
        tau_in = np.array([ki, di, -ki, -di, 0, 0, 0, 0])
        tau_out = np.array([0, 0, 0, 0, ko, do, -ko, -do])
        s = np.vstack([tau_in, tau_in, tau_out, tau_out])   # motor load torque, T1, T2, load drive torque
        phi, gam = _zoh(a, b, h)
        if scheme == "jacobi-feedthrough":       # torques of the outputs at t_n
            return phi + gam @ s @ c
        # torques read after the step from the shafts' inputs of t_n: one step stale
        return np.block([[phi, gam @ s @ c], [np.eye(16), np.zeros((16, 16))]])
    # gear-carries-shafts(-held): gear + both shaft springs integrated together, far-end angles affine
    # over the step (phi(t) = phi_n + w_n (t - t_n), w held); the motor and the load get the
    # shaft torques the gear FMU outputs after its step (evaluated with the extrapolated far
    # ends at t_{n+1}), held over the next step (libcosim's Jacobi order)
    a_g = ag.copy()
    # shaft torques on the pinion / gear: T1 = ki (phi_m - theta1) + di (w_m - omega1), T2 likewise
    a_g[6:, 2] -= bg[6:, 0] * ki
    a_g[6:, 8] -= bg[6:, 0] * di
    a_g[6:, 5] += bg[6:, 1] * ko
    a_g[6:, 11] += bg[6:, 1] * do
    # far-end inputs r = (phi_m, w_m, phi_L, w_L)
    b_r = np.zeros((12, 4))
    b_r[:, 0], b_r[:, 1] = bg[:, 0] * ki, bg[:, 0] * di
    b_r[:, 2], b_r[:, 3] = -bg[:, 1] * ko, -bg[:, 1] * do
    phi_g, g0, g1 = _affine(a_g, b_r, h)
    phi_m, gm = _zoh(am, bm, h)
    phi_l, gl = _zoh(al, bl, h)
    # state z = (motor 2, gear 12, load 2, held torques 2 read by the rotors)
    z = np.zeros((18, 18))
    z[:2, :2], z[:2, 16:17] = phi_m, gm
    z[14:16, 14:16], z[14:16, 17:18] = phi_l, gl
    r_of = np.zeros((4, 18))
    r_of[0, 0] = r_of[1, 1] = r_of[2, 14] = r_of[3, 15] = 1.0
    # the far-end rates for the affine part: d phi/dt = w (held), d w/dt = 0
    rdot_of = np.zeros((4, 18))
    rdot_of[0, 1] = rdot_of[2, 15] = 1.0
    z[2:14, 2:14] = phi_g
    z[2:14] += g0 @ r_of + g1 @ rdot_of
    # torques after the step: shaft torques from the gear state at t_{n+1} and the extrapolated far ends
    rnext = r_of + h * rdot_of
    gear_next = z[2:14]
    tin = ki * (rnext[0] - gear_next[2]) + di * (rnext[1] - gear_next[8])
    tout = ko * (gear_next[5] - rnext[2]) + do * (gear_next[11] - rnext[3])
    z[16], z[17] = tin, tout
    if scheme == "gear-carries-shafts-held":
        return z
    # the rotors extrapolate their torque input (input_extrapolation = 1, as the drivetrain
    # assembly sets it): tau(t) = tau_n + (tau_n - tau_{n-1}) t / h, exact for that affine input;
    # the state gains the previous step's torques
    pm_, g0m, g1m = _affine(am, bm, h)
    pl_, g0l, g1l = _affine(al, bl, h)
    e = np.zeros((20, 20))
    e[:18, :18] = z
    e[:2, :] = 0.0
    e[:2, :2], e[:2, 16], e[:2, 18] = pm_, (g0m + g1m / h)[:, 0], (-g1m / h)[:, 0]
    e[14:16, :] = 0.0
    e[14:16, 14:16], e[14:16, 17], e[14:16, 19] = pl_, (g0l + g1l / h)[:, 0], (-g1l / h)[:, 0]
    e[18, 16] = e[19, 17] = 1.0
    return e


def spectral_radius(lin: dict, h: float, scheme: str) -> float:
    """Largest |eigenvalue| of the step map, the rigid-body rotation's eigenvalue 1 left out."""
    ev = np.linalg.eigvals(coupling_map(lin, h, scheme))
    ev = np.delete(ev, np.argmin(np.abs(ev - 1.0)))
    return float(np.max(np.abs(ev)))


def _bisect(unstable, lo, hi, rel):
    while hi / lo > 1.0 + rel:
        mid = math.sqrt(lo * hi)
        lo, hi = (lo, mid) if unstable(mid) else (mid, hi)
    return lo, hi


def predicted_limit(lin: dict, scheme: str, h_min=1e-6, h_max=1e-1) -> float:
    """The first step on a log scan from h_min at which the spectral radius exceeds 1, refined."""
    grid = np.geomspace(h_min, h_max, 121)
    bad = [h for h in grid if spectral_radius(lin, h, scheme) > 1.0 + 1e-9]
    if not bad:
        return math.inf
    hi = bad[0]
    lo = grid[np.searchsorted(grid, hi) - 1]
    lo, hi = _bisect(lambda h: spectral_radius(lin, h, scheme) > 1.0 + 1e-9, lo, hi, 1e-4)
    return math.sqrt(lo * hi)


def shaft_mode_limit(k: float, d: float, j_a: float, j_b: float, scheme: str) -> float:
    """Closed-form Jury bound for two inertias on one shaft (module docstring)."""
    j = j_a * j_b / (j_a + j_b)

    def stable(h):
        a, b = k * h * h / j, d * h / j
        if scheme == "jacobi":
            return b - 1.5 * a > (b - 0.5 * a) ** 2 and b < 1.0 + 1.5 * a
        return 0.5 * a < b < 2.0
    lo, hi = 1e-9, 1.0
    while stable(hi):
        hi *= 2
    lo, hi = _bisect(lambda h: not stable(h), lo, hi, 1e-6)
    return math.sqrt(lo * hi)


# ---------------------------------------------------------------------------- measurement
def _perturbed(assembly: dt.Assembly, factor: float) -> dt.Assembly:
    inst = [dt.Instance(i.name, i.fmu, {**i.start, "w_start": i.start["w_start"] * factor})
            if i.name == "motor" else i for i in assembly.instances]
    return dt.Assembly(inst, assembly.connections, assembly.name)


def _without_extrapolation(assembly: dt.Assembly) -> dt.Assembly:
    """The assembly with its rotors holding their torque input (input_extrapolation 0)."""
    inst = [dt.Instance(i.name, i.fmu, {**i.start, "input_extrapolation": 0.0}) if "input_extrapolation" in i.start
            else i for i in assembly.instances]
    return dt.Assembly(inst, assembly.connections, assembly.name)


def measured_unstable(assembly: dt.Assembly, h: float, coupling: str) -> bool:
    """Whether the run at step h fails or its oscillation grows; with the shafts in the gear FMU
    (three FMUs, plain Jacobi) the run is IN_GEAR_STEPS steps long, at least RUN_TIME."""
    in_gear = coupling.startswith("gear-carries-shafts")
    record = ["gear.tau_in", "gear.tau_out", "gear.F_mesh"] if in_gear else \
        ["shaft_in.tau", "shaft_out.tau", "gear.F_mesh"]
    run_time = max(RUN_TIME, IN_GEAR_STEPS * h) if in_gear else RUN_TIME
    try:
        res = dt.simulate(assembly, run_time, h, coupling="jacobi" if in_gear else coupling, record=record)
    except RuntimeError:
        return True
    n = len(res)
    q2, q4 = slice(n // 4, n // 2), slice(3 * n // 4, n)
    for name in record:
        x = res[name]
        if not np.all(np.isfinite(x)):
            return True
        amp = lambda part: np.max(np.abs(x[part] - np.mean(x[part])))  # noqa: E731
        if amp(q4) > 1.3 * amp(q2):
            return True
    return False


def measured_limit(assembly, coupling: str, guess: float, rel=0.02) -> tuple:
    lo, hi = guess / 1.5, guess * 1.5
    while measured_unstable(assembly, lo, coupling):
        lo, hi = lo / 1.5, lo
    while not measured_unstable(assembly, hi, coupling):
        lo, hi = hi, hi * 1.5
    return _bisect(lambda h: measured_unstable(assembly, h, coupling), lo, hi, rel)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="the default shafts only")
    args = parser.parse_args()
    settings = {"default shafts": dt.ShaftParameters(2e4, 10.0), "input shaft d = 1": dt.ShaftParameters(2e4, 1.0)}
    if args.quick:
        settings = dict(list(settings.items())[:1])
    rows, out = [], {}
    with tempfile.TemporaryDirectory() as tmp:
        components = dt.build_component_fmus(Path(tmp))
        gear = build_fmu(out_dir=Path(tmp) / "gear")
        for label, shaft in settings.items():
            nominal = min(2.5e-5, shaft.d / (2.0 * shaft.k))  # the assembly's own checks pass at it
            params = dt.DrivetrainParameters(input_shaft=shaft, step=nominal)
            assembly, op, info = dt.drivetrain_assembly(components, gear, params, start="operating-point")
            assembly = _perturbed(assembly, 1.01)
            lin = linear_drivetrain(params, info, op)
            j_gear = info.model.J1 + info.model.J2 / info.ratio ** 2   # pinion + gear referred to the pinion
            in_gear, _, _ = dt.drivetrain_assembly(components, gear, dt.DrivetrainParameters(
                input_shaft=shaft, step=1e-3, shafts="in-gear"), start="operating-point")
            in_gear = _perturbed(in_gear, 1.01)
            held = _without_extrapolation(in_gear)
            for scheme in SCHEMES:
                pred = predicted_limit(lin, scheme)
                closed = shaft_mode_limit(shaft.k, shaft.d, params.motor.J, j_gear, scheme) \
                    if not scheme.startswith("gear-carries-shafts") else math.nan
                target = {"gear-carries-shafts": in_gear, "gear-carries-shafts-held": held}.get(scheme, assembly)
                meas = measured_limit(target, scheme, pred)
                rows.append((label, scheme, pred, closed, meas))
                key = f"{'default' if label.startswith('default') else 'light'}_{scheme.replace('-', '_')}"
                out[f"{key}_predicted_s"] = pred
                out[f"{key}_measured_s"] = None if math.isnan(meas[0]) else [meas[0], meas[1]]
                print(f"  {label}, {scheme}: predicted {pred:.4g} s, measured {meas[0]:.4g}...{meas[1]:.4g} s",
                      flush=True)
            out[f"{'default' if label.startswith('default') else 'light'}_f_max_Hz"] = info.model.f_max
    print(f"\n{'setting':>20} {'coupling':>20} {'predicted h* [s]':>17} {'shaft mode alone':>17} "
          f"{'measured h* [s]':>22}")
    for label, scheme, pred, closed, meas in rows:
        m = f"{meas[0]:.3g} ... {meas[1]:.3g}"
        c = "" if math.isnan(closed) else f"{closed:.3g}"
        print(f"{label:>20} {scheme:>20} {pred:>17.3g} {c:>17} {m:>22}")
    print(json.dumps(out))


if __name__ == "__main__":
    main()
