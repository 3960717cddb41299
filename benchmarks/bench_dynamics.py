"""Real-time factor of the numpy stepper (gearmodel.dynamics.advance) on the paper case,
before and after the switch from ETD2RK at one table interval to the third-order
exponential Runge-Kutta method (Hochbruck & Ostermann, c = 0, 1/3, 2/3) at two.

Paper case: the project's mesh table of the paper gear set, DynamicParameters()
defaults (mu = 0.05), T1 = 1000 N m, speed-regulated load at 31.56 rad/s, started
from the static equilibrium. Communication intervals dt = T_mesh/32 (the CLI's),
T_mesh/8 and 1e-3 s (the FMU benchmark's), internal step automatic.

Steppers compared in the same process (so that the shared VM's drift cancels):

* ``ExpRK3``   the library's fused step (:func:`gearmodel.dynamics.advance`), h = h_max
               = two table intervals at the nominal speed (50.2 us);
* ``ETD2RK``   the previous library stepper, reproduced here verbatim (one fused 30x24
               matvec per sub-step, Cox & Matthews ETD2RK) at one table interval
               (25.1 us): the "before";
* ``textbook`` the ExpRK3 step in its textbook form (three stage states formed with
               matrix products, full-state mesh evaluations), for reference.

Prints, per configuration, the median / min / max over >= 5 runs of the real-time
factor (simulated seconds per wall-clock second), the speed-up after/before, the DTE
error of each stepper against the DOP853 reference (``--accuracy``, % of the DTE
fluctuation RMS over 20 steady-state mesh cycles, as tests/test_dynamics.py) and a
breakdown of what one call and one internal step cost.

    python benchmarks/bench_dynamics.py [--repeats 5] [--duration 0.5] [--no-accuracy]
"""
import argparse
import math
import statistics
import time
import timeit

import numpy as np

from gearmodel import dynamics as dy
from gearmodel.mesh_table import mesh_stiffness_table


# ----------------------------------------------------------------------------- before: fused ETD2RK
def _etd2_fused_matrices(pm, prop):
    """The previous library's 30x24 ETD2RK step matrix, its init matrix and the 4x4 block
    C g0 (dynamics.py before the ExpRK3 switch, _fused_step)."""
    n, nb, bu, bup, bc, by, bp, nout = 13, 24, 13, 17, 21, 24, 26, 30
    phi, g0, g1 = prop.phi, prop.g0, prop.g1
    c = dy._output_matrix(pm)
    r = np.zeros((n, nb))
    r[:, :n] = phi
    r[:, bu:bup] = g0[:, :4] - g1[:, :4]
    r[:, bup:bc] = g1[:, :4]
    r[:, bc:] = g0[:, 4:]
    e = np.zeros((3, nb))
    e[:, bc:] = np.eye(3)
    gc = g0[:, 4:] @ e
    step = np.zeros((nout, nb))
    step[:n] = r
    step[bc:nb] = e
    step[by:bp] = c[:2] @ r
    step[bp:] = c @ (phi @ r + gc)
    init = np.zeros((nout, nb))
    init[:n, :n] = np.eye(n)
    init[bc:nb] = e
    init[by:bp, :n] = c[:2]
    init[bp:] = c @ phi @ init[:n] + c @ gc
    hp = tuple(float(v) for v in (c @ g0[:, :4]).ravel())
    return np.ascontiguousarray(step), np.ascontiguousarray(init), hp


def make_advance_etd2(pm):
    """advance() of the previous library version (fused ETD2RK, h <= one table interval),
    paper-case fast path only (uniform table, no tooth error, contact loss on)."""
    h_lim = min(pm.pitch / pm.params.omega1 / pm.n_phase, 0.5 / (2.0 * math.pi * pm.f_max))
    cache = {}

    def internal_step(dt, max_step):
        lim = h_lim if max_step is None else min(h_lim, float(max_step))
        n = max(1, int(math.ceil(dt / lim * (1.0 - 1e-12))))
        return n, dt / n

    def propagator(h, regulated):
        key = (float(h), bool(regulated))
        prop = cache.get(key)
        if prop is None:
            prop = cache[key] = _etd2_fused_matrices(pm, pm.propagator(h, regulated))
        return prop

    def advance_etd2(x, t, dt, T1, T2, pm_, max_step=None, omega_ref=None):
        # the same argument handling as the previous library version (per-call cost)
        pm_ = dy._as_prepared(pm_, None)
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(dt)
        if max_step is not None and not (math.isfinite(max_step) and max_step > 0):
            raise ValueError(max_step)
        x = np.asarray(x, dtype=float).reshape(-1)
        if x.size != 13:
            raise ValueError(x.size)
        n, h = internal_step(dt, max_step)
        regulated = omega_ref is not None
        step, init, hp = propagator(h, regulated)
        w2 = float(omega_ref) * pm.rb1 / pm.rb2 if regulated else 0.0
        a = np.zeros(30)
        b = np.empty(30)
        a[:13] = x
        ma, mb = memoryview(a), memoryview(b)
        ma[21] = float(T1)
        ma[22] = float(T2)
        ma[23] = w2
        va, vb = a[:24], b[:24]
        np.dot(init, va, out=b)
        seq = ((mb, vb, a), (ma, va, b)) * (n // 2) + (((mb, vb, a),) if n % 2 else ())
        out = seq[-1][2]
        (h00, h01, h02, h03, h10, h11, h12, h13,
         h20, h21, h22, h23, h30, h31, h32, h33) = hp
        dot = np.dot
        p = pm.params
        if not (pm.uniform and not p.error_amplitude and p.contact_loss):
            raise NotImplementedError("paper-case fast path only")
        (kv, kd), (nv, nd), (av, ad), (bv, bd) = pm._lists
        nph, ph0, ip = pm.n_phase, float(pm.phase[0]), 1.0 / pm.pitch
        mu, k0, cm = p.mu, pm.k0, p.c_mesh
        for m, src, dst in seq:
            d, dd = m[24], m[25]
            v = ((m[2] * ip - ph0) % 1.0) * nph
            j = int(v)
            if j >= nph:
                j = nph - 1
            w = v - j
            fm = (kv[j] + w * kd[j]) * d + cm * dd
            if d <= 0.0 or fm < 0.0:
                fm = 0.0
            mf = mu * fm
            r0 = fm - k0 * d - cm * dd
            r1 = mf * (nv[j] + w * nd[j])
            r2 = mf * (av[j] + w * ad[j])
            r3 = mf * (bv[j] + w * bd[j])
            d = m[26] + h00 * r0 + h01 * r1 + h02 * r2 + h03 * r3
            dd = m[27] + h10 * r0 + h11 * r1 + h12 * r2 + h13 * r3
            v = (((m[28] + h20 * r0 + h21 * r1 + h22 * r2 + h23 * r3) * ip - ph0) % 1.0) * nph
            j = int(v)
            if j >= nph:
                j = nph - 1
            w = v - j
            fm = (kv[j] + w * kd[j]) * d + cm * dd
            if d <= 0.0 or fm < 0.0:
                fm = 0.0
            mf = mu * fm
            m[13] = r0
            m[14] = r1
            m[15] = r2
            m[16] = r3
            m[17] = fm - k0 * d - cm * dd
            m[18] = mf * (nv[j] + w * nd[j])
            m[19] = mf * (av[j] + w * ad[j])
            m[20] = mf * (bv[j] + w * bd[j])
            dot(step, src, out=dst)
        return out[:13].copy()
    advance_etd2.h_lim = h_lim
    return advance_etd2


# ----------------------------------------------------------------------------- textbook ExpRK3
def advance_textbook(x, t, dt, T1, T2, pm, max_step=None, omega_ref=None):
    """The ExpRK3 step in its textbook form (stage states formed explicitly)."""
    n, h = dy.internal_step(pm, dt, max_step)
    regulated = omega_ref is not None
    pr = pm.propagator(h, regulated)
    w2 = float(omega_ref) * pm.rb1 / pm.rb2 if regulated else 0.0
    cv = np.array((float(T1), float(T2), w2))
    c2, c3, c = pr.g0_s2[:, 4:] @ cv, pr.g0_s3[:, 4:] @ cv, pr.g0[:, 4:] @ cv
    a21, a31, a32 = pr.g0_s2[:, :4], pr.g0_s3[:, :4] - 2.0 * pr.g1_s3[:, :4], 2.0 * pr.g1_s3[:, :4]
    b1, b3 = pr.g0[:, :4] - 1.5 * pr.g1[:, :4], 1.5 * pr.g1[:, :4]
    inputs = dy._input_function(pm)
    x = np.array(x, dtype=float)
    for _ in range(n):
        un = inputs(x.tolist())
        u2 = inputs((pr.phi_s2 @ x + a21 @ un + c2).tolist())
        u3 = inputs((pr.phi_s3 @ x + a31 @ un + a32 @ u2 + c3).tolist())
        x = pr.phi @ x + b1 @ un + b3 @ u3 + c
    return x


# ----------------------------------------------------------------------------- measurements
def run_once(adv, pm, duration, dt, omega, T2, max_step=None):
    x = dy.static_equilibrium(pm)
    n = int(round(duration / dt))
    t0 = time.perf_counter()
    for _ in range(n):
        x = adv(x, 0.0, dt, 1000.0, T2, pm, max_step=max_step, omega_ref=omega)
    return n * dt / (time.perf_counter() - t0)


def dte_error(adv, pm, T2, omega):
    """RMS DTE difference to the DOP853 reference over 20 mesh cycles after 10 cycles
    of settling, in % of the DTE fluctuation RMS (tests/test_dynamics.py's contract)."""
    dt = pm.pitch / omega / 32
    x = dy.static_equilibrium(pm)
    for _ in range(320):
        x = adv(x, 0.0, dt, 1000.0, T2, pm, omega_ref=omega)
    xs = [x]
    for _ in range(640):
        xs.append(adv(xs[-1], 0.0, dt, 1000.0, T2, pm, omega_ref=omega))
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
    adv2 = make_advance_etd2(pm)
    steppers = (("ExpRK3", dy.advance), ("ETD2RK", adv2), ("textbook", advance_textbook))
    print(f"paper case: mu={p.mu}, T1={p.T1} N m, omega1={p.omega1:.4g} rad/s, mesh {1 / t_mesh:.2f} Hz, "
          f"table {table.n_phase} phases (interval {t_mesh / table.n_phase * 1e6:.2f} us), "
          f"f_max {pm.f_max:.0f} Hz (1/omega_max {1e6 / (2 * math.pi * pm.f_max):.1f} us), "
          f"h_max {pm.h_max * 1e6:.2f} us; median of {reps} runs of {a.duration:g} s simulated")
    if not a.no_accuracy:
        print("\nDTE error vs DOP853 reference (20 steady-state mesh cycles), % of the DTE fluctuation RMS:")
        for label, adv in steppers[:2]:
            h = pm.h_max if adv is dy.advance else adv2.h_lim
            print(f"  {label:9s} h = {h * 1e6:5.2f} us: {dte_error(adv, pm, T2, p.omega1):.4f} %")
    configs = [("dt = T_mesh/32 (CLI)", t_mesh / 32), ("dt = T_mesh/8", t_mesh / 8), ("dt = 1e-3 s (FMU bench)", 1e-3)]
    print(f"\n{'configuration':26s} {'stepper':9s} {'h [us]':>7s} {'RTF median':>11s} {'min':>7s} "
          f"{'max':>7s} {'us/call':>8s} {'after/before':>13s}")
    for name, dt in configs:
        med = {}
        for label, adv in steppers:
            h = dt / dy.internal_step(pm, dt)[0] if adv is not adv2 else dt / math.ceil(dt / adv2.h_lim * (1 - 1e-12))
            dur = a.duration / (5 if label == "textbook" else 1)
            run_once(adv, pm, 0.02, dt, p.omega1, T2)  # warm the propagator cache
            rtf = [run_once(adv, pm, dur, dt, p.omega1, T2) for _ in range(reps)]
            med[label] = statistics.median(rtf)
            ratio = f"{med['ExpRK3'] / med[label]:13.2f}" if label == "ETD2RK" else ""
            print(f"{name:26s} {label:9s} {h * 1e6:7.2f} {med[label]:11.2f} {min(rtf):7.2f} {max(rtf):7.2f} "
                  f"{dt / med[label] * 1e6:8.2f} {ratio}")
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
    items = [(f"one advance call, dt = T_mesh/32 ({n} sub-steps)", call),
             ("  per-call overhead (checks, buffers, init matvec)", call - n * per_step),
             (f"  one internal step of {h * 1e6:.1f} us (from {n} vs {32 * n} sub-steps)", per_step),
             (f"    fused {dy._N_OUT}x{dy._N_BUF} matvec np.dot(out=)", med_us(lambda: np.dot(prop.step, src, out=out))),
             ("    mesh evaluation (as a call; inlined 3x in advance)", med_us(lambda: f(1.7e-5, 1e-4, 3.0, 31.56))),
             ("    buffer I/O via memoryview (8 writes, 9 reads)", med_us(io))]
    print(f"\n{'cost of the fused ExpRK3 stepper (median of 5)':60s} {'us':>8s}")
    for name, v in items:
        print(f"{name:60s} {v:8.3f}")
    print("\nPer ExpRK3 step: 1 matvec + 3 inlined mesh evaluations (phase index, 4 interpolations,\n"
          "force, contact check) + 36 multiply-adds for the stage outputs (3 + 3 outputs x 4 + 8\n"
          "inputs) + 17 memoryview accesses, all CPython interpreter overhead; 20 000 steps per\n"
          "simulated second at two table intervals (256 phases x 155.7 Hz / 2), against 40 000\n"
          "ETD2RK steps (2 evaluations each) before.")


if __name__ == "__main__":
    main()
