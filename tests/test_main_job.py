"""The main job end to end (report, FMU build, fmpy co-simulation), on a short run."""
import json
import math

import pytest

from gearmodel.paper_case import run_paper_case


@pytest.fixture(scope="module")
def job(tmp_path_factory):
    out = tmp_path_factory.mktemp("job")
    return out, run_paper_case(str(out), duration=0.2, step=1e-4)


@pytest.mark.slow
def test_main_job_writes_everything(job):
    out, s = job
    for name in ("fmu_summary.json", "fmu_outputs.csv", "fmu/HelicalGearPair.fmu", "report/summary.json",
                 "report/comparison.md", *s["figures"]):
        assert (out / name).is_file(), name
    data = json.loads((out / "fmu_summary.json").read_text())
    assert data["mu"] == 0.05 and len(data["figures"]) == 3
    # every output of the job is written atomically: no temporary file is left behind (the
    # report's comparison.md and its words on the paper: tests/test_report.py::test_report_files)
    assert not [p.name for p in out.rglob(".*")]


@pytest.mark.slow
def test_main_job_physics(job):
    _, s = job
    # Mean speeds over the steady window: the ratio is z2/z1 up to the speed ripple averaged
    # over a non-integer number of ripple periods (ripple ~0.1 % of omega, so 1e-3).
    assert s["speed_ratio"] == pytest.approx(102 / 31, rel=1e-3)
    assert s["omega1_mean_rad_per_s"] == pytest.approx(31.56, rel=2e-3)
    # The DTE is dominated by the mesh frequency: within one FFT bin of the window.
    window = s["duration_s"] - s["settle_s"]
    assert abs(s["dominant_frequency_dte_Hz"] - s["mesh_frequency_Hz"]) < 1.0 / window
    # Mean mesh force balances the input torque: F = T1 / (r_b1 cos beta_b + mu fric_l1),
    # within the friction share (mu fric_l1 / (r_b1 cos beta_b) < 1 %).
    from gearmodel.geometry import GearPair
    g = GearPair()
    f_static = 1000.0 / (g.base_radius1 * math.cos(g.base_helix_angle))
    assert s["signals"]["F_mesh"]["mean"] == pytest.approx(f_static, rel=0.01)


@pytest.mark.slow
def test_main_job_at_mu_0_runs_at_its_operating_point(tmp_path):
    """The FMU's T2 start value balances T1 at the FMU's built-in mu (0.05); the main job at
    another mu passes the load torque for that mu, so the pair neither speeds up nor slows
    down: the mean pinion speed is the nominal 31.56 rad/s to 0.1 % (with the load torque
    for mu = 0.05 the pinion reached 35.4 rad/s within 0.2 s)."""
    from gearmodel.paper_case import run_paper_case
    s = run_paper_case(str(tmp_path), mu=0.0, duration=0.1, step=1e-4)
    assert abs(s["omega1_mean_rad_per_s"] - 31.56) <= 1e-3 * 31.56
