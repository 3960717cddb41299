"""Drivetrain co-simulation: component FMUs, the fixed-step master, the SSP archive run by
fmpy.ssp and by libcosim, the steady-state physics, and the two-stage gearbox.

All FMUs are built once per session; the four runs of the single-stage drivetrain (0.3 s
of a run-up from rest at the default 5e-5 s step, about 2 s each, libcosim 5 s) are
shared by the tests. Tolerances are stated at each assertion with their reason.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
from fmpy.validation import validate_fmu
from scipy.integrate import solve_ivp

from gearmodel import drivetrain as dt
from gearmodel import ssp
from gearmodel.fmu_build import build_fmu

T_RUN = 0.3      # s: run-up (~0.1 s) and settling of the shaft modes (decay times <= 40 ms)
WINDOW = 0.1     # s: steady-state window (15.6 mesh cycles at 31.56 rad/s)
STAGE2 = {"gear": {"z1": 27, "z2": 90, "normal_module": 0.006, "helix_angle": 0.3, "face_width": 0.06},
          "table": {"torque": 3300.0, "n_slices": 32, "n_phase": 128}}


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    out = tmp_path_factory.mktemp("drivetrain_fmus")
    cache = out / "cache"
    return {"components": dt.build_component_fmus(out, backend="pythonfmu"), "gear": build_fmu(out_dir=out / "gear", cache_dir=cache, backend="pythonfmu"),
            "gear2": build_fmu(STAGE2, out_dir=out / "gear2", cache_dir=cache, backend="pythonfmu"), "dir": out}


@pytest.fixture(scope="session")
def runs(fmus):
    params = dt.DrivetrainParameters()
    assembly, op, gear = dt.drivetrain_assembly(fmus["components"], fmus["gear"], params)
    archive = ssp.write_ssp(assembly, fmus["dir"] / "drivetrain.ssp", T_RUN, params.step)
    h = params.step
    return {"assembly": assembly, "op": op, "gear": gear, "ssp": archive, "params": params,
            "master": dt.simulate(assembly, T_RUN, h),
            "zero": dt.simulate(assembly, T_RUN, h, initial_inputs="zero"),
            "fmpy": ssp.run_fmpy(archive, T_RUN, h),
            "libcosim": ssp.run_libcosim(archive, T_RUN, h),
            "libcosim_direct": dt.simulate_libcosim(assembly, T_RUN, h)}


def _common(a, b):
    return [n for n in b.dtype.names if n != "time" and n in a.dtype.names]


def _window_means(res, names):
    sel = res["time"] >= res["time"][-1] - WINDOW
    return {n: float(np.mean(res[n][sel])) for n in names}


# ---------------------------------------------------------------------------- components
def test_component_fmus_validate_and_declare_units_and_feedthrough(fmus):
    from fmpy import read_model_description

    for model, path in fmus["components"].items():
        assert validate_fmu(str(path)) == [], model
        md = read_model_description(str(path))
        assert all(v.unit for v in md.modelVariables), model
        assert all(v.description for v in md.modelVariables), model
    md = read_model_description(str(fmus["components"]["TorsionalSpringDamper"]))
    index = {v.name: i + 1 for i, v in enumerate(md.modelVariables)}
    tau = next(u for u in md.outputs if u.variable.name == "tau")
    assert sorted(index[d.name] for d in tau.dependencies) == sorted(index[n] for n in ("phi_a", "w_a", "phi_b", "w_b"))


def test_motor_and_load_integrate_their_equations(fmus):
    """Motor (Kloss curve) and load (quadratic torque) with constant input torques against
    scipy's solve_ivp at rtol 1e-11. The FMUs take RK4 steps of 2.5e-6 s; RK4's global
    error (h^4 times the solution's fourth derivative, decay rates <= 3.2e3 1/s) is below
    1e-9 relative here; the tolerance 1e-7 leaves room for the reference's own error."""
    motor = {"J": 0.5, "omega_sync": 32.0, "T_breakdown": 2500.0, "s_breakdown": 0.1, "phi_start": 0.0,
             "w_start": 0.0, "max_internal_step": 2.5e-6}
    load = {"J": 5.0, "k_v": 20.0, "k_q": 36.0, "phi_start": 0.1, "w_start": 1.0, "max_internal_step": 2.5e-6}
    asm = dt.Assembly((dt.Instance("motor", fmus["components"]["InductionMotor"], {**motor, "tau": 300.0}),
                       dt.Instance("load", fmus["components"]["InertiaLoad"], {**load, "tau": 500.0})), ())
    res = dt.simulate(asm, 0.05, 1e-3)

    def kloss(w):
        s = (32.0 - w) / 32.0
        return 2 * 2500.0 * s * 0.1 / (s * s + 0.01)

    ref_m = solve_ivp(lambda t, x: [x[1], (kloss(x[1]) - 300.0) / 0.5], (0, 0.05), [0.0, 0.0],
                      t_eval=res["time"], rtol=1e-11, atol=1e-12, method="DOP853")
    ref_l = solve_ivp(lambda t, x: [x[1], (500.0 - 20.0 * x[1] - 36.0 * x[1] * abs(x[1])) / 5.0], (0, 0.05),
                      [0.1, 1.0], t_eval=res["time"], rtol=1e-11, atol=1e-12, method="DOP853")
    np.testing.assert_allclose(res["motor.w"], ref_m.y[1], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(res["motor.phi"], ref_m.y[0], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(res["load.w"], ref_l.y[1], rtol=1e-7)
    np.testing.assert_allclose(res["motor.tau_em"], [kloss(w) for w in res["motor.w"]], rtol=1e-12)
    # Started from rest (s = 1): the torque the drivetrain's run-up starts with
    # (MotorParameters.starting_torque, same T_b and s_b) is the FMU's Kloss torque at
    # standstill, 2 T_b s_b / (1 + s_b^2) = 500/1.01 N m.
    assert res["motor.w"][0] == 0.0
    assert res["motor.tau_em"][0] == pytest.approx(500.0 / 1.01, rel=1e-12)
    assert dt.MotorParameters(J=0.5, T_breakdown=2500.0, s_breakdown=0.1).starting_torque == pytest.approx(
        res["motor.tau_em"][0], rel=1e-12)
    np.testing.assert_allclose(res["load.P_load"], res["load.tau_load"] * res["load.w"], rtol=1e-12)


def test_rotor_extrapolates_its_torque_input(fmus):
    """input_extrapolation = 1: the load FMU driven by a torque ramp tau_n = a + b t_n set at
    each communication point (h = 1e-3 s) holds tau_0 over the first step (no history) and then
    applies tau_n + (tau_n - tau_n-1)(t - t_n)/h, which is the ramp itself: against solve_ivp of
    J w' = tau(t) - k_v w - k_q w|w| with that input (DOP853, rtol 1e-11) to 1e-7 relative, as
    test_motor_and_load_integrate_their_equations. With the torque held (0) the error is the
    ramp's lag (observed 9e-12 against 2.5e-2 held, native FMU). A value other than
    0 or 1 fails initialization naming it."""
    a, b, h, n = 100.0, 4e4, 1e-3, 50
    load = {"J": 5.0, "k_v": 20.0, "k_q": 36.0, "phi_start": 0.1, "w_start": 1.0, "max_internal_step": 2.5e-6}

    def tau(t):
        return a if t < h else a + b * t

    ref = solve_ivp(lambda t, x: [x[1], (tau(t) - 20.0 * x[1] - 36.0 * x[1] * abs(x[1])) / 5.0], (0, n * h),
                    [0.1, 1.0], t_eval=np.arange(1, n + 1) * h, rtol=1e-11, atol=1e-12, method="DOP853",
                    first_step=1e-6, max_step=h / 4)
    errors = {}
    for extrapolation in (1.0, 0.0):
        slave, vr, _ = _component(fmus, "InertiaLoad", f"ramp{int(extrapolation)}")
        slave.setupExperiment(startTime=0.0)
        slave.enterInitializationMode()
        for k, v in {**load, "input_extrapolation": extrapolation}.items():
            slave.setReal([vr[k]], [v])
        slave.exitInitializationMode()
        w = []
        for k in range(n):
            slave.setReal([vr["tau"]], [a + b * k * h])
            slave.doStep(k * h, h)
            w.append(slave.getReal([vr["w"]])[0])
        slave.terminate()
        slave.freeInstance()
        errors[extrapolation] = np.max(np.abs(np.array(w) - ref.y[1]) / np.abs(ref.y[1]))
    assert errors[1.0] <= 1e-7 and errors[0.0] > 1e-3, errors
    slave, vr, messages = _component(fmus, "InductionMotor", "bad")
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.setReal([vr["input_extrapolation"]], [0.5])
    slave.exitInitializationMode()    # pythonfmu: a failed initialization reads NaN, then discards
    assert any("initialization failed" in m and "input_extrapolation=0.5 must be 0" in m for _, m in messages)
    _component_discard(slave, 0.0, 1e-3)
    slave.freeInstance()


def test_shaft_torque_follows_its_inputs_directly(fmus):
    """tau = k (phi_a - phi_b - phi_rel0) + d (w_a - w_b), exact up to round-off (1e-12
    relative). Direct feedthrough: at t_0 the master's propagation gives the torque of the
    initial angles; in the Jacobi loop the torque read after the step [t_n, t_n+1] is that of
    the inputs held over it, the angles at t_n (the one-step coupling lag)."""
    shaft = fmus["components"]["TorsionalSpringDamper"]
    src = dt.Instance("src", fmus["components"]["InertiaLoad"],
                      {"J": 1.0, "k_v": 0.0, "k_q": 0.0, "phi_start": 0.3, "w_start": 2.0, "tau": 0.0})
    asm = dt.Assembly((src, dt.Instance("shaft", shaft, {"k": 1e4, "d": 7.0, "phi_rel0": 0.05})),
                      [("src.phi", "shaft.phi_a"), ("src.w", "shaft.w_a")])
    res = dt.simulate(asm, 0.01, 1e-3)
    expected = 1e4 * (res["src.phi"] - 0.05) + 7.0 * res["src.w"]
    assert res["shaft.tau"][0] == pytest.approx(expected[0], rel=1e-12)
    np.testing.assert_allclose(res["shaft.tau"][1:], expected[:-1], rtol=1e-12)
    np.testing.assert_allclose(res["shaft.P_loss"][1:], 7.0 * res["src.w"][:-1] ** 2, rtol=1e-12)


# ---------------------------------------------------------------------------- two ways
@pytest.mark.slow
def test_ssp_archive_carries_the_start_values_exactly(runs):
    bindings = ssp.read_bindings(runs["ssp"])   # fmpy's read_ssd: also validates against the SSP 1.0 schema
    expected = {f"{i.name}.{k}": v for i in runs["assembly"].instances for k, v in i.start.items()}
    assert bindings == expected


@pytest.mark.slow
def test_master_reproduces_fmpy_ssp_exactly(runs):
    """With fmpy.ssp's convention for the first step (connected inputs 0) the master makes
    the same FMI calls with the same values in the same order (Jacobi), so the trajectories
    are identical to the bit: zero tolerance."""
    a, b = runs["zero"], runs["fmpy"]
    names = _common(a, b)
    assert len(names) >= 20 and len(b) == len(a) - 1
    for n in names:
        np.testing.assert_array_equal(a[n][1:], b[n], err_msg=n)
    np.testing.assert_allclose(a["time"][1:], b["time"], rtol=1e-12)


@pytest.mark.slow
def test_master_agrees_with_libcosim(runs):
    """Same (Jacobi) coupling. libcosim propagates values already in initialization mode;
    the gear FMU's outputs there are its static equilibrium for the values set so far,
    the same values the master's "outputs" start propagates, so both importers make the
    same calls with the same values: the differences left are round-off (libcosim counts
    time in integer nanoseconds). Observed: every signal within 2.3e-9 of its range
    pointwise; tolerance 1e-7 (40x). The steady-state means are taken over windows selected
    by time on each result, which can differ by one sample at the edge (a 1 % mesh-force
    ripple over ~2000 samples: ~1e-6); tolerance 1e-5."""
    a, c = runs["master"], runs["libcosim"]
    np.testing.assert_allclose(a["time"][1:], c["time"], rtol=0, atol=1e-12)
    for n in _common(a, c):
        rng = np.ptp(c[n])
        assert np.max(np.abs(a[n][1:] - c[n])) <= 1e-7 * rng + 1e-300, n
    names = ["motor.w", "load.w", "shaft_in.tau", "shaft_out.tau", "gear.F_mesh", "motor.P_em", "load.P_load"]
    ma, mc = _window_means(a, names), _window_means(c, names)
    for n in names:
        assert mc[n] == pytest.approx(ma[n], rel=1e-5), n


@pytest.mark.slow
def test_libcosim_master_of_an_assembly_equals_libcosim_on_its_ssp_archive_and_the_fmpy_master(runs):
    """simulate_libcosim builds the libcosim execution from the Assembly itself (no archive):
    the same slaves, initial values and connections as libcosim's SSP loader makes, so the
    same calls in the same library: identical to the bit (tolerance 0). Against the fmpy
    master (Jacobi) it differs by round-off only, as the SSP run does (tolerance as in
    test_master_agrees_with_libcosim: 1e-7 of each signal's range)."""
    d, c, a = runs["libcosim_direct"], runs["libcosim"], runs["master"]
    assert set(d.dtype.names) == set(c.dtype.names) and len(d) == len(c) == len(a) - 1
    for n in d.dtype.names:
        np.testing.assert_array_equal(d[n], c[n], err_msg=n)
    for n in _common(a, d):
        assert np.max(np.abs(a[n][1:] - d[n])) <= 1e-7 * np.ptp(d[n]) + 1e-300, n


@pytest.mark.slow
def test_master_agrees_with_fmpy_ssp_in_steady_state(runs):
    """fmpy.ssp starts with zero inputs for the first step (a 2-step torque dip at t = 0), so
    its run-up is shifted by a fraction of a mesh cycle and the mesh-periodic signals differ
    pointwise; the steady-state means agree to 4e-7 (observed; tolerance 1e-5) and the RMS
    of the DTE fluctuation to 3e-4 (tolerance 2e-3)."""
    a, f = runs["master"], runs["fmpy"]
    names = ["motor.w", "load.w", "gear.omega1", "gear.omega2", "shaft_in.tau", "shaft_out.tau", "gear.F_mesh",
             "motor.P_em", "load.P_load"]
    ma, mf = _window_means(a, names), _window_means(f, names)
    for n in names:
        assert mf[n] == pytest.approx(ma[n], rel=1e-5), n

    def rms(res):
        sel = res["time"] >= res["time"][-1] - WINDOW
        return np.std(res["gear.dte"][sel])
    assert rms(f) == pytest.approx(rms(a), rel=2e-3)


@pytest.mark.slow
def test_gauss_seidel_coupling_agrees_in_steady_state(fmus, runs):
    """Gauss-Seidel order: steady-state means within 1e-5 of the Jacobi run (observed 1e-6)."""
    gs = dt.simulate(runs["assembly"], T_RUN, runs["params"].step, coupling="gauss-seidel")
    names = ["motor.w", "load.w", "shaft_in.tau", "shaft_out.tau", "gear.F_mesh", "motor.P_em"]
    ma, mg = _window_means(runs["master"], names), _window_means(gs, names)
    for n in names:
        assert mg[n] == pytest.approx(ma[n], rel=1e-5), n


# ---------------------------------------------------------------------------- physics
@pytest.mark.slow
@pytest.mark.parametrize("run", ["master", "fmpy", "libcosim"])
def test_steady_state_speed_ratio_and_power_balance(runs, run):
    """In steady state the load turns at the motor speed over r_b2/r_b1 (the shafts do not
    wind up on average: ratio error observed 3e-7, tolerance 1e-5); the motor runs at the
    designed operating point (Kloss slip at 1000 N m: 2e-7 observed, tolerance 1e-4); and
    P_em = P_load + P_friction + P_damping + dE/dt closes to 0.12 % of the tooth-friction loss
    (tolerance 1 %: the gear's mesh and bearing damping and stored mesh energy are not
    counted, docs/drivetrain.md). The dynamic friction loss is within 1 % of the library's
    quasi-static T1 w1 - T2 w2 (observed 0.15 %)."""
    res = runs[run]
    ss = dt.steady_state(res, runs["assembly"], {"gear": runs["gear"]}, WINDOW)
    op = runs["op"]
    assert abs(ss["ratio_error"]) < 1e-5
    assert ss["ratio"] == pytest.approx(102 / 31, rel=1e-12)
    assert ss["omega_motor"] == pytest.approx(op["omega1"], rel=1e-4)
    assert abs(ss["residual_rel_friction"]) < 1e-2
    assert ss["P_friction"] == pytest.approx(op["P_friction_quasi_static"], rel=1e-2)
    assert ss["P_load"] == pytest.approx(op["T2"] * op["omega_load"], rel=1e-4)


@pytest.mark.slow
def test_two_stage_gearbox_two_gear_fmus_in_one_process(fmus):
    """Two gear FMUs from two configs (different tables, build hashes and modules) in one
    assembly: overall ratio i1 i2 in steady state (tolerance 2e-5 over the last 0.1 s of a
    0.6 s run-up, observed 6e-6; the load's slowest mode still decays at 0.4 s), each stage's ratio, and the power balance with both
    friction losses (tolerance 1 % of the loss, observed 0.03 %)."""
    params = dt.DrivetrainParameters()
    asm, op, (g1, g2) = dt.two_stage_assembly(fmus["components"], fmus["gear"], fmus["gear2"], params)
    assert g1.model.params != g2.model.params and g1.ratio != g2.ratio
    res = dt.simulate(asm, 0.6, params.step)
    ss = dt.steady_state(res, asm, {"stage1": g1, "stage2": g2}, WINDOW)
    assert ss["ratio"] == pytest.approx((102 / 31) * (90 / 27), rel=1e-12)
    assert abs(ss["ratio_error"]) < 2e-5
    assert ss["stage1.ratio_measured"] == pytest.approx(g1.ratio, rel=2e-5)
    assert ss["stage2.ratio_measured"] == pytest.approx(g2.ratio, rel=2e-5)
    assert abs(ss["residual_rel_friction"]) < 1e-2
    assert ss["P_load"] == pytest.approx(op["T_out"] * op["omega_load"], rel=2e-3)


# ---------------------------------------------------------------------------- coupling stability
def test_feedthrough_coupling_hands_on_the_torque_of_the_same_communication_point(fmus):
    """coupling="jacobi-feedthrough": the shaft's torque read at t_n is that of the angles
    at t_n (no one-step lag, unlike test_shaft_torque_follows_its_inputs_directly), exact
    up to round-off (1e-12 relative)."""
    shaft = fmus["components"]["TorsionalSpringDamper"]
    src = dt.Instance("src", fmus["components"]["InertiaLoad"],
                      {"J": 1.0, "k_v": 0.0, "k_q": 0.0, "phi_start": 0.3, "w_start": 2.0, "tau": 0.0})
    asm = dt.Assembly((src, dt.Instance("shaft", shaft, {"k": 1e4, "d": 7.0, "phi_rel0": 0.05})),
                      [("src.phi", "shaft.phi_a"), ("src.w", "shaft.w_a")])
    res = dt.simulate(asm, 0.01, 1e-3, coupling="jacobi-feedthrough")
    np.testing.assert_allclose(res["shaft.tau"], 1e4 * (res["src.phi"] - 0.05) + 7.0 * res["src.w"], rtol=1e-12)


def test_feedthrough_coupling_refuses_an_algebraic_loop(fmus):
    shaft = fmus["components"]["TorsionalSpringDamper"]
    asm = dt.Assembly((dt.Instance("a", shaft), dt.Instance("b", shaft)), [("a.tau", "b.phi_a"), ("b.tau", "a.phi_a")])
    with pytest.raises(ValueError, match=r"\['a', 'b'\] form an algebraic loop"):
        dt.simulate(asm, 0.01, 1e-3, coupling="jacobi-feedthrough")
    with pytest.raises(ValueError, match="coupling='explicit'; allowed: jacobi, jacobi-feedthrough, gauss-seidel"):
        dt.simulate(asm, 0.01, 1e-3, coupling="explicit")


def test_feedthrough_is_taken_per_variable(fmus, runs):
    """A gear FMU carrying only its output shaft (its tau_out feeds through from phi_out, w_out)
    with the input shaft an FMU on its T1 (which feeds through nothing): no algebraic loop,
    although gear and shaft_in are both feedthrough instances connected both ways; the gear's
    feedthrough is ordered by the inputs it feeds through, not by every connection into it."""
    asm = runs["assembly"]
    g = asm.instance("gear").start
    out = runs["params"].output_shaft
    t2 = g["T2"]
    gear = dt.Instance("gear", asm.instance("gear").fmu,
                       {**g, "T2": 0.0, "k_shaft_out": out.k, "d_shaft_out": out.d,
                        "phi_out": asm.instance("load").start["phi_start"], "w_out": 0.0})
    assert t2 != 0.0
    instances = [i if i.name != "gear" else gear for i in asm.instances if i.name != "shaft_out"]
    connections = [c for c in asm.connections if "shaft_out" not in c[0] and "shaft_out" not in c[1]]
    connections += [("load.phi", "gear.phi_out"), ("load.w", "gear.w_out"), ("gear.tau_out", "load.tau")]
    res = dt.simulate(dt.Assembly(instances, connections, "mixed"), 2e-3, 1e-4, coupling="jacobi-feedthrough",
                      record=["gear.tau_out", "shaft_in.tau"])
    assert len(res) == 21 and np.all(np.isfinite(res["gear.tau_out"]))


def test_libcosim_master_refuses_what_libcosim_cannot_run(fmus):
    """simulate_libcosim: a step that is not a whole number of nanoseconds (libcosim's time
    unit), an unknown start value and a connection between two outputs are refused before
    anything runs, naming the value."""
    load = dt.Instance("load", fmus["components"]["InertiaLoad"],
                       {"J": 2.0, "tau": 1.0, "k_v": 0.0, "k_q": 0.0, "w_start": 0.0})
    asm = dt.Assembly((load,), ())
    with pytest.raises(ValueError, match=r"step=1\.5e-10 s is not a whole number of nanoseconds"):
        dt.simulate_libcosim(asm, 1e-3, 1.5e-10)
    with pytest.raises(ValueError, match=r"start value load\.mass: InertiaLoad\.fmu has no parameter or input"):
        dt.simulate_libcosim(dt.Assembly((dt.Instance("load", load.fmu, {"mass": 1.0}),), ()), 1e-3, 1e-4)
    two = dt.Assembly((load, dt.Instance("other", load.fmu)), [("load.w", "other.phi")])
    with pytest.raises(ValueError, match=r"connection load\.w -> other\.phi is not from an output to an input"):
        dt.simulate_libcosim(two, 1e-3, 1e-4)
    res = dt.simulate_libcosim(asm, 1e-3, 1e-4, record=["load.w"])
    assert res.dtype.names == ("time", "load.w") and len(res) == 10
    # J w' = tau (no load torque) from rest: w = tau t / J, which RK4 integrates exactly (up to round-off)
    np.testing.assert_allclose(res["load.w"], res["time"] * 1.0 / 2.0, rtol=1e-12)


def test_libcosim_master_refuses_two_files_of_one_guid_and_names_why_an_fmu_failed(fmus, native_fmu, tmp_path):
    """libcosim's SSP loader keeps one FMU per GUID: two different files with one GUID are refused
    before loading (a copy is one file's bytes under another path; the same file twice is fine).
    An FMU that fails to instantiate (the native gear FMU with its table damaged, repacked) is
    reported with libcosim's reason, the FMU's own message."""
    import shutil
    import zipfile

    load = fmus["components"]["InertiaLoad"]
    copy = tmp_path / "copy" / "InertiaLoad.fmu"
    copy.parent.mkdir()
    shutil.copyfile(load, copy)
    start = {"J": 2.0, "tau": 1.0, "k_v": 0.0, "k_q": 0.0, "w_start": 0.0}
    same = dt.Assembly((dt.Instance("a", load, start), dt.Instance("b", load, start)), ())
    assert len(dt.simulate_libcosim(same, 1e-3, 1e-4)) == 10
    two = dt.Assembly((dt.Instance("a", load, start), dt.Instance("b", copy, start)), ())
    with pytest.raises(ValueError, match=r"instance b: .* has the GUID .* of .*InertiaLoad\.fmu; libcosim would run"):
        dt.simulate_libcosim(two, 1e-3, 1e-4)
    bad = tmp_path / "bad" / "HelicalGearPair.fmu"
    bad.parent.mkdir()
    with zipfile.ZipFile(native_fmu) as zin, zipfile.ZipFile(bad, "w") as zout:
        for item in zin.infolist():
            data = bytearray(zin.read(item.filename))
            if item.filename == "resources/mesh_table.bin":
                data[1000] ^= 1
            zout.writestr(item, bytes(data))
    with pytest.raises(RuntimeError, match=r"libcosim could not load .*mesh_table\.bin does not match the SHA-256"):
        dt.simulate_libcosim(dt.Assembly((dt.Instance("gear", bad, {}),), ()), 1e-2, 1e-3)


def test_an_fmu_rewritten_in_place_is_extracted_afresh(fmus, tmp_path):
    """The master extracts each FMU once per process (cosim.unzipped), keyed by its bytes'
    SHA-256: another FMU written to the same path is run as itself, not as the cached one."""
    import os
    import shutil

    path = tmp_path / "component.fmu"
    shutil.copy(fmus["components"]["InertiaLoad"], path)
    first = dt.simulate(dt.Assembly((dt.Instance("c", path),), ()), 1e-3, 1e-3)
    shutil.copy(fmus["components"]["TorsionalSpringDamper"], path)
    os.utime(path, ns=(1, 1))   # even with an old modification time
    second = dt.simulate(dt.Assembly((dt.Instance("c", path),), ()), 1e-3, 1e-3)
    assert "c.w" in first.dtype.names and "c.tau" in second.dtype.names and "c.w" not in second.dtype.names


def _grows(res, names=("shaft_in.tau", "shaft_out.tau", "gear.F_mesh")) -> bool:
    """A growing oscillation (benchmarks/study_coupling.py's criterion): the largest deviation
    from the mean over the last quarter of the run exceeds 1.3 times that of the second."""
    n = len(res)
    for name in names:
        x = res[name]
        amp = [np.max(np.abs(x[s] - np.mean(x[s]))) for s in (slice(n // 4, n // 2), slice(3 * n // 4, n))]
        if not np.all(np.isfinite(x)) or amp[1] > 1.3 * amp[0]:
            return True
    return False


@pytest.mark.slow
@pytest.mark.parametrize("coupling, h_predicted", [("jacobi", 7.37e-5), ("jacobi-feedthrough", 1.20e-3)])
def test_coupling_is_stable_below_and_unstable_above_its_predicted_limit(fmus, coupling, h_predicted):
    """The stability limit of the linearised drivetrain's discrete coupling map (spectral
    radius 1; docs/drivetrain.md, "Stability of the coupling", computed by
    benchmarks/study_coupling.py: 7.37e-5 s with the torques one step stale, 1.20e-3 s with
    the feedthrough resolved) against the FMU drivetrain from its operating point, the
    motor 1 % fast, 0.08 s: stable at 0.85 h*, growing (or failing) at 1.25 h*. The margins:
    the measured limits are 4-5 % above the predicted ones (nonlinear mesh, finite run)."""
    params = dt.DrivetrainParameters(step=2.5e-5)
    asm, _, _ = dt.drivetrain_assembly(fmus["components"], fmus["gear"], params, start="operating-point")
    inst = [dt.Instance(i.name, i.fmu, {**i.start, "w_start": 1.01 * i.start["w_start"]}) if i.name == "motor" else i
            for i in asm.instances]
    asm = dt.Assembly(inst, asm.connections, asm.name)
    record = ["shaft_in.tau", "shaft_out.tau", "gear.F_mesh"]
    assert not _grows(dt.simulate(asm, 0.08, 0.85 * h_predicted, coupling=coupling, record=record))
    try:
        unstable = _grows(dt.simulate(asm, 0.08, 1.25 * h_predicted, coupling=coupling, record=record))
    except RuntimeError:   # the gear FMU refuses to step once the vibration has lost contact
        unstable = True
    assert unstable


@pytest.mark.slow
def test_feedthrough_coupling_at_a_longer_step_keeps_the_steady_state_physics(fmus, runs):
    """The run-up at 2.5x today's step (1.25e-4 s, stable: the Jacobi coupling is not, its
    limit is 7.4e-5 s): the steady state as in test_steady_state_speed_ratio_and_power_balance
    (same tolerances and reasons), and the means within 1e-5 of the Jacobi run at 5e-5 s
    (observed ~1e-7: the coupling error is first order in h, docs/drivetrain.md)."""
    params = dt.DrivetrainParameters(step=1.25e-4, coupling="jacobi-feedthrough")
    asm, op, gear = dt.drivetrain_assembly(fmus["components"], fmus["gear"], params)
    res = dt.simulate(asm, T_RUN, params.step, coupling=params.coupling)
    ss = dt.steady_state(res, asm, {"gear": gear}, WINDOW)
    assert abs(ss["ratio_error"]) < 1e-5
    assert ss["omega_motor"] == pytest.approx(op["omega1"], rel=1e-4)
    assert abs(ss["residual_rel_friction"]) < 1e-2
    assert ss["P_friction"] == pytest.approx(op["P_friction_quasi_static"], rel=1e-2)
    names = ["motor.w", "load.w", "shaft_in.tau", "shaft_out.tau", "gear.F_mesh", "motor.P_em"]
    ma, mf = _window_means(runs["master"], names), _window_means(res, names)
    for n in names:
        assert mf[n] == pytest.approx(ma[n], rel=1e-5), n


# ---------------------------------------------------------------------------- shafts in the gear FMU
H_IN_GEAR = 1e-3   # s: 20 x today's step (docs/drivetrain.md: limit 6.0e-3 s, accuracy)
IN_GEAR_LIMIT = 5.68e-3   # s: the predicted limit (benchmarks/study_coupling.py, gear-carries-shafts)


@pytest.fixture(scope="session")
def in_gear(fmus):
    params = dt.DrivetrainParameters(step=H_IN_GEAR, shafts="in-gear")
    assembly, op, gear = dt.drivetrain_assembly(fmus["components"], fmus["gear"], params)
    return {"assembly": assembly, "op": op, "gear": gear,
            "master": dt.simulate(assembly, T_RUN, H_IN_GEAR),
            "libcosim": dt.simulate_libcosim(assembly, T_RUN, H_IN_GEAR)}


def test_gear_carrying_its_shafts_is_three_fmus_started_in_equilibrium(in_gear):
    """Motor, gear, load; the gear's own torque inputs 0 and its far-end inputs the rotors' start
    (the input shaft twisted by the motor's starting torque: tau_in at t = 0 is that torque to
    round-off, 1e-12)."""
    asm = in_gear["assembly"]
    assert [i.name for i in asm.instances] == ["motor", "gear", "load"]
    assert sorted(asm.connections) == sorted([
        ("motor.phi", "gear.phi_in"), ("motor.w", "gear.w_in"), ("gear.tau_in", "motor.tau"),
        ("load.phi", "gear.phi_out"), ("load.w", "gear.w_out"), ("gear.tau_out", "load.tau")])
    g = asm.instance("gear").start
    assert g["T1"] == g["T2"] == 0.0 and g["phi_in"] == asm.instance("motor").start["phi_start"]
    m = dt.DrivetrainParameters().motor
    assert in_gear["master"]["gear.tau_in"][0] == pytest.approx(m.starting_torque, rel=1e-12)


@pytest.mark.parametrize("run", ["master", "libcosim"])
def test_gear_carrying_its_shafts_keeps_the_steady_state_physics(in_gear, runs, run):
    """The run-up from rest at 1e-3 s (20 x today's step; with shaft FMUs Jacobi is unstable
    above 7.4e-5 s): the speed ratio as in test_steady_state_speed_ratio_and_power_balance
    (tolerance 1e-5), the power balance to 0.1 % of the friction loss (the issue's bound;
    observed 0.028 % at this step, 0.014 % for the shaft-FMU run at 5e-5 s, 0.45 % at 2e-3 s),
    the window a whole number of mesh periods (steady_state), and the steady-state speeds and
    powers within 2e-5 of the shaft-FMU run's (observed <= 1.2e-5, the friction loss; both
    runs carry their coupling's error)."""
    res, op = in_gear[run], in_gear["op"]
    ss = dt.steady_state(res, in_gear["assembly"], {"gear": in_gear["gear"]}, WINDOW)
    ref = dt.steady_state(runs["master"], runs["assembly"], {"gear": runs["gear"]}, WINDOW)
    assert abs(ss["ratio_error"]) < 1e-5
    assert ss["omega_motor"] == pytest.approx(op["omega1"], rel=1e-4)
    assert abs(ss["residual_rel_friction"]) < 1e-3
    assert ss["P_shaft_damping"] > 0
    cycles = ss["window"] * ss["omega_motor"] / in_gear["gear"].model.pitch
    assert cycles == pytest.approx(round(cycles), abs=1e-3) and round(cycles) == 15
    for key in ("omega_motor", "omega_load", "P_em", "P_load", "P_friction"):
        assert ss[key] == pytest.approx(ref[key], rel=2e-5), key


def test_gear_carrying_its_shafts_libcosim_equals_the_fmpy_master(in_gear):
    """The same Jacobi order in both importers (libcosim propagates in initialization mode the
    values the master's start propagates): pointwise within 1e-7 of each signal's range
    (observed 5e-10, round-off of libcosim's nanosecond clock and the gear's integrator)."""
    a, c = in_gear["master"], in_gear["libcosim"]
    np.testing.assert_allclose(a["time"][1:], c["time"], rtol=0, atol=1e-12)
    for n in _common(a, c):
        assert np.max(np.abs(a[n][1:] - c[n])) <= 1e-7 * np.ptp(c[n]) + 1e-300, n


def test_libcosim_samples_read_directly_equal_libcosimpys(in_gear, monkeypatch):
    """The run's samples read by one libcosimc call per column into numpy (the default) equal,
    bit for bit, those libcosimpy's own time_series_real_samples returns (a second run of the
    same execution, deterministic: libcosim is bit-reproducible, test above). The installed
    libcosimpy must take the direct path, else this test would compare the fallback with itself."""
    from libcosimpy.CosimObserver import CosimObserver

    observer = CosimObserver.create_time_series(buffer_size=8)
    direct = ssp.real_samples_reader
    assert direct(observer).direct and not direct(observer, direct=False).direct
    monkeypatch.setattr(ssp, "real_samples_reader", lambda obs: direct(obs, direct=False))
    by_libcosimpy = dt.simulate_libcosim(in_gear["assembly"], T_RUN, H_IN_GEAR)
    for n in in_gear["libcosim"].dtype.names:
        np.testing.assert_array_equal(by_libcosimpy[n], in_gear["libcosim"][n], err_msg=n)


def test_gear_carrying_its_shafts_runs_from_its_ssp_archive(in_gear, fmus):
    """The three-FMU assembly as an SSP archive: libcosim on it equals libcosim on the assembly
    to the bit (the same execution), fmpy.ssp equals the master with its zero first-step inputs
    to the bit (as test_master_reproduces_fmpy_ssp_exactly for the shaft FMUs), and fmpy.ssp's
    steady state keeps the physics (tolerances of test_gear_carrying_its_shafts_keeps_the_steady_state_physics)."""
    asm = in_gear["assembly"]
    archive = ssp.write_ssp(asm, fmus["dir"] / "in_gear.ssp", T_RUN, H_IN_GEAR)
    by_cosim = ssp.run_libcosim(archive, T_RUN, H_IN_GEAR)
    for n in in_gear["libcosim"].dtype.names:
        np.testing.assert_array_equal(by_cosim[n], in_gear["libcosim"][n], err_msg=n)
    # the archive carries libcosim's own algorithm (OSP annotation: the base step, read by
    # libcosim to whole ns by truncation, and no worker threads), which run_libcosim takes at
    # that step; libcosim's default algorithm (worker pool, the step passed) gives the same bits
    import re
    import zipfile

    from libcosimpy.CosimExecution import CosimExecution

    ssd = zipfile.ZipFile(archive).read("SystemStructure.ssd").decode()
    step = re.search(r'<osp:FixedStepAlgorithm baseStepSize="([^"]+)" numWorkerThreads="0"', ssd)
    n, h_ns = ssp.libcosim_steps(T_RUN, H_IN_GEAR)
    assert step and int(float(step.group(1)) * 1e9) == h_ns and ssp.archive_fixed_step(archive) == (h_ns, 0)
    assert ssp.libcosim_ssp_execution(archive, h_ns)[1] is True
    assert ssp.libcosim_ssp_execution(archive, 2 * h_ns)[1] is False
    pool = ssp._run_ssp_execution(CosimExecution.from_ssp_file(str(archive), step_size=h_ns), n, h_ns, None)
    for n in in_gear["libcosim"].dtype.names:
        np.testing.assert_array_equal(pool[n], in_gear["libcosim"][n], err_msg=n)
    by_fmpy = ssp.run_fmpy(archive, T_RUN, H_IN_GEAR)
    zero = dt.simulate(asm, T_RUN, H_IN_GEAR, initial_inputs="zero")
    for n in _common(zero, by_fmpy):
        np.testing.assert_array_equal(zero[n][1:], by_fmpy[n], err_msg=n)
    ss = dt.steady_state(by_fmpy, asm, {"gear": in_gear["gear"]}, WINDOW)
    assert abs(ss["ratio_error"]) < 1e-5 and abs(ss["residual_rel_friction"]) < 1e-3


@pytest.mark.slow
def test_gear_carrying_its_shafts_is_stable_below_and_unstable_above_its_predicted_limit(fmus):
    """The predicted limit 5.68e-3 s (the rotors extrapolating their torque input, as the
    assembly sets them; docs/drivetrain.md; measured 5.68-5.75e-3 s) from the operating point,
    the motor 1 % fast, 120 steps: stable at 0.85 h*, growing at 1.25 h*."""
    params = dt.DrivetrainParameters(step=H_IN_GEAR, shafts="in-gear")
    asm, _, _ = dt.drivetrain_assembly(fmus["components"], fmus["gear"], params, start="operating-point")
    inst = [dt.Instance(i.name, i.fmu, {**i.start, "w_start": 1.01 * i.start["w_start"]}) if i.name == "motor" else i
            for i in asm.instances]
    asm = dt.Assembly(inst, asm.connections, asm.name)
    record = ["gear.tau_in", "gear.tau_out", "gear.F_mesh"]
    for factor, grows in ((0.85, False), (1.25, True)):
        h = factor * IN_GEAR_LIMIT
        try:
            unstable = _grows(dt.simulate(asm, 120 * h, h, record=record), record)
        except RuntimeError:
            unstable = True
        assert unstable == grows, factor


def test_gear_carrying_its_shafts_refuses_what_it_cannot_run(fmus):
    """A step above MAX_STEP_SHAFTS_IN_GEAR, an unknown shaft model and the two-stage gearbox
    (whose intermediate shaft couples two gear FMUs) are refused, naming the value."""
    with pytest.raises(ValueError, match=r"step=0\.003 s is too long for shafts='in-gear': at most 0\.002 s"):
        dt.DrivetrainParameters(step=3e-3, shafts="in-gear")
    with pytest.raises(ValueError, match=r"shafts='inside'; allowed: fmus, in-gear"):
        dt.DrivetrainParameters(shafts="inside")
    with pytest.raises(ValueError, match=r"shafts=<int>; allowed"):
        dt.DrivetrainParameters(shafts=3)
    with pytest.raises(ValueError, match=r"shafts='in-gear': the two-stage gearbox has shaft FMUs only"):
        dt.two_stage_assembly(fmus["components"], fmus["gear"], fmus["gear2"],
                              dt.DrivetrainParameters(step=1e-3, shafts="in-gear"))


# ---------------------------------------------------------------------------- validation
def test_parameters_are_validated(fmus):
    with pytest.raises(ValueError, match=r"input_shaft\.d=10\.0 N m s/rad is below 2 k h = 40 N m s/rad: the 'jacobi'"):
        dt.DrivetrainParameters(step=1e-3)
    with pytest.raises(ValueError, match=r"input_shaft\.d=10\.0 N m s/rad is below 1 k h = 12 N m s/rad"):
        dt.DrivetrainParameters(step=6e-4, coupling="jacobi-feedthrough")
    with pytest.raises(ValueError, match=r"coupling='libcosim'; allowed: jacobi, gauss-seidel, jacobi-feedthrough"):
        dt.DrivetrainParameters(coupling="libcosim")
    # the mesh-mode condition step * f_max <= 0.13 is the stale-torque coupling's only
    dt.drivetrain_assembly(fmus["components"], fmus["gear"],
                           dt.DrivetrainParameters(step=1.25e-4, coupling="jacobi-feedthrough"))
    with pytest.raises(ValueError, match=r"s_breakdown=0"):
        dt.MotorParameters(s_breakdown=0)
    with pytest.raises(ValueError, match=r"torque=3000\.0 N m exceeds the breakdown torque"):
        dt.DrivetrainParameters(torque=3000.0)
    slow = dt.DrivetrainParameters(step=9e-5, input_shaft=dt.ShaftParameters(2e4, 10.0),
                                   output_shaft=dt.ShaftParameters(2e5, 100.0))
    with pytest.raises(ValueError, match=r"step=9e-05 s is too long"):
        dt.drivetrain_assembly(fmus["components"], fmus["gear"], slow)
    inst = dt.Instance("gear", fmus["gear"])
    with pytest.raises(ValueError, match="prefix"):
        dt.Assembly((inst, dt.Instance("gear2", fmus["gear"])), ())
    with pytest.raises(ValueError, match="more than one connection"):
        dt.Assembly((inst, dt.Instance("x", fmus["gear"])), [("gear.omega1", "x.T1"), ("gear.omega2", "x.T1")])


def test_component_state_rollback_is_bit_identical(fmus):
    """The component FMUs claim canGetAndSetFMUstate/canSerializeFMUstate: a rollback is
    bit-identical (a malformed or edited state is refused: test_component_state_integrity)."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = fmus["components"]["InertiaLoad"]
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="load")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    slave.setReal([vr["tau"]], [500.0])
    slave.doStep(0.0, 1e-3)
    state = slave.getFMUstate()
    slave.doStep(1e-3, 1e-3)
    first = slave.getReal([vr["w"], vr["phi"]])
    slave.setFMUstate(state)
    slave.doStep(1e-3, 1e-3)
    assert slave.getReal([vr["w"], vr["phi"]]) == first
    slave.terminate()
    slave.freeInstance()


def _component(fmus, model, name="c"):
    """A pythonfmu component instance through fmpy with its log messages collected."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave, defaultCallbacks, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    path = fmus["components"][model]
    md = read_model_description(str(path))
    messages = []
    callbacks = fmi2CallbackFunctions()
    callbacks.logger = fmi2CallbackLoggerTYPE(lambda env, n, status, cat, msg: messages.append((status, msg.decode())))
    callbacks.allocateMemory, callbacks.freeMemory = defaultCallbacks.allocateMemory, defaultCallbacks.freeMemory
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
    slave.instantiate(callbacks=callbacks, loggingOn=True)
    slave._keep = callbacks   # the callbacks must outlive the instance
    return slave, {v.name: v.valueReference for v in md.modelVariables}, messages


def _component_discard(slave, t, h):
    from fmpy.fmi1 import FMICallException
    from fmpy.fmi2 import fmi2Discard

    with pytest.raises(FMICallException) as exc:
        slave.doStep(t, h)
    assert exc.value.status == fmi2Discard


@pytest.mark.parametrize("misuse, words", [
    ("terminate", "fmi2DoStep is not allowed in state terminated"),
    ("set_output", "fmi2SetReal: w is an output and cannot be set"),
    ("set_parameter", "fmi2SetReal: parameter J is fixed after initialization"),
    ("unknown", "fmi2GetReal: no Real variable has value reference 999"),
    ("sub_steps", "more than the limit of 100000 per fmi2DoStep"),
    ("discarded", "fmi2DoStep is not allowed in state stepFailed"),
])
def test_component_misuse_is_an_error_and_later_steps_are_discarded(fmus, misuse, words):
    """The component slaves follow the FMI 2.0 state machine as the gear pair (and the native
    backend) do: a misused call changes nothing, is logged as an error, and every later
    fmi2DoStep is discarded naming it (pythonfmu 0.7 lets no other call return an error).
    A step needing more than fmi_common.MAX_SUBSTEPS RK4 steps is discarded at once."""
    import time

    from fmpy.fmi2 import fmi2Error

    slave, vr, messages = _component(fmus, "InductionMotor")
    slave.setupExperiment(startTime=0.0)
    if misuse == "sub_steps":
        slave.setReal([vr["max_internal_step"]], [1e-9])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    before = slave.getReal([vr["w"], vr["phi"], vr["J"]])
    if misuse == "terminate":
        slave.terminate()
    elif misuse == "set_output":
        slave.setReal([vr["w"]], [1e3])
    elif misuse == "set_parameter":
        slave.setReal([vr["J"]], [2.0])
    elif misuse == "unknown":
        slave.getReal([999])
    elif misuse == "discarded":
        slave.setReal([vr["tau"]], [float("nan")])
        _component_discard(slave, 0.0, 1e-3)
    t0 = time.perf_counter()
    _component_discard(slave, 0.0, 1e-3)
    assert time.perf_counter() - t0 < 1.0
    assert slave.getReal([vr["w"], vr["phi"], vr["J"]]) == before
    assert any(words in m for _, m in messages), messages
    assert misuse == "sub_steps" or any(status == fmi2Error and words in m for status, m in messages)
    slave.freeInstance()


def test_component_failed_initialization_reads_nan(fmus):
    slave, vr, messages = _component(fmus, "InertiaLoad")
    slave.setupExperiment(startTime=0.0)
    slave.setReal([vr["J"]], [-1.0])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    assert all(math.isnan(v) for v in slave.getReal([vr["w"], vr["phi"], vr["P_load"]]))
    assert any("initialization failed" in m and "J=-1.0" in m for _, m in messages), messages
    _component_discard(slave, 0.0, 1e-3)
    slave.freeInstance()


def _sealed(state: dict) -> bytes:
    import hashlib

    body = {k: v for k, v in state.items() if k != "sha256"}
    digest = hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()
    return json.dumps({**body, "sha256": digest}).encode()


@pytest.mark.parametrize("model, edit, words", [
    ("InertiaLoad", None, "checksum does not match"),
    ("InertiaLoad", ("variables", "w", 1.5), "outputs ['w'] do not follow"),
    ("InertiaLoad", ("state", "w", 1.5), "do not follow from its internal state"),
    ("InertiaLoad", ("variables", "P_load", float("nan")), "outputs ['P_load'] do not follow"),
    ("InertiaLoad", ("state", "phi", float("inf")), "not finite"),
    ("InertiaLoad", ("fixed", "J", 6.0), "differ from their values at initialization"),
    ("InertiaLoad", ("machine", None, "running"), "state machine or time is malformed"),
    ("TorsionalSpringDamper", ("variables", "phi_a", 0.2), "outputs ['tau'] do not follow"),
])
def test_component_state_integrity(fmus, model, edit, words):
    """Component FMU states carry a SHA-256 checksum (an edited blob without it recomputed is
    refused) and are restored only if their outputs follow from their internal state and
    inputs and their values are finite; a refused state leaves the instance's own state."""
    slave, vr, messages = _component(fmus, model)
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    first = next(iter(vr))
    slave.setReal([vr[first]], [0.7])          # an input
    slave.doStep(0.0, 1e-3)
    own = slave.getFMUstate()
    blob = bytes(slave.serializeFMUstate(own))
    state = json.loads(blob.decode())
    assert state["machine"] == "stepComplete" and len(state["sha256"]) == 64
    if edit is None:
        bad = blob.replace(b'"time": 0.001', b'"time": 0.002')
        assert bad != blob
    else:
        section, key, value = edit
        if key is None:
            state[section] = value
        else:
            state[section][key] = value
        bad = _sealed(state)
    before = slave.getReal(list(vr.values()))
    slave.setFMUstate(slave.deSerializeFMUstate(bad))
    assert any("refused" in m and words in m for _, m in messages), messages
    assert slave.getReal(list(vr.values())) == before
    _component_discard(slave, 1e-3, 1e-3)
    slave.setFMUstate(slave.deSerializeFMUstate(_sealed(json.loads(blob.decode()))))   # intact: accepted
    slave.doStep(1e-3, 1e-3)
    slave.freeFMUstate(own)
    slave.terminate()
    slave.freeInstance()


def test_component_instantiation_leaves_sys_path_alone(fmus):
    import sys

    path_len = len(sys.path)
    for k in range(10):
        slave, _, _ = _component(fmus, "TorsionalSpringDamper", f"s{k}")
        slave.freeInstance()
    assert len(sys.path) == path_len


def test_gear_info_confines_the_table_file_to_resources(fmus, tmp_path):
    """gear_info reads the table named in resources/gearpair_build.json only as a plain file
    name inside resources/ (as the slave does)."""
    import zipfile

    src = fmus["gear"]
    for bad in ("../mesh_table.npz", "/etc/hostname", "sub/mesh_table.npz", ".."):
        dst = tmp_path / "bad.fmu"
        with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
            for item in zin.infolist():
                data = zin.read(item.filename)
                if item.filename == "resources/gearpair_build.json":
                    data = json.dumps({**json.loads(data), "table_file": bad}).encode()
                zout.writestr(item, data)
        with pytest.raises(ValueError, match="is not a plain file name inside resources/"):
            dt.gear_info(dst)
    assert dt.gear_info(src).ratio > 1


def test_libcosim_ssd_names_each_connector_once_when_an_output_feeds_two_inputs():
    """SSP: a component's connector names are unique; an output coupled to two inputs is one
    connector with two connections."""
    from xml.etree.ElementTree import fromstring

    xml = fromstring(ssp.libcosim_ssd([("a", "/tmp/a.fmu", {}), ("b", "/tmp/b.fmu", {}), ("c", "/tmp/c.fmu", {})],
                                      [("a.y", "b.u"), ("a.y", "c.u")], 1_000_000, 1.0))
    q = "{" + ssp.NS["ssd"] + "}"
    connectors = {c.get("name"): [k.get("name") for k in c.iter(q + "Connector")] for c in xml.iter(q + "Component")}
    assert connectors == {"a": ["y"], "b": ["u"], "c": ["u"]}
    assert len(list(xml.iter(q + "Connection"))) == 2


def test_archive_fixed_step_reads_libcosims_annotation_and_nothing_else(tmp_path):
    """The step libcosim reads from the OSP annotation of the default experiment (seconds
    truncated to whole ns, as write_ssp writes them half a nanosecond above; the last algorithm
    there counts), and None for what libcosim would not find there: a file that is not an
    archive, an archive without SystemStructure.ssd, an SSD without the annotation, with the
    algorithm outside the default experiment or in an annotation of another type (libcosimpy
    crashes the process when asked to run such an archive by its own algorithm), or with a
    base step that is not a positive number of nanoseconds."""
    import zipfile

    def archive(name, ssd):
        path = tmp_path / name
        with zipfile.ZipFile(path, "w") as z:
            if ssd is not None:
                z.writestr("SystemStructure.ssd", ssd)
        return path

    def algorithm(step, workers="0"):
        return f'<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{step}" numWorkerThreads="{workers}"/></osp:Algorithm>'

    def ssd(*steps, where="experiment", kind=ssp.OSP_ANNOTATION):
        annotation = (f'<ssd:Annotations><ssc:Annotation type="{kind}">{"".join(algorithm(s) for s in steps)}'
                      '</ssc:Annotation></ssd:Annotations>')
        inner = f"<ssd:DefaultExperiment>{annotation}</ssd:DefaultExperiment>" if where == "experiment" else annotation
        return (f'<ssd:SystemStructureDescription xmlns:ssd="{ssp.NS["ssd"]}" xmlns:ssc="{ssp.NS["ssc"]}" '
                f'xmlns:osp="{ssp.OSP_NS}">{inner}</ssd:SystemStructureDescription>')

    assert ssp.archive_fixed_step(archive("a.ssp", ssd(repr(1000000.5e-9)))) == (1000000, 0)
    assert ssp.archive_fixed_step(archive("two.ssp", ssd("1e-3", "2e-3"))) == (2000000, 0)   # the last one
    folder = tmp_path / "unpacked"
    folder.mkdir()
    (folder / "SystemStructure.ssd").write_text(ssd("2.5e-4"))
    assert ssp.archive_fixed_step(folder) == (250000, 0)
    (tmp_path / "not.ssp").write_bytes(b"not a zip archive")
    for path in (tmp_path / "not.ssp", tmp_path / "missing.ssp", archive("empty.ssp", None),
                 archive("plain.ssp", f'<ssd:SystemStructureDescription xmlns:ssd="{ssp.NS["ssd"]}"/>'),
                 archive("broken.ssp", "<unclosed"), archive("outside.ssp", ssd("1e-3", where="root")),
                 archive("other_type.ssp", ssd("1e-3", kind="com.example")),
                 archive("nan.ssp", ssd("nan")), archive("negative.ssp", ssd("-1e-3")),
                 archive("huge.ssp", ssd("1e300")), archive("sub_ns.ssp", ssd("1e-10")),
                 archive("text.ssp", ssd("fast"))):
        assert ssp.archive_fixed_step(path) is None, path.name
