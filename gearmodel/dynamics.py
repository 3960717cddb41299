"""6-DOF bending-torsion-axial dynamics of a helical gear pair with tooth friction.

Models the lumped-parameter helical pair of the reference paper [1]: pinion (1) and
gear (2), each with a translation y along the transverse line of action, a translation
z along its axis and a rotation theta, on linear bearings (stiffness k_b, damping c_b
in y and z), coupled by one mesh spring-damper along the tooth normal (the normal of
the tooth surface lies in the plane of action, inclined by the base helix angle
beta_b to the transverse plane). The spring is the friction-modulated time-varying
mesh stiffness k_e of a :class:`gearmodel.mesh_table.MeshTable`, looked up at the mesh
phase given by the pinion's actual rotation angle and at the friction coefficient mu.
Sliding friction enters as the paper's sums Sigma sgn(xi_i) mu N_i with the moment
arms l_i and D - l_i, evaluated from the table's friction factors times the
instantaneous mesh force. Two integrators are provided: a numpy-only fixed-step
exponential integrator (:func:`advance`, used by the FMU) and a
``scipy.integrate.solve_ivp`` reference (:func:`reference_solution`).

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
reads/writes through a memoryview, the paper case's mesh evaluation inlined: about
2.4 us per 50 us sub-step, against 1.6 us per 25 us ETD2RK sub-step before (real-time
factor ~14 instead of ~11 at dt = T_mesh/32, ~18 instead of ~14 at dt = 1 ms;
benchmarks/bench_dynamics.py), with a smaller error (DTE 0.027 % instead of 0.049 % of
its fluctuation RMS against the reference). Equal to the textbook form to round-off
(tested).

Coordinates, state vector and sign convention (derived in docs/theory-dynamics.md)
---------------------------------------------------------------------------------
``q = [y1, z1, theta1, y2, z2, theta2]`` [m, m, rad, m, m, rad]; the state is
``x = [q (6), qdot (6), xi (1)]`` (13 floats), ``xi = integral (theta2_dot - omega2_ref) dt``
[rad] being the integrator of the optional speed-regulating load (zero and frozen when
the load torque is prescribed).

* y points along the transverse line of action in the direction in which the pinion
  pushes the gear; z along the axes such that the tooth normal is
  n = (cos beta_b, sin beta_b) in (y, z).
* theta1 is positive in the pinion's driving sense, theta2 positive in the gear's
  driven sense, so rigid meshing is r_b1 theta1 = r_b2 theta2.
* Mesh approach along the tooth normal (the dynamic transmission error, DTE)::

      delta = cos(bb) (y1 + r_b1 theta1 - y2 - r_b2 theta2) + sin(bb) (z1 - z2) = g . q

  with g = [cb, sb, r_b1 cb, -cb, -sb, -r_b2 cb].
* Normal mesh force (compressive, >= 0; zero when the teeth separate)::

      F = k_e(phase, mu) (delta - e) + c_m (delta_dot - e_dot),  F = 0 if delta - e <= 0

  e(phase) is the no-load transmission error (tooth error) along the normal; its
  components along y and z are e_y = e cb and e_z = e sb (as in [1]).
* Generalised forces: mesh -F g; friction +mu F w with
  w = fric_n [cb, sb, 0, -cb, -sb, 0] + fric_l1 [0, 0, -1, 0, 0, 0] + fric_l2 [0, 0, 0, 0, 0, 1]
  (fric_* = Sigma s_i N_i (1, l_i, D - l_i) / F from the table, s_i = +1 in recess);
  input torque +T1 on theta1; load torque -T2 on theta2; bearings -K_b q - C_b qdot::

      m1 y1''  + c_b y1'  + k_b y1  = -F cb + mu F fric_n cb
      m1 z1''  + c_b z1'  + k_b z1  = -F sb + mu F fric_n sb
      J1 th1''                      =  T1 - F r_b1 cb - mu F fric_l1
      m2 y2''  + c_b y2'  + k_b y2  =  F cb - mu F fric_n cb
      m2 z2''  + c_b z2'  + k_b z2  =  F sb - mu F fric_n sb
      J2 th2''                      = -T2 + F r_b2 cb + mu F fric_l2

  Quasi-statically T1 = F (r_b1 cb + mu fric_l1), the table's torque balance.

The translational friction terms are the paper's projection of the friction force on y
and z with cos/sin beta_b, implemented as printed (relative sign included) although the
physical friction force acts perpendicular to the plane of action, a direction this
model has no degree of freedom for (docs/theory-dynamics.md, errata).

References
----------
.. [1] The reference paper (shared/paper/helical-gear-friction-paper.txt): 6-DOF
   equations of motion, F_y, F_z, e_y = e cos beta_b, e_z = e sin beta_b, friction sums,
   D = (r_b1 + r_b2) tan(alpha_wt), dynamic parameters m, c_m, c_b, k_b, T1, P.
.. [2] A. Kahraman, "Dynamic analysis of a multi-mesh helical gear train",
   J. Mech. Des. 116 (1994) 706-712: mesh deflection projected on the tooth normal,
   F_y = F cos beta_b, F_z = F sin beta_b (consistent single-spring form).
.. [3] M. Hochbruck, A. Ostermann, "Explicit exponential Runge-Kutta methods for
   semilinear parabolic problems", SIAM J. Numer. Anal. 43 (2005) 1069-1090, and
   "Exponential integrators", Acta Numerica 19 (2010) 209-286: the third-order scheme
   with c2 = 1/3, c3 = 2/3, b2 = 0. Compared with (not used): S. M. Cox, P. C. Matthews,
   "Exponential time differencing for stiff systems", J. Comput. Phys. 176 (2002)
   430-455 (ETD2RK, the previous stepper; ETD3RK).
.. [4] N. J. Higham, "The scaling and squaring method for the matrix exponential
   revisited", SIAM J. Matrix Anal. Appl. 26 (2005) 1179-1193; C. Van Loan,
   "Computing integrals involving the matrix exponential", IEEE TAC 23 (1978) 395-404
   (block-matrix exponential for the hold integrals).
.. [5] G. Niemann, H. Winter, Maschinenelemente II, Springer 1989: polar moment of a
   solid disc blank (via gearmodel.geometry.GearPair.blank_inertia).
.. [6] M. Vaishya, R. Singh, "Sliding friction-induced non-linearity and parametric
   effects in gear dynamics", J. Sound Vib. 248 (2001) 671-694: friction direction
   sgn(sliding velocity), smoothed for numerical integration.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from .mesh_table import MeshTable, computed_phase_count

#: Number of state variables: q (6), qdot (6), speed-controller integrator (1).
N_STATE = 13
#: Names of the state variables, in order.
STATE_NAMES = ("y1", "z1", "theta1", "y2", "z2", "theta2",
               "y1_dot", "z1_dot", "theta1_dot", "y2_dot", "z2_dot", "theta2_dot", "xi")
STATE_UNITS = ("m", "m", "rad", "m", "m", "rad", "m/s", "m/s", "rad/s", "m/s", "m/s", "rad/s", "rad")

#: The paper's power [W]; omega1 = P / T1.
PAPER_POWER = 31.56e3
PAPER_TORQUE = 1000.0


def _check(name, value, lo, hi, lo_open=True, hi_open=True, unit="", allow_none=False):
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name}={value!r} must be a real number")
    v = float(value)
    bad = (not math.isfinite(v)) or (v <= lo if lo_open else v < lo) or (v >= hi if hi_open else v > hi)
    if bad:
        lb = "(" if lo_open else "["
        rb = ")" if hi_open else "]"
        raise ValueError(f"{name}={value!r} {unit} is outside the allowed range {lb}{lo}, {hi}{rb} {unit}".replace("  ", " "))


@dataclass(frozen=True)
class DynamicParameters:
    """Dynamic parameters of the 6-DOF model (SI units), the paper's values [1] as defaults.

    Parameters
    ----------
    m1, m2 : float
        Masses of pinion and gear [kg] (paper: 42.2 kg each), in (0, 1e5).
    J1, J2 : float or None
        Polar moments of inertia [kg m^2], in (0, 1e4). Not in the paper: ``None`` takes
        them from the gear blanks, J = rho pi b (r^4 - r_bore^4) / 2 at the reference
        radius (:meth:`gearmodel.geometry.GearPair.blank_inertia`, [5]), see
        :func:`resolve_inertias`.
    c_mesh : float
        Mesh damping c_m along the tooth normal [N s/m] (paper: 250), in [0, 1e8).
    c_bearing, k_bearing : float
        Bearing damping [N s/m] (paper: 1.53e4), in [0, 1e9), and stiffness [N/m]
        (paper: 5e8), in (0, 1e13), in y for both gears.
    c_bearing_z, k_bearing_z : float or None
        The same in z; ``None`` uses the y values (the paper gives one value for both).
    mu : float
        Friction coefficient [-], in [0, 0.5]; must lie inside the table's mu grid. The
        paper states none; 0.05 is a typical mean coefficient of lubricated steel gears
        (ISO/TR 14179-2 gives 0.04 ... 0.08 for such operating points).
    error_amplitude, error_phase : float
        No-load transmission error along the tooth normal, e(phase) =
        error_amplitude sin(2 pi phase + error_phase) [m], [rad]; amplitude in [0, 1e-3].
        Default 0: the table describes error-free involutes and already carries the
        parametric excitation in k_e; using its loaded STE as e would count it twice.
    contact_loss : bool
        If true (default) the mesh force is clipped to F >= 0 and vanishes when the
        teeth separate (delta - e <= 0).
    T1 : float
        Nominal input torque [N m] (paper: 1000), finite, > 0.
    omega1 : float
        Nominal pinion speed [rad/s], > 0 (paper: P / T1 = 31.56 rad/s).
    speed_bandwidth : float
        Natural frequency [Hz] of the speed-regulating load, in (0, 1e3): the load
        torque is T2 + c_s (theta2_dot - omega2_ref) + k_s xi with
        k_s = J_eq (2 pi f)^2, c_s = 2 zeta J_eq 2 pi f, J_eq = J2 + J1 (r_b2/r_b1)^2
        (the drive-train rigid-body inertia referred to the gear).
    speed_damping_ratio : float
        zeta of that loop, in (0, 10].
    friction_speed_scale : float
        omega_f [rad/s], in (0, 1e3]: the friction forces follow the direction of sliding,
        which reverses with the pinion speed, through sigma = tanh(theta1_dot / omega_f)
        (a regularised sign, as in Vaishya & Singh 2001 [6]): sigma = 1 in forward running
        (tanh(31.56 / 0.01) = 1 exactly in double precision), -1 when the pinion runs
        backward, and friction vanishes at standstill instead of chattering.
    """

    m1: float = 42.2
    m2: float = 42.2
    J1: float | None = None
    J2: float | None = None
    c_mesh: float = 250.0
    c_bearing: float = 1.53e4
    k_bearing: float = 5e8
    c_bearing_z: float | None = None
    k_bearing_z: float | None = None
    mu: float = 0.05
    error_amplitude: float = 0.0
    error_phase: float = 0.0
    contact_loss: bool = True
    T1: float = PAPER_TORQUE
    omega1: float = PAPER_POWER / PAPER_TORQUE
    speed_bandwidth: float = 5.0
    speed_damping_ratio: float = 1.0
    friction_speed_scale: float = 0.01

    def __post_init__(self) -> None:
        _check("m1", self.m1, 0.0, 1e5, unit="kg")
        _check("m2", self.m2, 0.0, 1e5, unit="kg")
        _check("J1", self.J1, 0.0, 1e4, unit="kg m^2", allow_none=True)
        _check("J2", self.J2, 0.0, 1e4, unit="kg m^2", allow_none=True)
        _check("c_mesh", self.c_mesh, 0.0, 1e8, lo_open=False, unit="N s/m")
        _check("c_bearing", self.c_bearing, 0.0, 1e9, lo_open=False, unit="N s/m")
        _check("k_bearing", self.k_bearing, 0.0, 1e13, unit="N/m")
        _check("c_bearing_z", self.c_bearing_z, 0.0, 1e9, lo_open=False, unit="N s/m", allow_none=True)
        _check("k_bearing_z", self.k_bearing_z, 0.0, 1e13, unit="N/m", allow_none=True)
        _check("mu", self.mu, 0.0, 0.5, lo_open=False, hi_open=False)
        _check("error_amplitude", self.error_amplitude, 0.0, 1e-3, lo_open=False, hi_open=False, unit="m")
        _check("error_phase", self.error_phase, -1e3, 1e3, unit="rad")
        if not isinstance(self.contact_loss, (bool, np.bool_)):
            raise ValueError(f"contact_loss={self.contact_loss!r} must be True or False")
        _check("T1", self.T1, 0.0, 1e7, unit="N m")
        _check("omega1", self.omega1, 0.0, 1e5, unit="rad/s")
        _check("speed_bandwidth", self.speed_bandwidth, 0.0, 1e3, unit="Hz")
        _check("friction_speed_scale", self.friction_speed_scale, 0.0, 1e3, hi_open=False, unit="rad/s")
        _check("speed_damping_ratio", self.speed_damping_ratio, 0.0, 10.0, hi_open=False)

    @classmethod
    def from_gear(cls, gear, **kwargs) -> "DynamicParameters":
        """Parameters with J1, J2 from the blanks of ``gear`` (a GearPair) unless given."""
        kwargs.setdefault("J1", gear.blank_inertia(1))
        kwargs.setdefault("J2", gear.blank_inertia(2))
        return cls(**kwargs)

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_dict(cls, data: dict) -> "DynamicParameters":
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ValueError(f"unknown dynamic parameter(s) {unknown}; allowed: {sorted(known)}")
        return cls(**data)

    def replace(self, **changes) -> "DynamicParameters":
        d = self.to_dict()
        d.update(changes)
        return DynamicParameters(**d)


def resolve_inertias(params: DynamicParameters, table: MeshTable) -> tuple:
    """(J1, J2) [kg m^2]: the given values, or the blank inertias of the table's gear pair.

    The blank is the solid steel annulus between the bore and the reference circle
    (GearPair.blank_inertia [5]); for the paper's set J1 = 0.0193, J2 = 1.97 kg m^2 (bores 50 mm and 317.5 mm).
    """
    j1, j2 = params.J1, params.J2
    if j1 is None or j2 is None:
        from .geometry import GearPair  # lazy: keeps the FMU import surface small
        if not table.gear:
            raise ValueError("J1/J2 are None and the mesh table carries no gear parameters; "
                             "give J1 and J2 explicitly")
        gear = GearPair.from_dict(table.gear)
        j1 = gear.blank_inertia(1) if j1 is None else j1
        j2 = gear.blank_inertia(2) if j2 is None else j2
    return float(j1), float(j2)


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

    ``step`` (_N_OUT x _N_BUF) is the whole third-order exponential Runge-Kutta step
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
    """

    h: float
    regulated: bool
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


#: Inputs of the exponential integrator, the columns of B:
#: 0 mesh-force residual r = F - k0 delta - c_m delta_dot [N] (acts along -g);
#: 1 mu F fric_n [N]; 2 mu F fric_l1 [N m]; 3 mu F fric_l2 [N m]; 4 T1 [N m];
#: 5 T2 [N m]; 6 omega2_ref [rad/s] (speed-regulated load only).
N_INPUT = 7
#: Layout of the fused stepper's work buffer (see :class:`Propagator`): state, the
#: varying inputs at the step start and at the third stage, the constant inputs, then
#: the output-only rows (C x_{n+1}; the linear parts of the next step's stages 2 and 3,
#: 4 values each).
_B_U, _B_U3, _B_C, _N_BUF, _B_Y, _B_S2, _B_S3, _N_OUT = 13, 17, 21, 24, 24, 28, 32, 36


@dataclass(frozen=True)
class PreparedModel:
    """Per-(table, params) constants for fast stepping; build with :func:`prepare`.

    Immutable except for a small cache of :class:`Propagator` objects keyed by
    (h, regulated); the cached values are a pure function of the key, so results do not
    depend on the cache (bit-identical with or without it).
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
    _lists: tuple = field(repr=False, default=())
    _cache: dict = field(repr=False, default_factory=dict, compare=False)

    # ------------------------------------------------------------ lookups (vectorised)
    def phase_of(self, theta1):
        """Mesh phase in [0, 1) from the pinion angle (table.mesh_phase)."""
        return np.mod(np.asarray(theta1, dtype=float) / self.pitch, 1.0)

    def interp(self, row, phase):
        return np.interp(np.mod(phase, 1.0), self.phase, row, period=1.0)

    def error(self, phase):
        """No-load transmission error e(phase) [m] and de/dphase [m]."""
        p = self.params
        arg = 2.0 * np.pi * np.asarray(phase) + p.error_phase
        return p.error_amplitude * np.sin(arg), p.error_amplitude * 2.0 * np.pi * np.cos(arg)

    def mesh_inputs(self):
        """The scalar mesh-input function of :func:`_mesh_inputs` (cached; a pure
        function of the model)."""
        f = self._cache.get("mesh_inputs")
        if f is None:
            f = _mesh_inputs(self)
            self._cache["mesh_inputs"] = f
        return f

    def propagator(self, h: float, regulated: bool) -> Propagator:
        key = (float(h), bool(regulated))
        prop = self._cache.get(key)
        if prop is None:
            prop = _make_propagator(self, float(h), bool(regulated))
            if len(self._cache) > 16:
                self._cache.clear()
            self._cache[key] = prop
        return prop


def prepare(table: MeshTable, params: DynamicParameters = DynamicParameters()) -> PreparedModel:
    """Precompute everything :func:`advance` needs for ``table`` and ``params``.

    * The table rows at ``params.mu`` (linear interpolation in mu, [1]).
    * The linear part: mass matrix, bearing stiffness/damping plus the mean mesh
      stiffness k0 g g^T and the mesh damping c_m g g^T.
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
    sc = table.scalars
    rb1, rb2, bb, D = (float(sc["base_radius1"]), float(sc["base_radius2"]),
                       float(sc["base_helix_angle"]), float(sc["path_length"]))
    cb, sb = math.cos(bb), math.sin(bb)
    wts = table.mu_weights(params.mu)
    rows = {n: np.array(table.row(n, wts), dtype=float) for n in ("k_mesh", "fric_n", "fric_l1", "fric_l2", "ste")}
    for a in rows.values():
        a.flags.writeable = False
    k0 = float(np.mean(rows["k_mesh"]))
    g = np.array([cb, sb, rb1 * cb, -cb, -sb, -rb2 * cb])
    w_n = np.array([cb, sb, 0.0, -cb, -sb, 0.0])
    mass = np.array([params.m1, params.m1, j1, params.m2, params.m2, j2])
    kz = params.k_bearing if params.k_bearing_z is None else params.k_bearing_z
    cz = params.c_bearing if params.c_bearing_z is None else params.c_bearing_z
    k_lin = np.diag([params.k_bearing, kz, 0.0, params.k_bearing, kz, 0.0]) + k0 * np.outer(g, g)
    c_lin = np.diag([params.c_bearing, cz, 0.0, params.c_bearing, cz, 0.0]) + params.c_mesh * np.outer(g, g)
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
    return PreparedModel(params=params, J1=j1, J2=j2, rb1=rb1, rb2=rb2, cb=cb, sb=sb, D=D, pitch=pitch,
                         n_phase=n, n_computed=n_computed, phase=phase, k_row=rows["k_mesh"], fn_row=rows["fric_n"],
                         fl1_row=rows["fric_l1"], fl2_row=rows["fric_l2"], ste_row=rows["ste"], k0=k0,
                         g=g, w_n=w_n, mass=mass, k_lin=k_lin, c_lin=c_lin, k_s=k_s, c_s=c_s,
                         h_max=h_max, f_max=f_max, uniform=uniform, _lists=lists)


def _system_matrices(pm: PreparedModel, regulated: bool):
    """(A, B) of the linear part x' = A x + B u (13 states, N_INPUT inputs)."""
    n = N_STATE
    a = np.zeros((n, n))
    minv = 1.0 / pm.mass
    a[0:6, 6:12] = np.eye(6)
    a[6:12, 0:6] = -pm.k_lin * minv[:, None]
    a[6:12, 6:12] = -pm.c_lin * minv[:, None]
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


def _phi_blocks(a_s, b_s, h, levels):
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


def _make_propagator(pm: PreparedModel, h: float, regulated: bool) -> Propagator:
    """Van Loan block exponentials [4] of the balanced system (step h and h/2).

    The raw block matrix is badly scaled (K/M h ~ 1e4 against h ~ 1e-5), which would
    force ~14 squarings and cost ~1e-12 relative accuracy (a spurious torque imbalance).
    Velocities are therefore scaled by the highest natural angular frequency and every
    input column to the norm of the scaled A h (a diagonal similarity, exact to round-off),
    which brings the norm near omega_max h ~ 1.
    """
    a, b = _system_matrices(pm, regulated)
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
    e, e0, e1 = _phi_blocks(a_s, b_s, h, 2)
    e2, e20 = _phi_blocks(a_s, b_s, h / 3.0, 1)
    e3, e30, e31 = _phi_blocks(a_s, b_s, 2.0 * h / 3.0, 2)
    phi, g0, g1 = e * sx, e0 * su, e1 * su
    phi_s2, g0_s2 = e2 * sx, e20 * su
    phi_s3, g0_s3, g1_s3 = e3 * sx, e30 * su, e31 * su
    step, init, h2, h31, h32 = _fused_step(pm, phi, g0, g1, phi_s2, g0_s2, phi_s3, g0_s3, g1_s3)
    for arr in (phi, g0, g1, phi_s2, g0_s2, phi_s3, g0_s3, g1_s3, step, init):
        arr.flags.writeable = False
    return Propagator(h=h, regulated=regulated, phi=phi, g0=g0, g1=g1, phi_s2=phi_s2, g0_s2=g0_s2,
                      phi_s3=phi_s3, g0_s3=g0_s3, g1_s3=g1_s3, step=step, init=init, h2=h2, h31=h31, h32=h32)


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
    r = np.zeros((n, _N_BUF))
    r[:, :n] = phi
    r[:, _B_U:_B_U3] = g0[:, :4] - 1.5 * g1[:, :4]
    r[:, _B_U3:_B_C] = 1.5 * g1[:, :4]
    r[:, _B_C:] = g0[:, 4:]
    e = np.zeros((3, _N_BUF))
    e[:, _B_C:] = np.eye(3)
    gc2 = g0_s2[:, 4:] @ e
    gc3 = g0_s3[:, 4:] @ e

    def outputs(rows):  # the full output matrix for x_{n+1} = rows @ buffer
        out = np.zeros((_N_OUT, _N_BUF))
        out[:n] = rows
        out[_B_C:_N_BUF] = e
        out[_B_Y:_B_S2] = c @ rows
        out[_B_S2:_B_S3] = c @ (phi_s2 @ rows + gc2)
        out[_B_S3:] = c @ (phi_s3 @ rows + gc3)
        return np.ascontiguousarray(out)

    ident = np.zeros((n, _N_BUF))
    ident[:, :n] = np.eye(n)
    flat = lambda m: tuple(float(v) for v in (c @ m[:, :4]).ravel())  # noqa: E731
    return (outputs(r), outputs(ident), flat(g0_s2), flat(g0_s3 - 2.0 * g1_s3), flat(2.0 * g1_s3))


# ---------------------------------------------------------------------------- mesh force
def _mesh_scalar(pm: PreparedModel, s) -> tuple:
    """Mesh quantities at state ``s`` (a sequence of 13 floats), scalar fast path.

    Returns (F, k, fric_n, fric_l1, fric_l2). Same equations as :func:`mesh_forces`
    (the vectorised form used for post-processing and the reference integrator).
    """
    (kv, kd), (nv, nd), (av, ad), (bv, bd) = pm._lists
    n = pm.n_phase
    pos = s[2] / pm.pitch
    if pm.uniform:
        u = ((pos - pm.phase[0]) % 1.0) * n
        i = int(u)
        if i >= n:  # float rounding at the period end
            i = n - 1
        w = u - i
    else:
        ph = pos % 1.0
        i = int(np.searchsorted(pm.phase, ph, side="right")) - 1
        if i < 0:
            lo, hi = pm.phase[-1] - 1.0, pm.phase[0]
            i = n - 1
            w = (ph - lo) / (hi - lo)
        else:
            hi = pm.phase[i + 1] if i + 1 < n else pm.phase[0] + 1.0
            w = (ph - pm.phase[i]) / (hi - pm.phase[i])
    k = kv[i] + w * kd[i]
    cb, sb = pm.cb, pm.sb
    delta = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + cb * (pm.rb1 * s[2] - pm.rb2 * s[5])
    ddot = cb * (s[6] - s[9]) + sb * (s[7] - s[10]) + cb * (pm.rb1 * s[8] - pm.rb2 * s[11])
    p = pm.params
    if p.error_amplitude:
        arg = 2.0 * math.pi * pos + p.error_phase
        d = delta - p.error_amplitude * math.sin(arg)
        ddot = ddot - p.error_amplitude * 2.0 * math.pi * math.cos(arg) * s[8] / pm.pitch
    else:
        d = delta
    f = k * d + p.c_mesh * ddot
    if p.contact_loss and (d <= 0.0 or f < 0.0):
        f = 0.0
    return f, k, nv[i] + w * nd[i], av[i] + w * ad[i], bv[i] + w * bd[i]


def mesh_forces(x, pm: PreparedModel) -> dict:
    """Vectorised mesh quantities for states ``x`` of shape (..., 13) (or (..., 12)).

    Returns arrays: ``phase`` [-], ``k_mesh`` [N/m], ``delta`` (DTE along the tooth
    normal) [m], ``delta_dot`` [m/s], ``e`` [m], ``e_dot`` [m/s], ``F`` normal mesh force
    [N], ``fric_n`` [-], ``fric_l1`` [m], ``fric_l2`` [m], and the generalised friction
    forces ``Q_fric`` (..., 6) [N, N, N m, N, N, N m].
    """
    x = np.asarray(x, dtype=float)
    q, v = x[..., 0:6], x[..., 6:12]
    phase = pm.phase_of(q[..., 2])
    k = pm.interp(pm.k_row, phase)
    fn = pm.interp(pm.fn_row, phase)
    fl1 = pm.interp(pm.fl1_row, phase)
    fl2 = pm.interp(pm.fl2_row, phase)
    cb, sb = pm.cb, pm.sb
    delta = cb * (q[..., 0] - q[..., 3]) + sb * (q[..., 1] - q[..., 4]) + cb * (pm.rb1 * q[..., 2] - pm.rb2 * q[..., 5])
    ddot = cb * (v[..., 0] - v[..., 3]) + sb * (v[..., 1] - v[..., 4]) + cb * (pm.rb1 * v[..., 2] - pm.rb2 * v[..., 5])
    e, de = pm.error(phase)
    e_dot = de * v[..., 2] / pm.pitch
    d = delta - e
    f = k * d + pm.params.c_mesh * (ddot - e_dot)
    if pm.params.contact_loss:
        f = np.where((d > 0.0) & (f > 0.0), f, 0.0)
    mu = pm.params.mu * np.tanh(v[..., 2] / pm.params.friction_speed_scale)  # direction of sliding
    qf = np.zeros(x.shape[:-1] + (6,))
    qf[..., 0] = mu * f * fn * cb
    qf[..., 1] = mu * f * fn * sb
    qf[..., 2] = -mu * f * fl1
    qf[..., 3] = -mu * f * fn * cb
    qf[..., 4] = -mu * f * fn * sb
    qf[..., 5] = mu * f * fl2
    return {"phase": phase, "k_mesh": k, "delta": delta, "delta_dot": ddot, "e": e, "e_dot": e_dot,
            "F": f, "fric_n": fn, "fric_l1": fl1, "fric_l2": fl2, "Q_fric": qf, "mu_eff": mu}


def load_torque(x, T2, pm: PreparedModel, omega_ref=None):
    """Load torque on the gear [N m]: T2, or T2 + c_s (th2dot - w2ref) + k_s xi when
    speed-regulated with pinion reference speed ``omega_ref`` (w2ref = omega_ref r_b1/r_b2)."""
    x = np.asarray(x, dtype=float)
    if omega_ref is None:
        return np.broadcast_to(np.asarray(T2, dtype=float), x.shape[:-1]).copy()
    w2 = omega_ref * pm.rb1 / pm.rb2
    return T2 + pm.c_s * (x[..., 11] - w2) + pm.k_s * x[..., 12]


def rhs(x, T1, T2, pm: PreparedModel, omega_ref=None) -> np.ndarray:
    """State derivative dx/dt of the full nonlinear model (vectorised over leading axes)."""
    x = np.asarray(x, dtype=float)
    q, v = x[..., 0:6], x[..., 6:12]
    m = mesh_forces(x, pm)
    gen = -m["F"][..., None] * pm.g + m["Q_fric"]
    gen = gen - q @ (pm.k_lin - pm.k0 * np.outer(pm.g, pm.g)).T - v @ (pm.c_lin - pm.params.c_mesh * np.outer(pm.g, pm.g)).T
    gen[..., 2] += T1
    gen[..., 5] -= load_torque(x, T2, pm, omega_ref)
    out = np.empty_like(x)
    out[..., 0:6] = v
    out[..., 6:12] = gen / pm.mass
    out[..., 12] = 0.0 if omega_ref is None else x[..., 11] - omega_ref * pm.rb1 / pm.rb2
    return out


def mesh_outputs(x, table, params: DynamicParameters | None = None) -> dict:
    """Mesh outputs at state(s) ``x``: at least ``F_mesh`` [N], ``dte`` [m], ``k_mesh`` [N/m].

    ``table`` is a MeshTable (then ``params`` is required) or a PreparedModel. Also
    returns ``F_y``, ``F_z`` (mesh force components on the gear [N]), ``phase``,
    ``friction_force`` mu' F fric_n [N], ``friction_torque1`` (on the pinion, -mu' F fric_l1)
    and ``friction_torque2`` (on the gear, +mu' F fric_l2) [N m], ``friction_power`` [W]
    (the power the friction terms withdraw, -Q_fric . qdot, as in :func:`energy_powers`:
    mu' F (fric_l1 theta1_dot - fric_l2 theta2_dot - fric_n (cb (y1_dot - y2_dot)
    + sb (z1_dot - z2_dot))); its rotational part is Sigma mu N_i |v_s,i| >= 0), ``e`` [m].
    mu' = mu tanh(theta1_dot / friction_speed_scale) carries the direction of sliding.
    """
    pm = _as_prepared(table, params)
    x = np.asarray(x, dtype=float)
    m = mesh_forces(x, pm)
    mu, f = m["mu_eff"], m["F"]
    return {
        "F_mesh": f, "dte": m["delta"], "k_mesh": m["k_mesh"], "phase": m["phase"], "e": m["e"],
        "F_y": f * pm.cb, "F_z": f * pm.sb,
        "friction_force": mu * f * m["fric_n"],
        "friction_torque1": -mu * f * m["fric_l1"],
        "friction_torque2": mu * f * m["fric_l2"],
        "friction_power": -np.sum(m["Q_fric"] * x[..., 6:12], axis=-1),
    }


def mesh_output_values(x, pm: "PreparedModel") -> tuple:
    """(F_mesh [N], dte [m], k_mesh [N/m], friction_power [W]) of one state ``x``: the
    scalar fast path of :func:`mesh_outputs` (same equations, about 50x cheaper per
    call), for the FMU's outputs after every communication step."""
    s = x.tolist() if isinstance(x, np.ndarray) else list(x)
    f, k, fn, fl1, fl2 = _mesh_scalar(pm, s)
    cb, sb = pm.cb, pm.sb
    delta = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + cb * (pm.rb1 * s[2] - pm.rb2 * s[5])
    mu = pm.params.mu * math.tanh(s[8] / pm.params.friction_speed_scale)
    power = mu * f * (fl1 * s[8] - fl2 * s[11] - fn * (cb * (s[6] - s[9]) + sb * (s[7] - s[10])))
    return f, delta, k, power


def _as_prepared(table, params) -> PreparedModel:
    if isinstance(table, PreparedModel):
        if params is not None and params != table.params:
            raise ValueError("params differ from the PreparedModel's params; prepare a new model")
        return table
    if params is None:
        raise ValueError("params is required with a MeshTable")
    return prepare(table, params)


# ---------------------------------------------------------------------------- stepper
#: The most internal sub-steps one call of :func:`advance` takes (under a second of CPython
#: at 2.5-4 us per sub-step): a longer interval or a smaller internal step raises ValueError
#: instead of running for minutes. The native FMUs allow 2,000,000 per fmi2DoStep.
MAX_SUBSTEPS = 200_000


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
#: ms for the paper case) and 0.083 % (as computed, 60 per ms). Two intervals as computed give
#: 1.15 %: the sub-step rate folds the harmonics of the piecewise-linear table's slope jumps
#: onto the lightly damped mesh mode (benchmarks/study_internal_step.py, study_smooth_table.py).
FMU_STEP_INTERVALS_SMOOTH = 1.0
FMU_STEP_INTERVALS_AS_COMPUTED = 1.0 / 1.5


def fmu_internal_step(pm: PreparedModel) -> float:
    """The FMUs' default ``max_internal_step`` [s] (see FMU_STEP_INTERVALS_SMOOTH), at the
    nominal speed params.omega1, and at most :attr:`PreparedModel.h_max`."""
    k = FMU_STEP_INTERVALS_SMOOTH if pm.n_computed != pm.n_phase else FMU_STEP_INTERVALS_AS_COMPUTED
    return min(pm.h_max, k * pm.pitch / pm.params.omega1 / pm.n_computed)


def advance(x, t, dt, T1, T2, table, params=None, max_step=None, omega_ref=None):
    """Integrate the model from state ``x`` at time ``t`` over one interval ``dt`` [s].

    Torques T1 (input, on the pinion) and T2 (load, on the gear) [N m] are held constant.
    With ``omega_ref`` (pinion reference speed [rad/s]) the load is speed-regulated:
    T2 is then the feed-forward torque and x[12] the controller integrator.

    ``table`` is a :class:`PreparedModel` from :func:`prepare` (fast; ``params`` may be
    None) or a MeshTable with ``params`` (prepared on every call: slow).

    Scheme: third-order exponential Runge-Kutta (ExpRK3, Hochbruck & Ostermann [3]): the
    linear part (masses, bearings, mean mesh stiffness k0 and mesh damping) is integrated
    exactly with precomputed matrix exponentials and phi-functions; the remainder
    (k_e - k0) delta, contact loss, friction and torques is evaluated at x_n and at two
    stages (t + h/3, t + 2h/3), each with the mesh phase from its own theta1. numpy only;
    deterministic (no adaptivity, fixed sub-steps n = ceil(dt/h), h <= :func:`internal_step`;
    more than :data:`MAX_SUBSTEPS` of them raise ValueError before any work).

    Implementation: each sub-step is one 36x24 matrix-vector product
    (:attr:`Propagator.step`) on a preallocated buffer [x, u_n, u_3, T1, T2, w2] that
    also yields C x_{n+1} and the linear parts of the next step's stages, so the three
    mesh evaluations per step work on four scalars (delta, delta_dot, theta1,
    theta1_dot) read and written through a memoryview; the stage states themselves are
    never formed. Same scheme as the textbook form (:func:`_fused_step`),
    identical up to round-off. Returns the new state (a new array).
    """
    pm = _as_prepared(table, params)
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
    prop = pm.propagator(h, regulated)
    w2 = float(omega_ref) * pm.rb1 / pm.rb2 if regulated else 0.0
    a = np.zeros(_N_OUT)
    b = np.empty(_N_OUT)
    a[:N_STATE] = x
    ma, mb = memoryview(a), memoryview(b)
    ma[_B_C] = float(T1)
    ma[_B_C + 1] = float(T2)
    ma[_B_C + 2] = w2
    va, vb = a[:_N_BUF], b[:_N_BUF]
    np.dot(prop.init, va, out=b)
    # ping-pong between the two buffers: (memoryview of the current one, its buffer
    # view, the other buffer that receives x_{n+1}); the result is in ``out`` of the
    # last sub-step (iterated, never a sequence of length n)
    from itertools import cycle, islice
    seq = islice(cycle(((mb, vb, a), (ma, va, b))), n)
    out = a if n % 2 else b
    (a00, a01, a02, a03, a10, a11, a12, a13,
     a20, a21, a22, a23, a30, a31, a32, a33) = prop.h2
    (b00, b01, b02, b03, b10, b11, b12, b13,
     b20, b21, b22, b23, b30, b31, b32, b33) = prop.h31
    (c00, c01, c02, c03, c10, c11, c12, c13,
     c20, c21, c22, c23, c30, c31, c32, c33) = prop.h32
    step, dot = prop.step, np.dot
    p = pm.params
    if pm.uniform and not p.error_amplitude and p.contact_loss:
        # the paper case: _mesh_inputs' fast path inlined three times (saves three calls
        # per step); theta1_dot only sets the direction of sliding, tanh(theta1_dot / omega_f)
        (kv, kd), (nv, nd), (av, ad), (bv, bd) = pm._lists
        nph, ph0, ip = pm.n_phase, float(pm.phase[0]), 1.0 / pm.pitch
        mu, k0, cm = p.mu, pm.k0, p.c_mesh
        isc, tanh = 1.0 / p.friction_speed_scale, math.tanh
        for m, src, dst in seq:
            d, dd = m[24], m[25]                       # inputs at x_n
            v = ((m[26] * ip - ph0) % 1.0) * nph
            j = int(v)
            if j >= nph:
                j = nph - 1
            w = v - j
            fm = (kv[j] + w * kd[j]) * d + cm * dd
            if d <= 0.0 or fm < 0.0:
                fm = 0.0
            mf = mu * tanh(m[27] * isc) * fm
            r0 = fm - k0 * d - cm * dd
            r1 = mf * (nv[j] + w * nd[j])
            r2 = mf * (av[j] + w * ad[j])
            r3 = mf * (bv[j] + w * bd[j])
            d = m[28] + a00 * r0 + a01 * r1 + a02 * r2 + a03 * r3   # at stage 2 (t + h/3)
            dd = m[29] + a10 * r0 + a11 * r1 + a12 * r2 + a13 * r3
            v = (((m[30] + a20 * r0 + a21 * r1 + a22 * r2 + a23 * r3) * ip - ph0) % 1.0) * nph
            j = int(v)
            if j >= nph:
                j = nph - 1
            w = v - j
            fm = (kv[j] + w * kd[j]) * d + cm * dd
            if d <= 0.0 or fm < 0.0:
                fm = 0.0
            mf = mu * tanh((m[31] + a30 * r0 + a31 * r1 + a32 * r2 + a33 * r3) * isc) * fm
            q0 = fm - k0 * d - cm * dd
            q1 = mf * (nv[j] + w * nd[j])
            q2 = mf * (av[j] + w * ad[j])
            q3 = mf * (bv[j] + w * bd[j])
            d = (m[32] + b00 * r0 + b01 * r1 + b02 * r2 + b03 * r3      # at stage 3 (t + 2h/3)
                 + c00 * q0 + c01 * q1 + c02 * q2 + c03 * q3)
            dd = (m[33] + b10 * r0 + b11 * r1 + b12 * r2 + b13 * r3
                  + c10 * q0 + c11 * q1 + c12 * q2 + c13 * q3)
            v = (((m[34] + b20 * r0 + b21 * r1 + b22 * r2 + b23 * r3
                   + c20 * q0 + c21 * q1 + c22 * q2 + c23 * q3) * ip - ph0) % 1.0) * nph
            j = int(v)
            if j >= nph:
                j = nph - 1
            w = v - j
            fm = (kv[j] + w * kd[j]) * d + cm * dd
            if d <= 0.0 or fm < 0.0:
                fm = 0.0
            mf = mu * tanh((m[35] + b30 * r0 + b31 * r1 + b32 * r2 + b33 * r3
                            + c30 * q0 + c31 * q1 + c32 * q2 + c33 * q3) * isc) * fm
            m[13] = r0
            m[14] = r1
            m[15] = r2
            m[16] = r3
            m[17] = fm - k0 * d - cm * dd
            m[18] = mf * (nv[j] + w * nd[j])
            m[19] = mf * (av[j] + w * ad[j])
            m[20] = mf * (bv[j] + w * bd[j])
            dot(step, src, out=dst)                    # x_{n+1} and the next stages' parts
        return out[:N_STATE].copy()
    f = pm.mesh_inputs()
    for m, src, dst in seq:
        r0, r1, r2, r3 = f(m[24], m[25], m[26], m[27])               # inputs at x_n
        q0, q1, q2, q3 = f(m[28] + a00 * r0 + a01 * r1 + a02 * r2 + a03 * r3,   # at stage 2
                           m[29] + a10 * r0 + a11 * r1 + a12 * r2 + a13 * r3,
                           m[30] + a20 * r0 + a21 * r1 + a22 * r2 + a23 * r3,
                           m[31] + a30 * r0 + a31 * r1 + a32 * r2 + a33 * r3)
        m[17], m[18], m[19], m[20] = f(                                # at stage 3
            m[32] + b00 * r0 + b01 * r1 + b02 * r2 + b03 * r3 + c00 * q0 + c01 * q1 + c02 * q2 + c03 * q3,
            m[33] + b10 * r0 + b11 * r1 + b12 * r2 + b13 * r3 + c10 * q0 + c11 * q1 + c12 * q2 + c13 * q3,
            m[34] + b20 * r0 + b21 * r1 + b22 * r2 + b23 * r3 + c20 * q0 + c21 * q1 + c22 * q2 + c23 * q3,
            m[35] + b30 * r0 + b31 * r1 + b32 * r2 + b33 * r3 + c30 * q0 + c31 * q1 + c32 * q2 + c33 * q3)
        m[13] = r0
        m[14] = r1
        m[15] = r2
        m[16] = r3
        dot(step, src, out=dst)                                      # x_{n+1}
    return out[:N_STATE].copy()


def _input_function(pm: PreparedModel):
    """Varying inputs of the exponential integrator for a full state.

    Returns f(s) -> array (r, mu F fric_n, mu F fric_l1, mu F fric_l2) for a state
    given as a list of 13 floats, r = F - k0 delta - c_m delta_dot; delta, delta_dot
    from s, then :func:`_mesh_inputs` (the function the stepper uses; checked against
    :func:`mesh_forces` in the tests).
    """
    f = pm.mesh_inputs()
    cb, sb, a1, a2 = pm.cb, pm.sb, pm.cb * pm.rb1, pm.cb * pm.rb2

    def full(s):
        delta = cb * (s[0] - s[3]) + sb * (s[1] - s[4]) + a1 * s[2] - a2 * s[5]
        ddot = cb * (s[6] - s[9]) + sb * (s[7] - s[10]) + a1 * s[8] - a2 * s[11]
        return np.array(f(delta, ddot, s[2], s[8]))
    return full


def _mesh_inputs(pm: PreparedModel):
    """Scalar fast path of the varying inputs of the exponential integrator.

    Returns f(delta, delta_dot, theta1, theta1_dot) -> (r, mu F fric_n, mu F fric_l1,
    mu F fric_l2) as a tuple of floats, r = F - k0 delta - c_m delta_dot [N]; the same
    equations as :func:`mesh_forces` (mesh phase from theta1; theta1_dot only for the
    rate of the tooth error).
    """
    (kv, kd), (nv, nd), (av, ad), (bv, bd) = pm._lists
    n, ph0, ip = pm.n_phase, float(pm.phase[0]), 1.0 / pm.pitch
    p = pm.params
    mu, k0, cm = p.mu, pm.k0, p.c_mesh
    isc, tanh = 1.0 / p.friction_speed_scale, math.tanh
    if not pm.uniform or p.error_amplitude or not p.contact_loss:
        ea, ep, cl = p.error_amplitude, p.error_phase, p.contact_loss
        phase, pitch = pm.phase, pm.pitch

        def general(delta, ddot, th, thd):
            pos = th * ip
            if pm.uniform:
                u = ((pos - ph0) % 1.0) * n
                i = int(u)
                if i >= n:
                    i = n - 1
                w = u - i
            else:
                ph = pos % 1.0
                i = int(np.searchsorted(phase, ph, side="right")) - 1
                if i < 0:
                    lo, hi = phase[-1] - 1.0, phase[0]
                    i = n - 1
                    w = (ph - lo) / (hi - lo)
                else:
                    hi = phase[i + 1] if i + 1 < n else phase[0] + 1.0
                    w = (ph - phase[i]) / (hi - phase[i])
            if ea:
                arg = 2.0 * math.pi * pos + ep
                d = delta - ea * math.sin(arg)
                dd = ddot - ea * 2.0 * math.pi * math.cos(arg) * thd / pitch
            else:
                d, dd = delta, ddot
            f = (kv[i] + w * kd[i]) * d + cm * dd
            if cl and (d <= 0.0 or f < 0.0):
                f = 0.0
            mf = mu * tanh(thd * isc) * f
            return (f - k0 * delta - cm * ddot, mf * (nv[i] + w * nd[i]),
                    mf * (av[i] + w * ad[i]), mf * (bv[i] + w * bd[i]))
        return general

    def fast(delta, ddot, th, thd):  # uniform grid, no tooth error, contact loss on (the paper case)
        v = ((th * ip - ph0) % 1.0) * n
        i = int(v)
        if i >= n:
            i = n - 1
        w = v - i
        f = (kv[i] + w * kd[i]) * delta + cm * ddot
        if delta <= 0.0 or f < 0.0:
            f = 0.0
        mf = mu * tanh(thd * isc) * f
        return (f - k0 * delta - cm * ddot, mf * (nv[i] + w * nd[i]),
                mf * (av[i] + w * ad[i]), mf * (bv[i] + w * bd[i]))
    return fast


def _rhs_scalar(pm: PreparedModel, s, T1, T2, w2, regulated):
    """dx/dt for one state (list of 13 floats); scalar version of :func:`rhs` for the
    reference integrator (about 20x cheaper per call than the vectorised form)."""
    f, k, fn, fl1, fl2 = _mesh_scalar(pm, s)
    p = pm.params
    mu = p.mu * math.tanh(s[8] / p.friction_speed_scale)
    cb, sb = pm.cb, pm.sb
    kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
    cz = p.c_bearing if p.c_bearing_z is None else p.c_bearing_z
    kb, cbr = p.k_bearing, p.c_bearing
    fnet = f - mu * f * fn  # along -n on the pinion, +n on the gear
    t2 = T2 + (pm.c_s * (s[11] - w2) + pm.k_s * s[12] if regulated else 0.0)
    m = pm.mass
    return [s[6], s[7], s[8], s[9], s[10], s[11],
            (-fnet * cb - kb * s[0] - cbr * s[6]) / m[0],
            (-fnet * sb - kz * s[1] - cz * s[7]) / m[1],
            (T1 - f * pm.rb1 * cb - mu * f * fl1) / m[2],
            (fnet * cb - kb * s[3] - cbr * s[9]) / m[3],
            (fnet * sb - kz * s[4] - cz * s[10]) / m[4],
            (-t2 + f * pm.rb2 * cb + mu * f * fl2) / m[5],
            (s[11] - w2) if regulated else 0.0]


# ---------------------------------------------------------------------------- equilibrium
def quasi_static_load(pm: PreparedModel, theta1: float, T1: float, direction: float = 1.0) -> dict:
    """Quasi-static mesh force and load torque at pinion angle theta1 for input torque T1.

    Torque balance of the pinion, T1 = F (r_b1 cb + mu' fric_l1) (table convention),
    and of the gear, T2 = F (r_b2 cb + mu' fric_l2); F [N], T2 [N m]; mu' = direction mu,
    direction = tanh(theta1_dot / friction_speed_scale) (1: forward running).
    """
    ph = float(pm.phase_of(theta1))
    mu = pm.params.mu * direction
    fl1, fl2 = float(pm.interp(pm.fl1_row, ph)), float(pm.interp(pm.fl2_row, ph))
    f = T1 / (pm.rb1 * pm.cb + mu * fl1)
    return {"F": f, "T2": f * (pm.rb2 * pm.cb + mu * fl2), "phase": ph}


def mean_load_torque(pm: PreparedModel, T1: float) -> float:
    """Phase-averaged quasi-static load torque T2 [N m] for input torque T1 (the
    feed-forward of the speed-regulated load; T2/T1 < r_b2/r_b1 by the friction loss)."""
    ph = pm.phase
    mu = pm.params.mu
    f = T1 / (pm.rb1 * pm.cb + mu * pm.interp(pm.fl1_row, ph))
    return float(np.mean(f * (pm.rb2 * pm.cb + mu * pm.interp(pm.fl2_row, ph))))


def static_equilibrium(table, params=None, T1=None, omega1=None, theta1=0.0) -> np.ndarray:
    """State x0 (13,) of quasi-static equilibrium at pinion angle ``theta1`` [rad].

    Rigid-body rotation at omega1 [rad/s] (theta2_dot = omega1 r_b1/r_b2), translations at
    rest; the mesh force F balances T1 [N m] on the pinion (:func:`quasi_static_load`),
    the bearings carry F (1 - mu fric_n) along the tooth normal components, and the mesh
    approach is delta = e + (F + c_m e_dot)/k_e so that F is reproduced. theta2 follows
    from delta. The integrator state xi is 0. Defaults: T1, omega1 from params.
    """
    pm = _as_prepared(table, params)
    p = pm.params
    T1 = p.T1 if T1 is None else float(T1)
    omega1 = p.omega1 if omega1 is None else float(omega1)
    if not math.isfinite(T1) or T1 < 0:
        raise ValueError(f"T1={T1!r} N m must be finite and >= 0: a negative pinion torque loads the "
                         "coast flanks, which the model does not contain")
    if not math.isfinite(omega1) or omega1 < 0:
        raise ValueError(f"omega1={omega1!r} rad/s must be finite and >= 0")
    sigma = math.tanh(omega1 / p.friction_speed_scale)  # no friction at standstill
    ql = quasi_static_load(pm, theta1, T1, sigma)
    f, ph = ql["F"], ql["phase"]
    k = float(pm.interp(pm.k_row, ph))
    fn = float(pm.interp(pm.fn_row, ph))
    e, de = (float(v) for v in pm.error(ph))
    e_dot = de * omega1 / pm.pitch
    delta = e + (f + p.c_mesh * e_dot) / k
    kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
    fb = f * (1.0 - sigma * p.mu * fn)  # net force on the pinion along -n (mesh minus friction projection)
    y1, z1 = -fb * pm.cb / p.k_bearing, -fb * pm.sb / kz
    y2, z2 = -y1, -z1
    # delta = cb (y1 - y2) + sb (z1 - z2) + cb (rb1 th1 - rb2 th2)
    th2 = (pm.cb * (y1 - y2) + pm.sb * (z1 - z2) + pm.cb * pm.rb1 * theta1 - delta) / (pm.cb * pm.rb2)
    x = np.zeros(N_STATE)
    x[0:6] = (y1, z1, theta1, y2, z2, th2)
    x[8] = omega1
    x[11] = omega1 * pm.rb1 / pm.rb2
    return x


# ---------------------------------------------------------------------------- reference
def reference_solution(x0, t_eval, T1, T2, table, params=None, omega_ref=None,
                       rtol=1e-10, atol=None, method="DOP853"):
    """Reference trajectory by ``scipy.integrate.solve_ivp`` (adaptive, tight tolerance).

    Same model as :func:`advance` (vectorised :func:`rhs`); T1, T2 constant [N m].
    ``atol`` defaults to per-state scales (1e-13 m, 1e-12 rad, 1e-9 m/s, 1e-8 rad/s).
    The step is limited to one interval of the computed table grid at the nominal speed
    so that the kinks of the piecewise-linear k_e(phase) are not stepped over blindly (a
    spline-resampled table has no kinks at its finer points).
    Returns an array (len(t_eval), 13). scipy is imported here only.
    """
    from scipy.integrate import solve_ivp  # lazy: the stepper needs numpy only

    pm = _as_prepared(table, params)
    t_eval = np.asarray(t_eval, dtype=float)
    if atol is None:
        atol = np.array([1e-13, 1e-13, 1e-12, 1e-13, 1e-13, 1e-12,
                         1e-9, 1e-9, 1e-8, 1e-9, 1e-9, 1e-8, 1e-12])
    max_step = pm.pitch / max(pm.params.omega1, 1e-9) / pm.n_computed
    regulated = omega_ref is not None
    w2 = float(omega_ref) * pm.rb1 / pm.rb2 if regulated else 0.0
    T1, T2 = float(T1), float(T2)
    sol = solve_ivp(lambda t, x: _rhs_scalar(pm, x.tolist(), T1, T2, w2, regulated),
                    (t_eval[0], t_eval[-1]), np.asarray(x0, dtype=float), method=method,
                    t_eval=t_eval, rtol=rtol, atol=atol, max_step=max_step)
    if not sol.success:
        raise RuntimeError(f"reference integration failed: {sol.message}")
    return sol.y.T


# ---------------------------------------------------------------------------- linear analysis
def linear_matrices(pm: PreparedModel, k_mesh: float | None = None) -> tuple:
    """(M, C, K) 6x6 of the model linearised about a loaded state with constant
    k_e = ``k_mesh`` (default the mean k0), contact maintained, friction factors fixed
    at their means and the load torque prescribed (no speed loop). The friction force
    mu F w with F = k delta + c_m delta_dot adds the non-symmetric terms
    -mu w (k g^T) to K and -mu w (c_m g^T) to C (see the module docstring).
    """
    k = pm.k0 if k_mesh is None else float(k_mesh)
    p = pm.params
    kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
    cz = p.c_bearing if p.c_bearing_z is None else p.c_bearing_z
    kb = np.diag([p.k_bearing, kz, 0.0, p.k_bearing, kz, 0.0])
    cbm = np.diag([p.c_bearing, cz, 0.0, p.c_bearing, cz, 0.0])
    w = (np.mean(pm.fn_row) * pm.w_n + np.mean(pm.fl1_row) * np.array([0, 0, -1.0, 0, 0, 0])
         + np.mean(pm.fl2_row) * np.array([0, 0, 0, 0, 0, 1.0]))
    g = pm.g
    K = kb + k * np.outer(g, g) - p.mu * k * np.outer(w, g)
    C = cbm + p.c_mesh * np.outer(g, g) - p.mu * p.c_mesh * np.outer(w, g)
    return np.diag(pm.mass), C, K


def natural_frequencies(pm: PreparedModel, k_mesh: float | None = None, damped: bool = True) -> np.ndarray:
    """Natural frequencies [Hz] of :func:`linear_matrices`, ascending, rigid-body mode (0 Hz)
    included. ``damped``: imaginary parts of the eigenvalues of the first-order system
    [[0, I], [-M^-1 K, -M^-1 C]] / 2 pi; otherwise sqrt(eig(M^-1 K)) / 2 pi (undamped)."""
    M, C, K = linear_matrices(pm, k_mesh)
    minv = np.linalg.inv(M)
    if not damped:
        ev = np.linalg.eigvals(minv @ K)
        return np.sort(np.sqrt(np.abs(ev.real))) / (2.0 * math.pi)
    a = np.zeros((12, 12))
    a[:6, 6:] = np.eye(6)
    a[6:, :6] = -minv @ K
    a[6:, 6:] = -minv @ C
    lam = np.linalg.eigvals(a)
    f = np.abs(lam.imag) / (2.0 * math.pi)
    # each oscillatory mode appears as a conjugate pair; keep one of each pair
    f = np.sort(f)
    osc = f[f > 1e-3][::2]  # below 1 mHz: the rigid-body rotation (numerically ~1e-6 Hz)
    n_rigid = 6 - osc.size
    return np.concatenate([np.zeros(max(n_rigid, 0)), osc])


def modal_damping_ratios(pm: PreparedModel, k_mesh: float | None = None) -> np.ndarray:
    """Damping ratios -Re(lambda)/|lambda| of the oscillatory modes, ordered like
    :func:`natural_frequencies` (its non-zero entries)."""
    M, C, K = linear_matrices(pm, k_mesh)
    minv = np.linalg.inv(M)
    a = np.zeros((12, 12))
    a[:6, 6:] = np.eye(6)
    a[6:, :6] = -minv @ K
    a[6:, 6:] = -minv @ C
    lam = np.linalg.eigvals(a)
    lam = lam[lam.imag > 2.0 * math.pi * 1e-3]
    lam = lam[np.argsort(lam.imag)]
    return -lam.real / np.abs(lam)


# ---------------------------------------------------------------------------- energy
def _slope(pm: PreparedModel, row: np.ndarray, phase) -> np.ndarray:
    """d(row)/d(phase) of the periodic piecewise-linear interpolant (per-interval constant)."""
    ph = np.concatenate([pm.phase, [pm.phase[0] + 1.0]])
    vals = np.concatenate([row, [row[0]]])
    slopes = np.diff(vals) / np.diff(ph)
    p = np.mod(np.asarray(phase) - pm.phase[0], 1.0) + pm.phase[0]
    i = np.clip(np.searchsorted(ph, p, side="right") - 1, 0, slopes.size - 1)
    return slopes[i]


def energy_powers(x, T1, T2_load, pm: PreparedModel) -> dict:
    """Energies [J] and powers [W] along states ``x`` (N, 13), for the energy balance

        d/dt (E_kin + V) = P_in - P_out - P_bearing - P_mesh_damping - P_friction + P_param

    E_kin = 1/2 qdot^T M qdot; V = bearing springs + 1/2 k_e d+^2 (d = delta - e, d+ = max(d, 0)
    with contact loss); P_in = T1 theta1_dot; P_out = T2_load theta2_dot; P_bearing =
    qdot^T C_b qdot; P_mesh_damping = (F - k_e d+) d_dot; P_friction = -Q_fric . qdot (the
    power the friction terms withdraw); P_param = 1/2 (dk_e/dt) d+^2 - F e_dot, the work
    rate of the time-varying stiffness and of the tooth error. The last term is a source
    in any model with F = k(t) d (the stiffness changes with the pinion angle, and that
    change does work on the spring); it is booked explicitly here. ``T1``, ``T2_load``
    scalars or arrays (N,).
    """
    x = np.asarray(x, dtype=float)
    q, v = x[:, 0:6], x[:, 6:12]
    p = pm.params
    m = mesh_forces(x, pm)
    kz = p.k_bearing if p.k_bearing_z is None else p.k_bearing_z
    cz = p.c_bearing if p.c_bearing_z is None else p.c_bearing_z
    d = m["delta"] - m["e"]
    dp = np.maximum(d, 0.0) if p.contact_loss else d
    d_dot = m["delta_dot"] - m["e_dot"]
    kdot = _slope(pm, pm.k_row, m["phase"]) * v[:, 2] / pm.pitch
    ekin = 0.5 * np.sum(pm.mass * v ** 2, axis=1)
    vb = 0.5 * p.k_bearing * (q[:, 0] ** 2 + q[:, 3] ** 2) + 0.5 * kz * (q[:, 1] ** 2 + q[:, 4] ** 2)
    vm = 0.5 * m["k_mesh"] * dp ** 2
    return {
        "E_kin": ekin, "V_bearing": vb, "V_mesh": vm, "E_total": ekin + vb + vm,
        "P_in": np.asarray(T1) * v[:, 2],
        "P_out": np.asarray(T2_load) * v[:, 5],
        "P_bearing": p.c_bearing * (v[:, 0] ** 2 + v[:, 3] ** 2) + cz * (v[:, 1] ** 2 + v[:, 4] ** 2),
        "P_mesh_damping": (m["F"] - m["k_mesh"] * dp) * d_dot,
        "P_friction": -np.sum(m["Q_fric"] * v, axis=1),
        "P_param": 0.5 * kdot * dp ** 2 - m["F"] * m["e_dot"],
    }


def _integrate(y, t):
    """Composite Simpson (odd number of equally spaced points) or trapezoid [J]."""
    y, t = np.asarray(y, dtype=float), np.asarray(t, dtype=float)
    n = y.size
    if n >= 3 and n % 2 == 1 and np.allclose(np.diff(t), t[1] - t[0], rtol=1e-9, atol=0):
        h = t[1] - t[0]
        return float(h / 3.0 * (y[0] + y[-1] + 4.0 * y[1:-1:2].sum() + 2.0 * y[2:-1:2].sum()))
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def energy_balance(t, x, T1, T2_load, pm: PreparedModel) -> dict:
    """Integrated energy balance over a recorded run (t (N,), x (N, 13)) [J].

    Returns W_in, W_out, dE (change of kinetic + elastic energy), W_bearing,
    W_mesh_damping, W_friction, W_param, ``dissipation`` = W_bearing + W_mesh_damping +
    W_friction, ``residual`` = W_in - W_out + W_param - dE - dissipation and
    ``residual_without_param`` (the balance with the stiffness-variation work omitted),
    plus the relative residuals (divided by the dissipation).
    """
    t = np.asarray(t, dtype=float)
    pw = energy_powers(x, T1, T2_load, pm)
    if np.ndim(T1) == 0:  # constant torque: exact input work
        w_in = float(T1) * float(x[-1, 2] - x[0, 2])
    else:
        w_in = _integrate(pw["P_in"], t)
    if np.ndim(T2_load) == 0:
        w_out = float(T2_load) * float(x[-1, 5] - x[0, 5])
    else:
        w_out = _integrate(pw["P_out"], t)
    out = {"W_in": w_in, "W_out": w_out, "dE": float(pw["E_total"][-1] - pw["E_total"][0])}
    for k in ("bearing", "mesh_damping", "friction"):
        out["W_" + k] = _integrate(pw["P_" + k], t)
    # stiffness/error work as Stieltjes sums int 1/2 d+^2 dk - int F de (trapezoidal in the
    # integrand, exact increments of k and e): k_e has a slope jump at every table point,
    # which a quadrature of 1/2 k_dot d+^2 in time would straddle.
    m = mesh_forces(x, pm)
    d = m["delta"] - m["e"]
    d2 = (np.maximum(d, 0.0) if pm.params.contact_loss else d) ** 2
    out["W_param"] = float(np.sum(0.25 * (d2[1:] + d2[:-1]) * np.diff(m["k_mesh"]))
                           - np.sum(0.5 * (m["F"][1:] + m["F"][:-1]) * np.diff(m["e"])))
    diss = out["W_bearing"] + out["W_mesh_damping"] + out["W_friction"]
    out["dissipation"] = diss
    out["residual"] = w_in - w_out + out["W_param"] - out["dE"] - diss
    out["residual_without_param"] = w_in - w_out - out["dE"] - diss
    out["relative_residual"] = abs(out["residual"]) / abs(diss) if diss else math.inf
    out["relative_residual_without_param"] = abs(out["residual_without_param"]) / abs(diss) if diss else math.inf
    return out
