"""The main job: the paper case end to end, from the quasi-static model to the FMU in fmpy.

1. the paper reproduction (:mod:`gearmodel.report`) into ``OUT/report/``;
2. the ``HelicalGearPair`` FMU of the paper's gear set (:mod:`gearmodel.fmu_build`, the
   native backend where a C compiler is found) into ``OUT/fmu/``, and for comparison the
   pythonfmu FMU into ``OUT/fmu_pythonfmu/``;
3. an fmpy co-simulation of the FMU at the paper's operating point (T1 = 1000 N m, the
   FMU's steady load torque, omega1 = P/T1), whose outputs are summarised (speeds and
   ratio, mesh force, dynamic transmission error, y and z vibration of both gears,
   dominant frequency against the mesh frequency) and plotted (time series, y-z
   orbits, DTE spectrum with the mesh harmonics) into ``OUT/``.

References
----------
.. [1] The reference paper (shared/paper): operating point and vibration trajectories.
"""
from __future__ import annotations

import json
import math
import os
import time

import numpy as np

from .fmu_contract import PAPER_SPEED

OUTPUTS = ("y1", "z1", "theta1", "y2", "z2", "theta2", "omega1", "omega2", "F_mesh", "dte", "k_mesh")


def _progress_callback(duration: float):
    try:
        from tqdm import tqdm
    except ImportError:
        return None, None
    bar = tqdm(total=duration, desc="fmpy co-simulation [s]", unit="s", leave=False, mininterval=0.5, disable=None,
               bar_format="{desc}: {percentage:3.0f}%|{bar}| {n:.3f}/{total:.3f}")

    def step_finished(t, recorder):
        bar.update(min(t, duration) - bar.n)  # update() honours mininterval; refresh() would not
        return True

    return step_finished, bar


def operating_point(fmu, mu: float) -> dict:
    """Start values for a steady run at friction coefficient ``mu``: mu, and the load torque
    T2 that balances the FMU's T1 at that mu (the FMU's own T2 start value is the one for its
    built-in mu; :func:`gearmodel.dynamics.mean_load_torque`)."""
    from .drivetrain import gear_info
    from .dynamics import mean_load_torque

    info = gear_info(fmu, {"mu": mu})
    return {"mu": mu, "T2": mean_load_torque(info.model, info.start["T1"])}


def _backend_of(fmu) -> str:
    import zipfile

    with zipfile.ZipFile(fmu) as zf:
        return json.loads(zf.read("resources/gearpair_build.json")).get("backend", "pythonfmu")


def compare_backends(native_res, out_dir: str, duration: float, step: float, mu: float) -> dict:
    """The pythonfmu FMU of the same gear set on the same grid: its real-time factor and the
    largest deviation of the native FMU's outputs from it, relative to each output's range
    (both run the same scheme; they differ by round-off, which this neutrally stable
    rotation amplifies slowly: tests/test_fmu_native.py)."""
    from fmpy import simulate_fmu

    from .fmu_build import build_fmu

    fmu = build_fmu(out_dir=os.path.join(out_dir, "fmu_pythonfmu"), backend="pythonfmu")
    t0 = time.perf_counter()
    res = simulate_fmu(str(fmu), stop_time=duration, output_interval=step, start_values=operating_point(fmu, mu),
                       output=list(OUTPUTS))
    wall = time.perf_counter() - t0
    dev = {k: float(np.max(np.abs(native_res[k] - res[k])) / max(float(np.ptp(res[k])), 1e-300)) for k in OUTPUTS}
    worst = max(dev, key=dev.get)
    return {"pythonfmu_fmu": str(fmu), "pythonfmu_real_time_factor": duration / wall,
            "largest_relative_deviation": dev[worst], "largest_deviation_output": worst, "deviation": dev}


def fmu_summary(res, z1: int, z2: int, settle: float, wall: float, duration: float) -> dict:
    """Steady-state statistics of an fmpy result (structured array with ``OUTPUTS``)."""
    from .simulation import dominant_frequency

    t = res["time"]
    m = t >= settle
    dt = float(np.median(np.diff(t)))
    omega1 = float(res["omega1"][m].mean())
    f_mesh = omega1 * z1 / (2 * math.pi)

    def stats(name):
        x = res[name][m]
        fluct = x - x.mean()
        return {"mean": float(x.mean()), "rms_fluctuation": float(np.sqrt(np.mean(fluct ** 2))),
                "peak_to_peak": float(np.ptp(x))}

    disp = {k: stats(k) for k in ("y1", "z1", "y2", "z2", "dte", "F_mesh")}
    corr1 = float(np.corrcoef(res["y1"][m], res["z1"][m])[0, 1])
    corr2 = float(np.corrcoef(res["y2"][m], res["z2"][m])[0, 1])
    return {
        "duration_s": duration,
        "communication_step_s": dt,
        "settle_s": settle,
        "wall_time_s": wall,
        "real_time_factor": duration / wall,
        "omega1_mean_rad_per_s": omega1,
        "omega2_mean_rad_per_s": float(res["omega2"][m].mean()),
        "speed_ratio": omega1 / float(res["omega2"][m].mean()),
        "tooth_ratio": z2 / z1,
        "mesh_frequency_Hz": f_mesh,
        "dominant_frequency_dte_Hz": dominant_frequency(res["dte"][m], dt),
        "k_mesh_mean_N_per_m": float(res["k_mesh"][m].mean()),
        "signals": disp,
        "y_over_z_rms_pinion": disp["y1"]["rms_fluctuation"] / max(disp["z1"]["rms_fluctuation"], 1e-300),
        "y_over_z_rms_gear": disp["y2"]["rms_fluctuation"] / max(disp["z2"]["rms_fluctuation"], 1e-300),
        "corr_y_z_pinion": corr1,
        "corr_y_z_gear": corr2,
    }


def plot_fmu_run(res, summary: dict, out_dir: str) -> list:
    """Time series, y-z orbits and the DTE spectrum of the FMU run (PNG)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from .report import atomic_path
    from .simulation import amplitude_spectrum

    files = []
    t = res["time"]
    m = t >= summary["settle_s"]
    fm = summary["mesh_frequency_Hz"]
    last = t >= t[-1] - 4 / fm

    fig, axs = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    axs[0].plot(t[last], res["omega1"][last], label="omega1")
    axs[0].plot(t[last], res["omega2"][last] * summary["tooth_ratio"], "--", label="omega2 z2/z1")
    axs[0].set_ylabel("speed [rad/s]")
    axs[0].legend()
    axs[1].plot(t[last], res["F_mesh"][last] / 1e3)
    axs[1].set_ylabel("mesh force [kN]")
    axs[2].plot(t[last], res["dte"][last] * 1e6)
    axs[2].set_ylabel("DTE [µm]")
    axs[2].set_xlabel("time [s]")
    fig.suptitle("HelicalGearPair FMU in fmpy: last four mesh cycles")
    fig.tight_layout()
    with atomic_path(os.path.join(out_dir, "fmu_timeseries.png")) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    files.append("fmu_timeseries.png")

    fig, axs = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, (y, z, name) in zip(axs, (("y1", "z1", "pinion"), ("y2", "z2", "gear"))):
        ax.plot(res[y][m] * 1e6, res[z][m] * 1e6, lw=0.6)
        ax.set_xlabel(f"{y} [µm]")
        ax.set_ylabel(f"{z} [µm]")
        ax.set_title(f"{name} centre orbit (y-z)")
        ax.ticklabel_format(useOffset=False)
    fig.tight_layout()
    with atomic_path(os.path.join(out_dir, "fmu_orbits.png")) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    files.append("fmu_orbits.png")

    f, amp = amplitude_spectrum(res["dte"][m], summary["communication_step_s"])
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.semilogy(f, np.maximum(amp * 1e6, 1e-12))
    for k in range(1, 9):
        ax.axvline(k * fm, color="r", ls=":", lw=0.8)
    ax.set_xlim(0, 9 * fm)
    ax.set_xlabel("frequency [Hz] (dotted: mesh harmonics)")
    ax.set_ylabel("DTE amplitude [µm]")
    ax.set_title("Spectrum of the dynamic transmission error")
    fig.tight_layout()
    with atomic_path(os.path.join(out_dir, "fmu_spectrum.png")) as tmp:
        fig.savefig(tmp, dpi=110)
    plt.close(fig)
    files.append("fmu_spectrum.png")
    return files


def run_paper_case(out_dir: str = "results", mu: float = 0.05, duration: float = 0.5,
                   step: float = 1e-4) -> dict:
    """Report, FMU build and fmpy simulation of the paper case; returns the FMU summary."""
    from fmpy import simulate_fmu

    from .fmu_build import build_fmu
    from .geometry import GearPair
    from .report import write_report

    gear = GearPair()
    t_mesh = 2 * math.pi / (PAPER_SPEED * gear.z1)
    if not (math.isfinite(duration) and duration >= 8 * t_mesh):
        raise ValueError(f"duration={duration!r} s must be at least eight mesh cycles ({8 * t_mesh:.4g} s): "
                         "four to settle and four to plot")
    if not (math.isfinite(step) and 0 < step <= t_mesh / 8):
        raise ValueError(f"step={step!r} s must be in (0, {t_mesh / 8:.4g}] s (eight samples per mesh cycle)")
    os.makedirs(out_dir, exist_ok=True)
    report = write_report(os.path.join(out_dir, "report"), mu=mu)
    fmu = build_fmu(out_dir=os.path.join(out_dir, "fmu"))   # native where a C compiler is found
    backend = _backend_of(fmu)
    callback, bar = _progress_callback(duration)
    t0 = time.perf_counter()
    res = simulate_fmu(str(fmu), stop_time=duration, output_interval=step, start_values=operating_point(fmu, mu),
                       output=list(OUTPUTS), step_finished=callback)
    wall = time.perf_counter() - t0
    if bar is not None:
        bar.close()
    omega1 = PAPER_SPEED
    settle = min(20 * 2 * math.pi / (omega1 * gear.z1), 0.5 * duration)
    summ = fmu_summary(res, gear.z1, gear.z2, settle, wall, duration)
    summ["mu"] = mu
    summ["fmu"] = str(fmu)
    summ["backend"] = backend
    if backend == "native":
        summ["backends"] = compare_backends(res, out_dir, duration, step, mu)
    summ["figures"] = plot_fmu_run(res, summ, out_dir)
    from .report import atomic_path, write_text_atomic

    write_text_atomic(os.path.join(out_dir, "fmu_summary.json"), json.dumps(summ, indent=2))
    header = ",".join(("time",) + OUTPUTS)
    with atomic_path(os.path.join(out_dir, "fmu_outputs.csv")) as tmp:
        np.savetxt(tmp, np.column_stack([res[k] for k in ("time",) + OUTPUTS]), delimiter=",", header=header,
                   comments="")
    summ["report"] = report
    return summ
