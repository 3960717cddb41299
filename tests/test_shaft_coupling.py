"""The gear pair carrying its shafts (gearmodel.dynamics with k_shaft_in, d_shaft_in,
k_shaft_out, d_shaft_out and the far ends; the pythonfmu HelicalGearPair with them).

Expected numbers come from outside the code under test: the exact solution of the linear
model with affine far ends (scipy's matrix exponential of the augmented system, assembled
here), the DOP853 reference of the same ODE (an adaptive integrator, rtol 1e-11), the
third-order convergence of the scheme, the static torque balance (zero acceleration), the
first law with the shafts' strain energy, damper loss and the far ends' work, and the
library stepper itself for the FMU (the slave calls it: round-off agreement).

The shaft set of these tests: k_shaft_in = 1e5 N m/rad (the pinion on its input shaft at
sqrt(k / J1) / 2 pi = 362 Hz), d_shaft_in = 5 N m s/rad, k_shaft_out = 3e5 N m/rad, d_shaft_out
= 20 N m s/rad, the far ends turning at the operating speeds (omega1 = 31.56 rad/s and
omega1 r_b1 / r_b2), the input shaft pre-twisted by T1 / k_shaft_in with T1 = 1000 N m and
the output shaft by the quasi-static load torque: the paper's operating point, carried by
the shafts instead of the torque inputs (T1 = T2 = 0).
"""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from gearmodel import dynamics as dy
from gearmodel.fmu_contract import GEAR_PAIR_DYNAMIC_PARAMETERS, HELICAL_GEAR_PAIR

sys.path.insert(0, str(Path(__file__).resolve().parent))
from test_dynamics import synthetic_table  # noqa: E402
# the FMU helpers and session fixtures of the FMU tests (the fixtures are used by name)
from test_fmu import ROUND_OFF, Instance, cache, paper  # noqa: E402,F401

SHAFTS = {"k_shaft_in": 1e5, "d_shaft_in": 5.0, "k_shaft_out": 3e5, "d_shaft_out": 20.0}
T1_NOMINAL = 1000.0


@pytest.fixture(scope="module")
def paper_table():
    from gearmodel.mesh_table import mesh_stiffness_table
    return mesh_stiffness_table()


def operating_point(pm, T1=T1_NOMINAL, omega1=None):
    """(x0, far_ends at t = 0): the static equilibrium with T1 carried by the pre-twisted input
    shaft (T1 input 0) and the quasi-static load torque by the pre-twisted output shaft, the far
    ends turning at the pinion's and the gear's speeds."""
    p = pm.params
    w1 = p.omega1 if omega1 is None else omega1
    w2 = w1 * pm.rb1 / pm.rb2
    phi_in = T1 / p.k_shaft_in
    x0 = dy.static_equilibrium(pm, None, 0.0, w1, far_ends=(phi_in, w1, 0.0, w2))
    t2 = dy.quasi_static_load(pm, 0.0, T1, math.tanh(w1 / p.friction_speed_scale))["T2"]
    return x0, (phi_in, w1, x0[5] - t2 / p.k_shaft_out, w2)


def run(pm, x, fe0, dt, n, T1=0.0, T2=0.0, max_step=None):
    """States at k dt, k = 0..n: one call per interval with the far ends of the rigid motion."""
    xs = [x]
    for k in range(n):
        x = dy.advance(x, k * dt, dt, T1, T2, pm, max_step=max_step, far_ends=dy.far_ends_at(fe0, k * dt))
        xs.append(x)
    return np.array(xs)


# ---------------------------------------------------------------------------- without shafts
def test_without_shafts_far_ends_are_never_read(paper_table):
    """k = d = 0 (the default): advance gives the same bits with far_ends omitted, None, any
    numbers or NaN (never read), through contact changes too (T1 reversing: the ladder), and
    the propagators carry no slope blocks (the shaftless matrices as before). That these bits
    equal those of the code before the shafts was checked when they were added (0.05 s of the
    paper case at 1 ms, speed-regulated: identical state vectors)."""
    p = dy.DynamicParameters()
    pm = dy.prepare(paper_table, p)
    assert not p.has_shafts and p == dy.DynamicParameters(**dict.fromkeys(SHAFTS, 0.0))
    x0 = dy.static_equilibrium(pm)
    x0[6:12] += [2e-3, -1e-3, 0.02, 1e-3, 2e-3, 0.0]
    runs = []
    for far in ("omitted", None, (1.0, 2.0, 3.0, 4.0), (math.nan,) * 4):
        x, stats, out = x0.copy(), {}, []
        for k, t1 in enumerate((1000.0, 1000.0, -300.0, -300.0, 800.0)):
            kw = {} if far == "omitted" else {"far_ends": far}
            x = dy.advance(x, k * 1e-3, 1e-3, t1, 2000.0, pm, stats=stats, **kw)
            out.append(x)
        runs.append(np.array(out).tobytes())
        assert stats["events"] > 0             # the contact changes were located
    assert all(r == runs[0] for r in runs)
    assert dy.static_equilibrium(pm, far_ends=(5.0, 6.0, 7.0, 8.0)).tobytes() == dy.static_equilibrium(pm).tobytes()
    prop = pm.propagator(pm.h_max, False)
    assert prop.g1_s2 is None and prop.slope_step is None and prop.slope_init is None
    assert dy.shaft_torques(x0, pm, (math.nan,) * 4) == (0.0, 0.0)


# ---------------------------------------------------------------------------- accuracy
@pytest.mark.slow
def test_stepper_with_shafts_matches_the_dop853_reference(paper_table):
    """Paper gear set on its shafts, 20 mesh cycles at 1 ms calls from the operating point: the
    DTE against DOP853 (rtol 1e-11) of the same ODE at the FMUs' default internal step
    (dynamics.fmu_internal_step, 16.7 us) within 0.1 % of the DTE fluctuation RMS (the
    shaftless acceptance of the FMU step; measured 0.023 %), and the shaft torque tau_in
    within the same 0.1 % of its fluctuation RMS (measured 0.021 %)."""
    pm = dy.prepare(paper_table, dy.DynamicParameters(**SHAFTS))
    x0, fe0 = operating_point(pm)
    dt = 1e-3
    n = int(round(20 * pm.pitch / pm.params.omega1 / dt))
    xs = run(pm, x0, fe0, dt, n, max_step=dy.fmu_internal_step(pm))
    tt = np.arange(n + 1) * dt
    ref = dy.reference_solution(x0, tt, 0.0, 0.0, pm, far_ends=fe0, rtol=1e-11)
    fe = dy.far_ends_at(fe0, tt)
    a, b = dy.mesh_outputs(xs, pm, far_ends=fe), dy.mesh_outputs(ref, pm, far_ends=fe)
    for key, bound in (("dte", 1e-3), ("tau_in", 1e-3)):
        err = np.sqrt(np.mean((a[key] - b[key]) ** 2))
        fluct = np.sqrt(np.mean((b[key] - b[key].mean()) ** 2))
        assert err < bound * fluct, (key, err / fluct)


def test_affine_far_ends_are_integrated_exactly():
    """The model made linear (constant mesh stiffness, mu = 0, no contact loss): the exponential
    integrator is then exact for far ends moving at constant speed, whatever the internal step.
    Reference: scipy.linalg.expm of the augmented system [q, q_dot, phi_in, phi_out, 1] built
    here from M, C, K. One call of 20 ms, 20 calls of 1 ms and a third of the step agree with it
    to 1e-9 of each state's magnitude (measured 1e-12 ... 2e-10: expm's own round-off over the
    stiff mesh mode, omega_max T = 320); the far ends held at their mid-interval value instead
    of moving are off by 11 times the DTE."""
    from scipy.linalg import expm

    p = dy.DynamicParameters(mu=0.0, contact_loss=False, **SHAFTS)
    pm = dy.prepare(synthetic_table(k=8e8), p)
    w1 = p.omega1
    T1, T2 = 200.0, -50.0
    fe0 = (1000.0 / p.k_shaft_in, w1, 0.01, w1 * pm.rb1 / pm.rb2)
    x0 = dy.static_equilibrium(pm, None, T1, w1, far_ends=fe0)
    x0[6:12] += [2e-3, -1e-3, 0.5, 1e-3, 2e-3, -0.2]
    g, m = pm.g, pm.mass
    K = np.diag([p.k_bearing, p.k_bearing, p.k_shaft_in, p.k_bearing, p.k_bearing, p.k_shaft_out]) + pm.k0 * np.outer(g, g)
    C = np.diag([p.c_bearing, p.c_bearing, p.d_shaft_in, p.c_bearing, p.c_bearing, p.d_shaft_out]) + p.c_mesh * np.outer(g, g)
    a = np.zeros((15, 15))
    a[0:6, 6:12] = np.eye(6)
    a[6:12, 0:6] = -K / m[:, None]
    a[6:12, 6:12] = -C / m[:, None]
    a[8, 12], a[11, 13] = p.k_shaft_in / m[2], p.k_shaft_out / m[5]       # k phi_far on theta1, theta2
    a[8, 14] = (T1 + p.d_shaft_in * fe0[1]) / m[2]                          # the constant torques
    a[11, 14] = (-T2 + p.d_shaft_out * fe0[3]) / m[5]
    a[12, 14], a[13, 14] = fe0[1], fe0[3]                                   # phi_far' = w_far
    T = 0.02
    exact = expm(a * T) @ np.r_[x0[:12], fe0[0], fe0[2], 1.0]
    n, h = dy.internal_step(pm, 1e-3)
    long_call = dy.advance(x0, 0.0, T, T1, T2, pm, far_ends=fe0)
    short_calls = run(pm, x0, fe0, 1e-3, 20, T1, T2)[-1]
    smaller_step = dy.advance(x0, 0.0, T, T1, T2, pm, far_ends=fe0, max_step=h / 3.1)
    for x in (long_call, short_calls, smaller_step):
        err = np.abs(x[:12] - exact[:12]) / np.abs(exact[:12])
        assert np.all(err < 1e-9), err
        assert abs(g @ x[:6] - g @ exact[:6]) < 1e-9 * abs(g @ exact[:6])
    mid = dy.advance(x0, 0.0, T, T1 + p.k_shaft_in * fe0[1] * T / 2, T2, pm,
                     far_ends=(fe0[0], fe0[1], fe0[2] + fe0[3] * T / 2, 0.0))
    assert abs(g @ mid[:6] - g @ exact[:6]) > abs(g @ exact[:6])


def test_third_order_convergence_with_shafts():
    """The full model on its shafts (varying stiffness, friction, far ends moving): halving the
    internal step divides the DTE error by 2^3 (band 6.5 ... 10 as the shaftless test, which
    excludes second and fourth order; the 4096-phase table keeps the kinks' error below the
    smooth one), the reference being the same stepper at 1/16 of the finest step."""
    p = dy.DynamicParameters(mu=0.1, c_mesh=500.0, omega1=31.56 / 16, **SHAFTS)
    pm = dy.prepare(synthetic_table(k=8e8, k_var=0.06, fric=True, n_phase=4096), p)
    x0, fe0 = operating_point(pm, omega1=31.56)
    x0[6:12] += [1e-3, 0.0, 0.3, 0.0, 1e-3, 0.0]
    hs = (4e-5, 2e-5, 1e-5, 5e-6)
    assert pm.h_max > hs[0]
    dte = {h: dy.mesh_outputs(run(pm, x0, fe0, 4e-4, 40, max_step=h), pm)["dte"] for h in hs + (3.125e-7,)}
    errs = [np.sqrt(np.mean((dte[h] - dte[3.125e-7]) ** 2)) for h in hs]
    for e1, e2 in zip(errs, errs[1:]):
        assert 6.5 < e1 / e2 < 10.0, errs


# ---------------------------------------------------------------------------- statics, energy
def test_pre_twisted_shafts_are_a_static_equilibrium(paper_table):
    """The input shaft twisted by T1 / k_shaft_in (T1 input 0) gives today's equilibrium under T1
    (the same deflections to round-off) and zero acceleration: rhs below 1e-12 of the largest
    term of each equation (T1 / J1 for the pinion, F / m for the bearings; measured ~1e-15);
    the shaft torques are T1 and the quasi-static load torque. A total pinion torque outside
    the statics' range is refused naming the total."""
    pm = dy.prepare(paper_table, dy.DynamicParameters(**SHAFTS))
    x0, fe0 = operating_point(pm)
    plain = dy.static_equilibrium(dy.prepare(paper_table, dy.DynamicParameters()), None, T1_NOMINAL)
    assert np.allclose(x0, plain, rtol=1e-12, atol=0)
    tau_in, tau_out = dy.shaft_torques(x0, pm, fe0)
    t2 = dy.quasi_static_load(pm, 0.0, T1_NOMINAL)["T2"]
    assert tau_in == pytest.approx(T1_NOMINAL, rel=1e-12) and tau_out == pytest.approx(t2, rel=1e-12)
    acc = dy.rhs(x0, 0.0, 0.0, pm, far_ends=fe0)[6:12]
    f = T1_NOMINAL / (pm.rb1 * pm.cb)
    scale = np.array([f / pm.mass[0], f / pm.mass[1], T1_NOMINAL / pm.J1, f / pm.mass[3], f / pm.mass[4], t2 / pm.J2])
    assert np.all(np.abs(acc) < 1e-12 * scale), acc / scale
    with pytest.raises(ValueError, match=r"T1 \+ k_shaft_in \(phi_in - theta1\).*total pinion torque"):
        dy.static_equilibrium(pm, None, 0.0, 31.56, far_ends=(200.0, 31.56, 0.0, 9.6))


def test_energy_balance_with_shafts(paper_table):
    """The first law on the shafts (paper table, mu = 0.05, a kick), every internal step
    recorded over 4 mesh cycles at the FMUs' step: the far ends' work in, out, the shafts'
    strain energy in dE and their dampers' loss in the dissipation balance to 1e-4 of the
    dissipation (measured 7.5e-7); without the shaft dampers' loss it would not (5e-3)."""
    pm = dy.prepare(paper_table, dy.DynamicParameters(**SHAFTS))
    x0, fe0 = operating_point(pm)
    x0[6:12] += [2e-3, -1e-3, 0.5, 1e-3, 2e-3, -0.2]
    h = dy.fmu_internal_step(pm)
    n = int(round(4 * pm.pitch / pm.params.omega1 / h))
    n += n % 2                               # an odd number of samples: Simpson's rule
    xs = run(pm, x0, fe0, h, n, max_step=h)
    t = np.arange(n + 1) * h
    eb = dy.energy_balance(t, xs, 0.0, 0.0, pm, far_ends=dy.far_ends_at(fe0, t))
    assert eb["W_far_in"] > 0 and eb["W_far_out"] > 0 and eb["W_shaft_damping"] > 0
    assert eb["relative_residual"] < 1e-4, eb
    assert abs(eb["residual"] + eb["W_shaft_damping"]) > 1e-3 * eb["dissipation"]


# ---------------------------------------------------------------------------- bad values
@pytest.mark.parametrize("name, value", [("k_shaft_in", -1.0), ("k_shaft_in", 1e10), ("d_shaft_in", math.nan),
                                         ("d_shaft_in", 1e8), ("k_shaft_out", math.inf), ("k_shaft_out", -1e-9),
                                         ("d_shaft_out", -1.0), ("d_shaft_out", "5")])
def test_bad_shaft_parameters_raise_naming_them(name, value):
    with pytest.raises(ValueError, match=name):
        dy.DynamicParameters(**{name: value})


def test_bad_far_ends_raise_naming_them(paper_table):
    pm = dy.prepare(paper_table, dy.DynamicParameters(**SHAFTS))
    x0, fe0 = operating_point(pm)
    for bad in ((math.nan, 1.0, 0.0, 1.0), (0.0, 1.0, 0.0), "abcd", (0.0, math.inf, 0.0, 1.0)):
        with pytest.raises(ValueError, match="far_ends"):
            dy.advance(x0, 0.0, 1e-3, 0.0, 0.0, pm, far_ends=bad)
        with pytest.raises(ValueError, match="far_ends"):
            dy.static_equilibrium(pm, None, 0.0, 31.56, far_ends=bad)


# ---------------------------------------------------------------------------- the pythonfmu FMU
FAR_ENDS = ("phi_in", "w_in", "phi_out", "w_out")
SIGNALS = ("y1", "z1", "theta1", "y2", "z2", "theta2", "omega1", "omega2", "F_mesh", "dte", "k_mesh",
           "friction_power", "tau_in", "tau_out")


def _library_signals(x, model, far_ends) -> list:
    mesh = dy.mesh_outputs(x, model)
    state = {"y1": 0, "z1": 1, "theta1": 2, "y2": 3, "z2": 4, "theta2": 5, "omega1": 8, "omega2": 11}
    tau = dict(zip(("tau_in", "tau_out"), dy.shaft_torques(x, model, far_ends)))
    return [float(x[state[n]]) if n in state else float(tau[n]) if n in tau else float(mesh[n]) for n in SIGNALS]


def test_pythonfmu_fmu_with_shafts_equals_the_library_stepper(paper):
    """The pythonfmu HelicalGearPair with the shafts over 20 ms at 1 ms from the operating
    point, the far ends turning at the operating speeds: set by the host every step, except for
    steps 8-11 where it holds them (the FMU extrapolates them from the time they were set, which
    for this rigid motion is the motion itself). Against the library stepper called with the far
    ends of that motion: equal to ROUND_OFF (1e-9) of each signal's largest magnitude, tau_in and
    tau_out included. Also: a far end set after a step shows at once in the shaft torque (direct
    feedthrough), a rollback continues with the same bits, and a bad far-end input discards the
    step with the state unchanged."""
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Discard

    par = paper.info["parameters"]
    kwargs = {n: par[n] for n in GEAR_PAIR_DYNAMIC_PARAMETERS if n not in SHAFTS}
    model = dy.prepare(paper.table, dy.DynamicParameters(**kwargs, **SHAFTS, omega1=par["omega1_start"]))
    x, fe0 = operating_point(model, omega1=par["omega1_start"])
    inst = Instance(paper).init(T1=0.0, T2=0.0, **SHAFTS, **dict(zip(FAR_ENDS, fe0)))
    fmu_rows, lib_rows = [inst.get(SIGNALS)], [_library_signals(x, model, fe0)]
    dt, state = 1e-3, None
    for k in range(20):
        t = k * dt
        if not 8 <= k <= 11:
            inst.set(**dict(zip(FAR_ENDS, dy.far_ends_at(fe0, t))))
        if k == 15:
            state = inst.fmu.getFMUstate()
        inst.step(t, dt)
        x = dy.advance(x, t, dt, 0.0, 0.0, model, max_step=par["max_internal_step"], far_ends=dy.far_ends_at(fe0, t))
        fmu_rows.append(inst.get(SIGNALS))
        lib_rows.append(_library_signals(x, model, dy.far_ends_at(fe0, t + dt)))
    a, b = np.array(fmu_rows), np.array(lib_rows)
    err = np.abs(a - b).max(axis=0) / np.abs(b).max(axis=0)
    assert np.all(err <= ROUND_OFF), dict(zip(SIGNALS, err))
    assert np.abs(b[:, SIGNALS.index("tau_in")] - T1_NOMINAL).max() > 1.0      # the shaft torque moves
    # direct feedthrough: the shaft torques of the far ends just set (age 0)
    end = dy.far_ends_at(fe0, 20 * dt)
    inst.set(phi_in=end[0] + 1e-3, phi_out=end[2] - 2e-3)
    th1, w1, th2, w2, tau_in, tau_out = inst.get(("theta1", "omega1", "theta2", "omega2", "tau_in", "tau_out"))
    p = model.params
    assert tau_in == pytest.approx(p.k_shaft_in * (end[0] + 1e-3 - th1) + p.d_shaft_in * (end[1] - w1), rel=1e-12)
    assert tau_out == pytest.approx(p.k_shaft_out * (th2 - end[2] + 2e-3) + p.d_shaft_out * (w2 - end[3]), rel=1e-12)
    # rollback to step 15 (its far ends set): the same bits again
    inst.fmu.setFMUstate(state)
    inst.fmu.freeFMUstate(state)
    again = [inst.get(SIGNALS)]
    for k in range(15, 20):
        inst.set(**dict(zip(FAR_ENDS, dy.far_ends_at(fe0, k * dt))))
        inst.step(k * dt, dt)
        again.append(inst.get(SIGNALS))
    np.testing.assert_array_equal(np.array(again), a[15:])
    # a bad far-end input: discarded, nothing changed
    for name, value in (("phi_in", math.nan), ("w_out", 1e7), ("phi_out", -1e13)):
        state = inst.fmu.getFMUstate()
        before = inst.get(SIGNALS)
        inst.set(**{name: value})
        with pytest.raises(FMICallException) as exc:
            inst.step(20 * dt, dt)
        assert exc.value.status == fmi2Discard and f"input {name}=" in inst.messages[-1][1]
        inst.fmu.setFMUstate(state)
        inst.fmu.freeFMUstate(state)
        np.testing.assert_array_equal(inst.get(SIGNALS), before)
    inst.free()
    assert HELICAL_GEAR_PAIR.value_reference("tau_out") == len(HELICAL_GEAR_PAIR.variables) - 1
