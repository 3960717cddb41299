"""The 3-D equations of motion: the prepared model (:class:`Model3D`, :func:`prepare`), the
mesh law at the load centre, the state derivative, the outputs and the bearing loads.

Kinematics (docs/theory-3d.md gives the figure and the derivation). Global axes: y along
the transverse line of action T1 -> T2, z axial with the tooth normal n = (0, cb, sb) in
(x, y, z), x = y cross z normal to the plane of action. Pinion centre O1 = T1 - r_b1 e_x,
gear centre O2 = T1 + D e_y + r_b2 e_x. Each body has q_i = (x, y, z, psi_x, psi_y,
theta): small translations, small tilts about x and y, and the spin (the pinion's about
+z, the gear's about -z, so that rigid meshing is r_b1 theta1 = r_b2 theta2 as in
gearmodel.dynamics). A material point P = T1 + rho e_y + z e_z moves by u_i + r_i x (P - O_i),
so the approach along n of the two surfaces at the load centre (rho_c, z_c) is

    delta = g(phase) . q,  g = [0, cb, sb,  a, -r_b1 sb,  r_b1 cb,
                                0, -cb, -sb, -(a - D sb), -r_b2 sb, -r_b2 cb],
    a(phase) = rho_c sb - z_c cb

(the structure vector of the mesh; Kahraman [7], Velex & Maatar [2] evaluated at the
load centre). Mesh force F = k_e (delta - e) + c_m (delta_dot - e_dot), delta_dot = g . qdot
(the relative velocity of the material points), clipped at 0 with contact loss; its
generalised force is -F g. Friction acts on the pinion along +e_x (the direction opposing
the pinion's sliding in recess, v_rel = -v_s e_x, v_s = w1 rho1 - w2 rho2) with the
table's factors [3]: generalised force mu' F w,

    w = fric_n (e_x1 - e_x2) + fric_z (e_psiy1 - e_psiy2) - fric_l1 e_theta1 + fric_l2 e_theta2,

mu' = mu tanh(theta1_dot / omega_f) (direction of sliding, [6]). Equations of motion::

    M qddot + C_b qdot + K_b q = -F g + mu' F w + T1 e_theta1 - T2,load e_theta2

M = diag(m1, m1, m1, Jd1, Jd1, J1, m2, ..., J2); K_b, C_b the two-bearing matrices about
each body centre (Parameters3D.bearing_matrices: diagonal per direction and tilting for a
gear at mid-span, translation-tilt coupling for a gear off it). With lock_tilt the tilt
rows are constrained (qddot = 0 there). The reactions of the two bearings of a body
follow from the body's bearing force and moment by the lever rule (:func:`bearing_reactions`).

References
----------
[2], [3], [6], [7]: the package docstring (:mod:`gearmodel.dynamics3d`) lists the sources once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..dynamics.propagator import PhaseTableLookups
from .parameters import (N_DOF, N_STATE, PX1, PX2, PY1, PY2, TH1, TH2, TILT_DOFS, X1, X2, Parameters3D,
                         resolve_inertias, speed_loop_gains)
from .table3d import MeshTable3D

#: The mesh inputs of the integrator (the columns of B): r = F - k0 delta0 - c_m delta0_dot
#: (along -g0), F (a - a0) (the moment of the lever's variation), and mu' F times fric_n,
#: fric_l1, fric_l2, fric_z.
N_INPUT = 6
#: Constant inputs: T1, T2 [N m], omega2_ref [rad/s].
N_CONST = 3
#: What the mesh law needs from a state, C x: delta0 = g0 . q, its rate, theta1, theta1_dot,
#: psi_x1 - psi_x2 and its rate.
N_OBS = 6


@dataclass(frozen=True)
class Model3D(PhaseTableLookups):
    """Per-(table, params) constants of the 3-D model; build with :func:`prepare`. The phase
    lookups (``phase_of``, ``interp`` of a row of ``rows``, ``cached``) are gearmodel.dynamics'."""

    params: Parameters3D
    table: MeshTable3D
    mass: np.ndarray          # (12,) masses and inertias [kg, kg m^2]
    minv: np.ndarray          # (12,) their inverses, 0 on constrained (locked) DOFs
    free: np.ndarray          # (12,) bool, True where the DOF may move
    k_b: np.ndarray           # (12,) bearing stiffness diagonal
    c_b: np.ndarray           # (12,) bearing damping diagonal
    k_bo: np.ndarray          # (12, 12) off-diagonal part of K_b (translation-tilt coupling; 0 at mid-span)
    c_bo: np.ndarray          # (12, 12) the same of C_b
    coupled: bool             # True if a body sits off its bearings' mid-span (k_bo, c_bo not 0)
    rb1: float
    rb2: float
    cb: float
    sb: float
    D: float
    alpha_wt: float
    pitch: float
    n_phase: int
    phase: np.ndarray
    rows: dict                # the table rows at params.mu, plus 'lever' a(phase)
    k0: float
    a0: float
    g0: np.ndarray            # (12,) structure vector at the mean lever a0
    k_lin: np.ndarray         # (12, 12) K_b + k0 g0 g0^T
    c_lin: np.ndarray         # (12, 12) C_b + c_m g0 g0^T
    k_s: float
    c_s: float
    f_max: float
    h_max: float
    _lists: tuple = field(repr=False, default=())
    _cache: dict = field(repr=False, default_factory=dict, compare=False)

    def structure_vector(self, lever: float) -> np.ndarray:
        """g (12,) for the lever a = rho_c sb - z_c cb [m]."""
        cb, sb = self.cb, self.sb
        return np.array([0.0, cb, sb, lever, -self.rb1 * sb, self.rb1 * cb,
                         0.0, -cb, -sb, -(lever - self.D * sb), -self.rb2 * sb, -self.rb2 * cb])

    def friction_vector(self, fn: float, fl1: float, fl2: float, fz: float) -> np.ndarray:
        """w (12,): the generalised friction force per unit mu' F."""
        w = np.zeros(N_DOF)
        w[X1], w[X2] = fn, -fn
        w[PY1], w[PY2] = fz, -fz
        w[TH1], w[TH2] = -fl1, fl2
        return w


def prepare(table: MeshTable3D, params: Parameters3D = Parameters3D()) -> Model3D:
    """Precompute the model for ``table`` and ``params``: table rows at mu, the linear part
    (bearings, k0 g0 g0^T, c_m g0 g0^T with k0 the mean of the k_mesh row and g0 at the mean
    lever), and the internal step limit h_max = min(two table intervals at omega1, 1/omega_max)
    (the rule of gearmodel.dynamics.prepare; omega_max the highest undamped natural angular
    frequency of the linear part over the free DOFs)."""
    if not isinstance(table, MeshTable3D):
        raise ValueError(f"table must be a MeshTable3D, got {type(table).__name__}")
    if not isinstance(params, Parameters3D):
        raise ValueError(f"params must be Parameters3D, got {type(params).__name__}")
    if params.mu > table.mu_max:
        raise ValueError(f"mu={params.mu!r} is outside the table's range [0, {table.mu_max}]")
    n = table.phase.size
    if not np.allclose(table.phase, table.phase[0] + np.arange(n) / n, rtol=0, atol=1e-12):
        raise ValueError("the 3-D model needs a uniform phase grid (as mesh_table_3d builds)")
    gear = None
    if table.gear and None in (params.J1, params.J2, params.Jd1, params.Jd2):  # the blanks' inertias
        from ..geometry import GearPair   # (not needed, nor bundled, in the FMU: it gives all four)
        gear = GearPair.from_dict(table.gear)
    j1, j2, jd1, jd2 = resolve_inertias(params, gear)
    sc = table.scalars
    rb1, rb2, bb, D = (float(sc["base_radius1"]), float(sc["base_radius2"]), float(sc["base_helix_angle"]),
                       float(sc["path_length"]))
    cb, sb = math.cos(bb), math.sin(bb)
    rows = table.rows(params.mu)
    rows["lever"] = rows["centre_rho"] * sb - rows["centre_z"] * cb
    for r in rows.values():
        r.setflags(write=False)
    k0, a0 = float(np.mean(rows["k_mesh"])), float(np.mean(rows["lever"]))
    mass = np.array([params.m1, params.m1, params.m1, jd1, jd1, j1, params.m2, params.m2, params.m2, jd2, jd2, j2])
    free = np.ones(N_DOF, dtype=bool)
    if params.lock_tilt:
        free[list(TILT_DOFS)] = False
    minv = np.where(free, 1.0 / mass, 0.0)
    k_bm, c_bm = params.bearing_matrices()
    k_b, c_b = np.diag(k_bm).copy(), np.diag(c_bm).copy()
    k_bo, c_bo = k_bm - np.diag(k_b), c_bm - np.diag(c_b)
    coupled = bool(np.any(k_bo != 0.0) or np.any(c_bo != 0.0))
    bearings = dict(k_b=k_b, c_b=c_b, k_bo=k_bo, c_bo=c_bo, coupled=coupled)
    proto = Model3D(params=params, table=table, mass=mass, minv=minv, free=free, **bearings, rb1=rb1,
                    rb2=rb2, cb=cb, sb=sb, D=D, alpha_wt=float(sc["working_pressure_angle"]),
                    pitch=table.angular_pitch, n_phase=n, phase=table.phase, rows=rows, k0=k0, a0=a0,
                    g0=np.zeros(N_DOF), k_lin=np.zeros((N_DOF, N_DOF)), c_lin=np.zeros((N_DOF, N_DOF)),
                    k_s=0.0, c_s=0.0, f_max=0.0, h_max=0.0)
    g0 = proto.structure_vector(a0)
    k_lin = k_bm + k0 * np.outer(g0, g0)
    c_lin = c_bm + params.c_mesh * np.outer(g0, g0)
    k_s, c_s = speed_loop_gains(params, j1, j2, rb1, rb2)
    fi = np.flatnonzero(free)
    kk = k_lin[np.ix_(fi, fi)] / np.sqrt(np.outer(mass[fi], mass[fi]))
    f_max = math.sqrt(max(np.linalg.eigvalsh(kk).max(), 0.0)) / (2.0 * math.pi)
    h_max = min(2.0 * table.angular_pitch / params.omega1 / n, 1.0 / (2.0 * math.pi * f_max))
    for a in (mass, minv, free, k_b, c_b, k_bo, c_bo, g0, k_lin, c_lin):
        a.setflags(write=False)

    def ext(v):  # values and forward differences of the periodic row, for O(1) lookups
        v = np.asarray(v, dtype=float)
        return tuple(v.tolist()), tuple(np.diff(np.r_[v, v[0]]).tolist())

    lists = tuple(ext(rows[k]) for k in ("k_mesh", "lever", "fric_n", "fric_l1", "fric_l2", "fric_z"))
    return Model3D(params=params, table=table, mass=mass, minv=minv, free=free, **bearings, rb1=rb1,
                   rb2=rb2, cb=cb, sb=sb, D=D, alpha_wt=proto.alpha_wt, pitch=proto.pitch, n_phase=n,
                   phase=table.phase, rows=rows, k0=k0, a0=a0, g0=g0, k_lin=k_lin, c_lin=c_lin, k_s=k_s, c_s=c_s,
                   f_max=f_max, h_max=h_max, _lists=lists)


# ---------------------------------------------------------------------------- the mesh law
def mesh_law(model: Model3D):
    """The mesh law as one scalar function (cached per model)::

        law(delta0, delta0_dot, theta1, theta1_dot, dpsi, dpsi_dot)
            -> (r, F (a - a0), mu' F fric_n, mu' F fric_l1, mu' F fric_l2, mu' F fric_z, F, a, k_e)

    from the observed quantities C x (delta0 = g0 . q, dpsi = psi_x1 - psi_x2 and rates):
    delta = delta0 + (a - a0) dpsi is the approach at the load centre, F = k_e (delta - e) +
    c_m (delta_dot - e_dot) (0 with contact loss when delta - e <= 0 or F < 0) and
    r = F - k0 delta0 - c_m delta0_dot the part the linear propagator does not carry.
    k_e, a and the friction factors are linear in phase between the table points (the
    phase from theta1), e the tooth error. Floats in, floats out.
    """
    return model.cached("mesh_law", _make_mesh_law)


def _make_mesh_law(model: Model3D):
    (kv, kd), (av, ad), (nv, nd), (l1v, l1d), (l2v, l2d), (zv, zd) = model._lists
    p = model.params
    nph, ph0, ip = model.n_phase, float(model.phase[0]), 1.0 / model.pitch
    k0, a0, cm, cl = model.k0, model.a0, p.c_mesh, p.contact_loss
    mu, isc, tanh = p.mu, 1.0 / p.friction_speed_scale, math.tanh
    ea, eph, two_pi = p.error_amplitude, p.error_phase, 2.0 * math.pi

    def law(d0, dd0, th, thd, dpsi, dpsid):
        pos = th * ip
        v = ((pos - ph0) % 1.0) * nph
        i = int(v)
        if i >= nph:  # float rounding at the period end
            i = nph - 1
        w = v - i
        k = kv[i] + w * kd[i]
        a = av[i] + w * ad[i]
        da = a - a0
        d, dd = d0 + da * dpsi, dd0 + da * dpsid
        if ea:
            arg = two_pi * pos + eph
            d -= ea * math.sin(arg)
            dd -= ea * two_pi * math.cos(arg) * thd * ip
        f = k * d + cm * dd
        if cl and (d <= 0.0 or f < 0.0):
            f = 0.0
        mf = mu * tanh(thd * isc) * f
        return (f - k0 * d0 - cm * dd0, f * da, mf * (nv[i] + w * nd[i]), mf * (l1v[i] + w * l1d[i]),
                mf * (l2v[i] + w * l2d[i]), mf * (zv[i] + w * zd[i]), f, a, k)
    return law


def observe(model: Model3D, x) -> tuple:
    """C x of one state (sequence of 25 floats): the arguments of :func:`mesh_law`."""
    g0 = model.g0
    q, v = x[0:N_DOF], x[N_DOF:2 * N_DOF]
    return (float(np.dot(g0, q)), float(np.dot(g0, v)), float(q[TH1]), float(v[TH1]),
            float(q[PX1] - q[PX2]), float(v[PX1] - v[PX2]))


def observation_matrix(model: Model3D) -> np.ndarray:
    """C (N_OBS x N_STATE) with C x = :func:`observe` (x)."""
    c = np.zeros((N_OBS, N_STATE))
    c[0, 0:N_DOF] = model.g0
    c[1, N_DOF:2 * N_DOF] = model.g0
    c[2, TH1] = 1.0
    c[3, N_DOF + TH1] = 1.0
    c[4, PX1], c[4, PX2] = 1.0, -1.0
    c[5, N_DOF + PX1], c[5, N_DOF + PX2] = 1.0, -1.0
    return c


def input_matrices(model: Model3D, regulated: bool) -> tuple:
    """(A, B, B_c) of the linear part x' = A x + B u + B_c c, u the :data:`N_INPUT` mesh
    inputs, c = (T1, T2, omega2_ref) (the last only with the speed-regulated load)."""
    n = N_STATE
    mi = model.minv
    a = np.zeros((n, n))
    a[0:N_DOF, N_DOF:2 * N_DOF] = np.diag(model.free.astype(float))
    a[N_DOF:2 * N_DOF, 0:N_DOF] = -model.k_lin * mi[:, None]
    a[N_DOF:2 * N_DOF, N_DOF:2 * N_DOF] = -model.c_lin * mi[:, None]
    b = np.zeros((n, N_INPUT))
    o = N_DOF
    b[o:o + N_DOF, 0] = -model.g0 * mi
    b[o + PX1, 1], b[o + PX2, 1] = -mi[PX1], mi[PX2]
    b[o + X1, 2], b[o + X2, 2] = mi[X1], -mi[X2]
    b[o + TH1, 3] = -mi[TH1]
    b[o + TH2, 4] = mi[TH2]
    b[o + PY1, 5], b[o + PY2, 5] = mi[PY1], -mi[PY2]
    bc = np.zeros((n, N_CONST))
    bc[o + TH1, 0] = mi[TH1]
    bc[o + TH2, 1] = -mi[TH2]
    if regulated:  # load torque T2 + c_s (theta2_dot - w2ref) + k_s xi; xi' = theta2_dot - w2ref
        a[o + TH2, o + TH2] -= model.c_s * mi[TH2]
        a[o + TH2, 2 * N_DOF] -= model.k_s * mi[TH2]
        bc[o + TH2, 2] = model.c_s * mi[TH2]
        a[2 * N_DOF, o + TH2] = 1.0
        bc[2 * N_DOF, 2] = -1.0
    return a, b, bc


# ---------------------------------------------------------------------------- forces and outputs
def generalised_forces(model: Model3D, x) -> dict:
    """Mesh and friction at one state: ``F`` [N], ``delta`` (approach at the load centre)
    [m], ``k_mesh``, ``lever`` a [m], ``Q_mesh`` = -F g and ``Q_fric`` = mu' F w (12,)
    [N, N m], from :func:`mesh_law` (one arithmetic for stepper, reference and outputs)."""
    x = np.asarray(x, dtype=float)
    obs = observe(model, x)
    out = mesh_law(model)(*obs)
    f, a, k = out[6], out[7], out[8]
    g = model.structure_vector(a)
    qf = np.zeros(N_DOF)
    qf[X1], qf[X2] = out[2], -out[2]
    qf[PY1], qf[PY2] = out[5], -out[5]
    qf[TH1], qf[TH2] = -out[3], out[4]
    return {"F": f, "delta": obs[0] + (a - model.a0) * obs[4], "k_mesh": k, "lever": a, "g": g,
            "Q_mesh": -f * g, "Q_fric": qf}


def load_torque(model: Model3D, x, T2, omega_ref=None):
    """Load torque on the gear [N m]: T2, or T2 + c_s (theta2_dot - w2ref) + k_s xi when
    speed-regulated at pinion reference speed ``omega_ref`` (as gearmodel.dynamics)."""
    x = np.asarray(x, dtype=float)
    if omega_ref is None:
        return np.broadcast_to(np.asarray(T2, dtype=float), x.shape[:-1]).copy()
    w2 = omega_ref * model.rb1 / model.rb2
    return T2 + model.c_s * (x[..., N_DOF + TH2] - w2) + model.k_s * x[..., 2 * N_DOF]


def rhs(model: Model3D, x, T1, T2, omega_ref=None) -> np.ndarray:
    """dx/dt of the full nonlinear model at one state (25,)."""
    x = np.asarray(x, dtype=float)
    q, v = x[0:N_DOF], x[N_DOF:2 * N_DOF]
    m = generalised_forces(model, x)
    gen = m["Q_mesh"] + m["Q_fric"] - model.k_b * q - model.c_b * v
    if model.coupled:
        gen -= model.k_bo @ q + model.c_bo @ v
    gen[TH1] += T1
    gen[TH2] -= float(load_torque(model, x, T2, omega_ref))
    out = np.empty(N_STATE)
    out[0:N_DOF] = np.where(model.free, v, 0.0)
    out[N_DOF:2 * N_DOF] = gen * model.minv
    out[2 * N_DOF] = 0.0 if omega_ref is None else v[TH2] - omega_ref * model.rb1 / model.rb2
    return out


def bearing_loads(model: Model3D, x) -> np.ndarray:
    """Loads each body puts on its bearings, (..., 2, 5): per gear (F_x, F_y, F_z [N],
    M_x, M_y [N m] about the body centre) = K_b q + C_b qdot; on locked tilts the
    constraint's moment, i.e. the applied mesh and friction moments (the body does not tilt)."""
    xs = np.atleast_2d(np.asarray(x, dtype=float))
    out = np.empty((xs.shape[0], 2, 5))
    for n, s in enumerate(xs):
        load = model.k_b * s[0:N_DOF] + model.c_b * s[N_DOF:2 * N_DOF]
        if model.coupled:
            load = load + (model.k_bo @ s[0:N_DOF] + model.c_bo @ s[N_DOF:2 * N_DOF])
        if model.params.lock_tilt:
            m = generalised_forces(model, s)
            applied = m["Q_mesh"] + m["Q_fric"]
            for j in TILT_DOFS:
                load[j] = applied[j]
        out[n, 0], out[n, 1] = load[0:5], load[6:11]
    return out.reshape(np.shape(x)[:-1] + (2, 5))


def bearing_positions(model: Model3D) -> np.ndarray:
    """(2, 2): the axial positions z_A = -L/2 - e, z_B = L/2 - e [m] of the two bearings of
    each gear (rows pinion, gear) relative to its body centre (L = bearing_span, e its
    bearing_offset)."""
    half = 0.5 * model.params.bearing_span
    return np.array([[-half - e, half - e] for e in model.params.bearing_offsets()])


def bearing_reactions(model: Model3D, loads) -> np.ndarray:
    """Radial loads on each bearing from the bearing loads (..., 2, 5) of
    :func:`bearing_loads`: (..., 2, 2, 2), per gear, per bearing (A at z_A, B at z_B,
    :func:`bearing_positions`) the force (F_x, F_y) [N] the body puts on it. The lever rule
    of a shaft on two bearings (statically determinate, whatever the tilting stiffness):
    the two forces add up to the body's bearing force and their moment about the body
    centre, sum z_j e_z x F_j = (-sum z_j F_jy, sum z_j F_jx), is its bearing moment::

        F_Bx = (M_y - z_A F_x) / L,  F_Ax = F_x - F_Bx,
        F_By = (-M_x - z_A F_y) / L, F_Ay = F_y - F_By.

    The axial force is carried by the thrust bearing (not split)."""
    loads = np.asarray(loads, dtype=float)
    span = model.params.bearing_span
    za = bearing_positions(model)[:, 0]
    fx, fy, mx, my = loads[..., 0], loads[..., 1], loads[..., 3], loads[..., 4]
    out = np.empty(loads.shape[:-1] + (2, 2))
    out[..., 1, 0] = (my - za * fx) / span
    out[..., 1, 1] = (-mx - za * fy) / span
    out[..., 0, 0] = fx - out[..., 1, 0]
    out[..., 0, 1] = fy - out[..., 1, 1]
    return out


def reactions_to_gear_frame(model: Model3D, reactions) -> np.ndarray:
    """Per-bearing forces (..., 2) along (x, y) as (tangential, radial) [N], the axes of
    :func:`to_gear_frame`."""
    r = np.asarray(reactions, dtype=float)
    c, s = math.cos(model.alpha_wt), math.sin(model.alpha_wt)
    return np.stack([-s * r[..., 0] + c * r[..., 1], c * r[..., 0] + s * r[..., 1]], axis=-1)


def to_gear_frame(model: Model3D, loads) -> np.ndarray:
    """Bearing loads (..., 2, 5) in the gear frame of each body: (tangential, radial,
    axial force [N], moment about the tangential and the radial axis [N m]). Radial points
    from the pinion centre to the gear centre, e_r = cos(a_wt) e_x + sin(a_wt) e_y; tangential
    e_t = -sin(a_wt) e_x + cos(a_wt) e_y, the direction of the flanks' motion at the pitch point."""
    loads = np.asarray(loads, dtype=float)
    c, s = math.cos(model.alpha_wt), math.sin(model.alpha_wt)
    out = np.empty_like(loads)
    fx, fy, mx, my = loads[..., 0], loads[..., 1], loads[..., 3], loads[..., 4]
    out[..., 0] = -s * fx + c * fy
    out[..., 1] = c * fx + s * fy
    out[..., 2] = loads[..., 2]
    out[..., 3] = -s * mx + c * my
    out[..., 4] = c * mx + s * my
    return out


def from_gear_frame(model: Model3D, loads) -> np.ndarray:
    """The inverse of :func:`to_gear_frame`: gear-frame loads (..., 2, 5) back in the model's
    axes (F_x, F_y, F_z, M_x, M_y). The map (x, y) -> (t, r) = (-s x + c y, c x + s y) is a
    reflection (the (t, r) pair is left-handed in the x-y plane), so it is its own inverse."""
    return to_gear_frame(model, loads)


def outputs(model: Model3D, xs) -> dict:
    """Output time series of states ``xs`` (N, 25): ``F_mesh`` [N], ``dte`` (approach at the
    load centre) [m], ``k_mesh`` [N/m], ``lever`` [m], ``friction_force`` mu' F fric_n [N] (on
    the pinion along +x), ``friction_torque1`` -mu' F fric_l1, ``friction_torque2`` +mu' F fric_l2,
    ``friction_tilt`` mu' F fric_z [N m] (on the pinion about y), ``friction_power`` -Q_fric . qdot
    [W], ``bearing`` (N, 2, 5) (:func:`bearing_loads`)."""
    xs = np.atleast_2d(np.asarray(xs, dtype=float))
    keys = ("F_mesh", "dte", "k_mesh", "lever", "friction_force", "friction_torque1", "friction_torque2",
            "friction_tilt", "friction_power")
    res = {k: np.empty(xs.shape[0]) for k in keys}
    for n, s in enumerate(xs):
        m = generalised_forces(model, s)
        qf = m["Q_fric"]
        vals = (m["F"], m["delta"], m["k_mesh"], m["lever"], qf[X1], qf[TH1], qf[TH2], qf[PY1],
                -float(np.dot(qf, s[N_DOF:2 * N_DOF])))
        for k, v in zip(keys, vals):
            res[k][n] = v
    res["bearing"] = bearing_loads(model, xs)
    return res
