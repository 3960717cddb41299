"""``gearmodel simulate --model 3d`` (gearmodel.simulation3d): the CLI run, its files and
its summary.

Expected numbers come from outside the code under test: the textbook helical force
components computed here from the gear geometry (Shigley section 13-16), the model's own
statics (gearmodel.dynamics3d.static_equilibrium, a different code path from the time
integration), exact kinematic limits (nothing acts along x without friction; z = tan(beta_b) y
with equal y and z bearings), the linear growth of the friction excitation with mu (He,
Gunda & Singh 2007) and an analytic signal for the mesh-order fit.
"""
import io
import json
import math

import numpy as np
import pytest

from gearmodel import dynamics3d as d3
from gearmodel.cli import main
from gearmodel.geometry import GearPair
from gearmodel.simulation3d import Progress, mesh_order_amplitudes

GEAR = GearPair()
T1 = 1000.0
#: 39 mesh cycles: the default 20 cycles of settling, then 19 steady cycles.
DURATION = "0.25"
BEARINGS = [f"{c}{g}" for g in (1, 2) for c in ("F_t", "F_r", "F_a", "M_t", "M_r")]


def run(tmp, *extra):
    out = tmp / "out"
    assert main(["simulate", "--model", "3d", "--duration", DURATION, "--out", str(out), *extra]) == 0
    with open(out / "summary.json", encoding="utf-8") as fh:
        return json.load(fh), out


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    res = {}
    for mu in ("0", "0.05", "0.1"):
        extra = ["--mu", mu] + ([] if mu == "0" else ["--no-plots"])
        res[float(mu)] = run(tmp_path_factory.mktemp(f"mu{mu}"), *extra)
    return res


def static_gear_frame_loads(mu):
    """The model's static bearing loads (gear frame), averaged over the mesh phases."""
    m = d3.prepare(d3.mesh_table_3d(torque=T1), d3.Parameters3D(mu=mu))
    loads = [d3.to_gear_frame(m, d3.bearing_loads(m, d3.static_equilibrium(m, theta1=float(p) * m.pitch)))
             for p in m.phase]
    return np.mean(loads, axis=0)


@pytest.mark.slow   # three CLI runs of 39 mesh cycles (module fixture), about 8 s in all
def test_zero_friction_bearing_means_are_the_textbook_helical_forces(runs):
    s, out = runs[0.0]
    b = s["bearing_loads"]
    # textbook at the working pitch circle: F_t = T1 / r_w1, F_r = F_t tan(alpha_wt),
    # F_a = F_t tan(beta_w), tan(beta_w) = tan(beta_b) / cos(alpha_wt)
    a = GEAR.working_pressure_angle
    rw1 = GEAR.base_radius1 / math.cos(a)
    ft = T1 / rw1
    fa = ft * math.tan(GEAR.base_helix_angle) / math.cos(a)
    for name, expected in (("F_t", ft), ("F_r", ft * math.tan(a)), ("F_a", fa)):
        # the criterion, 0.1 %; the pinion's bearings carry the reaction to the mesh force
        assert b[name + "1"]["mean"] == pytest.approx(-expected, rel=1e-3)
        assert b[name + "2"]["mean"] == pytest.approx(expected, rel=1e-3)
    # the axial force's tilting moment F_a r_w: the load centre's offset from the pitch point
    # (0.49 mm along the line of action, moving over the face width) moves it by 0.2 %
    assert b["M_t1"]["mean"] == pytest.approx(fa * rw1, rel=5e-3)
    assert b["M_t2"]["mean"] == pytest.approx(fa * GEAR.base_radius2 / math.cos(a), rel=5e-3)
    # without friction nothing acts along x: no motion at all off the line of action
    d = s["displacements"]
    assert d["x1"]["rms_fluctuation"] == 0.0 and d["x2"]["mean"] == 0.0 and b["F_x1"]["peak"] == 0.0
    # equal y and z bearings, one force along n = (cb, sb) in (y, z): z = tan(beta_b) y exactly
    f = s["paper_findings"]["gear1"]
    assert f["y_over_z_rms"] == pytest.approx(1.0 / math.tan(GEAR.base_helix_angle), rel=1e-9)
    assert f["correlation_y_z"] > 1.0 - 1e-9
    assert f["largest_translation"] == "y" and f["correlation_x_y"] is None   # strict JSON: no NaN
    # the files
    for name in ("timeseries.npz", "timeseries.csv", "findings.md", "orbits.png", "bearing_loads.png",
                 "bearing_reactions.png", "bearing_spectra.png", "spectra.png"):
        assert (out / name).stat().st_size > 0, name
    assert sorted(s["figures"]) == ["bearing_loads.png", "bearing_reactions.png", "bearing_spectra.png", "orbits.png",
                                    "spectra.png"]
    with np.load(out / "timeseries.npz", allow_pickle=False) as z:
        units = json.loads(str(z["units"]))
        assert units["bearing_F_t1"] == "N" and units["bearing_M_t2"] == "N m" and units["psi_y1"] == "rad"
        steady = z["t"] >= s["steady_state_from_s"] - 1e-12
        assert np.mean(z["bearing_F_a2"][steady]) == pytest.approx(b["F_a2"]["mean"], rel=1e-12)
        assert np.allclose(z["bearing_F_res1"], np.hypot(z["bearing_F_t1"], z["bearing_F_r1"]), rtol=1e-14)
    header = (out / "timeseries.csv").read_text(encoding="utf-8").splitlines()[0]
    assert "x1 [m]" in header and "bearing_M_r2 [N m]" in header


@pytest.mark.slow
@pytest.mark.parametrize("mu", [0.0, 0.05, 0.1])
def test_bearing_means_equal_the_models_statics(runs, mu):
    s, _ = runs[mu]
    static = static_gear_frame_loads(mu)
    for gi, g in ((0, 1), (1, 2)):
        for col, c in enumerate(("F_t", "F_r", "F_a", "M_t", "M_r")):
            e = s["bearing_loads"][f"{c}{g}"]
            scale = np.abs(static[gi, :3] if col < 3 else static[gi, 3:]).max()
            # the steady response is periodic about the static state: the 0.1 % (measured
            # <= 3.0e-4 over these 19 steady cycles, a fraction of a cycle and the settling left;
            # <= 2.3e-5 over 136 cycles)
            assert abs(e["mean"] - static[gi, col]) < 1e-3 * scale, (c, g)
            for key in ("mean", "rms_fluctuation", "peak", "peak_to_peak"):
                assert math.isfinite(e[key])
            assert e["peak"] >= abs(e["mean"])
    for name in ("x1", "y1", "z1", "x2", "y2", "z2", "psi_x1", "psi_y1", "psi_x2", "psi_y2", "dte"):
        assert set(s["displacements"][name]) >= {"mean", "rms", "rms_fluctuation", "peak_to_peak",
                                                 "dominant_frequency_Hz", "mesh_order_amplitudes"}


@pytest.mark.slow
def test_friction_excites_the_off_line_of_action_motion_at_the_mesh_frequency(runs):
    amp = {mu: runs[mu][0]["displacements"]["x1"]["mesh_order_amplitudes"][0] for mu in runs}
    fx = {mu: runs[mu][0]["bearing_loads"]["F_x1"]["mesh_order_amplitudes"][0] for mu in runs}
    assert amp[0.0] == 0.0 and fx[0.0] == 0.0
    # the excitation mu' F fric_n is linear in mu (He, Gunda & Singh 2007: the off-line-of-action
    # response grows with mu); F and fric_n change little with mu: a ratio near 2 (measured 2.00)
    assert 1.7 < amp[0.1] / amp[0.05] < 2.3
    assert 1.7 < fx[0.1] / fx[0.05] < 2.3
    for mu in (0.05, 0.1):
        f = runs[mu][0]["paper_findings"]["gear1"]
        assert f["largest_translation"] == "x"
        assert abs(f["correlation_x_y"]) < 0.99 and not f["transverse_orbit_degenerate"]   # the issue: < 0.99
    # the summary's mesh-order amplitude against a DFT of the last whole mesh cycles of the
    # recorded x1 (the default output step is T_mesh / 128): the same periodic response
    s, out = runs[0.05][0], runs[0.05][1]
    with np.load(out / "timeseries.npz", allow_pickle=False) as z:
        x = z["x1"][-128 * 16:]
        th = z["theta1"][-128 * 16:]
    ph = 2 * np.pi * th / (2 * np.pi / GEAR.z1)
    dft = 2 * abs(np.mean((x - x.mean()) * np.exp(-1j * ph)))
    # the DFT against the mesh position (the regulated speed varies by 0.2 % p-p) over the last
    # 16 cycles, the fit over all 19 steady cycles of a response still settling: measured 1.3e-4
    assert s["displacements"]["x1"]["mesh_order_amplitudes"][0] == pytest.approx(dft, rel=2e-3)


def test_axial_bearing_stiffness_opens_the_y_z_orbit(tmp_path):
    s, _ = run(tmp_path, "--k-bearing-z", "2.5e8", "--no-plots")
    assert s["parameters"]["k_bearing_z"] == 2.5e8
    f = s["paper_findings"]["gear1"]
    # y and z now respond through different bearings (measured 0.957, as the library's test)
    assert f["correlation_y_z"] < 0.99 and not f["y_z_orbit_degenerate"]


def test_bearing_offsets_open_the_y_z_orbit_and_give_each_bearings_load(tmp_path):
    """The paper case (mu = 0.05, equal bearings) with the pinion L/4 towards its bearing B
    and the gear overhung 0.09 m beyond its bearing A (span 0.12 m): the y-z orbits open
    (the mesh's tilting moments act on y through the coupled bearings; docs/theory-3d.md
    section 6), and the summary gives the radial loads of each bearing: their means add up
    to the gear's, equal the lever rule of the model's statics, and the textbook references
    are the lever rule of the helical force components, computed here from the geometry."""
    s, out = run(tmp_path, "--bearing-offset1", "0.03", "--bearing-offset2", "-0.09", "--no-plots")
    assert s["parameters"]["bearing_offset1"] == 0.03 and s["parameters"]["bearing_offset2"] == -0.09
    for g in ("gear1", "gear2"):
        f = s["paper_findings"][g]
        assert abs(f["correlation_y_z"]) < 0.99 and not f["y_z_orbit_degenerate"]
    b = s["bearing_loads"]
    assert set(BEARINGS) <= set(b)                       # the earlier keys stay
    a = GEAR.working_pressure_angle
    rw = {1: GEAR.base_radius1 / math.cos(a), 2: GEAR.base_radius2 / math.cos(a)}
    ft = T1 / rw[1]
    fr, fa = ft * math.tan(a), ft * math.tan(GEAR.base_helix_angle) / math.cos(a)
    for g, e, sign in ((1, 0.03, -1.0), (2, -0.09, 1.0)):
        for c in ("F_t", "F_r"):
            # the bearings' loads add up to the gear's (the lever rule is linear: means too)
            assert b[f"{c}A{g}"]["mean"] + b[f"{c}B{g}"]["mean"] == pytest.approx(b[f"{c}{g}"]["mean"], rel=1e-9)
            for k in "AB":
                # the dynamic means equal the statics averaged over the mesh phases (the 0.1 % of
                # the gear's bearing loads above; relative to the gear's largest static force)
                assert b[f"{c}{k}{g}"]["relative_deviation_from_static_model"] < 1e-3
        # textbook lever rule, moments about the other bearing: bearing A at -L/2 - e, B at
        # L/2 - e; the pinion's bearings carry -F_t, -F_r and the moment +F_a r_w1 about the
        # tangential axis (the gear's the opposite forces, +F_a r_w2), which loads B radially
        # by +M/L and A by -M/L (right-handed (radial, tangential, axial) axes)
        za, zb = -0.06 - e, 0.06 - e
        m_t = fa * rw[g]
        expected = {"F_tA": sign * ft * zb / 0.12, "F_tB": -sign * ft * za / 0.12,
                    "F_rA": (sign * fr * zb - m_t) / 0.12, "F_rB": (-sign * fr * za + m_t) / 0.12}
        for k, v in expected.items():
            assert b[f"{k}{g}"]["static_textbook"] == pytest.approx(v, rel=1e-12, abs=1e-9 * ft), (k, g)
    assert b["F_resB1"]["mean"] > b["F_resA1"]["mean"]    # the pinion's near bearing carries more
    with np.load(out / "timeseries.npz") as z:
        assert {"bearing_F_tA1", "bearing_F_rB2", "bearing_F_resA2", "bearing_F_xB1", "bearing_F_yA1"} <= set(z.files)


def test_table_option_rebuilds_the_3d_table_from_the_recorded_gear(tmp_path):
    from gearmodel.load_sharing import MeshOptions
    from gearmodel.simulation3d import table_digest

    tab = tmp_path / "t.npz"
    assert main(["table", "--out", str(tab), "--phases", "64", "--slices", "16"]) == 0
    s, _ = run(tmp_path, "--table", str(tab), "--no-plots")
    assert s["table_hash"] == table_digest(d3.mesh_table_3d(options=MeshOptions(n_phase=64, n_slices=16)))


@pytest.mark.parametrize("argv,needle", [
    (["--model", "4d"], "--model"),
    (["--model", "3d", "--k-bearing-z", "-1"], "k-bearing-z"),
    (["--model", "3d", "--bearing-span", "nan"], "bearing-span"),
    (["--k-bearing-x", "1e8"], "--model 3d"),
    (["--lock-tilt"], "--model 3d"),
    (["--bearing-offset1", "0.01"], "--model 3d"),
    (["--model", "3d", "--bearing-offset2", "0.13"], "bearing_offset2=0.13 m is outside the allowed range"),
    (["--model", "3d", "--bearing-offset1", "x"], "bearing-offset1"),
    (["--model", "3d", "--backlash", "1e-4"], "--backlash needs --model paper-6dof"),  # was silently ignored
])
def test_bad_model_options_exit_2_with_one_line(tmp_path, capsys, argv, needle):
    try:
        code = main(["simulate", "--duration", "0.05", "--out", str(tmp_path / "o"), *argv])
    except SystemExit as exc:   # argparse errors
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and needle in err
    assert not (tmp_path / "o").exists()


def test_default_model_is_the_paper_6dof(tmp_path):
    out = tmp_path / "o"
    assert main(["simulate", "--duration", "0.05", "--out", str(out), "--no-plots"]) == 0
    s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    assert "bearing_loads" not in s and "x1" not in s["displacements"] and "y1" in s["displacements"]


def test_mesh_order_amplitudes_of_an_analytic_signal():
    p = np.linspace(0.0, 7.3, 4001)          # not a whole number of cycles
    y = 3.0 + 2.0 * np.cos(2 * np.pi * p + 0.4) + 0.5 * np.sin(4 * np.pi * p + 0.3)
    np.testing.assert_allclose(mesh_order_amplitudes(y, p), [2.0, 0.5, 0.0], atol=1e-12)


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self):
        return self.now


@pytest.mark.parametrize("tty", [False, True])
def test_progress_line_every_interval(tty):
    stream = io.StringIO()
    stream.isatty = lambda: tty
    clock = _Clock()
    p = Progress(10.0, stream, interval=5.0, clock=clock)
    for k in range(1, 13):                   # 1 s of wall time per simulated second
        clock.now = float(k)
        p.update(float(k) * 10.0 / 12)
    p.close()
    text = stream.getvalue()
    if tty:   # rewritten in place, one final newline
        assert text.count("\r") == 2 and text.endswith("\n") and text.count("\n") == 1
    else:     # one line per 5 s: at 5 s and 10 s
        lines = text.splitlines()
        assert len(lines) == 2 and "\r" not in text
        assert "4.167 of 10 s simulated (42 %)" in lines[0] and "about 7 s left" in lines[0]
    quiet = io.StringIO()
    short = Progress(10.0, quiet, interval=5.0, clock=_Clock())
    short.update(10.0)
    short.close()
    assert quiet.getvalue() == ""           # runs shorter than the interval print nothing
