"""Parameters of the 6-DOF helical-pair model: the state layout, the paper's constants,
:class:`DynamicParameters` (validated; the paper's values [1] as defaults) and the
gear-blank inertias (:func:`resolve_inertias`, [5]). Part of the FMU runtime.

References
----------
[1], [5]: the package docstring (:mod:`gearmodel.dynamics`) lists the sources once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING

import numpy as np

# The paper's constants (PAPER_POWER [W], PAPER_TORQUE [N m], omega1 = P / T1, ...) are defined
# once in gearmodel.fmu_contract (stdlib-only, bundled into the FMU) and exported here.
from ..fmu_contract import (PAPER_BEARING_DAMPING, PAPER_BEARING_STIFFNESS, PAPER_MASS,  # noqa: F401
                            PAPER_MESH_DAMPING, PAPER_POWER, PAPER_SPEED, PAPER_TORQUE, check_range)
from ..mesh_table import MeshTable

if TYPE_CHECKING:   # the prepared model is built from these parameters
    from .propagator import PreparedModel

#: Number of state variables: q (6), qdot (6), speed-controller integrator (1).
N_STATE = 13
#: Names of the state variables, in order.
STATE_NAMES = ("y1", "z1", "theta1", "y2", "z2", "theta2",
               "y1_dot", "z1_dot", "theta1_dot", "y2_dot", "z2_dot", "theta2_dot", "xi")
STATE_UNITS = ("m", "m", "rad", "m", "m", "rad", "m/s", "m/s", "rad/s", "m/s", "m/s", "rad/s", "rad")
#: Largest circumferential backlash [m] (0.1 m: beyond any gear's tooth-thickness allowance).
BACKLASH_MAX = 0.1


def check_parameter(name, value, lo, hi, lo_open=True, hi_open=True, unit="", allow_none=False) -> None:
    """ValueError naming ``name``, ``value`` and the range unless ``value`` lies in (lo, hi)
    (closed ends where not ``lo_open`` / ``hi_open``; :func:`gearmodel.fmu_contract.check_range`);
    None passes if ``allow_none``."""
    if value is None and allow_none:
        return
    check_range(name, value, lo, hi, unit, lo_open, hi_open)


# the former private name, still exported by the package
_check = check_parameter


def check_flag(name, value) -> None:
    """ValueError naming ``name`` unless ``value`` is a bool."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name}={value!r} must be True or False")


#: The allowed range of each number of :class:`DynamicParameters` (shared with
#: gearmodel.dynamics3d.Parameters3D): name -> (lo, hi, lo_open, hi_open, unit, allow_none).
PARAMETER_RANGES = {
    "m1": (0.0, 1e5, True, True, "kg", False),
    "m2": (0.0, 1e5, True, True, "kg", False),
    "J1": (0.0, 1e4, True, True, "kg m^2", True),
    "J2": (0.0, 1e4, True, True, "kg m^2", True),
    "c_mesh": (0.0, 1e8, False, True, "N s/m", False),
    "c_bearing": (0.0, 1e9, False, True, "N s/m", False),
    "k_bearing": (0.0, 1e13, True, True, "N/m", False),
    "c_bearing_z": (0.0, 1e9, False, True, "N s/m", True),
    "k_bearing_z": (0.0, 1e13, True, True, "N/m", True),
    "mu": (0.0, 0.5, False, False, "", False),
    "error_amplitude": (0.0, 1e-3, False, False, "m", False),
    "error_phase": (-1e3, 1e3, True, True, "rad", False),
    "backlash": (0.0, BACKLASH_MAX, False, False, "m", True),
    "T1": (-1e7, 1e7, True, True, "N m", False),
    "omega1": (0.0, 1e5, True, True, "rad/s", False),
    "speed_bandwidth": (0.0, 1e3, True, True, "Hz", False),
    "speed_damping_ratio": (0.0, 10.0, True, False, "", False),
    "friction_speed_scale": (0.0, 1e3, True, False, "rad/s", False),
    "k_shaft_in": (0.0, 1e10, False, True, "N m/rad", False),
    "d_shaft_in": (0.0, 1e8, False, True, "N m s/rad", False),
    "k_shaft_out": (0.0, 1e10, False, True, "N m/rad", False),
    "d_shaft_out": (0.0, 1e8, False, True, "N m s/rad", False),
}


def check_fields(obj, names, ranges: dict = PARAMETER_RANGES) -> None:
    """:func:`check_parameter` of the fields ``names`` of ``obj``, in this order, against
    ``ranges`` (name -> (lo, hi, lo_open, hi_open, unit, allow_none))."""
    for name in names:
        lo, hi, lo_open, hi_open, unit, allow_none = ranges[name]
        check_parameter(name, getattr(obj, name), lo, hi, lo_open, hi_open, unit, allow_none)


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
        If true (default) the teeth touch on one flank at a time: the drive flank for an
        approach d = delta - e > 0 (F >= 0), the coast flank for d < -j_bn (F <= 0), none in
        between (the mesh law, :mod:`.mesh_law`). False: the linear drive-flank law for every
        d (no contact loss, no backlash; for linear analysis).
    backlash : float or None
        Circumferential backlash j_wt [m] on the operating pitch circle, in [0, 0.1] m;
        the mesh law uses the normal backlash j_bn = j_wt cos(alpha_wt) cos(beta_b)
        (ISO/TR 10064-2). None: the table's gear set's
        (:attr:`gearmodel.geometry.GearPair.backlash`, by default ISO/TR 10064-2's
        minimum; :func:`resolve_backlash`).
    T1 : float
        Nominal input torque [N m] (paper: 1000), in (-1e7, 1e7): negative drives backward
        on the coast flanks.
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
    k_shaft_in, d_shaft_in : float
        Torsional stiffness [N m/rad], in [0, 1e10), and damping [N m s/rad], in [0, 1e8), of
        the input shaft between its far end (angle phi_in, speed w_in: the ``far_ends`` of
        :func:`gearmodel.dynamics.advance`) and the pinion: the torque tau_in = k_shaft_in
        (phi_in - theta1) + d_shaft_in (w_in - theta1_dot) drives the pinion, in addition to
        T1. Default 0: no shaft (today's model, bit-identical).
    k_shaft_out, d_shaft_out : float
        The same for the output shaft between the gear and its far end (phi_out, w_out):
        tau_out = k_shaft_out (theta2 - phi_out) + d_shaft_out (theta2_dot - w_out) brakes
        the gear (the torque it delivers to the load), in addition to T2. Default 0: no shaft.
    """

    m1: float = PAPER_MASS
    m2: float = PAPER_MASS
    J1: float | None = None
    J2: float | None = None
    c_mesh: float = PAPER_MESH_DAMPING
    c_bearing: float = PAPER_BEARING_DAMPING
    k_bearing: float = PAPER_BEARING_STIFFNESS
    c_bearing_z: float | None = None
    k_bearing_z: float | None = None
    mu: float = 0.05
    error_amplitude: float = 0.0
    error_phase: float = 0.0
    contact_loss: bool = True
    backlash: float | None = None
    T1: float = PAPER_TORQUE
    omega1: float = PAPER_SPEED
    speed_bandwidth: float = 5.0
    speed_damping_ratio: float = 1.0
    friction_speed_scale: float = 0.01
    k_shaft_in: float = 0.0
    d_shaft_in: float = 0.0
    k_shaft_out: float = 0.0
    d_shaft_out: float = 0.0

    def __post_init__(self) -> None:
        check_fields(self, ("m1", "m2", "J1", "J2", "c_mesh", "c_bearing", "k_bearing", "c_bearing_z", "k_bearing_z",
                            "mu", "error_amplitude", "error_phase"))
        check_flag("contact_loss", self.contact_loss)
        check_fields(self, ("backlash", "T1", "omega1", "speed_bandwidth", "friction_speed_scale",
                            "speed_damping_ratio", "k_shaft_in", "d_shaft_in", "k_shaft_out", "d_shaft_out"))

    @property
    def has_shafts(self) -> bool:
        """True if either shaft has a stiffness or a damping (then the far ends act)."""
        return bool(self.k_shaft_in or self.d_shaft_in or self.k_shaft_out or self.d_shaft_out)

    @classmethod
    def from_gear(cls, gear, **kwargs) -> "DynamicParameters":
        """Parameters with J1, J2 from the blanks of ``gear`` (a GearPair) unless given."""
        kwargs.setdefault("J1", gear.blank_inertia(1))
        kwargs.setdefault("J2", gear.blank_inertia(2))
        kwargs.setdefault("backlash", gear.backlash)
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


def far_end_tuple(far_ends) -> tuple:
    """The shafts' far ends (phi_in [rad], w_in [rad/s], phi_out [rad], w_out [rad/s]) as four
    floats (None: zeros); ValueError naming far_ends unless four finite real numbers."""
    if far_ends is None:
        return (0.0, 0.0, 0.0, 0.0)
    try:
        fe = tuple(float(v) for v in far_ends)
    except (TypeError, ValueError):
        fe = ()
    if isinstance(far_ends, (str, bytes)) or len(fe) != 4 or not all(map(math.isfinite, fe)):
        raise ValueError(f"far_ends={far_ends!r} must be four finite numbers (phi_in [rad], w_in [rad/s], "
                         "phi_out [rad], w_out [rad/s])")
    return fe


def far_end_values(far_ends, shape=()) -> tuple:
    """(phi_in, w_in, phi_out, w_out) of ``far_ends`` (a sequence of four scalars or arrays, or
    an array (..., 4); None: zeros), each broadcast to ``shape``."""
    if far_ends is None:
        return tuple(np.zeros(shape) for _ in range(4))
    fe = np.asarray(far_ends, dtype=float)
    if fe.shape[-1:] == (4,):
        return tuple(np.broadcast_to(fe[..., i], shape) for i in range(4))
    if fe.shape[:1] == (4,):
        return tuple(np.broadcast_to(fe[i], shape) for i in range(4))
    raise ValueError(f"far_ends of shape {fe.shape} must hold four values (phi_in, w_in, phi_out, w_out)")


def far_ends_at(far_ends, tau):
    """The far ends (N, 4) at times ``tau`` (N,) [s] after the time of ``far_ends`` = (phi_in,
    w_in, phi_out, w_out): each angle moving at its constant speed (the far-end motion
    :func:`gearmodel.dynamics.advance` assumes over a call)."""
    phi_in, w_in, phi_out, w_out = (float(v) for v in far_ends)
    tau = np.asarray(tau, dtype=float)
    return np.stack([phi_in + w_in * tau, np.full_like(tau, w_in), phi_out + w_out * tau,
                     np.full_like(tau, w_out)], axis=-1)


def shaft_torque_arrays(x, pm: PreparedModel, far_ends) -> tuple:
    """(tau_in, tau_out) [N m] along states ``x`` (..., 13) with the far ends at the same times
    (:func:`far_end_values`): vectorised :func:`gearmodel.dynamics.shaft_torques`."""
    x = np.asarray(x, dtype=float)
    p = pm.params
    phi_in, w_in, phi_out, w_out = far_end_values(far_ends, x.shape[:-1])
    zero = np.zeros(x.shape[:-1])
    # an absent shaft's far end is not read (as shaft_torques): 0, also for non-finite far ends
    tau_in = p.k_shaft_in * (phi_in - x[..., 2]) + p.d_shaft_in * (w_in - x[..., 8]) \
        if (p.k_shaft_in or p.d_shaft_in) else zero
    tau_out = p.k_shaft_out * (x[..., 5] - phi_out) + p.d_shaft_out * (x[..., 11] - w_out) \
        if (p.k_shaft_out or p.d_shaft_out) else zero
    return tau_in, tau_out


def resolve_inertias(params: DynamicParameters, table: MeshTable) -> tuple:
    """(J1, J2) [kg m^2]: the given values, or the blank inertias of the table's gear pair.

    The blank is the solid steel annulus between the bore and the reference circle
    (GearPair.blank_inertia [5]); for the paper's set J1 = 0.0193, J2 = 1.97 kg m^2 (bores 50 mm and 317.5 mm).
    """
    j1, j2 = params.J1, params.J2
    if j1 is None or j2 is None:
        from ..geometry import GearPair  # lazy: keeps the FMU import surface small
        if not table.gear:
            raise ValueError("J1/J2 are None and the mesh table carries no gear parameters; "
                             "give J1 and J2 explicitly")
        gear = GearPair.from_dict(table.gear)
        j1 = gear.blank_inertia(1) if j1 is None else j1
        j2 = gear.blank_inertia(2) if j2 is None else j2
    return float(j1), float(j2)


def resolve_backlash(params: DynamicParameters, table: MeshTable) -> float:
    """The circumferential backlash j_wt [m]: the given value, or the table's gear set's
    (:attr:`gearmodel.geometry.GearPair.backlash`; ISO/TR 10064-2's minimum by default)."""
    if params.backlash is not None:
        return float(params.backlash)
    if table.gear.get("backlash") is not None:  # the gear set's resolved value, recorded in the table
        return float(table.gear["backlash"])
    from ..geometry import GearPair  # lazy: keeps the FMU import surface small
    if not table.gear:
        raise ValueError("backlash is None and the mesh table carries no gear parameters; give backlash explicitly")
    return float(GearPair.from_dict(table.gear).backlash)
