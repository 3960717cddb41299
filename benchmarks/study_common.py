"""What the internal-step studies share: the FMU setting's run on the communication grid
and the DTE error metric (benchmarks/study_internal_step.py, study_table_resolution.py,
study_smooth_table.py).

Setting: the paper case with a prescribed load torque, communication grid DT = 1 ms,
``gearmodel.dynamics.advance(x, t, DT, T1, T2, pm, max_step=DT / n)`` once per grid point.
Metric: |DTE - DTE_ref| over the grid divided by the RMS of the reference DTE's fluctuation
about its mean (whole run), in %.
"""
from __future__ import annotations

import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from gearmodel import dynamics as dy  # noqa: E402

DT = 1e-3        # communication step [s]
T1 = 1000.0      # pinion torque [N m] (the paper's)


def grid_of(horizon: float, dt: float = DT) -> np.ndarray:
    """The communication times 0, dt, ..., horizon."""
    return np.arange(int(round(horizon / dt)) + 1) * dt


def run_grid(pm, x0, T2, n, horizon, dt=DT):
    """DTE at the communication grid, with exactly n internal sub-steps per communication step."""
    m = int(round(horizon / dt))
    x, xs, h = x0, [x0], dt / n
    for i in range(m):
        x = dy.advance(x, i * dt, dt, T1, T2, pm, max_step=h)
        xs.append(x)
    assert dy.internal_step(pm, dt, h)[0] == n
    return dy.mesh_outputs(np.array(xs), pm)["dte"]


def dte_errors(d, dr):
    """(max % full run, max % second half, rms % full run) against the reference DTE dr."""
    ac = math.sqrt(np.mean((dr - dr.mean()) ** 2))
    e = np.abs(d - dr) / ac * 100.0
    half = e.size // 2
    return float(e.max()), float(e[half:].max()), float(np.sqrt(np.mean(e ** 2)))


def err_pct(d, dr) -> float:
    """The maximum error over the run, % of the reference DTE fluctuation RMS."""
    return dte_errors(d, dr)[0]
