"""Speed sweeps of the gear FMU: steady-state metrics, resonance, serial = Dask (a real
``dask scheduler`` and ``dask worker`` on 127.0.0.1), Ctrl-C keeps finished points, CLI.

Sized to be quick: the FMU carries a coarse table (64 phases, 16 slices: larger internal
steps), the points settle for one slowest modal decay time and measure 4 mesh cycles.
"""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gearmodel import sweep as sw
from gearmodel.fmu_build import build_fmu

REPO = Path(__file__).resolve().parent.parent
QUICK = sw.SteadyStateOptions(settle_factor=1.0, window_cycles=4, max_time=0.2)
ENV = {**os.environ, "PYTHONPATH": str(REPO) + os.pathsep + os.environ.get("PYTHONPATH", "")}


@pytest.fixture(scope="session")
def fmu(tmp_path_factory):
    out = tmp_path_factory.mktemp("sweep_fmu")
    return build_fmu({"table": {"n_phase": 64, "n_slices": 16}}, out_dir=out, cache_dir=out / "cache", backend="pythonfmu")


def _cli(*args, **kw):
    return subprocess.run([sys.executable, "-m", "gearmodel.cli", *args], capture_output=True, text=True,
                          env=ENV, timeout=120, **kw)


def test_low_speed_point_is_quasi_static(fmu):
    """Far below every resonance (mesh 156 Hz vs the first mode at 499 Hz) the peak mesh
    force is within 5 % of the static one (observed 1.01), the mean speed stays at omega1
    (T2 balances T1 on average: 1e-4), and the RMS bearing forces equal the static bearing
    load F_static (cos beta_b, sin beta_b) within 1 % (the friction term mu fric_n and the
    small alternating part; observed 0.3 %)."""
    row = sw.run_point(fmu, sw.OperatingPoint(31.56, 1000.0, 0.05), QUICK)
    from gearmodel.drivetrain import gear_info

    pm = gear_info(fmu, {"mu": 0.05}).model
    assert row["converged"] == 1
    assert 1.0 <= row["dynamic_factor"] <= 1.05
    assert row["mean_speed_rad_s"] == pytest.approx(31.56, rel=1e-4)
    assert row["mesh_frequency_Hz"] == pytest.approx(31 * 31.56 / (2 * math.pi), rel=1e-12)
    for j in (1, 2):
        assert row[f"F_bearing_y{j}_rms_N"] == pytest.approx(row["F_static_N"] * pm.cb, rel=1e-2)
        assert row[f"F_bearing_z{j}_rms_N"] == pytest.approx(row["F_static_N"] * pm.sb, rel=1e-2)
    assert row["F_bearing_y1_ac_rms_N"] < 0.05 * row["F_bearing_y1_rms_N"]
    assert row["F_static_N"] == pytest.approx(1000.0 / (pm.rb1 * pm.cb), rel=1e-2)


def test_mesh_resonance_raises_dte_and_dynamic_factor(fmu):
    """At a mesh frequency of 0.95 f_max (the mesh mode) the RMS DTE and the dynamic factor
    are well above their values at 0.5 f_max and 1.5 f_max (a factor 2 at least; observed
    about 10 for the DTE, see the resonance plot in docs/drivetrain.md)."""
    from gearmodel.drivetrain import gear_info

    pm = gear_info(fmu).model
    speed = lambda f: f * pm.pitch                                  # noqa: E731 - omega1 for mesh frequency f
    rows = [sw.run_point(fmu, sw.OperatingPoint(speed(x * pm.f_max), 1000.0, 0.05), QUICK) for x in (0.5, 0.95, 1.5)]
    low, peak, high = rows
    assert peak["rms_dte_m"] > 2 * max(low["rms_dte_m"], high["rms_dte_m"])
    assert peak["dynamic_factor"] > max(low["dynamic_factor"], high["dynamic_factor"]) + 0.2


def test_serial_sweep_equals_a_real_dask_cluster(fmu, tmp_path):
    """A ``dask scheduler`` and a ``dask worker`` (2 processes) started as separate processes
    on 127.0.0.1; the sweep's rows equal the serial run's exactly: run_point is
    deterministic, and the CSV stores floats with repr (round trip)."""
    points = sw.grid([25.0, 45.0, 65.0], [800.0], [0.05])
    serial = sw.sweep(fmu, points, tmp_path / "serial.csv", QUICK, serial=True, progress=False)
    info = tmp_path / "scheduler.json"
    sched = subprocess.Popen([sys.executable, "-m", "dask", "scheduler", "--host", "127.0.0.1",
                              "--port", "0", "--no-dashboard", "--scheduler-file", str(info)],
                             env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker = None
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        worker = subprocess.Popen([sys.executable, "-m", "dask", "worker", address, "--nthreads", "1",
                                   "--nworkers", "2", "--host", "127.0.0.1", "--no-dashboard"],
                                  env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        from distributed import Client

        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        rows = sw.sweep(fmu, points, tmp_path / "dask.csv", QUICK, scheduler=address, progress=False)
    finally:
        for proc in (worker, sched):
            if proc is not None:
                proc.terminate()
        for proc in (worker, sched):
            if proc is not None:
                try:
                    proc.wait(timeout=30)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
    assert rows == serial
    on_disk = sorted(sw.read_csv(tmp_path / "dask.csv"), key=lambda r: r["index"])
    assert on_disk == [{k: (int(v) if k in ("index", "windows", "converged") else v) for k, v in r.items()}
                       for r in serial]


def test_ctrl_c_keeps_the_finished_points(fmu, tmp_path):
    """SIGINT to a running ``gearmodel sweep`` (local Dask cluster, 1 worker): exit code 130,
    one line on stderr, and every point finished before it is a complete CSV row."""
    speeds = ",".join(str(20.0 + 2 * k) for k in range(40))
    proc = subprocess.Popen([sys.executable, "-m", "gearmodel.cli", "sweep", "--fmu", str(fmu), "--speeds", speeds,
                             "--workers", "1", "--out", str(tmp_path), "--no-plot", "--settle-factor", "1",
                             "--window-cycles", "4", "--max-time", "0.2"],
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    csv_path = tmp_path / "sweep.csv"
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        if csv_path.exists() and len(csv_path.read_text().splitlines()) >= 3:
            break
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130
    lines = [ln for ln in err.splitlines() if ln.strip() and "%|" not in ln and "point/s" not in ln]
    assert len(lines) == 1 and "interrupted" in lines[0] and "of 40 points kept" in lines[0], err
    rows = sw.read_csv(csv_path)
    assert 2 <= len(rows) < 40
    assert all(len(r) == len(sw.COLUMNS) and r["converged"] in (0, 1) and r["rms_dte_m"] > 0 for r in rows)


def test_cli_writes_csv_and_plot(fmu, tmp_path):
    run = _cli("sweep", "--fmu", str(fmu), "--speeds", "30,50", "--torque", "900", "--mu", "0.02,0.05", "--serial",
               "--out", str(tmp_path), "--settle-factor", "1", "--window-cycles", "4", "--max-time", "0.2")
    assert run.returncode == 0, run.stderr
    rows = sw.read_csv(tmp_path / "sweep.csv")
    assert sorted((r["speed_rad_s"], r["mu"]) for r in rows) == [(30.0, 0.02), (30.0, 0.05), (50.0, 0.02), (50.0, 0.05)]
    assert all(r["torque_N_m"] == 900.0 for r in rows)
    assert (tmp_path / "resonance.png").stat().st_size > 10_000


def test_cli_help_and_bad_arguments():
    top = _cli("--help")
    assert top.returncode == 0
    for cmd in ("table", "report", "simulate", "sweep", "build-fmu"):
        assert cmd in top.stdout
    helptext = " ".join(_cli("sweep", "--help").stdout.split())
    for words in ("[rad/s] (default 20)", "[rad/s] (default 700)", "[N m]", "[s] (default 1)", "(default 2)",
                  "tcp://127.0.0.1:8786", "(default 50)"):
        assert words in helptext, words
    for args, key in ((["--points", "0"], "points=0"), (["--mu", "0.7"], "mu=0.7"), (["--speeds", "a,b"], "speeds"),
                      (["--fmu", "/nonexistent.fmu"], "/nonexistent.fmu"), (["--bogus"], "--bogus"),
                      (["--speed-min", "100", "--speed-max", "50", "--fmu", __file__], "speed-max")):
        run = _cli("sweep", *args)
        lines = run.stderr.strip().splitlines()
        assert run.returncode == 2 and len(lines) == 1 and key in lines[0] and "Traceback" not in run.stderr, (args, run.stderr)


def test_options_are_validated():
    with pytest.raises(ValueError, match="window_cycles=0"):
        sw.SteadyStateOptions(window_cycles=0)
    with pytest.raises(ValueError, match="speed=-1"):
        sw.OperatingPoint(-1.0, 1000.0, 0.05)
    with pytest.raises(ValueError, match="mu=0.6"):
        sw.OperatingPoint(30.0, 1000.0, 0.6)
