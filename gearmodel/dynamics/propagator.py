"""Exact discretisation of the linear part of the model and the fused ExpRK3 step matrix.

The matrix exponential (scaling and squaring with the [6/6] Pade approximant, [4]), the
prepared per-(table, params) model (:class:`PreparedModel`, :func:`prepare`: the table
rows at mu [1], the linear part), the system matrices (A, B) of x' = A x + B u, the
Van Loan block exponentials of the phi-functions [4] and the third-order exponential
Runge-Kutta step of Hochbruck & Ostermann [3] as one matrix (:func:`_fused_step`,
:class:`Propagator`). numpy only; part of the FMU runtime.

References
----------
[1], [3], [4]: the package docstring (:mod:`gearmodel.dynamics`) lists the sources once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from ..mesh_table import MeshTable, computed_phase_count
from .mesh_law import COAST, DRIVE, FREE, make_mesh_inputs
from .parameters import N_STATE, DynamicParameters, resolve_backlash, resolve_inertias

# ---------------------------------------------------------------------------- matrix exponential
_PADE6 = (1.0, 1.0 / 2, 5.0 / 44, 1.0 / 66, 1.0 / 792, 1.0 / 15840, 1.0 / 665280)


def expm(a: np.ndarray) -> np.ndarray:
    """Matrix exponential by scaling and squaring with the [6/6] Pade approximant [4].

    Scales to ||A/2^s||_1 <= 0.5, where the [6/6] approximant's relative error is below
    1e-16 (Higham 2005, table 2.3: theta_6 = 0.54 for double precision). numpy only.
    """
    a = np.asarray(a, dtype=float)
    nrm = np.max(np.sum(np.abs(a), axis=0)) if a.size else 0.0
    s = max(0, int(math.ceil(math.log2(nrm / 0.5)))) if nrm > 0.5 else 0
    x = a / (2.0 ** s)
    eye = np.eye(a.shape[0])
    p = eye * _PADE6[0]
    u = np.zeros_like(a)
    xp = eye
    for j in range(1, 7):
        xp = xp @ x
        if j % 2:
            u = u + _PADE6[j] * xp
        else:
            p = p + _PADE6[j] * xp
    r = np.linalg.solve(p - u, p + u)
    for _ in range(s):
        r = r @ r
    return r


# ---------------------------------------------------------------------------- prepared model
@dataclass(frozen=True)
class Propagator:
    """Exact discretisation of the linear part over one internal step h (see :func:`advance`).

    ``phi`` = exp(A h) (13x13); ``g0`` = h phi_1(A h) B = int_0^h exp(A s) ds B and
    ``g1`` = h phi_2(A h) B = (1/h) int_0^h exp(A s) (h - s) ds B (13 x N_INPUT), phi_k the
    exponential-integrator functions; ``phi_s2``, ``g0_s2`` the same as ``phi``, ``g0``
    for the stage step h/3 and ``phi_s3``, ``g0_s3``, ``g1_s3`` those of ``phi``, ``g0``,
    ``g1`` for the stage step 2h/3. From three block-matrix exponentials (Van Loan [4]).

    ``step`` (N_OUT x N_BUF) is the whole third-order exponential Runge-Kutta step
    (:func:`_fused_step`, [3]) as one matrix acting on the work buffer ``[x_n (13), u_n
    (4), u_3 (4), T1, T2, w2]`` (u_n, u_3 the varying inputs at x_n and at the third
    stage): rows 0-12 give x_{n+1} = phi x_n + (g0 - 3/2 g1) u_n + 3/2 g1 u_3 + g0_c (T1,
    T2, w2); rows 21-23 copy the constant inputs; rows 24-27 give (delta, delta_dot,
    theta1, theta1_dot) = C x_{n+1}; rows 28-31 and 32-35 the linear parts C (phi_s2
    x_{n+1} + g0_s2,c c) and C (phi_s3 x_{n+1} + g0_s3,c c) of the next step's stages 2
    and 3. Rows 13-20 are zero (slots filled by the caller). ``init`` maps the buffer
    with x_0 to the same outputs for x_0. ``h2``, ``h31``, ``h32`` (16 floats each,
    row-major 4x4) are the stages' responses to the varying inputs, which are not known
    when the matrix is applied: C a21 (on u_n), C a31 (on u_n), C a32 (on u_2).

    With shafts (:attr:`DynamicParameters.has_shafts`) the constant inputs T1, T2 become the
    affine T_eff(t) = c + b (t - t_k) of the far ends (:func:`gearmodel.dynamics.advance`), and
    ``g1_s2`` = (h/3) phi_2(A h/3) B is formed too, for the exact affine forcing of stage 2
    (None without shafts: the shaftless matrices are formed as before, bit-identical).
    ``slope_step`` and ``slope_init`` (N_OUT x 3) are then the responses of ``step`` and
    ``init`` to the slope b of the constant inputs: x_{n+1} gains h g1_c b, the copied inputs
    h b (c_{k+1} = c_k + h b), the next step's stages C (phi_s2 h g1_c b + g0_s2,c h b +
    (h/3) g1_s2,c b) and C (phi_s3 h g1_c b + g0_s3,c h b + (2h/3) g1_s3,c b); ``init``'s
    stages gain C (h/3) g1_s2,c b and C (2h/3) g1_s3,c b.
    """

    h: float
    regulated: bool
    state: int
    phi: np.ndarray
    g0: np.ndarray
    g1: np.ndarray
    phi_s2: np.ndarray = field(repr=False, default=None)
    g0_s2: np.ndarray = field(repr=False, default=None)
    phi_s3: np.ndarray = field(repr=False, default=None)
    g0_s3: np.ndarray = field(repr=False, default=None)
    g1_s3: np.ndarray = field(repr=False, default=None)
    step: np.ndarray = field(repr=False, default=None)
    init: np.ndarray = field(repr=False, default=None)
    h2: tuple = field(repr=False, default=())
    h31: tuple = field(repr=False, default=())
    h32: tuple = field(repr=False, default=())
    g1_s2: np.ndarray | None = field(repr=False, default=None)
    slope_step: np.ndarray | None = field(repr=False, default=None)
    slope_init: np.ndarray | None = field(repr=False, default=None)


#: Depth of the dyadic ladder of sub-step fractions h/2^l (l = 0 .. LADDER_LEVELS) on which the
#: stepper locates a change of contact state: to h/1024 (40 ns at the FMUs' 40 us step).
LADDER_LEVELS = 10

#: Inputs of the exponential integrator, the columns of B:
#: 0 mesh-force residual r = F - k0 delta - c_m delta_dot [N] (acts along -g);
#: 1 mu F fric_n [N]; 2 mu F fric_l1 [N m]; 3 mu F fric_l2 [N m]; 4 T1 [N m];
#: 5 T2 [N m]; 6 omega2_ref [rad/s] (speed-regulated load only).
N_INPUT = 7
#: Layout of the fused stepper's work buffer (see :class:`Propagator`): state, the
#: varying inputs at the step start and at the third stage, the constant inputs, then
#: the output-only rows (C x_{n+1}; the linear parts of the next step's stages 2 and 3,
#: 4 values each).
B_U, B_U3, B_C, N_BUF, B_Y, B_S2, B_S3, N_OUT = 13, 17, 21, 24, 24, 28, 32, 36
# the former private names, still exported by the package
_B_U, _B_U3, _B_C, _N_BUF, _B_Y, _B_S2, _B_S3, _N_OUT = B_U, B_U3, B_C, N_BUF, B_Y, B_S2, B_S3, N_OUT


class PhaseTableLookups:
    """The lookups of a prepared model with a per-pitch phase grid (mixin of
    :class:`PreparedModel` and :class:`gearmodel.dynamics3d.Model3D`): the mesh phase of a pinion
    angle, periodic linear interpolation of a table row over it [1], and a per-model cache.
    The host provides ``pitch`` [rad], ``phase`` (the grid over [0, 1)) and ``_cache`` (a dict)."""

    def cached(self, key, make):
        """``make(self)``, computed once per model and key (a pure function of the model)."""
        value = self._cache.get(key)
        if value is None:
            value = self._cache[key] = make(self)
        return value

    def phase_of(self, theta1):
        """Mesh phase in [0, 1) from the pinion angle (table.mesh_phase)."""
        return np.mod(np.asarray(theta1, dtype=float) / self.pitch, 1.0)

    def interp(self, row, phase):
        """``row`` (over the phase grid) at ``phase``, linear and periodic with period 1."""
        return np.interp(np.mod(phase, 1.0), self.phase, row, period=1.0)


@dataclass(frozen=True)
class PreparedModel(PhaseTableLookups):
    """Per-(table, params) constants for fast stepping; build with :func:`prepare`.

    Immutable except for a small cache of :class:`Propagator` sets keyed by
    (h, regulated); the cached values are a pure function of the key, so results do not
    depend on the cache (bit-identical with or without it).

    Backlash and coast flank: ``backlash`` j_wt and ``j_bn`` = j_wt cos(alpha_wt) cos(beta_b)
    [m]; ``coast_rows`` (k, fric_n, fric_l1, fric_l2 of the coast flank at mu, over the coast
    phase), ``coast_offset`` phi_c0 (the table's, shifted by -j_wt / (2 p_w) for the pinion's
    half of the backlash allowance), ``k0_coast`` the mean coast stiffness and
    ``linear_mesh`` {state: (k0_s, c_s)} the mesh spring and damper in the linear part of
    each contact state (drive (k0, c_m), free (0, 0), coast (k0_coast, c_m)).

    No-load transmission error: ``e0_row`` and ``e0_coast_row`` [m] (the table's
    ``no_load_te`` rows at mu over the drive and the coast phase; 0 for perfect flanks), the
    mesh law's F = k (d - e_0) (drive) and k_c (d + j_bn + e_0,c) (coast).
    """

    params: DynamicParameters
    J1: float
    J2: float
    rb1: float
    rb2: float
    cb: float
    sb: float
    D: float
    pitch: float
    n_phase: int
    n_computed: int
    phase: np.ndarray
    k_row: np.ndarray
    fn_row: np.ndarray
    fl1_row: np.ndarray
    fl2_row: np.ndarray
    ste_row: np.ndarray
    k0: float
    g: np.ndarray
    w_n: np.ndarray
    mass: np.ndarray
    k_lin: np.ndarray
    c_lin: np.ndarray
    k_s: float
    c_s: float
    h_max: float
    f_max: float
    uniform: bool
    backlash: float = 0.0
    j_bn: float = 0.0
    coast_offset: float = 0.0
    coast_rows: tuple = field(repr=False, default=())
    k0_coast: float = 0.0
    linear_mesh: dict = field(repr=False, default_factory=dict)
    _lists: tuple = field(repr=False, default=())
    _coast_lists: tuple = field(repr=False, default=())
    e0_row: np.ndarray | None = field(repr=False, default=None)
    e0_coast_row: np.ndarray | None = field(repr=False, default=None)
    _e0_lists: tuple = field(repr=False, default=())
    _cache: dict = field(repr=False, default_factory=dict, compare=False)

    @property
    def lists(self) -> tuple:
        """The table rows k, fric_n, fric_l1, fric_l2 at mu as (values, forward differences)
        pairs of Python lists, for the scalar mesh law."""
        return self._lists

    @property
    def coast_lists(self) -> tuple:
        """The coast rows as :attr:`lists` (over the coast phase)."""
        return self._coast_lists

    @property
    def e0_lists(self) -> tuple:
        """The no-load error rows (drive, coast) as :attr:`lists` pairs (values, forward
        differences), for the scalar mesh law."""
        return self._e0_lists

    def k_lin_of(self, state: int) -> tuple:
        """(K, C) 6x6 of the linear part in contact state ``state``: bearings plus the state's
        mesh spring k0_s g g^T and damper c_s g g^T (:attr:`linear_mesh`)."""
        if state == DRIVE:
            return self.k_lin, self.c_lin
        k0, cm = self.linear_mesh[state]
        p, g = self.params, np.outer(self.g, self.g)
        kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
        cz = p.c_bearing if p.c_bearing_z is None else p.c_bearing_z
        return (np.diag([p.k_bearing, kz, p.k_shaft_in, p.k_bearing, kz, p.k_shaft_out]) + k0 * g,
                np.diag([p.c_bearing, cz, p.d_shaft_in, p.c_bearing, cz, p.d_shaft_out]) + cm * g)

    # ------------------------------------------------------------ lookups (vectorised)
    def error(self, phase):
        """No-load transmission error e(phase) [m] and de/dphase [m]."""
        p = self.params
        arg = 2.0 * np.pi * np.asarray(phase) + p.error_phase
        return p.error_amplitude * np.sin(arg), p.error_amplitude * 2.0 * np.pi * np.cos(arg)

    def mesh_inputs(self):
        """The scalar mesh-input function of :func:`make_mesh_inputs` (cached; a pure
        function of the model)."""
        return self.cached("mesh_inputs", make_mesh_inputs)

    def propagator(self, h: float, regulated: bool, state: int = DRIVE) -> Propagator:
        """The :class:`Propagator` of step ``h`` in contact state ``state``."""
        return self.propagators(h, regulated)[state][0]

    def propagators(self, h: float, regulated: bool) -> dict:
        """{state: (Propagator of h, of h/2, ..., of h/2^LADDER_LEVELS)} for the three contact
        states: everything the stepper needs for internal step ``h``, formed at once (the
        event location of :func:`gearmodel.dynamics.advance` forms no matrix exponential)."""
        key = (float(h), bool(regulated))
        props = self._cache.get(key)
        if props is None:
            props = {st: tuple(_make_propagator(self, float(h) / 2.0 ** lev, bool(regulated), st)
                               for lev in range(LADDER_LEVELS + 1))
                     for st in (DRIVE, FREE, COAST)}
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[key] = props
        return props


def prepare(table: MeshTable, params: DynamicParameters = DynamicParameters()) -> PreparedModel:
    """Precompute everything :func:`advance` needs for ``table`` and ``params``.

    * The table rows at ``params.mu`` (linear interpolation in mu, [1]).
    * The linear part: mass matrix, bearing stiffness/damping plus the mean mesh
      stiffness k0 g g^T and the mesh damping c_m g g^T, plus the shafts' k_shaft_in,
      d_shaft_in on theta1 and k_shaft_out, d_shaft_out on theta2.
    * The internal step limit h_max = min(two table intervals at omega1, 1 / (2 pi f_max)),
      see :func:`internal_step`.
    """
    if not isinstance(table, MeshTable):
        raise ValueError(f"table must be a MeshTable, got {type(table).__name__}")
    if not isinstance(params, DynamicParameters):
        raise ValueError(f"params must be DynamicParameters, got {type(params).__name__}")
    if params.mu > table.mu_max:
        raise ValueError(f"mu={params.mu!r} is outside the table's range [0, {table.mu_max}]")
    j1, j2 = resolve_inertias(params, table)
    backlash = resolve_backlash(params, table)
    sc = table.scalars
    # the gear set's own bound (GearPair.backlash_limit), recorded by tables built since it exists
    limit = sc.get("backlash_limit")
    if limit is not None and not backlash < float(limit):
        raise ValueError(f"backlash={backlash!r} m is outside the allowed range [0, {float(limit):.6g}) m of this gear "
                         "set (below 2 min(s_w1, s_w2): each tooth, thinned by half of it, must keep a thickness)")
    rb1, rb2, bb, D = (float(sc["base_radius1"]), float(sc["base_radius2"]),
                       float(sc["base_helix_angle"]), float(sc["path_length"]))
    cb, sb = math.cos(bb), math.sin(bb)
    wts = table.mu_weights(params.mu)
    names = ("k_mesh", "fric_n", "fric_l1", "fric_l2", "ste", "no_load_te")
    rows = {n: np.array(table.row(n, wts), dtype=float) for n in names + tuple(n + "_coast" for n in names)}
    for a in rows.values():
        a.flags.writeable = False
    k0 = float(np.mean(rows["k_mesh"]))
    k0_coast = float(np.mean(rows["k_mesh_coast"]))
    # the normal backlash (ISO/TR 10064-2) and the coast phase of a pinion thinned by half of it
    alpha_wt = math.atan2(D, rb1 + rb2)
    j_bn = backlash * math.cos(alpha_wt) * cb
    p_w = 2.0 * math.pi * rb1 / math.cos(alpha_wt) / float(sc["z1"])
    coast_offset = float((float(sc["coast_phase_offset"]) - 0.5 * backlash / p_w) % 1.0)
    linear_mesh = {DRIVE: (k0, params.c_mesh), FREE: (0.0, 0.0), COAST: (k0_coast, params.c_mesh)}
    g = np.array([cb, sb, rb1 * cb, -cb, -sb, -rb2 * cb])
    w_n = np.array([cb, sb, 0.0, -cb, -sb, 0.0])
    mass = np.array([params.m1, params.m1, j1, params.m2, params.m2, j2])
    kz = params.k_bearing if params.k_bearing_z is None else params.k_bearing_z
    cz = params.c_bearing if params.c_bearing_z is None else params.c_bearing_z
    # the shafts' torsional springs and dampers on theta1, theta2 (0 without shafts: the same bits)
    k_lin = (np.diag([params.k_bearing, kz, params.k_shaft_in, params.k_bearing, kz, params.k_shaft_out])
             + k0 * np.outer(g, g))
    c_lin = (np.diag([params.c_bearing, cz, params.d_shaft_in, params.c_bearing, cz, params.d_shaft_out])
             + params.c_mesh * np.outer(g, g))
    j_eq = j2 + j1 * (rb2 / rb1) ** 2
    wc = 2.0 * math.pi * params.speed_bandwidth
    k_s, c_s = j_eq * wc ** 2, 2.0 * params.speed_damping_ratio * j_eq * wc
    phase = table.phase
    n = phase.size
    uniform = bool(np.allclose(phase, phase[0] + np.arange(n) / n, rtol=0, atol=1e-12))
    # highest natural frequency of the linear part (k0, no damping), for the step choice
    kk = k_lin / np.sqrt(np.outer(mass, mass))
    f_max = math.sqrt(max(np.linalg.eigvalsh(kk).max(), 0.0)) / (2.0 * math.pi)
    for a in (g, w_n, mass, k_lin, c_lin):
        a.flags.writeable = False
    pitch = table.angular_pitch
    t_mesh = pitch / params.omega1
    n_computed = computed_phase_count(table)   # the table-resolution limit is the computed grid's
    h_max = min(2.0 * t_mesh / n_computed, 1.0 / (2.0 * math.pi * f_max))

    def ext(a):  # periodic extension for O(1) lookups: values and forward differences
        v = np.asarray(a, dtype=float)
        return tuple(v.tolist()), tuple(np.diff(np.r_[v, v[0]]).tolist())

    lists = (ext(rows["k_mesh"]), ext(rows["fric_n"]), ext(rows["fric_l1"]), ext(rows["fric_l2"]))
    coast_lists = tuple(ext(rows[n + "_coast"]) for n in ("k_mesh", "fric_n", "fric_l1", "fric_l2"))
    coast_rows = tuple(rows[n + "_coast"] for n in ("k_mesh", "fric_n", "fric_l1", "fric_l2"))
    return PreparedModel(params=params, J1=j1, J2=j2, rb1=rb1, rb2=rb2, cb=cb, sb=sb, D=D, pitch=pitch,
                         n_phase=n, n_computed=n_computed, phase=phase, k_row=rows["k_mesh"], fn_row=rows["fric_n"],
                         fl1_row=rows["fric_l1"], fl2_row=rows["fric_l2"], ste_row=rows["ste"], k0=k0,
                         g=g, w_n=w_n, mass=mass, k_lin=k_lin, c_lin=c_lin, k_s=k_s, c_s=c_s,
                         h_max=h_max, f_max=f_max, uniform=uniform, backlash=backlash, j_bn=j_bn,
                         coast_offset=coast_offset, coast_rows=coast_rows, k0_coast=k0_coast,
                         linear_mesh=linear_mesh, _lists=lists, _coast_lists=coast_lists,
                         e0_row=rows["no_load_te"], e0_coast_row=rows["no_load_te_coast"],
                         _e0_lists=(ext(rows["no_load_te"]), ext(rows["no_load_te_coast"])))


def _system_matrices(pm: PreparedModel, regulated: bool, state: int = DRIVE):
    """(A, B) of the linear part x' = A x + B u (13 states, N_INPUT inputs) in contact state
    ``state`` (:meth:`PreparedModel.k_lin_of`)."""
    n = N_STATE
    a = np.zeros((n, n))
    minv = 1.0 / pm.mass
    k_lin, c_lin = pm.k_lin_of(state)
    a[0:6, 6:12] = np.eye(6)
    a[6:12, 0:6] = -k_lin * minv[:, None]
    a[6:12, 6:12] = -c_lin * minv[:, None]
    b = np.zeros((n, N_INPUT))
    b[6:12, 0] = -pm.g * minv
    b[6:12, 1] = pm.w_n * minv
    b[8, 2] = -minv[2]
    b[11, 3] = minv[5]
    b[8, 4] = minv[2]
    b[11, 5] = -minv[5]
    if regulated:
        # load torque T2 + c_s (th2dot - w2ref) + k_s xi ; xi' = th2dot - w2ref
        a[11, 11] -= pm.c_s * minv[5]
        a[11, 12] -= pm.k_s * minv[5]
        b[11, 6] = pm.c_s * minv[5]
        a[12, 11] = 1.0
        b[12, 6] = -1.0
    return a, b


def phi_blocks(a_s, b_s, h, levels):
    """[exp(A h), h phi_1(A h) B, ..., h phi_levels(A h) B] of the scaled (A, B) from one
    block-matrix exponential (Van Loan [4]): the upper block row of exp of
    [[A h, B h, 0, ...], [0, 0, I, ...], ..., [0, ..., 0]]."""
    n, m = b_s.shape
    big = np.zeros((n + levels * m, n + levels * m))
    big[:n, :n] = a_s * h
    big[:n, n:n + m] = b_s * h
    for j in range(1, levels):
        big[n + (j - 1) * m:n + j * m, n + j * m:n + (j + 1) * m] = np.eye(m)
    e = expm(big)
    return [e[:n, :n]] + [e[:n, n + j * m:n + (j + 1) * m] for j in range(levels)]


# the former private name, still exported by the package
_phi_blocks = phi_blocks


def _make_propagator(pm: PreparedModel, h: float, regulated: bool, state: int = DRIVE) -> Propagator:
    """Van Loan block exponentials [4] of the balanced system (step h and h/2).

    The raw block matrix is badly scaled (K/M h ~ 1e4 against h ~ 1e-5), which would
    force ~14 squarings and cost ~1e-12 relative accuracy (a spurious torque imbalance).
    Velocities are therefore scaled by the highest natural angular frequency and every
    input column to the norm of the scaled A h (a diagonal similarity, exact to round-off),
    which brings the norm near omega_max h ~ 1.
    """
    a, b = _system_matrices(pm, regulated, state)
    n = N_STATE
    om = 2.0 * math.pi * max(pm.f_max, 1.0)
    dsc = np.ones(n)
    dsc[6:12] = om
    a_s = a * dsc[None, :] / dsc[:, None]          # D^-1 A D
    b_s = b / dsc[:, None]                         # D^-1 B
    na = max(np.max(np.sum(np.abs(a_s * h), axis=0)), 1e-300)
    cn = np.sum(np.abs(b_s * h), axis=0)
    ssc = np.where(cn > 0, na / np.where(cn > 0, cn, 1.0), 1.0)
    b_s = b_s * ssc[None, :]                       # D^-1 B S
    sx = dsc[:, None] / dsc[None, :]               # undo the state scaling: D Phi' D^-1
    su = dsc[:, None] / ssc[None, :]               # and the input scaling: D G' S^-1
    e, e0, e1 = phi_blocks(a_s, b_s, h, 2)
    e3, e30, e31 = phi_blocks(a_s, b_s, 2.0 * h / 3.0, 2)
    phi, g0, g1 = e * sx, e0 * su, e1 * su
    phi_s3, g0_s3, g1_s3 = e3 * sx, e30 * su, e31 * su
    g1_s2 = slope_step = slope_init = None
    if pm.params.has_shafts:   # the exact affine far-end forcing needs phi_2 at h/3 too
        e2, e20, e21 = phi_blocks(a_s, b_s, h / 3.0, 2)
        g1_s2 = e21 * su
    else:                      # as without shafts ever: the same bits
        e2, e20 = phi_blocks(a_s, b_s, h / 3.0, 1)
    phi_s2, g0_s2 = e2 * sx, e20 * su
    step, init, h2, h31, h32 = _fused_step(pm, phi, g0, g1, phi_s2, g0_s2, phi_s3, g0_s3, g1_s3)
    if g1_s2 is not None:
        slope_step, slope_init = _slope_responses(pm, h, g1, phi_s2, g0_s2, g1_s2, phi_s3, g0_s3, g1_s3)
    for arr in (phi, g0, g1, phi_s2, g0_s2, phi_s3, g0_s3, g1_s3, step, init, g1_s2, slope_step, slope_init):
        if arr is not None:
            arr.flags.writeable = False
    return Propagator(h=h, regulated=regulated, state=state, phi=phi, g0=g0, g1=g1, phi_s2=phi_s2, g0_s2=g0_s2,
                      phi_s3=phi_s3, g0_s3=g0_s3, g1_s3=g1_s3, step=step, init=init, h2=h2, h31=h31, h32=h32,
                      g1_s2=g1_s2, slope_step=slope_step, slope_init=slope_init)


def _output_matrix(pm: PreparedModel) -> np.ndarray:
    """C (4 x 13): (delta, delta_dot, theta1, theta1_dot) = C x, all the mesh inputs need."""
    c = np.zeros((4, N_STATE))
    c[0, 0:6] = pm.g
    c[1, 6:12] = pm.g
    c[2, 2] = 1.0
    c[3, 8] = 1.0
    return c


def _fused_step(pm: PreparedModel, phi, g0, g1, phi_s2, g0_s2, phi_s3, g0_s3, g1_s3):
    """(step, init, h2, h31, h32) of :class:`Propagator`: the ExpRK3 step as one matrix.

    The third-order exponential Runge-Kutta method of Hochbruck & Ostermann [3] (c2 = 1/3,
    c3 = 2/3, b2 = 0) for x' = A x + B u(x) + B_c c (c constant), with the stage
    matrices written through the blocks of :class:`Propagator` (g0_s3 = (2h/3) phi_1(2hA/3) B,
    g1_s3 = (2h/3) phi_2(2hA/3) B, so h phi_1,3 B = 3/2 g0_s3 and h phi_2,3 B = 3/2 g1_s3)::

        X2 = phi_s2 x_n + g0_s2 (u_n, c)                                   (t + h/3)
        X3 = phi_s3 x_n + (g0_s3 - 2 g1_s3) u_n + 2 g1_s3 u_2 + g0_s3,c c   (t + 2h/3)
        x_{n+1} = phi x_n + (g0 - 3/2 g1) u_n + 3/2 g1 u_3 + g0_c c

    (u_2 = u(X2), u_3 = u(X3)). The update is linear in the buffer [x_n, u_n, u_3, c]
    (u_2 enters only X3). The nonlinearity only needs C x of x_{n+1}, X2 and X3, so these
    are appended as output rows: C x_{n+1} and the linear parts of the next step's C X2
    and C X3; their dependence on the next step's inputs (not yet known when the matrix
    is applied) is the 4x4 blocks ``h2`` = C g0_s2[:, :4] (X2 on u_{n+1}), ``h31`` =
    C (g0_s3 - 2 g1_s3)[:, :4] (X3 on u_{n+1}) and ``h32`` = C 2 g1_s3[:, :4] (X3 on u_2).
    """
    n = N_STATE
    c = _output_matrix(pm)
    r = np.zeros((n, N_BUF))
    r[:, :n] = phi
    r[:, B_U:B_U3] = g0[:, :4] - 1.5 * g1[:, :4]
    r[:, B_U3:B_C] = 1.5 * g1[:, :4]
    r[:, B_C:] = g0[:, 4:]
    e = np.zeros((3, N_BUF))
    e[:, B_C:] = np.eye(3)
    gc2 = g0_s2[:, 4:] @ e
    gc3 = g0_s3[:, 4:] @ e

    def outputs(rows):  # the full output matrix for x_{n+1} = rows @ buffer
        out = np.zeros((N_OUT, N_BUF))
        out[:n] = rows
        out[B_C:N_BUF] = e
        out[B_Y:B_S2] = c @ rows
        out[B_S2:B_S3] = c @ (phi_s2 @ rows + gc2)
        out[B_S3:] = c @ (phi_s3 @ rows + gc3)
        return np.ascontiguousarray(out)

    ident = np.zeros((n, N_BUF))
    ident[:, :n] = np.eye(n)
    flat = lambda m: tuple(float(v) for v in (c @ m[:, :4]).ravel())  # noqa: E731
    return (outputs(r), outputs(ident), flat(g0_s2), flat(g0_s3 - 2.0 * g1_s3), flat(2.0 * g1_s3))


def _slope_responses(pm: PreparedModel, h, g1, phi_s2, g0_s2, g1_s2, phi_s3, g0_s3, g1_s3):
    """(slope_step, slope_init) of :class:`Propagator` (N_OUT x 3 each): the responses of the
    fused step and of its initial outputs to the slope b [N m/s] of the constant inputs.

    An input a + b tau over a step sigma contributes g0_c a + sigma g1_c b (the exact integral,
    g1 = sigma phi_2(A sigma) B; the augmented linear system of the far ends, docs/theory-dynamics.md
    "Shafts carried by the gear pair"), at every stage (sigma = h/3, 2h/3) and at the end (h).
    """
    n = N_STATE
    c = _output_matrix(pm)
    r = h * g1[:, 4:]                                  # x_{n+1}: h g1_c b
    step = np.zeros((N_OUT, 3))
    step[:n] = r
    step[B_C:N_BUF] = h * np.eye(3)                    # the next step's inputs c_k + h b
    step[B_Y:B_S2] = c @ r
    step[B_S2:B_S3] = c @ (phi_s2 @ r + h * g0_s2[:, 4:] + (h / 3.0) * g1_s2[:, 4:])
    step[B_S3:] = c @ (phi_s3 @ r + h * g0_s3[:, 4:] + (2.0 * h / 3.0) * g1_s3[:, 4:])
    init = np.zeros((N_OUT, 3))
    init[B_S2:B_S3] = c @ ((h / 3.0) * g1_s2[:, 4:])
    init[B_S3:] = c @ ((2.0 * h / 3.0) * g1_s3[:, 4:])
    return step, init


def as_prepared(table, params) -> PreparedModel:
    if isinstance(table, PreparedModel):
        if params is not None and params != table.params:
            raise ValueError("params differ from the PreparedModel's params; prepare a new model")
        return table
    if params is None:
        raise ValueError("params is required with a MeshTable")
    return prepare(table, params)


_as_prepared = as_prepared  # the former private name, still exported by the package
