"""Figures of a 3-D run (:mod:`gearmodel.simulation3d`): the orbits of each gear centre in
the transverse (x-y) and the y-z plane, the bearing forces and moments over the last mesh
cycles beside their static values, the forces on each of the two bearings of a shaft, their amplitude spectra, and the displacement and tilt
spectra, each with the mesh harmonics and natural frequencies marked. Units as a gear
engineer reads them: µm and nm for displacements, µrad for tilts, N and N m for loads.
matplotlib is imported here only.
"""
from __future__ import annotations

import os

import numpy as np

from . import dynamics3d as d3
from .simulation3d import GEAR_NAMES, reaction_references, static_bearing_loads, textbook_bearing_loads
from .simulation_core import amplitude_spectrum

GEAR_FRAME = (("F_t", "tangential force F_t", "N"), ("F_r", "radial force F_r", "N"), ("F_a", "axial force F_a", "N"),
              ("M_t", "tilting moment M_t (about the tangential axis)", "N m"),
              ("M_r", "tilting moment M_r (about the radial axis)", "N m"))


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _save(fig, path) -> str:
    from .report import atomic_path

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110)
    return os.path.basename(path)


def _finish(plt, fig, path) -> str:
    fig.tight_layout()
    out = _save(fig, path)
    plt.close(fig)
    return out


def _marks(ax, res, f_hi, n_harmonics=16):
    fm = res.mesh_frequency
    for k in range(1, n_harmonics + 1):
        if k * fm < f_hi:
            ax.axvline(k * fm, color="r", lw=0.5, alpha=0.35)
    for fn in d3.natural_frequencies(res.model)[1:]:
        if fn < f_hi:
            ax.axvline(fn, color="g", lw=0.6, ls="--", alpha=0.45)


def _f_top(res, n_harmonics=16):
    return max((n_harmonics + 0.5) * res.mesh_frequency, 1.1 * float(np.max(d3.natural_frequencies(res.model))))


def _spectra_panel(ax, res, signals, ylabel, ncol=1) -> float:
    """Amplitude spectra (log scale) of ``signals`` [(series name, label, scale, line style)] over the
    steady window, the mesh harmonics and natural frequencies marked, six decades shown
    below the largest peak; returns the top of the frequency axis [Hz]."""
    s, m = res.series, res.steady
    dt = float(s["t"][1] - s["t"][0])
    for name, label, scale, style in signals:
        f, a = amplitude_spectrum(s[name][m], dt)
        ax.semilogy(f, np.maximum(a * scale, 1e-9), label=label, **style)
    f_top = min(_f_top(res), f[-1])
    _marks(ax, res, f_top)
    ax.set_ylim(bottom=1e-6 * ax.get_ylim()[1])
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper right", ncol=ncol)
    return f_top


def plot_orbits_3d(res, path) -> str:
    """Orbits of the pinion and gear centres (steady state) in µm: transverse x-y (x normal
    to the plane of action, y along the line of action) and y-z (the paper's plane)."""
    plt = _pyplot()
    s, m = res.series, res.steady
    fig, axes = plt.subplots(2, 2, figsize=(10, 9))
    for row, g in enumerate(("1", "2")):
        for col, (a, b, la, lb) in enumerate((("x", "y", "x, normal to the plane of action", "y, line of action"),
                                              ("y", "z", "y, line of action", "z, axial"))):
            ax = axes[row, col]
            u, v = s[a + g][m] * 1e6, s[b + g][m] * 1e6
            ax.plot(u, v, lw=0.6)
            c = np.corrcoef(u, v)[0, 1] if np.std(u) > 0 and np.std(v) > 0 else float("nan")
            ax.set_xlabel(f"{a}{g} [µm] ({la})")
            ax.set_ylabel(f"{b}{g} [µm] ({lb})")
            ax.set_title(f"{GEAR_NAMES[int(g)]} centre, {a}–{b} orbit (correlation {c:+.3f})", fontsize=10)
            ax.grid(True, alpha=0.3)
    fig.suptitle(f"Gear-centre orbits, 3-D model, μ = {res.model.params.mu:g}")
    return _finish(plt, fig, path)


def plot_bearing_loads(res, path, n_cycles: int = 4) -> str:
    """Bearing forces [N] and moments [N m] of pinion and gear (gear frame) over the last
    ``n_cycles`` mesh cycles, with the static model's value (dashed) and the frictionless
    textbook value (dotted)."""
    plt = _pyplot()
    s = res.series
    sel = s["t"] >= s["t"][-1] - n_cycles / res.mesh_frequency
    t = s["t"][sel] * 1e3
    t1, w1 = float(np.mean(s["T1"][res.steady])), float(np.mean(s["theta1_dot"][res.steady]))
    static, book = static_bearing_loads(res.model, t1, w1), textbook_bearing_loads(res.model, t1)
    fig, axes = plt.subplots(len(GEAR_FRAME), 2, figsize=(11, 11), sharex=True)
    for col, g in enumerate((1, 2)):
        for row, (c, what, unit) in enumerate(GEAR_FRAME):
            ax = axes[row, col]
            ax.plot(t, s[f"bearing_{c}{g}"][sel], lw=0.8, label="dynamic")
            ax.axhline(static[col, row], color="k", ls="--", lw=0.8, label="static (model)")
            ax.axhline(book[col, row], color="0.5", ls=":", lw=1.0, label="textbook, no friction")
            ax.set_ylabel(f"{c} [{unit}]")
            ax.set_title(f"{GEAR_NAMES[g]} bearings: {what}", fontsize=9)
            ax.grid(True, alpha=0.3)
        axes[-1, col].set_xlabel("t [ms]")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.suptitle(f"Loads on the bearings, last {n_cycles} mesh cycles, μ = {res.model.params.mu:g}")
    return _finish(plt, fig, path)


def plot_bearing_reactions(res, path, n_cycles: int = 4) -> str:
    """Forces [N] on each of the two bearings A and B of pinion and gear (tangential F_t and
    radial F_r in the gear frame) over the last ``n_cycles`` mesh cycles, with the static
    model's and the frictionless textbook value carried to the bearing by the lever rule
    (dashed, dotted). With a body off mid-span the two bearings of a shaft share its load
    unequally, and the tilt adds a couple."""
    plt = _pyplot()
    s = res.series
    sel = s["t"] >= s["t"][-1] - n_cycles / res.mesh_frequency
    t = s["t"][sel] * 1e3
    t1, w1 = float(np.mean(s["T1"][res.steady])), float(np.mean(s["theta1_dot"][res.steady]))
    static = reaction_references(res.model, static_bearing_loads(res.model, t1, w1))
    book = reaction_references(res.model, textbook_bearing_loads(res.model, t1))
    fig, axes = plt.subplots(2, 4, figsize=(14, 7), sharex=True)
    for gi, g in enumerate((1, 2)):
        for bi, b in enumerate("AB"):
            for row, (c, what) in enumerate((("F_t", "tangential force F_t"), ("F_r", "radial force F_r"))):
                ax = axes[row, 2 * gi + bi]
                ax.plot(t, s[f"bearing_{c}{b}{g}"][sel], lw=0.8, label="dynamic")
                ax.axhline(static[gi, bi, row], color="k", ls="--", lw=0.8, label="static (model)")
                ax.axhline(book[gi, bi, row], color="0.5", ls=":", lw=1.0, label="textbook, no friction")
                ax.set_title(f"{GEAR_NAMES[g]}, bearing {b}: {what}", fontsize=9)
                ax.set_ylabel(f"{c} [N]")
                ax.grid(True, alpha=0.3)
            axes[-1, 2 * gi + bi].set_xlabel("t [ms]")
    axes[0, 0].legend(fontsize=7, loc="best")
    offsets = ", ".join(f"{GEAR_NAMES[g]} {1e3 * e:+.1f} mm" for g, e in
                        ((1, res.model.params.bearing_offset1), (2, res.model.params.bearing_offset2)))
    fig.suptitle(f"Forces on each bearing, last {n_cycles} mesh cycles, μ = {res.model.params.mu:g} "
                 f"(body offset from mid-span: {offsets})", fontsize=10)
    return _finish(plt, fig, path)


def plot_bearing_spectra(res, path) -> str:
    """Amplitude spectra of the bearing forces [N] and moments [N m] of pinion and gear."""
    plt = _pyplot()
    fig, axes = plt.subplots(2, 2, figsize=(11, 8), sharex=True)
    for col, g in enumerate((1, 2)):
        for row, comps in enumerate((GEAR_FRAME[:3], GEAR_FRAME[3:])):
            ax = axes[row, col]
            f_top = _spectra_panel(ax, res, [(f"bearing_{c}{g}", c, 1.0, {"lw": 0.8}) for c, _, _ in comps],
                                   "force amplitude [N]" if row == 0 else "moment amplitude [N m]")
            ax.set_title(f"{GEAR_NAMES[g]} bearings: " + ("forces" if row == 0 else "tilting moments"), fontsize=10)
        axes[-1, col].set_xlabel("frequency [Hz]")
        axes[-1, col].set_xlim(0, f_top)
    fig.suptitle(f"Bearing-load spectra, μ = {res.model.params.mu:g} (red: mesh harmonics k × "
                 f"{res.mesh_frequency:.1f} Hz; green dashed: natural frequencies)", fontsize=10)
    return _finish(plt, fig, path)


def plot_spectra_3d(res, path) -> str:
    """Amplitude spectra of the translations x, y, z [nm], the tilts [µrad] and the DTE [µm]."""
    plt = _pyplot()
    fig, axes = plt.subplots(3, 1, figsize=(10, 10), sharex=True)
    groups = ((("x1", "x2", "y1", "y2", "z1", "z2"), 1e9, "displacement amplitude [nm]"),
              (("psi_x1", "psi_y1", "psi_x2", "psi_y2"), 1e6, "tilt amplitude [µrad]"),
              (("dte",), 1e6, "DTE amplitude [µm]"))
    for ax, (names, scale, label) in zip(axes, groups):
        # the pinion's (…1) curves wide and translucent, the gear's dashed over them, one colour a pair
        styles = [{"lw": 1.8 if n.endswith("1") else 0.8, "ls": "-" if n.endswith("1") else "--",
                   "color": f"C{i // 2 if len(names) == 6 else i}", "alpha": 0.6 if n.endswith("1") else 1.0}
                  for i, n in enumerate(names)]
        f_top = _spectra_panel(ax, res, [(n, n, scale, st) for n, st in zip(names, styles)], label, ncol=3)
    axes[0].set_title(f"Spectra, 3-D model, μ = {res.model.params.mu:g}: x normal to the plane of action, y along "
                      "the line of action, z axial", fontsize=10)
    axes[-1].set_xlabel("frequency [Hz]")
    axes[-1].set_xlim(0, f_top)
    return _finish(plt, fig, path)


def write_figures(res, out_dir) -> list:
    """All figures of a 3-D run into ``out_dir``; returns their file names."""
    return [plot_orbits_3d(res, os.path.join(out_dir, "orbits.png")),
            plot_bearing_loads(res, os.path.join(out_dir, "bearing_loads.png")),
            plot_bearing_reactions(res, os.path.join(out_dir, "bearing_reactions.png")),
            plot_bearing_spectra(res, os.path.join(out_dir, "bearing_spectra.png")),
            plot_spectra_3d(res, os.path.join(out_dir, "spectra.png"))]
