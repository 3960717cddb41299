"""Running the 6-DOF helical-pair dynamics: scenarios, results, plots, summary, CLI.

Runs :mod:`gearmodel.dynamics` over a scenario (input torque as a function of time;
a prescribed load torque or a speed-regulating load that holds the paper case at its
nominal speed indefinitely), starting from the quasi-static equilibrium
(:func:`gearmodel.dynamics.static_equilibrium`) so that no start-up transient of the
static mesh deflection pollutes the results. Records all coordinates and velocities,
the dynamic transmission error, the mesh force and its components F_y = F cos beta_b,
F_z = F sin beta_b, the friction forces, torques and power, and k_e; derives the
y-z vibration trajectories (orbits) of pinion and gear [1], amplitude spectra with
the mesh harmonics marked, and a JSON summary.

Statistics are taken over the steady-state part of the run, after ``settle`` seconds
(default: 20 mesh cycles, five time constants 1/(zeta omega) of the least damped
vibration mode of the paper case). Amplitude spectra use a Hann window with
amplitude correction (window sum normalisation [2]).

References
----------
.. [1] The reference paper (shared/paper): vibration trajectories in the y-z plane,
   y amplitude larger than z, correlated trends.
.. [2] F. J. Harris, "On the use of windows for harmonic analysis with the discrete
   Fourier transform", Proc. IEEE 66 (1978) 51-83 (Hann window, coherent gain 0.5).
"""
from __future__ import annotations

import json
import math
import os
import sys
import time
from types import MappingProxyType
from dataclasses import dataclass, field

import numpy as np

from . import dynamics as dy
from .cli_args import OneLineParser, number
from .mesh_table import MeshTable

#: Time series written to timeseries.npz / .csv, with units.
SERIES_UNITS = MappingProxyType({
    "t": "s", **dict(zip(dy.STATE_NAMES, dy.STATE_UNITS)),
    "dte": "m", "F_mesh": "N", "F_y": "N", "F_z": "N", "k_mesh": "N/m", "phase": "1",
    "friction_force": "N", "friction_torque1": "N m", "friction_torque2": "N m",
    "friction_power": "W", "T1": "N m", "T2_load": "N m",
})


#: Work bounds of one run, checked before anything is allocated: output samples
#: (duration / dt_out; about 250 bytes each in memory, 1e6 = 250 MB, and as many CSV rows)
#: and internal integration steps (about 5 us each: 1e7 = about a minute).
MAX_OUTPUT_SAMPLES = 1_000_000
MAX_INTERNAL_STEPS = 10_000_000
#: Default output step: at least this many samples per period of the highest natural
#: frequency (and at least MIN_SAMPLES_PER_MESH per mesh cycle), see :func:`default_dt_out`.
SAMPLES_PER_MODE_PERIOD = 4
MIN_SAMPLES_PER_MESH = 32
#: Validity of the results: the dynamic transmission error may reach this fraction of the
#: normal module (the paper case runs at 0.3 %; at the gear set's torque limit about 5 %).
DTE_LIMIT_MODULE_FRACTION = 0.1


@dataclass(frozen=True)
class SimulationResult:
    """A recorded run. ``series`` maps the names of SERIES_UNITS to arrays (N,)."""

    series: dict
    model: dy.PreparedModel
    settle: float
    mesh_frequency: float
    load: str
    wall_time: float
    table_hash: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def t(self) -> np.ndarray:
        return self.series["t"]

    @property
    def steady(self) -> np.ndarray:
        """Boolean mask of the steady-state samples (t >= settle)."""
        return self.t >= self.settle - 1e-12


def _as_function(value, name):
    if callable(value):
        return value
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name}={value!r} must be finite or a function of time")
    return lambda t: v


def default_dt_out(pm: dy.PreparedModel, omega1: float) -> float:
    """The default output step [s]: T_mesh / N, N the smallest power of two >= 32 that gives
    at least SAMPLES_PER_MODE_PERIOD samples per period of the highest natural frequency
    (128 for the paper case: 50 us, 7.7 samples per period of its 2.58 kHz mode). A power
    of two keeps the mesh harmonics on the output grid and, with the default internal step
    of two table intervals (256 phases), one internal step per output step. T_mesh / 32
    would put the 16th mesh harmonic (2.49 kHz, beside the 2.58 kHz mode) at Nyquist."""
    t_mesh = pm.pitch / omega1
    f_top = max(float(np.max(dy.natural_frequencies(pm))), pm.f_max)
    n = max(MIN_SAMPLES_PER_MESH, SAMPLES_PER_MODE_PERIOD * f_top * t_mesh)
    return t_mesh / 2.0 ** math.ceil(math.log2(n) - 1e-9)


def _gear_of(table: MeshTable):
    from .geometry import GearPair
    try:
        return GearPair.from_dict(table.gear) if table.gear else None
    except (TypeError, ValueError):
        return None


def _check_torque(name, values, limit, what):
    """Torques ``values`` [N m] within [lo, hi] = limit, else ValueError naming ``name``."""
    lo, hi = limit
    v = np.asarray(values, dtype=float)
    bad = ~np.isfinite(v) | (v < lo) | (v > hi)
    if np.any(bad):
        first = float(v[np.argmax(bad)])
        raise ValueError(f"{name}={first:g} N m is outside the allowed range [{lo:.4g}, {hi:.4g}] N m ({what})")


def _advance_interval(x, t, dt, T1, T2, pm, max_step, omega_ref, n_sub):
    """dynamics.advance over one output interval, in chunks of at most dynamics.MAX_SUBSTEPS
    internal steps (long output intervals are allowed; advance bounds a single call)."""
    chunks = -(-n_sub // dy.MAX_SUBSTEPS)
    if chunks == 1:
        return dy.advance(x, t, dt, T1, T2, pm, max_step=max_step, omega_ref=omega_ref)
    for k in range(chunks):
        x = dy.advance(x, t + k * dt / chunks, dt / chunks, T1, T2, pm, max_step=max_step, omega_ref=omega_ref)
    return x


def simulate(table: MeshTable, params: dy.DynamicParameters = dy.DynamicParameters(), duration: float = 0.5,
             dt_out: float | None = None, T1=None, T2=None, load: str = "speed", omega1: float | None = None,
             settle: float | None = None, max_step: float | None = None) -> SimulationResult:
    """Run one scenario.

    Parameters
    ----------
    table : MeshTable (its mu grid must contain params.mu).
    params : DynamicParameters; T1 and omega1 default to params.T1, params.omega1.
    duration : simulated time [s], > 0.
    dt_out : output (communication) interval [s]; default :func:`default_dt_out` (a
        power-of-two fraction of the mesh period with at least four samples per period of
        the highest natural frequency: T_mesh / 128 for the paper case).
    T1 : input torque [N m], a number or a function of time t [s] (held constant over
        each output interval, as in the FMU); within [0, T_max], T_max the gear set's
        validity limit (GearPair.max_torque: 15.7 kN m for the paper's set).
    T2 : load torque [N m], number or function of t, within [-T_max, T_max] r_b2 / r_b1.
        With ``load="speed"`` it is the feed-forward of the speed-regulating load
        (default: the phase-averaged quasi-static load torque of T1(0)); with
        ``load="torque"`` the prescribed load (default the same value).
    load : "speed" (regulated at omega1) or "torque".
    settle : start of the steady-state window [s]; default 20 mesh cycles (capped at
        half the duration).
    max_step : cap of the internal step [s] (see dynamics.internal_step).

    Work is bounded before anything is allocated: at most MAX_OUTPUT_SAMPLES output
    samples (duration / dt_out) and MAX_INTERNAL_STEPS internal steps. A run whose dynamic
    transmission error leaves DTE_LIMIT_MODULE_FRACTION of the normal module (or is not
    finite) is refused: the linear mesh model does not hold there.
    """
    if not (isinstance(duration, (int, float)) and math.isfinite(duration) and duration > 0):
        raise ValueError(f"duration={duration!r} s must be finite and > 0")
    if load not in ("speed", "torque"):
        raise ValueError(f"load={load!r} must be 'speed' or 'torque'")
    pm = dy.prepare(table, params)
    omega1 = params.omega1 if omega1 is None else float(omega1)
    if not (math.isfinite(omega1) and omega1 > 0):
        raise ValueError(f"omega1={omega1!r} rad/s must be finite and > 0")
    t_mesh = pm.pitch / omega1
    if dt_out is None:
        dt_out = default_dt_out(pm, omega1)
        if duration < 4.0 * t_mesh:
            raise ValueError(f"duration={duration!r} s is shorter than four mesh cycles ({4.0 * t_mesh:.4g} s at "
                             f"{omega1:.4g} rad/s): too short for steady-state statistics and spectra")
    dt_out = float(dt_out)
    if not (math.isfinite(dt_out) and 0 < dt_out <= duration):
        raise ValueError(f"dt_out={dt_out!r} s must be in (0, duration={duration!r} s]")
    if max_step is not None and not (isinstance(max_step, (int, float)) and math.isfinite(max_step)
                                     and max_step > 0):
        raise ValueError(f"max_step={max_step!r} s must be finite and > 0")
    settle = min(20.0 * t_mesh, 0.5 * duration) if settle is None else float(settle)
    if not (math.isfinite(settle) and 0 <= settle < duration):
        raise ValueError(f"settle={settle!r} s must be in [0, duration)")
    # bound the work before allocating: output samples, then internal steps
    samples = duration / dt_out
    if samples > MAX_OUTPUT_SAMPLES:
        raise ValueError(f"dt_out={dt_out:g} s over duration={duration:g} s gives {samples:.3g} output samples, more "
                         f"than the {MAX_OUTPUT_SAMPLES:.0e} allowed (about 250 bytes each); shorten the duration "
                         f"to at most {MAX_OUTPUT_SAMPLES * dt_out:.3g} s or raise dt_out to at least "
                         f"{duration / MAX_OUTPUT_SAMPLES:.3g} s")
    n_out = max(1, int(round(samples)))
    n_sub, h = dy.internal_step(pm, dt_out, max_step)
    if n_out * n_sub > MAX_INTERNAL_STEPS:
        raise ValueError(f"{n_out * n_sub:.3g} internal steps of {h:.3g} s (max_step={max_step!r} s, dt_out="
                         f"{dt_out:.3g} s) over duration={duration:g} s, more than the {MAX_INTERNAL_STEPS:.0e} "
                         f"allowed (about a minute); raise max_step (the automatic step is {pm.h_max:.3g} s) or "
                         f"shorten the duration to at most {MAX_INTERNAL_STEPS / n_sub * dt_out:.3g} s")
    tt = np.arange(n_out + 1) * dt_out
    f1 = _as_function(params.T1 if T1 is None else T1, "T1")
    t1s = np.array([float(f1(t)) for t in tt])
    t1_0 = float(t1s[0])
    gear = _gear_of(table)
    ratio = pm.rb2 / pm.rb1
    if gear is not None:
        t_max = gear.max_torque
        _check_torque("T1", t1s, (0.0, t_max), "the gear set's validity limit GearPair.max_torque, T1 >= 0")
    f2 = _as_function(dy.mean_load_torque(pm, t1_0) if T2 is None else T2, "T2")
    t2s = np.array([float(f2(t)) for t in tt])
    if gear is not None:
        _check_torque("T2", t2s, (-t_max * ratio, t_max * ratio),
                      "the gear set's validity limit GearPair.max_torque times r_b2/r_b1")
    omega_ref = omega1 if load == "speed" else None
    x = dy.static_equilibrium(pm, None, t1_0, omega1)
    xs = np.empty((n_out + 1, dy.N_STATE))
    xs[0] = x
    wall = time.perf_counter()
    for j in range(n_out):
        x = _advance_interval(x, tt[j], dt_out, t1s[j], t2s[j], pm, max_step, omega_ref, n_sub)
        xs[j + 1] = x
    wall = time.perf_counter() - wall
    t2_load = dy.load_torque(xs, t2s, pm, omega_ref)
    mo = dy.mesh_outputs(xs, pm)
    _check_validity(mo["dte"], xs, gear, pm)
    series = {"t": tt}
    for i, name in enumerate(dy.STATE_NAMES):
        series[name] = xs[:, i]
    for name in ("dte", "F_mesh", "F_y", "F_z", "k_mesh", "phase", "friction_force", "friction_torque1",
                 "friction_torque2", "friction_power"):
        series[name] = mo[name]
    series["T1"] = t1s
    series["T2_load"] = t2_load
    return SimulationResult(series=series, model=pm, settle=settle, mesh_frequency=1.0 / t_mesh, load=load,
                            wall_time=wall, table_hash=table.content_hash,
                            extra={"omega1": omega1, "dt_out": dt_out, "duration": duration,
                                   "internal_step": dy.internal_step(pm, dt_out, max_step)[1]})


def _check_validity(dte, xs, gear, pm) -> None:
    """Refuse a run whose DTE leaves DTE_LIMIT_MODULE_FRACTION of the normal module."""
    # without the gear's parameters: m_n from the normal base pitch p_bt cos(beta_b) =
    # pi m_n cos(alpha_n), p_bt = r_b1 (2 pi / z1), with alpha_n = 20 deg
    m_n = gear.normal_module if gear is not None else \
        pm.rb1 * pm.pitch * pm.cb / (math.pi * math.cos(math.radians(20.0)))
    limit = DTE_LIMIT_MODULE_FRACTION * m_n
    worst = float(np.max(np.abs(dte))) if np.all(np.isfinite(dte)) and np.all(np.isfinite(xs)) else math.inf
    if not worst <= limit:
        raise ValueError(f"the dynamic transmission error reached {worst * 1e6:.4g} µm, more than "
                         f"{DTE_LIMIT_MODULE_FRACTION:g} of the normal module ({limit * 1e6:.4g} µm): the loads "
                         "of this run are outside the validity of the linear mesh model; lower the torques "
                         "(T1, T2) or check the speed and the load")


# ---------------------------------------------------------------------------- analysis
def amplitude_spectrum(y, dt):
    """One-sided amplitude spectrum of the fluctuation of ``y`` (mean removed), Hann
    window with amplitude correction [2]: a sinusoid of amplitude A shows a peak ~A.
    Returns (f [Hz], amplitude [unit of y])."""
    y = np.asarray(y, dtype=float)
    y = y - y.mean()
    w = np.hanning(y.size)
    spec = np.abs(np.fft.rfft(y * w)) * 2.0 / w.sum()
    return np.fft.rfftfreq(y.size, dt), spec


def dominant_frequency(y, dt) -> float:
    """Frequency [Hz] of the largest non-DC peak of :func:`amplitude_spectrum`, refined by
    a parabola through the three bins around it (log amplitude)."""
    f, a = amplitude_spectrum(y, dt)
    i = int(np.argmax(a[1:])) + 1
    if 1 <= i < a.size - 1 and a[i - 1] > 0 and a[i + 1] > 0:
        la, lb, lc = np.log(a[i - 1]), np.log(a[i]), np.log(a[i + 1])
        den = la - 2 * lb + lc
        off = 0.5 * (la - lc) / den if den != 0 else 0.0
        return float(f[i] + off * (f[1] - f[0]))
    return float(f[i])


def summary(res: SimulationResult) -> dict:
    """Summary statistics over the steady-state window (JSON-serialisable, SI units)."""
    s, m = res.series, res.steady
    dt = float(s["t"][1] - s["t"][0])
    out = {"units": "SI (m, N, W, Hz, s)", "steady_state_from_s": res.settle,
           "steady_state_samples": int(m.sum()), "mesh_frequency_Hz": res.mesh_frequency}
    amp = {}
    for name in ("y1", "z1", "y2", "z2", "dte"):
        v = s[name][m]
        ac = v - v.mean()
        amp[name] = {"mean": float(v.mean()), "rms": float(np.sqrt(np.mean(v ** 2))),
                     "rms_fluctuation": float(np.sqrt(np.mean(ac ** 2))), "peak_to_peak": float(np.ptp(v)),
                     "dominant_frequency_Hz": dominant_frequency(v, dt)}
    out["displacements"] = amp
    out["dominant_frequency_Hz"] = amp["dte"]["dominant_frequency_Hz"]
    out["dominant_frequency_in_mesh_harmonics"] = amp["dte"]["dominant_frequency_Hz"] / res.mesh_frequency
    out["mean_mesh_force_N"] = float(np.mean(s["F_mesh"][m]))
    out["mesh_force_peak_to_peak_N"] = float(np.ptp(s["F_mesh"][m]))
    out["mean_friction_power_W"] = float(np.mean(s["friction_power"][m]))
    out["mean_input_power_W"] = float(np.mean(s["T1"][m] * s["theta1_dot"][m]))
    out["mean_pinion_speed_rad_s"] = float(np.mean(s["theta1_dot"][m]))
    out["k_mesh_mean_N_per_m"] = float(np.mean(s["k_mesh"][m]))
    # the paper's qualitative findings: y larger than z, correlated trends
    finds = {}
    for g in ("1", "2"):
        yv, zv = s["y" + g][m] - s["y" + g][m].mean(), s["z" + g][m] - s["z" + g][m].mean()
        ry = float(np.sqrt(np.mean(yv ** 2)))
        rz = float(np.sqrt(np.mean(zv ** 2)))
        corr = float(np.corrcoef(yv, zv)[0, 1]) if ry > 0 and rz > 0 else float("nan")
        finds["gear" + g] = {"y_over_z_rms": ry / rz if rz > 0 else float("inf"),
                             "y_over_z_peak_to_peak": float(np.ptp(yv) / np.ptp(zv)) if np.ptp(zv) > 0 else float("inf"),
                             "correlation_y_z": corr,
                             "y_larger_than_z": bool(ry > rz), "trends_correlated": bool(corr > 0.5)}
    finds["quasi_static_ratio_cot_beta_b"] = 1.0 / math.tan(math.atan2(res.model.sb, res.model.cb))
    out["paper_findings"] = finds
    pm = res.model
    out["natural_frequencies_Hz"] = [float(v) for v in dy.natural_frequencies(pm)]
    out["parameters"] = {**pm.params.to_dict(), "J1_used": pm.J1, "J2_used": pm.J2, "k0_mean_mesh_stiffness": pm.k0,
                         "load": res.load, **res.extra}
    out["mu"] = pm.params.mu
    out["table_hash"] = res.table_hash
    out["real_time_factor"] = float(res.t[-1] / res.wall_time) if res.wall_time > 0 else None
    return out


# ---------------------------------------------------------------------------- output
def write_results(res: SimulationResult, out_dir, plots: bool = True) -> dict:
    """Write timeseries.npz (no pickle), timeseries.csv, summary.json and (optionally)
    orbits.png, spectra.png, timeseries.png into ``out_dir``. Returns the summary."""
    from .report import atomic_path, write_text_atomic

    os.makedirs(out_dir, exist_ok=True)
    s = res.series
    names = list(SERIES_UNITS)
    summ = summary(res)
    # every file through a temporary beside it (os.replace): none is ever left half-written
    with atomic_path(os.path.join(out_dir, "timeseries.npz")) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **{k: np.asarray(s[k], dtype=float) for k in names},
                 units=np.array(json.dumps(dict(SERIES_UNITS))))
    data = np.column_stack([s[k] for k in names])
    header = ",".join(f"{k} [{SERIES_UNITS[k]}]" for k in names)
    with atomic_path(os.path.join(out_dir, "timeseries.csv")) as tmp:
        np.savetxt(tmp, data, delimiter=",", header=header, comments="", fmt="%.10g")
    write_text_atomic(os.path.join(out_dir, "summary.json"),
                      json.dumps(summ, indent=2, sort_keys=True, default=lambda o: None))
    if plots:
        plot_orbits(res, os.path.join(out_dir, "orbits.png"))
        plot_spectra(res, os.path.join(out_dir, "spectra.png"))
        plot_timeseries(res, os.path.join(out_dir, "timeseries.png"))
    return summ


def _pyplot():
    import matplotlib  # lazy: plotting is optional
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path, dpi) -> None:
    from .report import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi)


def plot_orbits(res: SimulationResult, path) -> None:
    """The paper's figure: y-z vibration trajectories of pinion and gear centres (steady state), in µm."""
    plt = _pyplot()
    s, m = res.series, res.steady
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for ax, g, name in zip(axes, ("1", "2"), ("pinion", "gear")):
        ax.plot(s["y" + g][m] * 1e6, s["z" + g][m] * 1e6, lw=0.6)
        ax.set_xlabel(f"y{g} [µm] (line of action)")
        ax.set_ylabel(f"z{g} [µm] (axial)")
        ax.set_title(f"{name} centre orbit, μ = {res.model.params.mu:g}")
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    _save(fig, path, 120)
    plt.close(fig)


def plot_spectra(res: SimulationResult, path, n_harmonics: int = 16) -> None:
    """Amplitude spectra of y1, z1, y2, z2 (nm), the DTE (µm) and the mesh force (N), with
    the mesh harmonics and the natural frequencies marked."""
    plt = _pyplot()
    s, m = res.series, res.steady
    dt = float(s["t"][1] - s["t"][0])
    fig, axes = plt.subplots(3, 1, figsize=(10, 9.5), sharex=True)
    # y1/y2 and z1/z2 nearly coincide (the mesh force acts on both gears): distinct styles
    # (pinion: thick and light, gear: thin and dashed on top of it)
    styles = {"y1": dict(color="C0", ls="-", lw=2.2, alpha=0.45), "y2": dict(color="C0", ls="--", lw=0.9),
              "z1": dict(color="C3", ls="-", lw=2.2, alpha=0.45), "z2": dict(color="C3", ls=":", lw=1.1)}
    for name in ("y1", "y2", "z1", "z2"):
        f, a = amplitude_spectrum(s[name][m], dt)
        axes[0].semilogy(f, np.maximum(a * 1e9, 1e-6), label=name, **styles[name])
    f, a = amplitude_spectrum(s["dte"][m], dt)
    axes[1].semilogy(f, np.maximum(a * 1e6, 1e-9), lw=0.8, color="k", label="DTE")
    f, a = amplitude_spectrum(s["F_mesh"][m], dt)
    axes[2].semilogy(f, np.maximum(a, 1e-6), lw=0.8, color="C4", label="mesh force F_mesh")
    fm = res.mesh_frequency
    for ax, unit in zip(axes, ("displacement amplitude [nm]", "DTE amplitude [µm]", "force amplitude [N]")):
        for k in range(1, n_harmonics + 1):
            if k * fm < f[-1]:
                ax.axvline(k * fm, color="r", lw=0.5, alpha=0.4)
        for fn in dy.natural_frequencies(res.model)[1:]:
            ax.axvline(fn, color="g", lw=0.6, ls="--", alpha=0.5)
        ax.set_ylabel(unit)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="upper right")
    axes[0].set_title(f"Amplitude spectra, μ = {res.model.params.mu:g} (red: mesh harmonics k × {fm:.1f} Hz; "
                      "green dashed: natural frequencies)")
    axes[-1].set_xlabel("frequency [Hz]")
    f_top = float(np.max(dy.natural_frequencies(res.model)))
    axes[-1].set_xlim(0, min(f[-1], max((n_harmonics + 0.5) * fm, 1.1 * f_top)))
    fig.tight_layout()
    _save(fig, path, 120)
    plt.close(fig)


def plot_timeseries(res: SimulationResult, path, n_cycles: int = 4) -> None:
    """DTE, mesh force, k_e and friction force over the last ``n_cycles`` mesh cycles."""
    plt = _pyplot()
    s = res.series
    sel = s["t"] >= s["t"][-1] - n_cycles / res.mesh_frequency
    t = s["t"][sel] * 1e3
    fig, axes = plt.subplots(4, 1, figsize=(9, 9), sharex=True)
    for ax, (name, scale, unit) in zip(axes, (("dte", 1e6, "µm"), ("F_mesh", 1e-3, "kN"),
                                              ("k_mesh", 1e-6, "N/µm"), ("friction_force", 1.0, "N"))):
        ax.plot(t, s[name][sel] * scale, lw=0.8)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("t [ms]")
    fig.tight_layout()
    _save(fig, path, 120)
    plt.close(fig)


# ---------------------------------------------------------------------------- CLI
def add_simulate_command(subparsers):
    """Register ``simulate`` on an argparse subparsers object; returns the parser."""
    d = dy.DynamicParameters()
    p = subparsers.add_parser(
        "simulate", help="run the 6-DOF dynamics and write time series, plots and summary.json",
        description="Simulate the helical pair (6-DOF bending-torsion-axial dynamics with friction) "
                    "from its static equilibrium; writes timeseries.npz/.csv, orbits.png, spectra.png, "
                    "timeseries.png and summary.json into --out.")
    p.add_argument("--duration", type=number("duration", 0.0, unit="s"), required=True,
                   help=f"simulated time [s] (required); at most {MAX_OUTPUT_SAMPLES:.0e} output steps (--dt-out) "
                        f"and {MAX_INTERNAL_STEPS:.0e} internal steps (about a minute): 50 s at the defaults of the "
                        "paper case")
    p.add_argument("--mu", type=number("mu", 0.0, 0.5, lo_open=False), default=d.mu, help=f"friction coefficient [-] (default {d.mu})")
    p.add_argument("--speed", type=number("speed", 0.0, unit="rad/s"), default=None,
                   help=f"pinion speed [rad/s] (default {d.omega1:g} = P/T1 of the paper)")
    p.add_argument("--torque", type=number("torque", 0.0, unit="N m"), default=d.T1,
                   help=f"input torque T1 [N m] (default {d.T1:g}), at most the gear set's validity limit "
                        "(nominal Hertz pressure at the pitch point <= 0.02 E*: 15.7 kN m for the paper's set)")
    p.add_argument("--load", choices=("speed", "torque"), default="speed",
                   help="load: speed-regulating (holds --speed) or prescribed torque (default speed)")
    p.add_argument("--load-torque", type=number("load-torque", 0.0, unit="N m"), default=None,
                   help="load torque T2 [N m] (default: quasi-static value for T1 incl. friction loss), at most "
                        "the gear set's torque limit times r_b2/r_b1 (51.7 kN m for the paper's set); a run whose "
                        "dynamic transmission error exceeds 0.1 of the normal module is refused")
    p.add_argument("--c-mesh", type=number("c-mesh", 0.0, unit="N s/m", lo_open=False), default=d.c_mesh, help=f"mesh damping [N s/m] (default {d.c_mesh:g})")
    p.add_argument("--dt-out", type=number("dt-out", 0.0, unit="s"), default=None,
                   help="output interval [s] (default: T_mesh/N, N the smallest power of two >= 32 with at least "
                        "4 samples per period of the highest natural frequency: T_mesh/128 = 50 µs for the paper "
                        f"case); at most {MAX_OUTPUT_SAMPLES:.0e} output steps over --duration")
    p.add_argument("--settle", type=number("settle", 0.0, unit="s", lo_open=False), default=None,
                   help="start of the steady-state window [s] (default 20 mesh cycles)")
    p.add_argument("--max-step", type=number("max-step", 0.0, unit="s"), default=None,
                   help="cap of the internal integration step [s] (default: none, automatic); at most "
                        f"{MAX_INTERNAL_STEPS:.0e} internal steps over --duration")
    p.add_argument("--table", default=None,
                   help="mesh table .npz to use (default: build the paper gear set's table at --torque)")
    p.add_argument("--no-plots", action="store_true", help="skip the PNG plots (default: plots written)")
    p.add_argument("--out", required=True, help="output directory (required)")
    p.set_defaults(func=run_simulate_command)
    return p


def run_simulate_command(args) -> int:
    """Execute ``gearmodel simulate``; returns the exit code (2 on bad arguments)."""
    prog = "gearmodel simulate"
    try:
        from .mesh_table import load_table, mesh_stiffness_table
        if args.table:
            table = load_table(args.table)
            gear = _gear_of(table)
            if gear is None or not gear.is_paper_set():
                g = "gear parameters not recorded" if gear is None else (
                    f"z1={gear.z1}, z2={gear.z2}, m_n={gear.normal_module * 1e3:g} mm, "
                    f"β={math.degrees(gear.helix_angle):.4g}°")
                print(f"note: --table {args.table} is another gear set than the paper's ({g}): its mesh and blank "
                      "inertias are used; masses, bearings and the --speed default stay the paper's")
        else:
            table = mesh_stiffness_table(torque=args.torque)
        base = dy.DynamicParameters(mu=args.mu, c_mesh=args.c_mesh, T1=args.torque,
                                    **({"omega1": args.speed} if args.speed else {}))
        res = simulate(table, base, duration=args.duration, dt_out=args.dt_out, T1=args.torque,
                       T2=args.load_torque, load=args.load, settle=args.settle, max_step=args.max_step)
        summ = write_results(res, args.out, plots=not args.no_plots)
    except (ValueError, OSError) as exc:
        sys.stderr.write(f"{prog}: error: {' '.join(str(exc).split())}\n")
        return 2
    d = summ["displacements"]
    print(f"wrote {args.out}: y1 rms {d['y1']['rms_fluctuation'] * 1e9:.2f} nm, z1 rms "
          f"{d['z1']['rms_fluctuation'] * 1e9:.2f} nm, DTE p-p {d['dte']['peak_to_peak'] * 1e6:.4f} µm, "
          f"dominant {summ['dominant_frequency_Hz']:.1f} Hz, real-time factor {summ['real_time_factor']:.2f}")
    return 0


def main(argv=None) -> int:
    """Stand-alone entry (``python -m gearmodel.simulation simulate ...``)."""
    parser = OneLineParser(prog="gearmodel")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    add_simulate_command(sub)
    args = parser.parse_args(argv)
    return args.func(args)



def plot_sign_convention(path) -> None:
    """Draw the sign convention of gearmodel.dynamics (docs/figures/dynamics-sign-convention.png).

    Left: transverse plane with base circles, line of action T1-T2 (the y axis), positive
    theta1/theta2, the mesh force on each body and the friction force in recess (s = +1).
    Right: plane of action with the tooth normal n = (cos beta_b, sin beta_b) in (y, z).
    """
    plt = _pyplot()
    from matplotlib.patches import Circle, FancyArrowPatch, Arc
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 5.6), gridspec_kw={"width_ratios": [1.6, 1]})
    rb1, rb2 = 1.0, 2.0
    alpha = np.radians(38.0)  # exaggerated for legibility
    o1 = np.array([0.0, 0.0])
    a = (rb1 + rb2) / np.cos(alpha)
    o2 = np.array([a, 0.0])
    u = np.array([np.sin(alpha), -np.cos(alpha)])   # LOA direction T1 -> T2 = +y
    r = np.array([np.cos(alpha), np.sin(alpha)])    # perpendicular: O1 -> T1
    t1, t2 = o1 + rb1 * r, o2 - rb2 * r
    pc = o1 + np.array([rb1 / np.cos(alpha), 0.0])
    arrow = lambda p, q, c="k", lw=1.2: ax.add_patch(FancyArrowPatch(p, q, arrowstyle="-|>", mutation_scale=13,
                                                                     color=c, lw=lw))
    for o, rr, name in ((o1, rb1, "pinion (1)"), (o2, rb2, "gear (2)")):
        ax.add_patch(Circle(o, rr, fill=False, lw=1.0, ls="--"))
        ax.plot(*o, "k+", ms=10)
        ax.text(o[0], o[1] - 0.3, name, ha="center")
    ax.plot([t1[0], t2[0]], [t1[1], t2[1]], "b-", lw=1.5)
    for p_, nm, off in ((t1, "T1", (-0.35, 0.05)), (t2, "T2", (0.1, -0.15)), (pc, "C", (0.1, 0.05))):
        ax.plot(*p_, "ko", ms=4)
        ax.text(p_[0] + off[0], p_[1] + off[1], nm)
    arrow(t1 + 0.25 * r + 0.2 * u, t1 + 0.25 * r + 1.0 * u, "b")
    ax.text(*(t1 + 0.25 * r + 1.0 * u + [0.1, 0.1]), "+y", color="b", fontsize=10)
    pr = pc + 0.45 * u  # a contact point in recess
    ax.plot(*pr, "ro", ms=5)
    arrow(pr, pr + 0.8 * u, "k", 1.6)
    ax.text(*(pr + 0.8 * u + [0.1, 0.0]), "1", fontsize=10, weight="bold")
    arrow(pr, pr - 0.8 * u, "0.45", 1.6)
    ax.text(*(pr - 0.8 * u + [-0.25, 0.05]), "2", fontsize=10, weight="bold", color="0.45")
    arrow(pr, pr + 0.6 * r, "r")
    ax.text(*(pr + 0.6 * r + [0.05, 0.05]), "3", fontsize=10, weight="bold", color="r")
    arrow(pr, pr - 0.6 * r, "m")
    ax.text(*(pr - 0.6 * r + [-0.25, -0.2]), "4", fontsize=10, weight="bold", color="m")
    # rotation senses: pinion clockwise (contact point moves along +y), gear counter-clockwise
    ax.add_patch(Arc(o1, 1.2, 1.2, theta1=200, theta2=300, color="g", lw=1.5))
    e1 = o1 + 0.6 * np.array([np.cos(np.radians(200)), np.sin(np.radians(200))])
    arrow(o1 + 0.6 * np.array([np.cos(np.radians(215)), np.sin(np.radians(215))]), e1, "g")
    ax.text(o1[0] - 1.0, o1[1] - 0.85, "+theta1, +T1", color="g", fontsize=9)
    ax.add_patch(Arc(o2, 2.4, 2.4, theta1=190, theta2=250, color="g", lw=1.5))
    e2 = o2 + 1.2 * np.array([np.cos(np.radians(250)), np.sin(np.radians(250))])
    arrow(o2 + 1.2 * np.array([np.cos(np.radians(235)), np.sin(np.radians(235))]), e2, "g")
    ax.text(o2[0] - 0.5, o2[1] - 1.45, "+theta2, load -T2", color="g", fontsize=9)
    ax.text(-1.4, 2.0, "delta = cb (y1 + rb1 th1 - y2 - rb2 th2) + sb (z1 - z2)\n"
                       "F = k_e (delta - e) + c_m (delta' - e') >= 0", fontsize=9, family="monospace")
    ax.text(-1.4, -2.2, "red dot: a contact in recess (rho1 = l > rho_C, s = +1), D = T1T2\n"
                        "1: F cos(bb) on the gear (+y)     2: F cos(bb) on the pinion (-y)\n"
                        "3: friction mu N on the pinion, torque -mu N l (opposes theta1)\n"
                        "4: friction mu N on the gear, torque +mu N (D - l) (along theta2)", fontsize=8,
            family="monospace", va="top")
    ax.set_aspect("equal")
    ax.set_xlim(-1.5, a + 2.3)
    ax.set_ylim(-3.2, 2.6)
    ax.axis("off")
    ax.set_title("transverse plane (view along the pinion axis)")
    # plane of action
    bb = np.radians(26.5)
    bx.annotate("", xy=(1.0, 0.0), xytext=(0, 0), arrowprops=dict(arrowstyle="-|>", color="b"))
    bx.text(1.02, -0.05, "+y", color="b")
    bx.annotate("", xy=(0.0, 1.0), xytext=(0, 0), arrowprops=dict(arrowstyle="-|>", color="b"))
    bx.text(0.03, 1.0, "+z (axial)", color="b")
    bx.annotate("", xy=(0.8 * np.cos(bb), 0.8 * np.sin(bb)), xytext=(0, 0),
                arrowprops=dict(arrowstyle="-|>", color="k", lw=2))
    bx.text(0.8 * np.cos(bb) + 0.02, 0.8 * np.sin(bb), "n: force F n on the gear,\n-F n on the pinion", fontsize=8)
    bx.add_patch(Arc((0, 0), 0.6, 0.6, theta1=0, theta2=np.degrees(bb)))
    bx.text(0.33, 0.05, "beta_b", fontsize=8)
    bx.plot([-0.5 * np.sin(bb) + 0.3, 0.5 * np.sin(bb) + 0.3], [0.5 * np.cos(bb) - 0.2, -0.5 * np.cos(bb) - 0.2],
            "r-", lw=2)
    bx.text(0.45, -0.6, "contact line\n(perpendicular to n)", color="r", fontsize=8)
    bx.text(-0.35, -0.95, "F_y = F cos(bb), F_z = F sin(bb); friction projected as mu F fric_n (cb, sb)\n"
                          "on the pinion, opposite on the gear (the paper's projection)", fontsize=8)
    bx.set_aspect("equal")
    bx.set_xlim(-0.4, 1.5)
    bx.set_ylim(-1.1, 1.2)
    bx.axis("off")
    bx.set_title("plane of action (y, z)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
