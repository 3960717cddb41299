"""Verification of the 3-D helical-pair model (gearmodel.dynamics3d).

Expected numbers come from outside the code under test: the paper's 6-DOF model
(gearmodel.dynamics) in the limit mu = 0 with the tilts locked, a direct sum over the
slices of the load-sharing result (gearmodel.load_sharing.load_distribution), textbook
helical force components, explicit rigid-body kinematics of the contact points, an
eigen-analysis against the spectrum of an impulse response, the first law, and an
adaptive reference integrator (scipy DOP853).
"""
import math

import numpy as np
import pytest

from gearmodel import dynamics3d as d3
from gearmodel.geometry import GearPair
from gearmodel.load_sharing import MeshOptions, load_distribution

GEAR = GearPair()
SMALL = MeshOptions(n_phase=64, n_slices=16)
KICK = np.array([1e-3, 2e-3, -1e-3, 0.02, -0.01, 0.02, -1e-3, 1e-3, 2e-3, 0.01, 0.02, 0.0])


def synthetic_table(k=8e8, n_phase=256, mus=(0.0, 0.1, 0.3), rho=None, z=0.0):
    """A 3-D table of the paper's gear with constant stiffness k, the load centre fixed at
    (rho, z) (default: the pitch point, mid-face) and no friction factors."""
    ph = np.arange(n_phase) / n_phase
    rep = lambda a: np.tile(a, (len(mus), 1))  # noqa: E731
    zero = np.zeros(n_phase)
    sc = {"z1": GEAR.z1, "z2": GEAR.z2, "base_radius1": GEAR.base_radius1, "base_radius2": GEAR.base_radius2,
          "base_helix_angle": GEAR.base_helix_angle, "path_length": GEAR.path_length, "face_width": GEAR.face_width,
          "rho_pitch": GEAR.rho_pitch, "working_pressure_angle": GEAR.working_pressure_angle, "torque_nominal": 1000.0}
    return d3.MeshTable3D(phase=ph, mu=np.array(mus), k_mesh=rep(zero + k),
                          centre_rho=rep(zero + (GEAR.rho_pitch if rho is None else rho)), centre_z=rep(zero + z),
                          fric_n=rep(zero), fric_l1=rep(zero), fric_l2=rep(zero), fric_z=rep(zero), scalars=sc,
                          gear=GEAR.to_dict())


@pytest.fixture(scope="module")
def small_table():
    return d3.mesh_table_3d(options=SMALL)


@pytest.fixture(scope="module")
def paper_table():
    return d3.mesh_table_3d()


def mesh_amplitude(sig, per_cycle):
    """Amplitude of the mesh-frequency harmonic of a signal sampled per_cycle times per
    mesh cycle over a whole number of cycles (one DFT bin: exact for that harmonic)."""
    s = np.asarray(sig) - np.mean(sig)
    return 2.0 * abs(np.sum(s * np.exp(-2j * np.pi * np.arange(s.size) / per_cycle))) / s.size


# ----------------------------------------------------------------------------- parameters
@pytest.mark.parametrize("name,value", [("m1", 0.0), ("Jd1", -1.0), ("k_bearing_x", 0.0), ("c_bearing_z", -1.0),
                                        ("k_tilt", float("nan")), ("bearing_span", 0.0), ("mu", 0.6),
                                        ("lock_tilt", 1), ("omega1", 0.0), ("bearing_offset1", 0.1201),
                                        ("bearing_offset2", float("inf"))])
def test_bad_parameters_raise_naming_the_parameter(name, value):
    with pytest.raises(ValueError, match=name):
        d3.Parameters3D(**{name: value})


def test_tilt_defaults_are_two_bearings_at_half_the_span():
    # a rigid body on two springs k/2 at +-L/2: rocking stiffness 2 (k/2) (L/2)^2
    p = d3.Parameters3D(bearing_span=0.2)
    assert p.bearing_stiffness()[3] == pytest.approx(2 * (5e8 / 2) * 0.1 ** 2, rel=1e-15)
    assert p.bearing_damping()[4] == pytest.approx(2 * (1.53e4 / 2) * 0.1 ** 2, rel=1e-15)


def _two_bearing_matrix(kx, ky, kz, span, e):
    """Stiffness (6 x 6) about the body centre of two bearings, each with half of kx, ky
    along x, y at z_A = -L/2 - e, z_B = L/2 - e, and the axial kz: from the displacement of
    the bearing point, u + psi x (z_j e_z) (small rotations), summed as V = sum k/2 |d|^2."""
    k = np.zeros((6, 6))
    k[2, 2] = kz
    for zj in (-span / 2 - e, span / 2 - e):
        t = np.zeros((2, 6))           # (d_x, d_y) of the bearing point per DOF
        for i in range(6):
            q = np.zeros(6)
            q[i] = 1.0
            d = q[0:3] + np.cross(np.array([q[3], q[4], q[5]]), np.array([0.0, 0.0, zj]))
            t[:, i] = d[0:2]
        k += t.T @ np.diag([kx / 2, ky / 2]) @ t
    return k


@pytest.mark.parametrize("e", [0.0, 0.03, -0.09, 0.12])
def test_bearing_matrices_are_two_bearings_off_the_body_centre(e):
    # k_x = k_y (the default tilting stiffness k_bearing (L/2)^2 takes k_y for both tilts)
    p = d3.Parameters3D(bearing_offset1=e, bearing_offset2=-0.5 * e, k_bearing_z=3e8)
    kb, cb = p.bearing_matrices()
    np.testing.assert_allclose(kb[:6, :6], _two_bearing_matrix(5e8, 5e8, 3e8, 0.12, e), rtol=1e-14, atol=1e-6)
    np.testing.assert_allclose(kb[6:, 6:], _two_bearing_matrix(5e8, 5e8, 3e8, 0.12, -0.5 * e), rtol=1e-14, atol=1e-6)
    np.testing.assert_allclose(cb[:6, :6], _two_bearing_matrix(1.53e4, 1.53e4, 1.53e4, 0.12, e), rtol=1e-14,
                               atol=1e-12)
    assert np.all(kb[:6, 6:] == 0.0)
    if e == 0.0:   # at mid-span: today's diagonal, bit for bit
        assert np.array_equal(kb, np.diag(np.tile(p.bearing_stiffness(), 2)))
    # an explicit k_tilt is the pair's tilting stiffness about its mid-span: the body-centre
    # matrix is its rigid transfer by e, positive definite for any e (smallest tilting
    # eigenvalue of the 2 x 2 block at least k_tilt k/(k + k_tilt + k e^2))
    soft = d3.Parameters3D(k_tilt=1e3, bearing_offset1=e).bearing_matrices()[0]
    assert np.linalg.eigvalsh(soft[:5, :5]).min() > 0.0
    assert soft[4, 4] - soft[0, 4] ** 2 / soft[0, 0] == pytest.approx(1e3, rel=1e-6)


# ----------------------------------------------------------------------------- the table
def test_table_centre_and_moments_equal_a_direct_sum_over_the_slices(small_table):
    from gearmodel.mesh_table import mesh_stiffness_table
    base = mesh_stiffness_table(options=SMALL)   # the same load sharing: identical rows
    for name in ("k_mesh", "fric_n", "fric_l1", "fric_l2"):
        assert np.array_equal(getattr(small_table, name), getattr(base, name))
    cb = math.cos(GEAR.base_helix_angle)
    ds = GEAR.face_width / SMALL.n_slices
    for j in (0, 21, 50):
        for i_mu in (0, 4):
            mu = float(small_table.mu[i_mu])
            ld = load_distribution(GEAR, float(small_table.phase[j]), 1000.0, mu, SMALL)
            n_i = ld["f"] * ld["weight"] * ds / cb          # normal force of each contact element
            rho, z = ld["rho1"], ld["face"] - GEAR.face_width / 2
            s = np.sign(rho - GEAR.rho_pitch)
            f = n_i.sum()
            direct = {"centre_rho": np.sum(n_i * rho) / f, "centre_z": np.sum(n_i * z) / f,
                      "fric_n": np.sum(s * n_i) / f, "fric_l1": np.sum(s * n_i * rho) / f,
                      "fric_l2": np.sum(s * n_i * (GEAR.path_length - rho)) / f, "fric_z": np.sum(s * n_i * z) / f}
            for name, v in direct.items():
                # the single-phase solve stops its Hertz fixed point (converged to 1e-12 change)
                # at another iteration than the whole-table solve
                assert getattr(small_table, name)[i_mu, j] == pytest.approx(v, rel=1e-9, abs=1e-12 * GEAR.face_width)
    # the centre lies on the active path and within the face width
    assert np.all((small_table.centre_rho > GEAR.rho_start) & (small_table.centre_rho < GEAR.rho_end))
    assert np.all(np.abs(small_table.centre_z) < GEAR.face_width / 2)


# ----------------------------------------------------------------------------- the 6-DOF limit
def test_zero_mu_and_locked_tilts_reproduce_the_paper_6dof_model():
    from gearmodel import dynamics as dy
    from gearmodel.mesh_table import mesh_stiffness_table
    p3 = d3.Parameters3D(mu=0.0, lock_tilt=True)
    m = d3.prepare(d3.mesh_table_3d(options=SMALL), p3)
    pm = dy.prepare(mesh_stiffness_table(options=SMALL), p3.to_6dof())
    paper = [d3.STATE_NAMES.index(n) for n in dy.STATE_NAMES[:6]]
    sel = paper + [d3.N_DOF + i for i in paper] + [24]
    x3, x6 = d3.static_equilibrium(m), dy.static_equilibrium(pm)
    assert np.array_equal(x3[sel], x6)
    x3[d3.N_DOF + 1] += 1e-3          # the same kick in y1
    x6[6] += 1e-3
    T2 = dy.mean_load_torque(pm, 1000.0)
    dt = pm.pitch / p3.omega1 / 32
    a, b = [], []
    for _ in range(64):
        x3 = d3.advance(m, x3, dt, 1000.0, T2, max_step=pm.h_max, omega_ref=p3.omega1)
        x6 = dy.advance(x6, 0.0, dt, 1000.0, T2, pm, omega_ref=p3.omega1)
        a.append(x3)
        b.append(x6)
    a, b = np.array(a), np.array(b)
    # the off-line-of-action motion and the tilts are not excited at all
    assert np.all(a[:, [i for i in range(24) if i not in sel]] == 0.0)
    d_3, d_6 = d3.outputs(m, a)["dte"], dy.mesh_outputs(b, pm)["dte"]
    # same scheme and step; the step matrices agree to 1e-14 (different sizes of the block
    # exponentials), amplified over 256 steps (the bound of the fused-vs-textbook test)
    assert np.max(np.abs(d_3 - d_6)) < 1e-9 * np.std(d_6)
    assert np.max(np.abs(a[:, sel[:12]] - b[:, :12]) / np.abs(b[:, :12]).max(axis=0)) < 1e-9


# ----------------------------------------------------------------------------- statics and bearing loads
@pytest.mark.parametrize("lock", [False, True])
def test_static_bearing_loads_equal_the_textbook_helical_force_components(lock):
    m = d3.prepare(synthetic_table(), d3.Parameters3D(mu=0.0, lock_tilt=lock))
    tb = d3.helical_force_components(m, 1000.0)
    loads = d3.to_gear_frame(m, d3.bearing_loads(m, d3.static_equilibrium(m)))
    # the load on the pinion's bearings: against the mesh force, pushed away from the gear
    pinion = [-tb["F_t"], -tb["F_r"], -tb["F_a"], tb["M_a1"], 0.0]
    gear = [tb["F_t"], tb["F_r"], tb["F_a"], tb["M_a2"], 0.0]
    scale = tb["F_t"]
    np.testing.assert_allclose(loads[0, :3], pinion[:3], rtol=1e-13, atol=1e-12 * scale)
    np.testing.assert_allclose(loads[1, :3], gear[:3], rtol=1e-13, atol=1e-12 * scale)
    np.testing.assert_allclose(loads[0, 3:], pinion[3:], rtol=1e-13, atol=1e-12 * tb["M_a1"])
    np.testing.assert_allclose(loads[1, 3:], gear[3:], rtol=1e-13, atol=1e-12 * tb["M_a2"])


@pytest.mark.parametrize("lock", [False, True])
def test_static_bearing_reactions_equal_the_lever_rule_of_the_textbook_forces(lock):
    """Pinion L/4 towards bearing B, gear overhung 0.09 m (beyond its bearing A, span
    0.12 m): the static reactions of each bearing equal the textbook lever rule of a shaft
    on two bearings with the helical force components at the pitch point (the axial force's
    moment F_a r_w from its arm r_w), all computed here from the geometry."""
    e1, e2 = 0.03, -0.09
    m = d3.prepare(synthetic_table(), d3.Parameters3D(mu=0.0, lock_tilt=lock, bearing_offset1=e1,
                                                      bearing_offset2=e2))
    react = d3.reactions_to_gear_frame(m, d3.bearing_reactions(m, d3.bearing_loads(m, d3.static_equilibrium(m))))
    a = GEAR.working_pressure_angle
    rw1, rw2 = GEAR.base_radius1 / math.cos(a), GEAR.base_radius2 / math.cos(a)
    ft = 1000.0 / rw1
    fr, fa = ft * math.tan(a), ft * math.tan(GEAR.base_helix_angle) / math.cos(a)
    e_t, e_r, e_z = np.array([-math.sin(a), math.cos(a), 0.0]), np.array([math.cos(a), math.sin(a), 0.0]), np.eye(3)[2]
    span = 0.12
    # the mesh force on each gear at its pitch point (pinion pushed away from the gear)
    for gi, (force, point, e) in enumerate(((-(ft * e_t + fr * e_r + fa * e_z), rw1 * e_r, e1),
                                            (ft * e_t + fr * e_r + fa * e_z, -rw2 * e_r, e2))):
        z_a = -span / 2 - e                                   # bearing A, from the gear centre
        m_a = np.cross(point - z_a * e_z, force)               # moment about bearing A
        r_b = -np.cross(e_z, m_a) / span                       # moments about A: L e_z x R_B = (M_A)_transverse
        r_a = force - fa * np.sign(force[2]) * e_z - r_b       # the rest of the transverse force
        for bi, r in enumerate((r_a, r_b)):
            np.testing.assert_allclose(react[gi, bi], [r @ e_t, r @ e_r], rtol=0, atol=1e-12 * ft)
    assert abs(react[0, 1, 0]) > 2.9 * abs(react[0, 0, 0])     # the pinion's near bearing takes 3/4 of F_t


def test_static_bearing_loads_with_the_load_centre_and_friction(small_table):
    # the table's load centre and friction: forces and moments of the slices' resultant
    p = d3.Parameters3D(mu=0.05)
    m = d3.prepare(small_table, p)
    j = 13
    th = float(m.phase[j]) * m.pitch
    loads = d3.bearing_loads(m, d3.static_equilibrium(m, theta1=th))
    cb, sb = m.cb, m.sb
    rw = {k: float(m.rows[k][j]) for k in m.rows}
    f = 1000.0 / (m.rb1 * cb + p.mu * rw["fric_l1"])             # pinion torque balance
    # forces at P = T1 + rho e_y + z e_z; pinion centre O1 = T1 - r_b1 e_x
    arm1 = np.array([m.rb1, rw["centre_rho"], rw["centre_z"]])
    n = np.array([0.0, cb, sb])
    m_mesh = np.cross(arm1, -f * n)
    expected = [p.mu * f * rw["fric_n"], -f * cb, -f * sb, m_mesh[0], m_mesh[1] + p.mu * f * rw["fric_z"]]
    np.testing.assert_allclose(loads[0], expected, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(loads[0, :3], -loads[1, :3], rtol=1e-13)


# ----------------------------------------------------------------------------- friction power
def test_friction_power_equals_the_sum_of_mu_N_vs_over_the_contact_lines(small_table):
    p = d3.Parameters3D(mu=0.05)
    m = d3.prepare(small_table, p)
    j = 37
    x = d3.static_equilibrium(m, theta1=float(m.phase[j]) * m.pitch)
    f = d3.outputs(m, x)["F_mesh"][0]
    ld = load_distribution(GEAR, float(m.phase[j]), 1000.0, 0.05, SMALL)
    n_i = ld["f"] * ld["weight"] / ld["f"].dot(ld["weight"]) * f     # the dynamic F over the slices
    rho, z = ld["rho1"], ld["face"] - GEAR.face_width / 2
    w1, w2 = x[d3.N_DOF + 5], x[d3.N_DOF + 11]
    vs = w1 * rho - w2 * (GEAR.path_length - rho)                   # sliding velocity, rigid rotation
    expected = np.sum(p.mu * n_i * np.abs(vs))
    assert expected > 0
    assert d3.outputs(m, x)["friction_power"][0] == pytest.approx(expected, rel=1e-9)
    # with every body velocity: friction s mu N e_x on the pinion at P_i, its opposite on the gear,
    # the velocities of the material points from explicit rigid-body kinematics
    x[d3.N_DOF:2 * d3.N_DOF] += KICK
    n_i *= d3.outputs(m, x)["F_mesh"][0] / f                        # the kick changes F (mesh damping)
    v = x[d3.N_DOF:2 * d3.N_DOF]
    o1 = np.array([-GEAR.base_radius1, 0.0, 0.0])
    o2 = np.array([GEAR.base_radius2, GEAR.path_length, 0.0])
    om1 = np.array([v[3], v[4], v[5]])                               # pinion spin about +z
    om2 = np.array([v[9], v[10], -v[11]])                            # gear spin about -z
    s = np.sign(rho - GEAR.rho_pitch)
    power = 0.0
    for k in range(rho.size):
        pt = np.array([0.0, rho[k], z[k]])
        v1 = v[0:3] + np.cross(om1, pt - o1)
        v2 = v[6:9] + np.cross(om2, pt - o2)
        power -= s[k] * p.mu * n_i[k] * (v1[0] - v2[0])
    assert d3.outputs(m, x)["friction_power"][0] == pytest.approx(power, rel=1e-9)


# ----------------------------------------------------------------------------- modes
def test_natural_frequencies_match_impulse_response_peaks():
    p = d3.Parameters3D(mu=0.0, contact_loss=False, c_bearing=1e3, c_tilt=1.0, k_bearing_x=3e8, k_bearing_z=4e8)
    m = d3.prepare(synthetic_table(), p)
    fn = d3.natural_frequencies(m)
    x0 = np.zeros(d3.N_STATE)
    rng = np.random.default_rng(1)
    x0[d3.N_DOF:2 * d3.N_DOF] = rng.standard_normal(d3.N_DOF) / np.sqrt(m.mass)   # every mode about equally
    dt, nf = 1e-4, 2 ** 18
    xs = d3.simulate(m, x0, dt, 8000, 0.0, 0.0)
    f = np.fft.rfftfreq(nf, dt)
    peaks = set()
    for i in range(d3.N_DOF, 2 * d3.N_DOF):
        y = xs[:, i] - xs[:, i].mean()
        s = np.abs(np.fft.rfft(y * np.hanning(y.size), nf)) ** 2
        peaks |= {f[k] for k in range(2, f.size - 1) if s[k] > s[k - 1] and s[k] >= s[k + 1] and s[k] > 1e-3 * s.max()}
    peaks = np.array(sorted(peaks))
    distinct = np.unique(np.round(fn[fn > 1.0], 3))
    assert distinct.size >= 8
    for fe in distinct:
        # 0.8 s record, Hann window, zero-padded: a peak lies within a fraction of the 1.25 Hz bin
        assert np.min(np.abs(peaks - fe)) / fe < 0.002, (fe, peaks)


# ----------------------------------------------------------------------------- energy
def test_energy_balance_with_friction(small_table):
    p = d3.Parameters3D(mu=0.05)
    m = d3.prepare(small_table, p)
    T2 = d3.mean_load_torque(m, 1000.0)
    x0 = d3.static_equilibrium(m)
    x0[d3.N_DOF:2 * d3.N_DOF] += KICK
    n, h = d3.internal_step(m, m.pitch / p.omega1 / 8)
    xs = d3.simulate(m, x0, h, 8 * n * 6 + 1, 1000.0, T2, omega_ref=p.omega1)    # odd count: Simpson
    t = np.arange(xs.shape[0]) * h
    eb = d3.energy_balance(m, t, xs, 1000.0, d3.load_torque(m, xs, T2, p.omega1))
    assert eb["W_friction"] > 0 and eb["W_bearing"] > 0 and eb["W_mesh_damping"] > 0
    assert eb["relative_residual"] < 1e-4   # measured 3.5e-6


def test_energy_balance_without_friction_counts_the_moving_load_centre(small_table):
    # mu = 0: only damping dissipates; the stiffness variation and the moving load centre do
    # work on the mesh spring. The residual is the second-order error of booking that work
    # (trapezoidal integrand, exact increments): 6.0e-3, 1.6e-3, 3.8e-4, 7.5e-5 of the
    # dissipation at 1, 1/2, 1/4, 1/8 of the step of the friction case; here 1/16.
    p = d3.Parameters3D(mu=0.0, c_mesh=2e3)
    m = d3.prepare(small_table, p)
    T2 = d3.mean_load_torque(m, 1000.0)
    x0 = d3.static_equilibrium(m)
    x0[d3.N_DOF:2 * d3.N_DOF] += KICK
    n, h = d3.internal_step(m, m.pitch / p.omega1 / 8)
    xs = d3.simulate(m, x0, h / 16, 8 * n * 4 * 16 + 1, 1000.0, T2)
    t = np.arange(xs.shape[0]) * (h / 16)
    eb = d3.energy_balance(m, t, xs, 1000.0, T2)
    assert eb["W_friction"] == 0.0
    assert abs(eb["W_param"]) > 0.2 * eb["dissipation"]   # not negligible: the balance needs it
    assert eb["relative_residual"] < 1e-4


# ----------------------------------------------------------------------------- integrator
def _stepper_and_dop853(table, p: "d3.Parameters3D", periods: int):
    """The stepper and the DOP853 reference over ``periods`` mesh periods at 32 steps each, from
    the state after as many settling periods: (model, stepper states, reference states, start, dt, T2)."""
    m = d3.prepare(table, p)
    T2 = d3.mean_load_torque(m, 1000.0)
    dt = m.pitch / p.omega1 / 32
    x = d3.simulate(m, d3.static_equilibrium(m), dt, periods * 32, 1000.0, T2, omega_ref=p.omega1)[-1]
    xs = d3.simulate(m, x, dt, periods * 32, 1000.0, T2, omega_ref=p.omega1)
    ref = d3.reference_solution(m, x, np.arange(xs.shape[0]) * dt, 1000.0, T2, omega_ref=p.omega1)
    return m, xs, ref, x, dt, T2


def test_stepper_matches_the_dop853_reference(small_table):
    p = d3.Parameters3D(mu=0.05)
    m, xs, ref, x, dt, T2 = _stepper_and_dop853(small_table, p, 10)
    for name, i in (("dte", None), ("x1", 0), ("psi_y1", 4)):
        a = d3.outputs(m, xs)["dte"] if i is None else xs[:, i]
        r = d3.outputs(m, ref)["dte"] if i is None else ref[:, i]
        # the 6-DOF stepper's requirement: 0.5 % of the fluctuation RMS
        assert np.sqrt(np.mean((a - r) ** 2)) < 0.005 * np.std(r), name
    again = d3.simulate(m, x, dt, 10 * 32, 1000.0, T2, omega_ref=p.omega1)
    assert np.array_equal(again, xs)   # deterministic: a fixed sequence of operations


# ----------------------------------------------------------------------------- friction off the line of action
def test_off_line_of_action_response_at_the_mesh_frequency_grows_with_mu(small_table):
    amp = {}
    for mu in (0.0, 0.05, 0.1):
        p = d3.Parameters3D(mu=mu)
        m = d3.prepare(small_table, p)
        T2 = d3.mean_load_torque(m, 1000.0)
        dt = m.pitch / p.omega1 / 16
        xs = d3.simulate(m, d3.static_equilibrium(m), dt, 30 * 16, 1000.0, T2, omega_ref=p.omega1)[-20 * 16:]
        amp[mu] = mesh_amplitude(xs[:, 0], 16)
    assert amp[0.0] == 0.0          # nothing else acts along x
    assert amp[0.05] > 0.0
    # the x excitation is mu' F fric_n, linear in mu (He, Gunda & Singh 2007: the off-line-of-action
    # response grows with mu); F and fric_n change little with mu, hence a ratio near 2
    assert 1.7 < amp[0.1] / amp[0.05] < 2.3


def test_paper_case_orbits_and_bearing_load_means(paper_table):
    p = d3.Parameters3D(mu=0.05)
    m = d3.prepare(paper_table, p)
    T2 = d3.mean_load_torque(m, 1000.0)
    dt = m.pitch / p.omega1 / 32
    xs = d3.simulate(m, d3.static_equilibrium(m), dt, 40 * 32, 1000.0, T2, omega_ref=p.omega1)[-20 * 32:]
    s = d3.steady_summary(m, xs)
    static = np.mean([d3.bearing_loads(m, d3.static_equilibrium(m, theta1=ph * m.pitch)) for ph in m.phase], axis=0)
    # the dynamic means equal the phase average of the static loads (measured 2e-6 of the largest component)
    assert np.all(np.abs(s["bearing_mean"] - static) <= 1e-3 * np.abs(static).max(axis=1, keepdims=True))
    # the transverse orbit (x off, y along the line of action) is a loop, not a line
    assert abs(s["corr_xy1"]) < 0.99 and abs(s["corr_xy2"]) < 0.99
    assert mesh_amplitude(xs[:, 0], 32) > 0.5 * mesh_amplitude(xs[:, 1], 32)
    # with equal y and z bearings at the body centre y and z respond to the same force F n:
    # z = tan(beta_b) y exactly, in this model as in the paper's (docs/theory-3d.md)
    assert s["corr_yz1"] > 1.0 - 1e-9
    mz = d3.prepare(paper_table, p.replace(k_bearing_z=2.5e8))
    xz = d3.simulate(mz, d3.static_equilibrium(mz), dt, 40 * 32, 1000.0, d3.mean_load_torque(mz, 1000.0),
                     omega_ref=p.omega1)[-20 * 32:]
    assert d3.steady_summary(mz, xz)["corr_yz1"] < 0.99


# ----------------------------------------------------------------------------- a gear off its bearings' mid-span
def test_energy_balance_with_the_gears_off_mid_span(small_table):
    # the coupled bearing matrices: 1/2 q^T K_b q stored, qdot^T C_b qdot dissipated
    p = d3.Parameters3D(mu=0.05, bearing_offset1=0.03, bearing_offset2=-0.09)
    m = d3.prepare(small_table, p)
    assert m.coupled
    T2 = d3.mean_load_torque(m, 1000.0)
    x0 = d3.static_equilibrium(m)
    # a static equilibrium of every bearing DOF: the net generalised force is round-off of the mesh force
    net = d3.rhs(m, x0, 1000.0, T2, p.omega1)[d3.N_DOF:2 * d3.N_DOF] * m.mass
    assert np.abs(net[list(d3.BEARING_DOFS)]).max() < 1e-12 * np.abs(d3.generalised_forces(m, x0)["Q_mesh"]).max()
    x0[d3.N_DOF:2 * d3.N_DOF] += KICK
    n, h = d3.internal_step(m, m.pitch / p.omega1 / 8)
    xs = d3.simulate(m, x0, h, 8 * n * 6 + 1, 1000.0, T2, omega_ref=p.omega1)
    eb = d3.energy_balance(m, np.arange(xs.shape[0]) * h, xs, 1000.0, d3.load_torque(m, xs, T2, p.omega1))
    assert eb["relative_residual"] < 1e-4   # the bound of the mid-span test


def test_stepper_matches_the_dop853_reference_off_mid_span(small_table):
    # the stepper's linear part (K_b in A) against rhs (K_b q applied directly)
    p = d3.Parameters3D(mu=0.05, bearing_offset1=0.03, bearing_offset2=-0.09)
    _, xs, ref, _, _, _ = _stepper_and_dop853(small_table, p, 5)
    for name, i in (("y1", 1), ("psi_x1", 3), ("x2", 6)):
        # the 6-DOF stepper's requirement: 0.5 % of the fluctuation RMS
        assert np.sqrt(np.mean((xs[:, i] - ref[:, i]) ** 2)) < 0.005 * np.std(ref[:, i]), name


def test_gear_off_mid_span_opens_the_y_z_orbit(paper_table):
    """The y-z orbit of the paper case (mu = 0.05, the paper's equal bearings 5e8 N/m in x, y
    and z) is a line when each gear sits midway between its bearings: y and z then respond
    only to the one mesh force F n, through identical operators (the tilts do not feed back
    into translations), so z = tan(beta_b) y and the correlation is 1 to round-off. A gear
    off the mid-span (here the pinion at L/4 towards one bearing) couples y with the tilt
    psi_x, which the moving load centre's moment F a(phase) drives with its own time
    history, and x with psi_y (the axial force's moment): y no longer follows F alone and
    the orbit opens (measured correlation 0.68). The gear, still midway, keeps its line."""
    corr = {}
    for e1 in (0.0, 0.03):
        p = d3.Parameters3D(mu=0.05, bearing_offset1=e1)
        m = d3.prepare(paper_table, p)
        dt = m.pitch / p.omega1 / 32
        xs = d3.simulate(m, d3.static_equilibrium(m), dt, 30 * 32, 1000.0, d3.mean_load_torque(m, 1000.0),
                         omega_ref=p.omega1)[-10 * 32:]
        corr[e1] = d3.steady_summary(m, xs)
    assert abs(corr[0.0]["corr_yz1"] - 1.0) < 1e-9 and abs(corr[0.0]["corr_yz2"] - 1.0) < 1e-9
    assert abs(corr[0.03]["corr_yz1"]) < 0.99
    assert abs(corr[0.03]["corr_yz2"] - 1.0) < 1e-9
