"""The fixed-step exponential integrator of the 6-DOF model (:func:`advance`, used by the
FMU), its internal step rule (:func:`internal_step`, :data:`MAX_SUBSTEPS`) and the FMUs'
default internal step (:func:`fmu_internal_step`). numpy only; part of the FMU runtime.

Stepper implementation (speed)
------------------------------
:func:`advance` is the third-order exponential Runge-Kutta method of Hochbruck &
Ostermann [3] (ExpRK3, stages at c = 0, 1/3, 2/3, three mesh evaluations per step)
with the step fixed at two table intervals at the nominal speed (or 1/omega_max, an
accuracy bound on the mesh mode; docs/theory-dynamics.md section 4 gives the stability
analysis and why not Cox & Matthews' ETD3RK, which grows spuriously while the teeth are
separated). Its cost is CPython/numpy call overhead, not arithmetic, so the step is
*fused*: x_{n+1} = phi x_n + (g0 - 3/2 g1) u_n + 3/2 g1 u_3 + c is linear in the buffer
[x_n, u_n, u_3, T1, T2, w2], and the nonlinearity only needs delta, delta_dot, theta1
(theta1_dot for a tooth error) of x_{n+1} and of the next step's two stages; those are
extra rows of the same matrix (:class:`Propagator` ``step``, 36x24), with the stages'
dependence on the not-yet-known inputs as 4x4 blocks applied in Python. One
``np.dot(out=)`` per sub-step into two preallocated ping-pong buffers, scalar
reads/writes through a memoryview, and for a uniform table without tooth error (the
paper case, the FMUs) the table lookup written out and the mesh law
(:func:`gearmodel.dynamics.mesh_law.mesh_law_scalar`) called through a local name. With
the law written out in this loop a sub-step took about 2.4 us per 50 us sub-step, against
1.6 us per 25 us ETD2RK sub-step before (real-time factor ~14 instead of ~11 at
dt = T_mesh/32, ~18 instead of ~14 at dt = 1 ms; benchmarks/bench_dynamics.py), with a
smaller error (DTE 0.027 % instead of 0.049 % of its fluctuation RMS against the
reference); calling the one law instead adds ~0.3 us per sub-step (~10 %, three calls;
measured against the written-out loop in one process, bit-identical results). Equal to
the textbook form to round-off (tested).

Contact changes (backlash, both flanks)
---------------------------------------
Each contact state (drive 1, free 0, coast -1: the sign of the mesh force) has its own
linear part (drive: mean drive stiffness k0 and c_m; free: no mesh spring or damper;
coast: k0_coast and c_m), so the remainder stays small in every state and free flight is
exact (remainder and friction zero). A sub-step is taken with the linear part of the state
at its start; if the state at a stage or at its end differs, the sub-step is redone from
its start on the dyadic ladder h/2^l (l <= LADDER_LEVELS, propagators precomputed with
the step's; no matrix exponential at run time): bisection to the piece of h/2^LADDER_LEVELS
in which the state changes, that piece taken across, and the rest of the sub-step in
aligned dyadic pieces with the new state's linear part. At most MAX_EVENTS state changes
and MAX_TRIALS trial pieces per sub-step are located (chattering and grazing bounded);
beyond, pieces are taken with the state at their start. Deterministic: the same sequence
of operations for the same inputs. Accuracy: the piece across a change has a local velocity
error of order (k |d_dot| tau^2 + c_m |d_dot| tau) / m_eff, tau = h / 2^LADDER_LEVELS (the kink or
jump of the clipped law inside it), far below the ExpRK3 error of the sub-step; through impacts
the error falls by 7-8 per halving of h against the event-located DOP853 reference
(:func:`gearmodel.dynamics.reference_through_contact_changes`; docs/theory-dynamics.md, 4c). A
contact excursion shorter than h/3 between two checked points is not seen (none at the FMUs'
step in the reversing-torque case).

References
----------
[3]: the package docstring (:mod:`gearmodel.dynamics`) lists the sources once.
"""
from __future__ import annotations

import math
import numpy as np

from .mesh_law import COAST, DRIVE, FREE, mesh_law_scalar
from .parameters import N_STATE, far_end_tuple
from .propagator import B_C, LADDER_LEVELS, N_BUF, N_OUT, PreparedModel, _output_matrix, as_prepared

#: The most internal sub-steps one call of :func:`advance` takes (under a second of CPython
#: at 2.5-4 us per sub-step): a longer interval or a smaller internal step raises ValueError
#: instead of running for minutes. The native FMUs allow 2,000,000 per fmi2DoStep.
MAX_SUBSTEPS = 200_000
#: The most contact-state changes located within one sub-step, and the most trial pieces of
#: the dyadic ladder per sub-step (each located change costs at most 2 LADDER_LEVELS + 1).
MAX_EVENTS = 8
MAX_TRIALS = MAX_EVENTS * (2 * LADDER_LEVELS + 2)


def internal_step(pm: PreparedModel, dt: float, max_step: float | None = None) -> tuple:
    """(n, h): number and length of the fixed internal sub-steps for an interval dt.

    h <= pm.h_max = min(two intervals of the computed table grid at the nominal speed, 1 / (2 pi f_max)),
    f_max the highest natural frequency of the linear part, and h <= max_step.
    h is dt / n rounded to 12 significant digits: communication steps that differ only in
    their last bits (as importers form them, t_{n+1} - t_n) take the very same internal
    step, so they neither rebuild the propagator nor change the result; the n sub-steps
    then cover dt to 5e-13 relative.
    """
    lim = pm.h_max if max_step is None else min(pm.h_max, float(max_step))
    n = max(1, int(math.ceil(dt / lim * (1.0 - 1e-12))))
    return n, float(f"{dt / n:.12g}")


#: The FMUs' default internal step, in intervals of the computed table grid at the
#: nominal speed, for a spline-resampled table (mesh_table.resample_table) and for a table
#: used as computed. With 1 ms communication steps and a prescribed load torque, the DTE
#: error against the DOP853 reference then stays below 0.1 % of the DTE fluctuation RMS at
#: every speed within +-10 % of the nominal one: 0.046 % worst (resampled, 40 sub-steps per
#: ms for the paper case) and 0.081 % (as computed, 60 per ms). Two intervals as computed give
#: 1.15 %: the sub-step rate folds the harmonics of the piecewise-linear table's slope jumps
#: onto the lightly damped mesh mode (benchmarks/study_internal_step.py, study_smooth_table.py).
FMU_STEP_INTERVALS_SMOOTH = 1.0
FMU_STEP_INTERVALS_AS_COMPUTED = 1.0 / 1.5


def fmu_internal_step(pm: PreparedModel) -> float:
    """The FMUs' default ``max_internal_step`` [s] (see FMU_STEP_INTERVALS_SMOOTH), at the
    nominal speed params.omega1, and at most :attr:`PreparedModel.h_max`."""
    k = FMU_STEP_INTERVALS_SMOOTH if pm.n_computed != pm.n_phase else FMU_STEP_INTERVALS_AS_COMPUTED
    return min(pm.h_max, k * pm.pitch / pm.params.omega1 / pm.n_computed)


def _zone(f, contact_loss):
    """The contact state of mesh force f: sign(f) (DRIVE for the linear law without contact loss)."""
    if not contact_loss:
        return DRIVE
    return DRIVE if f > 0.0 else (COAST if f < 0.0 else FREE)


def _piece_function(pm: PreparedModel, c, slope=None):
    """piece(prop, x, c_start=None) -> (x_end, changed, zone_end): one ExpRK3 step of Propagator
    ``prop`` (its contact state's linear part) from the full state x (13,), constant inputs c (3,)
    (or ``c_start``); changed: the contact state at stage 2, stage 3 or the end differs from
    prop.state. With ``slope`` b (3,; shafts) the constant inputs are c_start + b tau over the
    piece, integrated exactly: sigma g1_c b at every stage sigma (:class:`Propagator`)."""
    inputs, cmat, cl = pm.mesh_inputs(), _output_matrix(pm), pm.params.contact_loss
    c = np.asarray(c, dtype=float)

    def u_at(xs, st):
        y = cmat @ xs
        r0, r1, r2, r3, f = inputs(y[0], y[1], y[2], y[3], st)
        return np.array((r0, r1, r2, r3)), _zone(f, cl)

    def piece(prop, x, c_start=None):
        st = prop.state
        cc = c if c_start is None else c_start
        un, _ = u_at(x, st)
        x2 = prop.phi_s2 @ x + prop.g0_s2[:, :4] @ un + prop.g0_s2[:, 4:] @ cc
        if slope is not None:
            x2 = x2 + (prop.h / 3.0) * (prop.g1_s2[:, 4:] @ slope)
        u2, z2 = u_at(x2, st)
        x3 = (prop.phi_s3 @ x + (prop.g0_s3[:, :4] - 2.0 * prop.g1_s3[:, :4]) @ un
              + 2.0 * prop.g1_s3[:, :4] @ u2 + prop.g0_s3[:, 4:] @ cc)
        if slope is not None:
            x3 = x3 + (2.0 * prop.h / 3.0) * (prop.g1_s3[:, 4:] @ slope)
        u3, z3 = u_at(x3, st)
        x1 = (prop.phi @ x + (prop.g0[:, :4] - 1.5 * prop.g1[:, :4]) @ un + 1.5 * prop.g1[:, :4] @ u3
              + prop.g0[:, 4:] @ cc)
        if slope is not None:
            x1 = x1 + prop.h * (prop.g1[:, 4:] @ slope)
        _, z1 = u_at(x1, st)
        return x1, (z2 != st or z3 != st or z1 != st), z1
    return piece


def _located_substep(pm: PreparedModel, ladder: dict, x, c, stats=None, slope=None):
    """One internal sub-step h from the full state x with the contact changes located on the
    dyadic ladder (module docstring). ``ladder`` = {state: (Propagator of h/2^l, l = 0..L)};
    ``c`` the constant inputs at the sub-step's start and ``slope`` (shafts) their rate b: a
    piece starting at tau0 within the sub-step uses c + b tau0 and integrates the slope exactly.
    Returns the new state (13,)."""
    piece = _piece_function(pm, c, slope)
    inputs, cmat, cl = pm.mesh_inputs(), _output_matrix(pm), pm.params.contact_loss
    y = cmat @ x
    state = _zone(inputs(y[0], y[1], y[2], y[3], DRIVE)[4], cl)
    total = 1 << LADDER_LEVELS
    pos, lev, events, trials = 0, 0, 0, 0
    h = ladder[state][0].h
    if slope is not None:
        c = np.asarray(c, dtype=float)
    while pos < total:
        c_start = None if slope is None else c + (pos * h / total) * slope
        x_new, changed, zone = piece(ladder[state][lev], x, c_start)
        trials += 1
        if changed and lev < LADDER_LEVELS and events < MAX_EVENTS and trials < MAX_TRIALS:
            lev += 1                                   # bisect: the state changes within this piece
            continue
        x, pos = x_new, pos + (total >> lev)
        if zone != state:
            events += 1
            state = zone
        if pos < total:                                # the largest aligned piece from pos
            lev = LADDER_LEVELS - ((pos & -pos).bit_length() - 1)
    if stats is not None:
        stats["events"] = stats.get("events", 0) + events
        stats["trials"] = stats.get("trials", 0) + trials
    return x


def far_end_forcing(pm: PreparedModel, T1, T2, far_ends):
    """(c0, b): the constant inputs (T1_eff, T2_eff) [N m] of the exponential integrator at the
    start of a call and their slope [N m/s] for shafts with far ends ``far_ends`` = (phi_in [rad],
    w_in [rad/s], phi_out, w_out) at that time, moving at constant speed over the call::

        T1_eff(tau) = T1 + k_shaft_in (phi_in + w_in tau) + d_shaft_in w_in
        T2_eff(tau) = T2 - k_shaft_out (phi_out + w_out tau) - d_shaft_out w_out

    (the shafts' torques less their parts on theta1, theta2, which the linear part carries;
    docs/theory-dynamics.md, "Shafts carried by the gear pair"). ``far_ends`` None: zeros.
    ValueError naming far_ends unless four finite numbers."""
    p = pm.params
    phi_in, w_in, phi_out, w_out = far_end_tuple(far_ends)
    c0 = (float(T1) + p.k_shaft_in * phi_in + p.d_shaft_in * w_in,
          float(T2) - p.k_shaft_out * phi_out - p.d_shaft_out * w_out)
    return c0, (p.k_shaft_in * w_in, -p.k_shaft_out * w_out)


def _extended(matrix, slope_response, b):
    """(N_OUT + 1) x (N_OUT + 1): ``matrix`` (N_OUT x N_BUF) on the whole buffer, its response to
    the constant inputs' slope ``b`` in the last column (on the buffer's constant 1) and that 1
    copied: one product per sub-step carries the shafts' exact affine forcing."""
    ext = np.zeros((N_OUT + 1, N_OUT + 1))
    ext[:N_OUT, :N_BUF] = matrix
    ext[:N_OUT, N_OUT] = slope_response @ b
    ext[N_OUT, N_OUT] = 1.0
    return ext


def advance(x, t, dt, T1, T2, table, params=None, max_step=None, omega_ref=None, stats=None, far_ends=None):
    """Integrate the model from state ``x`` at time ``t`` over one interval ``dt`` [s].

    Torques T1 (input, on the pinion) and T2 (load, on the gear) [N m] are held constant,
    of any sign. With ``omega_ref`` (pinion reference speed [rad/s]) the load is
    speed-regulated: T2 is then the feed-forward torque and x[12] the controller integrator.

    Shafts (``params.has_shafts``): ``far_ends`` = (phi_in, w_in, phi_out, w_out) [rad, rad/s]
    are the shafts' far ends at ``t``, moving at constant speed over the interval
    (phi_in(t + tau) = phi_in + w_in tau); the input shaft adds tau_in = k_shaft_in (phi_in -
    theta1) + d_shaft_in (w_in - theta1_dot) to the pinion, the output shaft -tau_out =
    -(k_shaft_out (theta2 - phi_out) + d_shaft_out (theta2_dot - w_out)) to the gear (T1, T2
    still act). The shafts' springs and dampers are in the linear part; the far ends' affine
    forcing is integrated exactly (:func:`far_end_forcing`). None: zeros. Without shafts
    ``far_ends`` is ignored (the same bits as without the argument).

    ``table`` is a :class:`PreparedModel` from :func:`prepare` (fast; ``params`` may be
    None) or a MeshTable with ``params`` (prepared on every call: slow).

    Scheme: third-order exponential Runge-Kutta (ExpRK3, Hochbruck & Ostermann [3]): the
    linear part of the contact state at the sub-step's start (masses, bearings, that
    state's mesh spring and damper) is integrated exactly with precomputed matrix
    exponentials and phi-functions; the remainder (the mesh force less the linear part's,
    friction and torques) is evaluated at x_n and at two stages (t + h/3, t + 2h/3), each
    with the mesh phase from its own theta1. A change of contact state within a sub-step
    is located on the dyadic ladder (module docstring). numpy only; deterministic (fixed
    sub-steps n = ceil(dt/h), h <= :func:`internal_step`; more than :data:`MAX_SUBSTEPS`
    of them raise ValueError before any work). ``stats`` (a dict, optional) receives the
    counts of located contact changes ("events") and ladder pieces ("trials").

    Implementation: while the contact state holds, each sub-step is one 36x24
    matrix-vector product (:attr:`Propagator.step` of the state) on a preallocated buffer
    [x, u_n, u_3, T1, T2, w2] that also yields C x_{n+1} and the linear parts of the next
    step's stages, so the three mesh evaluations per step work on four scalars (delta,
    delta_dot, theta1, theta1_dot) read and written through a memoryview; the stage states
    themselves are never formed. Same scheme as the textbook form (:func:`_fused_step`),
    identical up to round-off. A sub-step whose stages or end change state is redone from
    its start (kept in the other buffer) by :func:`_located_substep`. Returns the new state
    (a new array).
    """
    pm = as_prepared(table, params)
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt={dt!r} s must be finite and > 0")
    if max_step is not None and not (math.isfinite(max_step) and max_step > 0):
        raise ValueError(f"max_step={max_step!r} s must be finite and > 0")
    x = np.asarray(x, dtype=float).reshape(-1)  # copied into the work buffer below
    if x.size != N_STATE:
        raise ValueError(f"x must have {N_STATE} entries (layout STATE_NAMES), got {x.size}")
    n, h = internal_step(pm, dt, max_step)
    if n > MAX_SUBSTEPS:
        raise ValueError(f"the interval dt={dt!r} s needs {n} internal steps of {h:.6g} s, more than the "
                         f"limit of {MAX_SUBSTEPS} per call (MAX_SUBSTEPS); take shorter intervals or a "
                         "larger max_step (the FMUs' max_internal_step)")
    regulated = omega_ref is not None
    ladder = pm.propagators(h, regulated)
    w2 = float(omega_ref) * pm.rb1 / pm.rb2 if regulated else 0.0
    p = pm.params
    shafts = p.has_shafts
    if shafts:   # the far ends' affine forcing: c_k = c_0 + k h b, its slope carried by the matrices
        (t1e, t2e), (b1, b2) = far_end_forcing(pm, T1, T2, far_ends)
        c = (t1e, t2e, w2)
        slope = np.array((b1, b2, 0.0))
        c_at = lambda j: np.array(c) + (j * h) * slope  # noqa: E731 - the inputs at sub-step j
        extended = {}
        nb = N_OUT + 1                # the buffer with a constant 1 for the slope column
    else:
        c = (float(T1), float(T2), w2)
        slope = None
        nb = N_BUF
    cl = p.contact_loss
    cur = np.zeros(nb if shafts else N_OUT)
    oth = np.zeros(nb if shafts else N_OUT)
    cur[:N_STATE] = x
    cur[B_C:N_BUF] = c
    if shafts:
        cur[N_OUT] = oth[N_OUT] = 1.0
    law = mesh_law_scalar(pm)
    ip, ea = 1.0 / pm.pitch, p.error_amplitude
    mu, isc, tanh = p.mu, 1.0 / p.friction_speed_scale, math.tanh
    inputs = pm.mesh_inputs()
    dot = np.dot
    k = 0
    need_init = True
    state = DRIVE
    while True:
        if need_init:   # classify x_k and form its outputs with its state's matrices
            m = memoryview(cur)
            y = _output_matrix(pm) @ cur[:N_STATE]
            state = _zone(inputs(y[0], y[1], y[2], y[3], DRIVE)[4], cl)
            prop = ladder[state][0]
            if shafts:
                if state not in extended:
                    extended[state] = (_extended(prop.init, prop.slope_init, slope),
                                       _extended(prop.step, prop.slope_step, slope))
                init, step = extended[state]
            else:
                init, step = prop.init, prop.step
            dot(init, cur[:nb], out=oth)
            cur, oth = oth, cur
            (a00, a01, a02, a03, a10, a11, a12, a13,
             a20, a21, a22, a23, a30, a31, a32, a33) = prop.h2
            (b00, b01, b02, b03, b10, b11, b12, b13,
             b20, b21, b22, b23, b30, b31, b32, b33) = prop.h31
            (c00, c01, c02, c03, c10, c11, c12, c13,
             c20, c21, c22, c23, c30, c31, c32, c33) = prop.h32
            k0s, cms = pm.linear_mesh[state]
            need_init = False
        m = memoryview(cur)
        # inputs at x_k (and the check that x_k is still in the state of the step that led to it)
        if ea:
            r0, r1, r2, r3, fm = inputs(m[24], m[25], m[26], m[27], state)
        else:
            d, dd = m[24], m[25]
            fm, r1, r2, r3 = law(d, dd, m[26] * ip, mu * tanh(m[27] * isc))
            r0 = fm - k0s * d - cms * dd
        if cl and (fm > 0.0) - (fm < 0.0) != state:
            # the sub-step into x_k changed state at its end: redo it from x_{k-1} (in oth)
            x_prev = oth[:N_STATE].copy()
            cur[:N_STATE] = _located_substep(pm, ladder, x_prev, c_at(k - 1) if shafts else c, stats, slope)
            need_init = True
            continue
        if k == n:
            break
        changed = False
        if ea:
            q0, q1, q2, q3, fm = inputs(m[28] + a00 * r0 + a01 * r1 + a02 * r2 + a03 * r3,    # stage 2
                                        m[29] + a10 * r0 + a11 * r1 + a12 * r2 + a13 * r3,
                                        m[30] + a20 * r0 + a21 * r1 + a22 * r2 + a23 * r3,
                                        m[31] + a30 * r0 + a31 * r1 + a32 * r2 + a33 * r3, state)
        else:
            d = m[28] + a00 * r0 + a01 * r1 + a02 * r2 + a03 * r3             # at stage 2 (t + h/3)
            dd = m[29] + a10 * r0 + a11 * r1 + a12 * r2 + a13 * r3
            pos = (m[30] + a20 * r0 + a21 * r1 + a22 * r2 + a23 * r3) * ip
            mu_s = mu * tanh((m[31] + a30 * r0 + a31 * r1 + a32 * r2 + a33 * r3) * isc)
            fm, q1, q2, q3 = law(d, dd, pos, mu_s)
            q0 = fm - k0s * d - cms * dd
        if cl and (fm > 0.0) - (fm < 0.0) != state:
            changed = True
        args = (m[32] + b00 * r0 + b01 * r1 + b02 * r2 + b03 * r3                 # at stage 3 (t + 2h/3)
                + c00 * q0 + c01 * q1 + c02 * q2 + c03 * q3,
                m[33] + b10 * r0 + b11 * r1 + b12 * r2 + b13 * r3
                + c10 * q0 + c11 * q1 + c12 * q2 + c13 * q3,
                m[34] + b20 * r0 + b21 * r1 + b22 * r2 + b23 * r3
                + c20 * q0 + c21 * q1 + c22 * q2 + c23 * q3,
                m[35] + b30 * r0 + b31 * r1 + b32 * r2 + b33 * r3
                + c30 * q0 + c31 * q1 + c32 * q2 + c33 * q3)
        if ea:
            u30, u31, u32, u33, fm = inputs(*args, state)
        else:
            fm, u31, u32, u33 = law(args[0], args[1], args[2] * ip, mu * tanh(args[3] * isc))
            u30 = fm - k0s * args[0] - cms * args[1]
        if cl and (fm > 0.0) - (fm < 0.0) != state:
            changed = True
        if changed:   # a stage is in another contact state: locate the change from x_k
            oth[:N_STATE] = _located_substep(pm, ladder, cur[:N_STATE].copy(), c_at(k) if shafts else c, stats,
                                             slope)
            oth[B_C:N_BUF] = c_at(k + 1) if shafts else c
            cur, oth = oth, cur
            k += 1
            need_init = True
            continue
        m[13] = r0
        m[14] = r1
        m[15] = r2
        m[16] = r3
        m[17] = u30
        m[18] = u31
        m[19] = u32
        m[20] = u33
        dot(step, cur[:nb], out=oth)                                        # x_{k+1} and the next stages' parts
        cur, oth = oth, cur
        k += 1
    return cur[:N_STATE].copy()
