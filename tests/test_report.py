"""Paper reproduction: the report writes every figure and key, and its numbers hold."""
import json
import os

import pytest

from gearmodel.load_sharing import MeshOptions
from gearmodel.report import write_report

KEYS = ("xi_pitch", "max_load_xi", "mu", "jump_um", "jump_percent", "max_dev_away_um", "spur_jump_percent",
        "k_mean_N_per_m", "k_peak_to_peak_N_per_m", "iso6336_c_prime", "iso6336_c_gamma_alpha", "table_seconds")


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    summary = write_report(str(out))
    return out, summary


def test_report_files(report):
    out, summary = report
    data = json.loads((out / "summary.json").read_text())
    for key in KEYS:
        assert key in data
    for name in data["figures"]:
        png = (out / name).read_bytes()
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10000
    assert len(data["figures"]) == 6
    md = (out / "comparison.md").read_text(encoding="utf-8")
    assert "0.12 µm" in md and "| 0.15 |" in md and "load basis" in md.lower()
    # issue 11: why the jump and the spur figure differ from the paper's 12 % and 25 %
    assert "12 % would need mu of about" in md and "25 % is a literature value" in md
    assert " um" not in md and "not the paper's gear set" not in md
    assert data["paper_gear_set"] is True
    # atomic writes leave no temporary files behind
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]


def test_report_numbers(report):
    # (xi_C and the largest load at the pitch point: tests/test_geometry.py and
    # tests/test_mesh_model.py::test_largest_load_near_pitch_point, from the same functions)
    _, s = report
    # The jump is linear in mu: its ratio over the sweep equals the ratio of the mu values.
    sweep = s["mu_sweep"]
    assert sweep["0.1"]["jump_um"] / sweep["0.05"]["jump_um"] == pytest.approx(2.0, rel=1e-9)
    # The helical pair's mesh-level friction effect is smaller than the spur pair's (paper).
    assert s["mesh_ste_change_percent"] < s["spur_mesh_ste_change_percent"]


FAST = MeshOptions(n_phase=16, n_slices=8)


def test_report_at_mu_zero_is_complete(tmp_path):
    # issue 11: mu = 0 (inside the allowed range) divided by zero in comparison_markdown and
    # left a 0-byte comparison.md behind
    s = write_report(str(tmp_path), mu=0.0, options=FAST, figures=False)
    assert s["jump_um"] == 0.0 and s["jump_percent"] == 0.0
    md = (tmp_path / "comparison.md").read_text(encoding="utf-8")
    assert "12 % would need mu of about 0." in md and "deviation/jump is 0." in md
    assert json.loads((tmp_path / "summary.json").read_text())["mu"] == 0.0


def test_report_outputs_are_written_atomically(tmp_path, monkeypatch):
    import gearmodel.report as report
    (tmp_path / "comparison.md").write_text("previous report")
    monkeypatch.setattr(report, "comparison_markdown", lambda s: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        report.write_report(str(tmp_path), options=FAST, figures=False)
    # nothing half-written: the old file is intact, no summary.json, no temporary file
    assert (tmp_path / "comparison.md").read_text() == "previous report"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["comparison.md"]


def test_atomic_path_replaces_only_on_success(tmp_path):
    from gearmodel.report import atomic_path, write_text_atomic
    target = tmp_path / "a.json"
    write_text_atomic(target, "1")
    with pytest.raises(RuntimeError):
        with atomic_path(target) as tmp:
            assert tmp.endswith(".json") and tmp != str(target)
            with open(tmp, "w") as fh:
                fh.write("half")
            raise RuntimeError("disk full")
    assert target.read_text() == "1" and [p.name for p in tmp_path.iterdir()] == ["a.json"]
    old = os.umask(0o022)
    try:  # the permissions of an ordinary new file (not mkstemp's 0600)
        write_text_atomic(tmp_path / "b.md", "x")
    finally:
        os.umask(old)
    assert (tmp_path / "b.md").stat().st_mode & 0o777 == 0o644


def test_report_of_another_gear_set_says_so(tmp_path):
    from gearmodel.geometry import GearPair
    s = write_report(str(tmp_path), gear=GearPair(z1=27, z2=60, helix_angle=0.2618), options=FAST, figures=False)
    assert s["paper_gear_set"] is False
    md = (tmp_path / "comparison.md").read_text(encoding="utf-8")
    assert "not the paper's gear set" in md
