"""Exact geometry of the paper's gear set, the spur limit and bad input.

Reference values come from closed-form gear geometry (ISO 21771) evaluated here with
independent expressions, and from the paper's printed figures (eps values to the
paper's 4-5 significant digits; tolerance 1e-3 as the issue demands).
"""
import math

import numpy as np
import pytest

from gearmodel.geometry import GearPair, involute, inverse_involute

PAPER = GearPair()


def test_paper_contact_ratios_and_pitch_point():
    assert PAPER.transverse_contact_ratio == pytest.approx(1.4543, abs=1e-3)
    assert PAPER.overlap_ratio == pytest.approx(1.3431, abs=1e-3)
    assert PAPER.xi_pitch == pytest.approx(2.0403, abs=1e-3)


def test_independent_closed_forms():
    g = PAPER
    mn, b = 4.5e-3, 40e-3
    beta, an = math.radians(28.34), math.radians(20)
    at = math.atan(math.tan(an) / math.cos(beta))
    # Zero profile shift: working centre distance equals the reference centre distance.
    assert g.centre_distance == pytest.approx((31 + 102) * mn / (2 * math.cos(beta)), rel=1e-12)
    # tan(beta_b) = tan(beta) cos(alpha_t) is an independent identity for beta_b.
    assert math.tan(g.base_helix_angle) == pytest.approx(math.tan(beta) * math.cos(at), rel=1e-12)
    # eps_beta = b tan(beta_b) / p_bt is the same overlap ratio computed on the base cylinder.
    assert b * math.tan(g.base_helix_angle) / g.transverse_base_pitch == pytest.approx(g.overlap_ratio, rel=1e-12)
    # xi_C from the paper's definition xi = z/(2 pi) sqrt((r/r_b)^2 - 1) at the pitch radius.
    r1 = 31 * mn / math.cos(beta) / 2
    assert g.xi_from_radius(r1, 1) == pytest.approx(31 * math.tan(at) / (2 * math.pi), rel=1e-12)
    assert float(g.radius_from_xi(g.xi_pitch, 1)) == pytest.approx(r1, rel=1e-12)
    # Path of contact from the tip circles (Niemann-Winter form).
    ga = math.sqrt(g.tip_radius1 ** 2 - g.base_radius1 ** 2) + math.sqrt(
        g.tip_radius2 ** 2 - g.base_radius2 ** 2) - g.centre_distance * math.sin(at)
    assert ga / (math.pi * mn / math.cos(beta) * math.cos(at)) == pytest.approx(g.transverse_contact_ratio, rel=1e-12)


def test_involute_inverse_round_trip():
    a = np.linspace(0.01, 1.2, 50)
    back = np.array([inverse_involute(v) for v in involute(a)])
    np.testing.assert_allclose(back, a, rtol=0, atol=1e-12)


def test_mean_contact_length_is_exact():
    # Mean total contact-line length over a mesh cycle = eps_alpha b / cos(beta_b), exactly;
    # the uniform phase average of a piecewise-linear periodic function converges as 1/n^2.
    ph = np.arange(4096) / 4096
    expected = PAPER.transverse_contact_ratio * PAPER.face_width / math.cos(PAPER.base_helix_angle)
    assert PAPER.total_contact_length(ph).mean() == pytest.approx(expected, rel=1e-6)


def test_spur_limit():
    spur = PAPER.spur_equivalent()
    assert spur.transverse_pressure_angle == pytest.approx(math.radians(20), abs=1e-15)
    assert spur.overlap_ratio == 0.0
    ph = np.arange(1000) / 1000
    assert spur.total_contact_length(ph).mean() == pytest.approx(spur.transverse_contact_ratio * spur.face_width, rel=2e-3)
    # A vanishing helix angle converges to the spur geometry.
    tiny = GearPair(helix_angle=1e-9)
    assert tiny.transverse_contact_ratio == pytest.approx(spur.transverse_contact_ratio, rel=1e-9)
    # Spur gear 31/102, x = 0, ISO 53 rack: eps_alpha from the textbook formula.
    rb1, rb2 = 31 * 4.5e-3 / 2 * math.cos(math.radians(20)), 102 * 4.5e-3 / 2 * math.cos(math.radians(20))
    ra1, ra2 = (31 * 4.5e-3 / 2 + 4.5e-3), (102 * 4.5e-3 / 2 + 4.5e-3)
    a = 133 * 4.5e-3 / 2
    eps = (math.sqrt(ra1 ** 2 - rb1 ** 2) + math.sqrt(ra2 ** 2 - rb2 ** 2) - a * math.sin(math.radians(20))) / (
        math.pi * 4.5e-3 * math.cos(math.radians(20)))
    assert spur.transverse_contact_ratio == pytest.approx(eps, rel=1e-12)


def test_profile_shift_working_pressure_angle():
    g = GearPair(x1=0.3, x2=0.1)
    inv_w = involute(g.transverse_pressure_angle) + 2 * math.tan(g.normal_pressure_angle) * 0.4 / 133
    assert involute(g.working_pressure_angle) == pytest.approx(inv_w, rel=1e-12)
    assert g.centre_distance > PAPER.centre_distance


def test_to_from_dict_round_trip():
    assert GearPair.from_dict(PAPER.to_dict()) == PAPER
    with pytest.raises(ValueError, match="unknown gear parameter"):
        GearPair.from_dict({"teeth": 3})


@pytest.mark.parametrize("kwargs, match", [
    (dict(z1=31.5), r"z1=31\.5 must be an integer"),
    (dict(z2=5), r"z2=5 is outside the allowed range \[6, inf\)"),
    (dict(normal_module=0.0), r"normal_module=0\.0 m is outside"),
    (dict(normal_module=-1e-3), r"normal_module"),
    (dict(face_width=0.0), r"face_width=0\.0 m is outside"),
    (dict(youngs_modulus=-2e11), r"youngs_modulus"),
    (dict(poisson_ratio=0.5), r"poisson_ratio=0\.5 is outside the allowed range \(0, 0\.5\)"),
    (dict(poisson_ratio=0.0), r"poisson_ratio"),
    (dict(normal_pressure_angle=math.radians(40)), r"normal_pressure_angle"),
    (dict(helix_angle=math.radians(50)), r"helix_angle"),
    (dict(helix_angle=-0.1), r"helix_angle"),
    (dict(z1=9, bore_diameter1=0.01), r"z1=9 .*undercut"),
    (dict(x1=1.2, x2=0.0), r"tip interference"),
    (dict(z1=10, x1=1.2, bore_diameter1=0.01), r"x1=1\.2: the tooth tip is pointed"),
    (dict(helix_angle=0.0, addendum_coeff=0.5, dedendum_coeff=0.75, root_radius_coeff=0.2),
     r"transverse contact ratio eps_alpha=0\.\d+ is outside the allowed range \[1, inf\)"),
    (dict(face_width=float("nan")), r"face_width=nan must be finite"),
    (dict(youngs_modulus=float("inf")), r"youngs_modulus=inf must be finite"),
    (dict(x2=float("nan")), r"x2=nan must be finite"),
    (dict(bore_diameter1=0.2), r"bore_diameter1=0\.2 m is outside the allowed range"),
    (dict(z1="31"), r"z1='31' must be a real number"),
    # physical ranges (issue 11): a module of 1 nm, the stiffness of nothing, a 10**400-tooth pinion
    (dict(normal_module=1e-9), r"normal_module=1e-09 m is outside the allowed range \[5e-05, 0\.1\] m"),
    (dict(youngs_modulus=1e-300), r"youngs_modulus=1e-300 Pa is outside the allowed range \[5e\+08, 1e\+12\] Pa"),
    (dict(density=1e-3), r"density=0\.001 kg/m\^3 is outside the allowed range \[500, 25000\]"),
    (dict(z1=10 ** 400), r"z1=1000000.*\.\.\. must be finite"),
    (dict(normal_module="0.003"), r"normal_module='0\.003' must be a real number"),
    (dict(face_width=True), r"face_width=True must be a real number"),
    (dict(x1=[[[0.1]]] * 100), r"x1=\[\[\[0\.1\]\].{40,60} must be a real number$"),
])
def test_bad_input_names_parameter_value_and_range(kwargs, match):
    with pytest.raises(ValueError, match=match):
        GearPair(**kwargs)


def test_torque_limit_is_the_hertz_validity_limit():
    """GearPair.max_torque: the nominal Hertz pressure at the pitch point reaches 0.02 E*."""
    from gearmodel.geometry import HERTZ_PRESSURE_LIMIT
    g = PAPER
    t = g.max_torque
    assert t == pytest.approx(15724.5, rel=1e-4)
    # p0 = sqrt(q E* / (pi R)) at max_torque equals the limit
    cb = math.cos(g.base_helix_angle)
    r1, r2 = g.rho_pitch / cb, (g.path_length - g.rho_pitch) / cb
    e_star = g.youngs_modulus / (2 * (1 - g.poisson_ratio ** 2))
    q = t / (g.base_radius1 * cb) / (g.transverse_contact_ratio * g.face_width / cb)
    p0 = math.sqrt(q * e_star / (math.pi * r1 * r2 / (r1 + r2)))
    assert p0 == pytest.approx(HERTZ_PRESSURE_LIMIT * e_star, rel=1e-12)
    assert g.check_torque(1000) == 1000.0
    for bad in (0.0, -1.0, 1e300, t * 1.001):
        with pytest.raises(ValueError, match=r"torque=.* N m is outside the allowed range \(0, 1\.572e\+04\] N m"):
            g.check_torque(bad)
    # it scales with the material: a polymer gear set of the same geometry carries less
    assert GearPair(youngs_modulus=3e9, poisson_ratio=0.35).max_torque < t / 50


def test_paper_set_is_recognised():
    assert PAPER.is_paper_set()   # (a copy through to_dict equals PAPER: test_to_from_dict_round_trip)
    assert not GearPair(z1=27, z2=60).is_paper_set() and not PAPER.spur_equivalent().is_paper_set()
