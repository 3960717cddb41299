"""Quasi-static mesh model: compliance, load sharing, deformation, ISO 6336 check, convergence."""
import math

import numpy as np
import pytest

from gearmodel import iso6336
from gearmodel.compliance import (Material, beam_compliance, foundation_compliance, hertz_compliance,
                                  segmented_cantilever_compliance)
from gearmodel.deformation import deformation_along_path, reference_load
from gearmodel.friction import friction_direction, friction_power, sliding_velocity
from gearmodel.geometry import GearPair
from gearmodel.load_sharing import (MeshOptions, contact_grid, load_distribution, path_compliance,
                                    solve_load_sharing)
from gearmodel.mesh_table import mesh_stiffness_table
from gearmodel.tooth_profile import tooth_profile

PAPER = GearPair()
MAT = Material(PAPER.youngs_modulus, PAPER.poisson_ratio)


@pytest.fixture(scope="module")
def table():
    return mesh_stiffness_table()


def _mean_k(options, gear=PAPER):
    return mesh_stiffness_table(gear, options).k_mesh[0].mean()


# ---------------------------------------------------------------- compliance

@pytest.mark.parametrize("which", [1, 2])
def test_segmented_cantilever_equals_energy_method(which):
    # Two independent discretisations of the same beam mechanics (prismatic segments
    # with closed-form integrals vs Gauss quadrature of the energy): the segment error
    # is O(1/n^2) in the thickness variation, 3e-5 at 200 segments, so 2e-4 is a safe bound
    # and the halving test checks the convergence order.
    prof = tooth_profile(PAPER, which)
    rho = np.linspace(PAPER.rho_start, PAPER.rho_end, 9)
    if which == 2:
        rho = PAPER.path_length - rho
    c_nn, c_nf, _ = beam_compliance(prof, rho, MAT, n_gauss=200)
    s_nn, s_nf = segmented_cantilever_compliance(prof, rho, MAT, n_segments=200)
    assert np.max(np.abs(s_nn / c_nn - 1)) < 2e-4
    assert np.max(np.abs(s_nf / c_nf - 1)) < 2e-4
    e100 = np.max(np.abs(segmented_cantilever_compliance(prof, rho, MAT, 100)[0] / c_nn - 1))
    e400 = np.max(np.abs(segmented_cantilever_compliance(prof, rho, MAT, 400)[0] / c_nn - 1))
    assert e400 < e100 / 4


def test_uniform_cantilever_analytic_limit():
    # A prismatic beam of half thickness h and length L loaded at its free end by a
    # transverse unit force (alpha1 = 0, load at the centreline): bending L^3/(3EI) +
    # shear 1.2 L/(GA), exact (Timoshenko); this checks the energy integrals themselves.
    from gearmodel.tooth_profile import ToothProfile
    h = 3e-3
    prof = ToothProfile(y=np.array([0.0, 1.0]), h=np.array([h, h]), y_root=0.0, h_root=h, theta_root=0.05,
                        y_form=0.0, root_radius=0.0, base_radius=1.0, psi_b=0.0)
    # With r_b = 1 m and psi_b = 0, a contact at roll distance rho = 1e-6 m sits at
    # y_c = hypot(1, rho) on the centreline with alpha1 = 1e-6: a transverse end load.
    rho = np.array([1e-6])
    c_nn, _, parts = beam_compliance(prof, rho, MAT, n_gauss=64)
    y_c = math.hypot(1.0, 1e-6)
    I, A = (2 * h) ** 3 / 12, 2 * h
    assert parts["bending"][0] == pytest.approx(y_c ** 3 / (3 * MAT.beam_modulus * I), rel=1e-6)
    assert parts["shear"][0] == pytest.approx(1.2 * y_c / (MAT.shear_modulus * A), rel=1e-6)


def test_sainsot_reduces_to_published_formula():
    # For a normal load alone the quadratic form must equal Sainsot's printed expression
    # delta_f = cos^2(a_m)/E [L*(u/S)^2 + M*(u/S) + P*(1 + Q* tan^2 a_m)].
    from gearmodel.compliance import sainsot_coefficient
    prof = tooth_profile(PAPER, 1)
    rho = np.linspace(PAPER.rho_start, PAPER.rho_end, 5)
    c_nn, _ = foundation_compliance(prof, rho, MAT, PAPER.bore_radius(1))
    h_c, y_c, a1 = prof.contact_point(rho)
    u = (y_c - prof.root_radius) - h_c * np.tan(a1)
    s_f = 2 * prof.root_radius * prof.theta_root
    hf, tf = prof.root_radius / PAPER.bore_radius(1), prof.theta_root
    L, M, P, Q = (sainsot_coefficient(n, hf, tf) for n in "LMPQ")
    printed = np.cos(a1) ** 2 / PAPER.youngs_modulus * (L * (u / s_f) ** 2 + M * (u / s_f) + P * (1 + Q * np.tan(a1) ** 2))
    np.testing.assert_allclose(c_nn, printed, rtol=1e-12)
    # (The fit's published validity range is enforced by the library: test_sainsot_domain_is_enforced.)


def test_cornell_reduces_to_published_formula():
    # The older constant-coefficient formula (Weber / O'Donnell as printed by Cornell) for a
    # normal load alone, delta_f = (1 - nu^2) cos^2(a_m)/E [5.306 (u/H_f)^2
    # + 2 (1 - nu - 2 nu^2)/(1 - nu^2) (u/H_f) + 1.534 (1 + 0.4167 tan^2(a_m)/(1 + nu))],
    # H_f = 2 h_root, on the z1 = 20 pinion for which Sainsot's fit is refused.
    gear = GearPair(z1=20)
    prof = tooth_profile(gear, 1)
    rho = np.linspace(gear.rho_start, gear.rho_end, 5)
    c_nn, _ = foundation_compliance(prof, rho, MAT, gear.bore_radius(1), model="cornell")
    h_c, y_c, a1 = prof.contact_point(rho)
    u = (y_c - prof.root_radius) - h_c * np.tan(a1)
    H, nu, E = 2 * prof.h_root, PAPER.poisson_ratio, PAPER.youngs_modulus
    printed = (1 - nu ** 2) * np.cos(a1) ** 2 / E * (5.306 * (u / H) ** 2 + 2 * (1 - nu - 2 * nu ** 2) / (1 - nu ** 2)
                                                      * (u / H) + 1.534 * (1 + 0.4167 * np.tan(a1) ** 2 / (1 + nu)))
    np.testing.assert_allclose(c_nn, printed, rtol=1e-12)


def test_hertz_laws():
    f, L = 2.3e5, 0.05
    c = hertz_compliance(f, L, MAT, "nonlinear")
    force = f * L
    assert c * f == pytest.approx(1.275 * force ** 0.9 / (PAPER.youngs_modulus ** 0.9 * L ** 0.8), rel=1e-12)
    assert hertz_compliance(f, L, MAT, "linear") / L == pytest.approx(
        1 / (math.pi * PAPER.youngs_modulus * L / (4 * (1 - 0.09))), rel=1e-12)


# ---------------------------------------------------------------- load sharing

def test_load_sharing_equilibrium_and_compatibility():
    opts = MeshOptions()
    grid = contact_grid(PAPER, np.array([0.0, 0.37]), opts.n_slices)
    comp = path_compliance(PAPER, opts)
    sol = solve_load_sharing(PAPER, grid, comp, 1000.0, [0.0, 0.1], opts)
    w, ds = grid.weight, grid.slice_width
    for m, mu in enumerate([0.0, 0.1]):
        q = sol["q"][m]
        sgn = np.sign(grid.rho1 - PAPER.rho_pitch)
        torque = ds * np.sum(q * w * (PAPER.base_radius1 + sgn * mu / math.cos(PAPER.base_helix_angle) * grid.rho1), axis=(1, 2))
        np.testing.assert_allclose(torque, 1000.0, rtol=1e-12)
        # Compatibility: every contact deflects by the same mesh approach.
        act = w > 0
        delta = (q * sol["compliance"][m])[act]
        per_phase = np.broadcast_to(sol["delta_t"][m][:, None, None], q.shape)[act]
        np.testing.assert_allclose(delta, per_phase, rtol=1e-10)


def test_largest_load_near_pitch_point():
    d = load_distribution()
    xi_max = d["xi"][np.argmax(d["f"])]
    # The paper: highest load intensity at the pitch point (xi ~ 2.04). Contact points of
    # neighbouring slices are 0.023 apart in xi (64 slices); the maximum lies within two of
    # those spacings of the pitch point (observed 0.015).
    assert abs(xi_max - PAPER.xi_pitch) < 0.05
    # Normalised load has mean 1 over the contact length.
    assert np.sum(d["f_normalised"] * d["weight"]) * (PAPER.face_width / 64 / math.cos(PAPER.base_helix_angle)) \
        == pytest.approx(d["contact_length"], rel=1e-9)


def test_mu_zero_equals_frictionless_and_row_zero(table):
    opts = MeshOptions(mu_grid=(0.0,))
    alone = mesh_stiffness_table(PAPER, opts)
    np.testing.assert_array_equal(alone.k_mesh[0], table.k_mesh[0])
    np.testing.assert_array_equal(alone.ste[0], table.ste[0])
    assert np.all(table.fric_n[0] != 0)  # factors are load-weighted signs, mu-independent in form
    d = deformation_along_path(mu=0.0)
    np.testing.assert_array_equal(d["delta_mu"], d["delta_0"])
    assert d["jump"] == 0.0


def test_friction_sums_are_consistent(table):
    # |sum s N| <= sum N and the arms lie within the line of action.
    assert np.all(np.abs(table.fric_n) <= 1)
    D = table.scalars["path_length"]
    np.testing.assert_allclose(table.fric_l1 + table.fric_l2, table.fric_n * D, rtol=1e-12, atol=1e-15)


def test_friction_power_never_negative(table):
    # Per contact, from the kinematics of the pitch point (omega1 rho_C = omega2 (D - rho_C),
    # rolling without sliding there): v_s = (omega1 + omega2) (rho1 - rho_C), the friction
    # direction s = sgn(v_s) and the dissipation mu N |v_s|.
    w1 = 31.56
    w2 = w1 * PAPER.z1 / PAPER.z2
    rho = np.linspace(PAPER.rho_start, PAPER.rho_end, 301)
    v_exact = (w1 + w2) * (rho - PAPER.rho_pitch)
    v = sliding_velocity(PAPER, rho, w1)
    np.testing.assert_allclose(v, v_exact, rtol=0, atol=1e-12 * np.abs(v_exact).max())
    s = friction_direction(PAPER, rho)
    far = np.abs(v_exact) > 1e-9 * np.abs(v_exact).max()
    np.testing.assert_array_equal(s[far], np.sign(v_exact[far]))
    np.testing.assert_allclose(friction_power(PAPER, rho, 2.5e3, 0.1, w1), 0.1 * 2.5e3 * np.abs(v_exact),
                               rtol=0, atol=1e-9 * 2.5e2 * np.abs(v_exact).max())
    # From the table's factors: P = mu F (omega1 fric_l1 - omega2 fric_l2) = mu sum s N v_s >= 0.
    power = table.mu[:, None] * (w1 * table.fric_l1 - w2 * table.fric_l2)
    assert np.all(power >= -1e-12)
    assert np.all(power[1:] > 0)


def test_jump_sign_and_location():
    d = deformation_along_path(mu=0.1)
    ip = np.flatnonzero(np.abs(d["xi"] - PAPER.xi_pitch) < 1e-9)
    assert ip.size == 2
    dd = d["delta_mu"] - d["delta_0"]
    # Before the pitch point friction points toward the roots and lowers the deflection,
    # after it toward the tips and raises it; the jump is positive and sits at xi_C.
    assert np.all(dd[: ip[0] + 1] < 0) and np.all(dd[ip[1]:] > 0)
    assert d["jump"] > 0
    steps = np.abs(np.diff(d["delta_mu"]))
    assert np.argmax(steps) == ip[0]
    # Linear in mu: the jump doubles with mu (Hertz is unaffected by friction).
    d2 = deformation_along_path(mu=0.2)
    assert d2["jump"] == pytest.approx(2 * d["jump"], rel=1e-12)


def test_reference_load_basis():
    q = reference_load(PAPER, 1000.0)
    f_n = 1000.0 / (PAPER.base_radius1 * math.cos(PAPER.base_helix_angle))
    assert q * PAPER.transverse_contact_ratio * PAPER.face_width / math.cos(PAPER.base_helix_angle) \
        == pytest.approx(f_n, rel=1e-12)


# ---------------------------------------------------------------- ISO 6336 and convergence

def test_iso6336_method_b_arithmetic():
    # Method B by hand for the paper set: z_n = z / (cos^2 beta_b cos beta).
    zn1, zn2 = iso6336.virtual_teeth(PAPER)
    assert zn1 == pytest.approx(31 / (math.cos(PAPER.base_helix_angle) ** 2 * math.cos(PAPER.helix_angle)))
    q = 0.04723 + 0.15551 / zn1 + 0.25791 / zn2
    c_prime = 1 / q * 0.8 * 0.975 * math.cos(PAPER.helix_angle)
    assert iso6336.single_stiffness(PAPER) == pytest.approx(c_prime, rel=1e-12)
    assert iso6336.mesh_stiffness(PAPER) == pytest.approx(c_prime * (0.75 * PAPER.transverse_contact_ratio + 0.25), rel=1e-12)


@pytest.mark.parametrize("gear", [PAPER, PAPER.spur_equivalent(), GearPair(z1=27, z2=60, helix_angle=math.radians(15))])
def test_mean_mesh_stiffness_against_iso6336(gear):
    # The transverse mesh stiffness per unit face width, averaged over a mesh cycle,
    # against ISO 6336-1 method B c_gamma_alpha. Tolerance 15 %: method B is an empirical
    # fit whose own theory-to-measurement factor C_M = 0.8 is a 20 % correction, so an
    # analytical model agrees with it only to within about that scatter.
    table = mesh_stiffness_table(gear, MeshOptions(mu_grid=(0.0,)))
    k_t = table.k_mesh[0] * math.cos(gear.base_helix_angle) ** 2
    c_model = k_t.mean() / gear.face_width * 1e-9
    assert c_model == pytest.approx(iso6336.mesh_stiffness(gear), rel=0.15)


@pytest.mark.parametrize("field, value", [("n_slices", 128), ("n_phase", 512), ("n_profile", 256), ("n_gauss", 80)])
def test_convergence_doubling(field, value):
    base = MeshOptions(mu_grid=(0.0,))
    refined = MeshOptions(mu_grid=(0.0,), **{field: value})
    assert _mean_k(refined) == pytest.approx(_mean_k(base), rel=5e-3)


def test_spur_limit_of_the_table():
    # A vanishing helix angle gives the spur mesh (continuity of the slicing model).
    spur = mesh_stiffness_table(PAPER.spur_equivalent(), MeshOptions(mu_grid=(0.0,)))
    tiny_gear = GearPair(**{**PAPER.spur_equivalent().to_dict(), "helix_angle": 1e-7})
    tiny = mesh_stiffness_table(tiny_gear, MeshOptions(mu_grid=(0.0,)))
    assert tiny.k_mesh[0].mean() == pytest.approx(spur.k_mesh[0].mean(), rel=1e-3)
    # Spur: the stiffness switches between single and double contact, so its peak-to-peak
    # is a large fraction of the mean; helical overlap smooths it.
    helical = mesh_stiffness_table(PAPER, MeshOptions(mu_grid=(0.0,)))
    ptp = lambda t: np.ptp(t.k_mesh[0]) / t.k_mesh[0].mean()
    assert ptp(spur) > 2 * ptp(helical)


def test_sainsot_domain_is_enforced():
    # Outside the fit's domain the foundation compliance is refused with the parameter named.
    with pytest.raises(ValueError, match=r"bore_diameter1=0.01 m gives h_f = r_f/r_int = 14.\d+, outside the range \[1.4, 7.0\]"):
        mesh_stiffness_table(GearPair(bore_diameter1=0.01), MeshOptions(mu_grid=(0.0,)))
    with pytest.raises(ValueError, match=r"z1=20: .* theta_f = 0.15\d* rad is outside the range \[0.01, 0.12\]"):
        mesh_stiffness_table(GearPair(z1=20), MeshOptions(mu_grid=(0.0,)))
    # The older formula has no such domain and builds (its compliance against its printed
    # form: test_cornell_reduces_to_published_formula).
    mesh_stiffness_table(GearPair(z1=20), MeshOptions(mu_grid=(0.0,), foundation="cornell"))


def test_mesh_options_validation():
    with pytest.raises(ValueError, match="n_slices=2 must be an integer"):
        MeshOptions(n_slices=2)
    with pytest.raises(ValueError, match="mu_grid"):
        MeshOptions(mu_grid=(0.1, 0.2))
    with pytest.raises(ValueError, match="foundation='fem'"):
        MeshOptions(foundation="fem")
    with pytest.raises(ValueError, match="torque=-5"):
        mesh_stiffness_table(PAPER, MeshOptions(mu_grid=(0.0,)), torque=-5.0)
    # issue 11: a string where a boolean or number is expected is an error naming the field
    with pytest.raises(ValueError, match=r"plane_strain='false' must be true or false"):
        MeshOptions(plane_strain="false")
    with pytest.raises(ValueError, match=r"mu_grid=\['0', '0.1'\] must be a list of numbers"):
        MeshOptions(mu_grid=["0", "0.1"])
    with pytest.raises(ValueError, match=r"mu_grid='0' must be a list"):
        MeshOptions(mu_grid="0")
    assert MeshOptions(plane_strain=np.bool_(False)).plane_strain == False  # noqa: E712


def test_table_work_is_bounded_before_allocation():
    """issue 11: 20000 phases x 2000 slices (inside each option's range) raised MemoryError."""
    from gearmodel.load_sharing import TABLE_MEMORY_LIMIT, check_table_size, table_memory
    big = MeshOptions(n_phase=20000, n_slices=2000)
    assert table_memory(PAPER, big) > 50 * TABLE_MEMORY_LIMIT
    with pytest.raises(ValueError, match=r"about 144 GB .* more than the 2 GB allowed: n_phase=20000 x "
                                         r"n_slices=2000 .* allowed: n_phase x n_slices <= 5.56e\+05"):
        check_table_size(PAPER, big)
    with pytest.raises(ValueError, match=r"--phases=20000 x --slices=2000"):
        check_table_size(PAPER, big, names={"n_phase": "--phases", "n_slices": "--slices"})
    with pytest.raises(ValueError, match=r"n_profile=100000 x n_gauss=100000"):
        check_table_size(PAPER, MeshOptions(n_profile=100000, n_gauss=100000))
    check_table_size(PAPER, MeshOptions())                        # the default: 0.03 GB
    check_table_size(PAPER, MeshOptions(n_phase=1024, n_slices=256))  # the resolution study's finest
    # the library's stages refuse too, before their arrays exist (mesh_stiffness_table)
    many_mu = MeshOptions(mu_grid=tuple(np.linspace(0.0, 0.5, 1000)))  # a small grid, a large load sharing
    for opts in (big, many_mu, MeshOptions(n_slices=100000)):
        with pytest.raises(ValueError, match="GB allowed"):
            mesh_stiffness_table(PAPER, opts)
    with pytest.raises(ValueError, match="GB allowed"):
        path_compliance(PAPER, MeshOptions(n_profile=100000, n_gauss=100000))


def test_torque_beyond_the_validity_limit_is_refused():
    """issue 11: --torque 1e300 built a table; the limit is GearPair.max_torque (Hertz)."""
    limit = PAPER.max_torque
    for t in (1e300, 1.01 * limit):
        with pytest.raises(ValueError, match=r"torque=.* N m is outside the allowed range \(0, 1.572e\+04\] N m"):
            mesh_stiffness_table(PAPER, MeshOptions(n_phase=16, n_slices=8, mu_grid=(0.0,)), torque=t)
        with pytest.raises(ValueError, match="outside the allowed range"):
            deformation_along_path(PAPER, 0.05, t)
    with pytest.raises(ValueError, match=r"load=1e\+12 N/m is outside the allowed range"):
        deformation_along_path(PAPER, 0.05, load=1e12)
    # at the limit the table builds, and its deflection stays a few per cent of the module
    tab = mesh_stiffness_table(PAPER, MeshOptions(n_phase=16, n_slices=8, mu_grid=(0.0,)), torque=limit)
    assert 0.01 < tab.ste.max() / PAPER.normal_module < 0.1


def test_iso14179_mean_coefficient_paper_case():
    from gearmodel.friction import FrictionModel
    # By hand, ISO/TR 14179-2 units: F_bt/b [N/mm], v_sumC [m/s], rho_redC [mm], eta [mPa s], Ra [um].
    g = PAPER
    at = g.transverse_pressure_angle
    r1 = 31 * 4.5 / math.cos(g.helix_angle) / 2          # mm
    rb1 = r1 * math.cos(at)
    f_bt_per_b = 1000e3 / rb1 / 40.0                      # N/mm
    v_t = 31.56 * r1 * 1e-3                               # m/s, x = 0: working = reference circle
    v_sum = 2 * v_t * math.sin(at)
    rho1 = r1 * math.sin(at)
    rho2 = (102 * 4.5 / math.cos(g.helix_angle) / 2) * math.sin(at)
    rho_red = rho1 * rho2 / (rho1 + rho2) / math.cos(g.base_helix_angle)
    expected = 0.048 * (f_bt_per_b / (v_sum * rho_red)) ** 0.2 * 30 ** -0.05 * 0.5 ** 0.25
    mu = FrictionModel("iso14179", viscosity=0.03, roughness=0.5e-6).coefficient(g, 1000.0, 31.56)
    assert mu == pytest.approx(expected, rel=1e-12)
    assert 0.04 < mu < 0.06  # the mixed-EHL range the standard is made for
    assert FrictionModel(mu=0.07).coefficient(g, 1000.0, 31.56) == 0.07
    with pytest.raises(ValueError, match="mu=0.8 is outside"):
        FrictionModel(mu=0.8)
