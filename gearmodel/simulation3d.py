"""Running the 3-D lumped helical-pair model (6 DOF per gear, :mod:`gearmodel.dynamics3d`):
one scenario from its static equilibrium, its time series, summary, result files and
figures, and ``gearmodel simulate --model 3d``.

What is recorded: the 25 states (translations x off the line of action, y along it, z
axial; tilts psi_x, psi_y; spins), the mesh outputs of :func:`gearmodel.dynamics3d.outputs`
and the loads each gear puts on its bearings, in the model's axes (F_x, F_y, F_z, M_x, M_y)
and in the gear frame of a drivetrain engineer (tangential F_t, radial F_r, axial F_a, the
tilting moment M_t about the tangential axis, M_r about the radial axis;
:func:`gearmodel.dynamics3d.to_gear_frame`), and the radial loads of each of a gear's two
bearings (:func:`gearmodel.dynamics3d.bearing_reactions`, the lever rule). The summary states the static references the
bearing-load means are compared with: the textbook helical force components (Shigley
section 13-16, Niemann & Winter [9 of gearmodel.dynamics3d]) and the model's own statics
averaged over the mesh cycle. The mesh-order content of a signal is its least-squares
Fourier coefficient against the pinion's mesh phase theta1 / (2 pi / z1) (order tracking:
exact for a periodic response at a varying speed).

The paper's findings (y larger than z, correlated y-z trends [1]) are restated for the
3-D model: which translation dominates, the correlations of the transverse (x-y) and the
y-z orbit, and the mesh-frequency content of the off-line-of-action motion x, which the
friction force mu N excites (He, Gunda & Singh, J. Sound Vib. 301 (2007) 927-949).

References
----------
.. [1] The reference paper (shared/paper): vibration trajectories in the y-z plane,
   y amplitude larger than z, correlated trends.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys
import time
from dataclasses import dataclass

import numpy as np

from . import dynamics3d as d3
from .simulation_core import (SimulationResult, check_validity, dominant_frequency, load_torques, mesh_output_step,
                              run_settings)

#: Internal steps one run may take: about 50 us each in numpy (1e7: about 8 minutes, 200 s
#: of the paper case at the default step; a progress line every few seconds meanwhile).
MAX_INTERNAL_STEPS_3D = 10_000_000
#: Seconds between two progress lines.
PROGRESS_INTERVAL = 5.0
#: Mesh orders whose amplitudes the summary gives.
N_MESH_ORDERS = 3

#: Bearing-load components per gear in the gear frame, then the model's axes: (unit, what it is).
BEARING_COMPONENTS = {
    "F_t": ("N", "tangential bearing force (along the flanks' motion at the pitch point)"),
    "F_r": ("N", "radial bearing force (positive from the pinion centre towards the gear centre)"),
    "F_a": ("N", "axial bearing force (thrust, positive along the tooth normal's axial sense +z)"),
    "M_t": ("N m", "tilting bearing moment about the tangential axis (the axial force's moment F_a r_w)"),
    "M_r": ("N m", "tilting bearing moment about the radial axis"),
    "F_res": ("N", "resultant transverse bearing force |(F_t, F_r)| (the radial load a bearing sees)"),
    "F_x": ("N", "bearing force along x, normal to the plane of action (the friction direction)"),
    "F_y": ("N", "bearing force along y, the transverse line of action"),
    "F_z": ("N", "bearing force along z, axial"),
    "M_x": ("N m", "bearing moment about x"),
    "M_y": ("N m", "bearing moment about y"),
}
#: Per-bearing radial loads (bearing A at z_A = -L/2 - e, B at z_B = L/2 - e from the body
#: centre; :func:`gearmodel.dynamics3d.bearing_reactions`), key <component><A|B><gear>.
BEARING_REACTIONS = {
    f"{c}{b}": (unit, f"bearing {b} ({where}): {what}")
    for b, where in (("A", "at z = -L/2 - e"), ("B", "at z = +L/2 - e"))
    for c, unit, what in (("F_t", "N", "tangential force"), ("F_r", "N", "radial force (positive towards the gear "
                                                                               "centre)"),
                          ("F_res", "N", "resultant radial load |(F_t, F_r)|"), ("F_x", "N", "force along x"),
                          ("F_y", "N", "force along y"))}
GEAR_NAMES = {1: "pinion", 2: "gear"}
#: Displacements in the summary: the translations, the tilts and the DTE.
DISPLACEMENTS = ("x1", "y1", "z1", "x2", "y2", "z2", "psi_x1", "psi_y1", "psi_x2", "psi_y2", "dte")

SERIES_UNITS_3D = {"t": "s", **dict(zip(d3.STATE_NAMES, d3.STATE_UNITS)),
                   "dte": "m", "F_mesh": "N", "k_mesh": "N/m", "lever": "m", "phase": "1",
                   "friction_force": "N", "friction_torque1": "N m", "friction_torque2": "N m",
                   "friction_tilt": "N m", "friction_power": "W", "T1": "N m", "T2_load": "N m",
                   **{f"bearing_{c}{g}": u for g in (1, 2) for c, (u, _) in BEARING_COMPONENTS.items()},
                   **{f"bearing_{c}{g}": u for g in (1, 2) for c, (u, _) in BEARING_REACTIONS.items()}}


@dataclass(frozen=True)
class Simulation3DResult(SimulationResult):
    """A recorded 3-D run (the fields of the 6-DOF run's record, ``model`` a
    :class:`gearmodel.dynamics3d.Model3D`): ``series`` maps the names of
    :data:`SERIES_UNITS_3D` to arrays (N,)."""


class Progress:
    """Progress of a long run on ``stream``: every ``interval`` seconds of wall time one line
    (simulated time, share done, elapsed, estimate left); on a terminal the line is
    rewritten in place. Runs shorter than ``interval`` print nothing."""

    def __init__(self, total: float, stream=None, interval: float = PROGRESS_INTERVAL, clock=time.perf_counter,
                 prefix: str = "gearmodel simulate"):
        self.total, self.stream, self.interval, self.clock, self.prefix = total, stream, interval, clock, prefix
        self.start = self.last = clock()
        self.tty = bool(stream is not None and getattr(stream, "isatty", lambda: False)())
        self.printed = False

    def update(self, t_sim: float) -> None:
        if self.stream is None:
            return
        now = self.clock()
        if now - self.last < self.interval:
            return
        self.last = now
        el = now - self.start
        share = t_sim / self.total if self.total > 0 else 1.0
        left = el * (1.0 / share - 1.0) if share > 0 else math.inf
        line = (f"{self.prefix}: {t_sim:.4g} of {self.total:.4g} s simulated ({100 * share:.0f} %), "
                f"{el:.0f} s elapsed, about {left:.0f} s left")
        self.stream.write(("\r" + line + "\033[K") if self.tty else line + "\n")
        self.stream.flush()
        self.printed = True

    def close(self, note: str = "") -> None:
        """End the progress display; after a long run (a line was printed) also ``note``."""
        if self.stream is None or not self.printed:
            return
        if self.tty:
            self.stream.write("\n")
        if note:
            self.stream.write(f"{self.prefix}: {note}\n")
        self.stream.flush()


def table_digest(table: d3.MeshTable3D) -> str:
    """sha256 of the table's grids and scalars (identifies the table a summary came from)."""
    h = hashlib.sha256()
    for name in ("phase", "mu") + d3.GRID_ARRAYS:
        h.update(np.ascontiguousarray(getattr(table, name), dtype="<f8").tobytes())
    h.update(json.dumps(table.scalars, sort_keys=True).encode())
    return h.hexdigest()


def default_dt_out_3d(model: d3.Model3D, omega1: float) -> float:
    """The default output step of the 6-DOF simulation's rule
    (:func:`gearmodel.simulation_core.mesh_output_step`; T_mesh / 128 = 50 us for the paper case)."""
    return mesh_output_step(model.pitch / omega1, max(float(np.max(d3.natural_frequencies(model))), model.f_max))


def simulate_3d(table: d3.MeshTable3D, params: d3.Parameters3D = d3.Parameters3D(), duration: float = 0.5,
                dt_out: float | None = None, T1=None, T2=None, load: str = "speed", omega1: float | None = None,
                settle: float | None = None, max_step: float | None = None, progress=None) -> Simulation3DResult:
    """Run one scenario of the 3-D model from its static equilibrium.

    Arguments as :func:`gearmodel.simulation_core.simulate` (``table`` a MeshTable3D,
    ``params`` Parameters3D): T1, T2 [N m] numbers or functions of t (held over each
    output interval), T2 by default the phase-averaged quasi-static load torque; load
    "speed" (regulated at omega1) or "torque"; settle the start of the steady-state window
    (default 20 mesh cycles, at most half the duration). ``progress``: a text stream for
    :class:`Progress` lines (None: silent). Work is bounded before anything is allocated
    (MAX_OUTPUT_SAMPLES output samples, :data:`MAX_INTERNAL_STEPS_3D` internal steps); a
    run whose DTE leaves DTE_LIMIT_MODULE_FRACTION of the normal module is refused.
    """
    model = d3.prepare(table, params)
    omega1, t_mesh, dt_out, settle, n_out = run_settings(duration, load, params.omega1 if omega1 is None else omega1,
                                                         model.pitch, dt_out, lambda w: default_dt_out_3d(model, w),
                                                         max_step, settle)
    n_sub, h = d3.internal_step(model, dt_out, max_step)
    if n_out * n_sub > MAX_INTERNAL_STEPS_3D:
        raise ValueError(f"{n_out * n_sub:.3g} internal steps of {h:.3g} s over duration={duration:g} s, more than "
                         f"the {MAX_INTERNAL_STEPS_3D:.0e} allowed (about 8 minutes); raise max_step (automatic: "
                         f"{model.h_max:.3g} s) or shorten the duration to at most "
                         f"{MAX_INTERNAL_STEPS_3D / n_sub * dt_out:.3g} s")
    tt = np.arange(n_out + 1) * dt_out
    t1s, t2s, gear = load_torques(tt, params.T1 if T1 is None else T1, T2,
                                  lambda t1: d3.mean_load_torque(model, t1), table, model.rb2 / model.rb1)
    omega_ref = omega1 if load == "speed" else None
    x = d3.static_equilibrium(model, float(t1s[0]), omega1)
    xs = np.empty((n_out + 1, d3.N_STATE))
    xs[0] = x
    chunks = -(-n_sub // d3.MAX_SUBSTEPS)   # advance bounds the sub-steps of one call
    prog = Progress(duration, progress)
    wall = time.perf_counter()
    for j in range(n_out):
        for k in range(chunks):
            x = d3.advance(model, x, dt_out / chunks, t1s[j], t2s[j], max_step=max_step, omega_ref=omega_ref)
        xs[j + 1] = x
        prog.update(tt[j + 1])
    wall = time.perf_counter() - wall
    prog.close(f"integrated in {wall:.0f} s; now the outputs, summary and files")
    out = d3.outputs(model, xs)
    check_validity(out["dte"], xs, gear, model)
    series = {"t": tt, **{name: xs[:, i] for i, name in enumerate(d3.STATE_NAMES)}}
    for name in ("dte", "F_mesh", "k_mesh", "lever", "friction_force", "friction_torque1", "friction_torque2",
                 "friction_tilt", "friction_power"):
        series[name] = out[name]
    series["phase"] = model.phase_of(xs[:, d3.STATE_NAMES.index("theta1")])
    series["T1"] = t1s
    series["T2_load"] = d3.load_torque(model, xs, t2s, omega_ref)
    glob, frame = out["bearing"], d3.to_gear_frame(model, out["bearing"])
    for gi in (0, 1):
        g = gi + 1
        for c, arr, col in (("F_t", frame, 0), ("F_r", frame, 1), ("F_a", frame, 2), ("M_t", frame, 3),
                            ("M_r", frame, 4), ("F_x", glob, 0), ("F_y", glob, 1), ("F_z", glob, 2),
                            ("M_x", glob, 3), ("M_y", glob, 4)):
            series[f"bearing_{c}{g}"] = arr[:, gi, col].copy()
        series[f"bearing_F_res{g}"] = np.hypot(frame[:, gi, 0], frame[:, gi, 1])
    react = d3.bearing_reactions(model, glob)                     # (N, gear, bearing, x/y)
    react_frame = d3.reactions_to_gear_frame(model, react)        # (N, gear, bearing, t/r)
    for gi in (0, 1):
        for bi, b in enumerate("AB"):
            g = gi + 1
            for c, arr, col in (("F_t", react_frame, 0), ("F_r", react_frame, 1), ("F_x", react, 0),
                                ("F_y", react, 1)):
                series[f"bearing_{c}{b}{g}"] = arr[:, gi, bi, col].copy()
            series[f"bearing_F_res{b}{g}"] = np.hypot(react_frame[:, gi, bi, 0], react_frame[:, gi, bi, 1])
    return Simulation3DResult(series=series, model=model, settle=settle, mesh_frequency=1.0 / t_mesh, load=load,
                              wall_time=wall, table_hash=table_digest(table),
                              extra={"omega1": omega1, "dt_out": dt_out, "duration": duration, "internal_step": h,
                                     "T1_initial": float(t1s[0])})


# ---------------------------------------------------------------------------- analysis
def mesh_order_projector(order_position, n_orders: int = N_MESH_ORDERS) -> np.ndarray:
    """The least-squares projector (2 n_orders + 1, N) onto a mean and n_orders cosine-sine
    pairs of the mesh position ``order_position`` (theta1 / angular pitch, in mesh cycles):
    computed once per window, applied to every signal of it."""
    p = 2.0 * math.pi * np.asarray(order_position, dtype=float)
    cols = [np.ones_like(p)]
    for k in range(1, n_orders + 1):
        cols += [np.cos(k * p), np.sin(k * p)]
    return np.linalg.pinv(np.column_stack(cols))


def mesh_order_amplitudes(y, order_position=None, n_orders: int = N_MESH_ORDERS, projector=None) -> list:
    """Amplitudes of the mesh orders 1..n_orders of ``y`` against the mesh position
    (least-squares fit of a mean and n_orders cosine-sine pairs: exact for a response
    periodic in the mesh position); ``projector`` from :func:`mesh_order_projector`."""
    proj = mesh_order_projector(order_position, n_orders) if projector is None else projector
    y = np.asarray(y, dtype=float)
    coef = proj @ (y - y.mean())
    return [float(math.hypot(coef[2 * k - 1], coef[2 * k])) for k in range(1, (coef.size - 1) // 2 + 1)]


def _stats(v, dt, proj) -> dict:
    ac = v - v.mean()
    return {"mean": float(v.mean()), "rms": float(np.sqrt(np.mean(v ** 2))),
            "rms_fluctuation": float(np.sqrt(np.mean(ac ** 2))), "peak_to_peak": float(np.ptp(v)),
            "min": float(v.min()), "max": float(v.max()),
            "dominant_frequency_Hz": dominant_frequency(v, dt) if np.ptp(v) > 0 else 0.0,
            "mesh_order_amplitudes": mesh_order_amplitudes(v, projector=proj)}


def static_bearing_loads(model: d3.Model3D, T1: float, omega1: float) -> np.ndarray:
    """The model's static bearing loads in the gear frame (2, 5), averaged over the table's
    mesh phases: the reference of the dynamic means (equal for a steady response)."""
    loads = [d3.bearing_loads(model, d3.static_equilibrium(model, T1, omega1, theta1=float(ph) * model.pitch))
             for ph in model.phase]
    return d3.to_gear_frame(model, np.mean(loads, axis=0))


def reaction_references(model: d3.Model3D, frame_loads) -> np.ndarray:
    """Per-bearing (F_t, F_r) [N] (2 gears, 2 bearings, 2) of gear-frame bearing loads
    (2, 5) (static or textbook) by the lever rule of :func:`gearmodel.dynamics3d.bearing_reactions`."""
    return d3.reactions_to_gear_frame(model, d3.bearing_reactions(model, d3.from_gear_frame(model, frame_loads)))


def textbook_bearing_loads(model: d3.Model3D, T1: float) -> np.ndarray:
    """Bearing loads (2, 5) in the gear frame of the frictionless textbook helical mesh at
    the working pitch circle (:func:`gearmodel.dynamics3d.helical_force_components`): the
    pinion's bearings carry (-F_t, -F_r, -F_a, M_a1, 0), the gear's (F_t, F_r, F_a, M_a2, 0)."""
    tb = d3.helical_force_components(model, T1)
    return np.array([[-tb["F_t"], -tb["F_r"], -tb["F_a"], tb["M_a1"], 0.0],
                     [tb["F_t"], tb["F_r"], tb["F_a"], tb["M_a2"], 0.0]])


def summary_3d(res: Simulation3DResult) -> dict:
    """Summary over the steady-state window (JSON-serialisable, SI units): the keys of the
    6-DOF summary (``displacements.<name>.rms_fluctuation``, ...) for the 3-D coordinates,
    ``bearing_loads.<component><gear>`` and ``paper_findings``."""
    s, m, model = res.series, res.steady, res.model
    dt = float(s["t"][1] - s["t"][0])
    pos = s["theta1"][m] / model.pitch
    proj = mesh_order_projector(pos)
    out = {"model": "3d", "units": "SI (m, rad, N, N m, W, Hz, s)", "steady_state_from_s": res.settle,
           "steady_state_samples": int(m.sum()), "mesh_frequency_Hz": res.mesh_frequency,
           "mesh_order_amplitudes": f"amplitudes of mesh orders 1..{N_MESH_ORDERS} (least squares against "
                                    "theta1 / (2 pi / z1))"}
    out["displacements"] = {n: {**_stats(s[n][m], dt, proj), "unit": SERIES_UNITS_3D[n]} for n in DISPLACEMENTS}
    out["dominant_frequency_Hz"] = out["displacements"]["dte"]["dominant_frequency_Hz"]
    out["dominant_frequency_in_mesh_harmonics"] = out["dominant_frequency_Hz"] / res.mesh_frequency
    for key, name in (("mean_mesh_force_N", "F_mesh"), ("mean_friction_power_W", "friction_power"),
                      ("mean_pinion_speed_rad_s", "theta1_dot"), ("k_mesh_mean_N_per_m", "k_mesh"),
                      ("mean_load_centre_lever_m", "lever")):
        out[key] = float(np.mean(s[name][m]))
    out["mesh_force_peak_to_peak_N"] = float(np.ptp(s["F_mesh"][m]))
    out["mean_input_power_W"] = float(np.mean(s["T1"][m] * s["theta1_dot"][m]))
    T1 = float(np.mean(s["T1"][m]))
    static = static_bearing_loads(model, T1, float(np.mean(s["theta1_dot"][m])))
    book = textbook_bearing_loads(model, T1)
    react_static, react_book = reaction_references(model, static), reaction_references(model, book)
    loads = {}
    for gi, g in ((0, 1), (1, 2)):
        for col, c in enumerate(BEARING_COMPONENTS):
            unit, what = BEARING_COMPONENTS[c]
            v = s[f"bearing_{c}{g}"][m]
            e = {**_stats(v, dt, proj), "peak": float(np.max(np.abs(v))), "unit": unit,
                 "description": f"{GEAR_NAMES[g]}: {what}"}
            if col < 5:   # gear frame: the static references
                scale = np.abs(static[gi, :3] if unit == "N" else static[gi, 3:]).max()
                e["static_model"] = float(static[gi, col])
                e["static_textbook"] = float(book[gi, col])
                e["relative_deviation_from_static_model"] = float(abs(e["mean"] - static[gi, col]) / scale)
                e["relative_deviation_from_textbook"] = float(abs(e["mean"] - book[gi, col]) / scale)
            loads[f"{c}{g}"] = e
        scale = np.abs(static[gi, :3]).max()
        for c, (unit, what) in BEARING_REACTIONS.items():
            v = s[f"bearing_{c}{g}"][m]
            e = {**_stats(v, dt, proj), "peak": float(np.max(np.abs(v))), "unit": unit,
                 "description": f"{GEAR_NAMES[g]}: {what}"}
            col = {"F_t": 0, "F_r": 1}.get(c[:-1])
            if col is not None:   # the lever rule of the static references
                bi = "AB".index(c[-1])
                e["static_model"] = float(react_static[gi, bi, col])
                e["static_textbook"] = float(react_book[gi, bi, col])
                e["relative_deviation_from_static_model"] = float(abs(e["mean"] - e["static_model"]) / scale)
                e["relative_deviation_from_textbook"] = float(abs(e["mean"] - e["static_textbook"]) / scale)
            loads[f"{c}{g}"] = e
    out["bearing_loads"] = loads
    out["bearing_loads_reference"] = (
        "static_model: the model's static bearing loads averaged over the mesh phases (friction and the load "
        "centre included); static_textbook: frictionless helical force components at the working pitch circle "
        "(F_t = T1/r_w1, F_r = F_t tan alpha_wt, F_a = F_t tan beta_w, M_t = F_a r_w); relative deviations "
        "are of the mean, relative to the largest static force (moment) of that gear. <component>A<gear>, "
        "<component>B<gear>: the radial loads on each of the gear's two bearings (A at z = -L/2 - e, B at "
        "z = L/2 - e from the gear centre; L the bearing span, e the bearing offset), from the gear's bearing "
        "force and moment by the lever rule; their static references are the lever rule of the references above")
    out["paper_findings"] = _findings(s, m, model, proj)
    out["natural_frequencies_Hz"] = [float(v) for v in d3.natural_frequencies(model)]
    out["parameters"] = {**model.params.to_dict(), "k0_mean_mesh_stiffness": model.k0,
                         "mean_load_centre_lever_a0": model.a0, "load": res.load, **res.extra}
    out["mu"] = model.params.mu
    out["table_hash"] = res.table_hash
    out["real_time_factor"] = float(res.t[-1] / res.wall_time) if res.wall_time > 0 else None
    return out


def _findings(s, m, model, proj) -> dict:
    """The paper's qualitative findings [1] read in the 3-D model, per gear."""
    def corr(a, b):
        return float(np.corrcoef(a, b)[0, 1]) if np.std(a) > 0 and np.std(b) > 0 else float("nan")

    finds = {}
    for g in ("1", "2"):
        v = {d: s[d + g][m] - np.mean(s[d + g][m]) for d in ("x", "y", "z")}
        r = {d: float(np.sqrt(np.mean(a ** 2))) for d, a in v.items()}
        amp = {d: mesh_order_amplitudes(v[d], projector=proj)[0] for d in v}
        ratio = lambda a, b: a / b if b > 0 else float("inf")  # noqa: E731
        finds["gear" + g] = {
            "rms_fluctuation_m": r, "mesh_frequency_amplitude_m": amp,
            "largest_translation": max(r, key=r.get), "y_larger_than_z": bool(r["y"] > r["z"]),
            "x_over_y_rms": ratio(r["x"], r["y"]), "y_over_z_rms": ratio(r["y"], r["z"]),
            "x_over_y_mesh_frequency": ratio(amp["x"], amp["y"]),
            "correlation_x_y": corr(v["x"], v["y"]), "correlation_y_z": corr(v["y"], v["z"]),
            "transverse_orbit_degenerate": bool(abs(corr(v["x"], v["y"])) > 0.99) if r["x"] > 0 else True,
            "y_z_orbit_degenerate": bool(abs(corr(v["y"], v["z"])) > 0.99)}
    finds["quasi_static_ratio_cot_beta_b"] = model.cb / model.sb
    return finds


# ---------------------------------------------------------------------------- output
def write_results_3d(res: Simulation3DResult, out_dir, plots: bool = True) -> dict:
    """Write timeseries.npz (no pickle), timeseries.csv, summary.json, findings.md and
    (optionally) the figures (:mod:`gearmodel.simulation3d_plots`) into ``out_dir``.
    Returns the summary."""
    from .report import atomic_path, write_text_atomic

    os.makedirs(out_dir, exist_ok=True)
    s, names = res.series, list(SERIES_UNITS_3D)
    summ = summary_3d(res)
    with atomic_path(os.path.join(out_dir, "timeseries.npz")) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **{k: np.asarray(s[k], dtype=float) for k in names},
                 units=np.array(json.dumps(SERIES_UNITS_3D)))
    header = ",".join(f"{k} [{SERIES_UNITS_3D[k]}]" for k in names)
    with atomic_path(os.path.join(out_dir, "timeseries.csv")) as tmp:
        np.savetxt(tmp, np.column_stack([s[k] for k in names]), delimiter=",", header=header, comments="",
                   fmt="%.10g")
    if plots:
        from .simulation3d_plots import write_figures
        summ["figures"] = write_figures(res, out_dir)
    write_text_atomic(os.path.join(out_dir, "summary.json"),
                      json.dumps(json_safe(summ), indent=2, sort_keys=True, allow_nan=False))
    write_text_atomic(os.path.join(out_dir, "findings.md"), findings_markdown(summ))
    return summ


def json_safe(value):
    """``value`` with every NaN or infinite float as None (strict JSON; e.g. a correlation
    with a coordinate that does not move)."""
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def findings_markdown(summ: dict) -> str:
    """How the paper's conclusions read in this 3-D run (markdown, numbers from ``summ``)."""
    f, d, b = summ["paper_findings"], summ["displacements"], summ["bearing_loads"]
    nm = lambda v: f"{v * 1e9:.1f} nm"  # noqa: E731
    lines = [f"# The paper's findings in the 3-D model (μ = {summ['mu']:g})", "",
             f"Steady state from {summ['steady_state_from_s']:.4g} s ({summ['steady_state_samples']} samples), "
             f"mesh frequency {summ['mesh_frequency_Hz']:.2f} Hz. x is normal to the plane of action (the "
             "direction of tooth friction), y along the transverse line of action, z axial.", "",
             "| | pinion | gear |", "|---|---|---|"]
    for label, key, fmt in (("RMS fluctuation x, y, z", "rms_fluctuation_m", None),
                            ("mesh-frequency amplitude x, y, z", "mesh_frequency_amplitude_m", None),
                            ("largest translation", "largest_translation", str),
                            ("x/y (RMS)", "x_over_y_rms", "{:.3f}".format),
                            ("y/z (RMS; cot βb = {:.3f})".format(f["quasi_static_ratio_cot_beta_b"]), "y_over_z_rms",
                             "{:.3f}".format),
                            ("correlation x–y (transverse orbit)", "correlation_x_y", "{:+.4f}".format),
                            ("correlation y–z", "correlation_y_z", "{:+.6f}".format)):
        cells = []
        for g in ("gear1", "gear2"):
            v = f[g][key]
            cells.append(", ".join(nm(v[c]) for c in "xyz") if fmt is None else fmt(v))
        lines.append(f"| {label} | {cells[0]} | {cells[1]} |")
    g1 = f["gear1"]
    lines += ["", "**y dominant?** " + (
        "Yes: y is the largest translation." if g1["largest_translation"] == "y" else
        f"No: the largest translation is {g1['largest_translation']} (x/y = {g1['x_over_y_rms']:.2f} for the "
        "pinion). The paper's 6-DOF model has no x and projects friction onto y; here friction acts along x."),
        f"y > z holds ({'yes' if g1['y_larger_than_z'] else 'no'}: y/z = {g1['y_over_z_rms']:.3f}).", "",
        "**y–z coupling.** " + (
            f"The y–z orbit is a line (correlation {g1['correlation_y_z']:+.6f}): y and z respond to the one "
            "mesh force along the tooth normal through bearings of equal stiffness at the gear centre, "
            "z = tan βb · y; a gear off the mid-span of its bearings (--bearing-offset1/2: the tilting moments then "
            "act on y) or different radial and axial bearing stiffness (--k-bearing-z) opens it."
            if g1["y_z_orbit_degenerate"]
            else f"The y–z orbit is open (correlation {g1['correlation_y_z']:+.4f})."),
        "The transverse (x–y) orbit is " + ("a line" if g1["transverse_orbit_degenerate"] else "a loop") +
        f" (correlation {g1['correlation_x_y']:+.4f}).", "",
        "**Bearing loads** (mean; static model / textbook without friction):", "",
        "| component | pinion | gear |", "|---|---|---|"]
    for c in ("F_t", "F_r", "F_a", "M_t", "M_r"):
        unit = BEARING_COMPONENTS[c][0]
        cells = [f"{b[c + g]['mean']:.1f} ({b[c + g]['static_model']:.1f} / {b[c + g]['static_textbook']:.1f}) "
                 f"{unit}, RMS fluct. {b[c + g]['rms_fluctuation']:.2f}" for g in ("1", "2")]
        lines.append(f"| {c} | {cells[0]} | {cells[1]} |")
    lines += ["", f"DTE mean {d['dte']['mean'] * 1e6:.3f} µm, p-p {d['dte']['peak_to_peak'] * 1e6:.3f} µm; "
              f"friction power {summ['mean_friction_power_W']:.1f} W.", ""]
    return "\n".join(lines)


# ---------------------------------------------------------------------------- CLI
MODELS = ("paper-6dof", "3d")
#: Options of ``simulate`` that only the 3-D model has, with their Parameters3D field.
OPTIONS_3D = {"k_bearing_x": "--k-bearing-x", "k_bearing_z": "--k-bearing-z", "bearing_span": "--bearing-span",
              "bearing_offset1": "--bearing-offset1", "bearing_offset2": "--bearing-offset2",
              "lock_tilt": "--lock-tilt"}


def add_model_option(parser):
    """Add ``--model`` and the 3-D options to the ``simulate`` parser; ``--model 3d`` runs
    :func:`run_simulate_3d_command`, ``paper-6dof`` (default) the parser's own command."""
    from .cli_args import number

    p3 = d3.Parameters3D()
    parser.add_argument("--model", choices=MODELS, default="paper-6dof",
                        help="dynamic model: paper-6dof (the paper's y, z, theta per gear; default) or 3d (x, y, z, "
                             "two tilts and the spin per gear, friction normal to the plane of action, bearing "
                             "forces [N] and moments [N m]; also writes findings.md and bearing-load figures)")
    parser.add_argument("--k-bearing-x", type=number("k-bearing-x", 0.0, 1e13, unit="N/m", hi_open=True),
                        default=None, help="3d only: bearing stiffness off the line of action x [N/m] (default: "
                                           f"the paper's {p3.k_bearing:g}, as along y)")
    parser.add_argument("--k-bearing-z", type=number("k-bearing-z", 0.0, 1e13, unit="N/m", hi_open=True),
                        default=None, help="3d only: axial bearing stiffness [N/m] (default: the paper's "
                                           f"{p3.k_bearing:g}, as along y)")
    parser.add_argument("--bearing-span", type=number("bearing-span", 0.0, 10.0, unit="m", hi_open=True),
                        default=None, help="3d only: distance between the two bearings of each shaft [m] "
                                           f"(default {p3.bearing_span:g}); sets the tilting stiffness "
                                           "k_bearing (span/2)^2")
    for g, body in ((1, "pinion"), (2, "gear")):
        parser.add_argument(f"--bearing-offset{g}", type=number(f"bearing-offset{g}", -10.0, 10.0, unit="m",
                                                                lo_open=False),
                            default=None, help=f"3d only: axial position of the {body}'s centre relative to the "
                                               "mid-span of its two bearings [m] (default 0: midway), within "
                                               "+-bearing-span (beyond +-span/2: overhung); couples its "
                                               "translations with its tilts")
    parser.add_argument("--lock-tilt", action="store_true", default=None,
                        help="3d only: hold the tilts at zero (their moments reported as bearing moments)")
    six_dof = parser.get_default("func")

    def dispatch(args):
        if args.model == "3d":
            if getattr(args, "backlash", None) is not None:  # the 3-D mesh law has no coast flank
                sys.stderr.write("gearmodel simulate: error: --backlash needs --model paper-6dof (the 3d model "
                                 "has no backlash or coast flank: its teeth only lose contact)\n")
                return 2
            return run_simulate_3d_command(args)
        given = [opt for name, opt in OPTIONS_3D.items() if getattr(args, name, None) is not None]
        if given:
            sys.stderr.write(f"gearmodel simulate: error: {given[0]} needs --model 3d (the paper-6dof model has no "
                             "x, tilts or separate axial bearing)\n")
            return 2
        return six_dof(args)
    parser.set_defaults(func=dispatch)
    return parser


def table_3d_for(args):
    """The 3-D table of a ``simulate`` call: the paper gear set's at --torque, or with
    --table rebuilt from the gear and load-sharing options that file records (the same load
    sharing: its k_mesh must equal the file's)."""
    from .geometry import GearPair
    from .load_sharing import MeshOptions
    from .mesh_table import load_table

    if not args.table:
        return d3.mesh_table_3d(torque=args.torque)
    base = load_table(args.table)
    if not base.gear:
        raise ValueError(f"--table {args.table}: records no gear parameters; --model 3d rebuilds its table from them")
    opts = dict(base.options)
    torque = float(opts.pop("torque", args.torque))
    names = {f.name for f in dataclasses.fields(MeshOptions)}
    kw = {k: (tuple(v) if k == "mu_grid" else v) for k, v in opts.items() if k in names}
    table = d3.mesh_table_3d(GearPair.from_dict(base.gear), MeshOptions(**kw), torque)
    if table.k_mesh.shape != base.k_mesh.shape or not np.allclose(table.k_mesh, base.k_mesh, rtol=1e-9, atol=0):
        raise ValueError(f"--table {args.table}: the 3-D table rebuilt from its gear and options differs from its "
                         "k_mesh (another version of the load sharing); rebuild the file with gearmodel table")
    return table


def run_simulate_3d_command(args) -> int:
    """Execute ``gearmodel simulate --model 3d``; returns the exit code (2 on bad arguments)."""
    prog = "gearmodel simulate"
    try:
        table = table_3d_for(args)
        kw = {name: getattr(args, name) for name in OPTIONS_3D if getattr(args, name, None) is not None}
        params = d3.Parameters3D(mu=args.mu, c_mesh=args.c_mesh, T1=args.torque,
                                 **({"omega1": args.speed} if args.speed else {}), **kw)
        res = simulate_3d(table, params, duration=args.duration, dt_out=args.dt_out, T1=args.torque,
                          T2=args.load_torque, load=args.load, settle=args.settle, max_step=args.max_step,
                          progress=sys.stderr)
        summ = write_results_3d(res, args.out, plots=not args.no_plots)
    except (ValueError, OSError) as exc:
        sys.stderr.write(f"{prog}: error: {' '.join(str(exc).split())}\n")
        return 2
    d, b, f = summ["displacements"], summ["bearing_loads"], summ["paper_findings"]["gear1"]
    print(f"wrote {args.out} (3d): rms x1 {d['x1']['rms_fluctuation'] * 1e9:.2f}, y1 "
          f"{d['y1']['rms_fluctuation'] * 1e9:.2f}, z1 {d['z1']['rms_fluctuation'] * 1e9:.2f} nm, corr x-y "
          f"{f['correlation_x_y']:+.3f}, y-z {f['correlation_y_z']:+.3f}; pinion bearings F_t "
          f"{b['F_t1']['mean']:.0f} N, F_r {b['F_r1']['mean']:.0f} N, F_a {b['F_a1']['mean']:.0f} N, M_t "
          f"{b['M_t1']['mean']:.1f} N m; DTE p-p {d['dte']['peak_to_peak'] * 1e6:.4f} µm, real-time factor "
          f"{summ['real_time_factor']:.2f}")
    return 0
