"""Parameters of the 3-D lumped helical-pair model: the state layout and
:class:`Parameters3D` (frozen, validated on construction; the paper's values [1] where
the paper gives them), the bearing stiffness and damping per direction including
tilting, and the blank inertias (polar and diametral) the defaults take.

References
----------
[1], [7], [8]: the package docstring (:mod:`gearmodel.dynamics3d`) lists the sources once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..dynamics.parameters import PARAMETER_RANGES, check_fields, check_flag
from ..fmu_contract import (PAPER_BEARING_DAMPING, PAPER_BEARING_STIFFNESS, PAPER_MASS, PAPER_MESH_DAMPING,
                            PAPER_SPEED, PAPER_TORQUE)

#: Degrees of freedom per gear body, in this order: x (off the line of action, normal to
#: the plane of action), y (along the transverse line of action), z (axial), psi_x,
#: psi_y (tilts about x and y), theta (spin; the pinion's driving, the gear's driven sense).
DOF_PER_GEAR = ("x", "y", "z", "psi_x", "psi_y", "theta")
N_DOF = 12
#: State: q (12), qdot (12), the speed-loop integrator xi (1).
N_STATE = 2 * N_DOF + 1
STATE_NAMES = tuple(f"{d}{g}" for g in (1, 2) for d in DOF_PER_GEAR) + \
    tuple(f"{d}{g}_dot" for g in (1, 2) for d in DOF_PER_GEAR) + ("xi",)
STATE_UNITS = ("m", "m", "m", "rad", "rad", "rad") * 2 + ("m/s", "m/s", "m/s", "rad/s", "rad/s", "rad/s") * 2 + ("rad",)
#: Indices into q of each gear's DOFs.
X1, Y1, Z1, PX1, PY1, TH1, X2, Y2, Z2, PX2, PY2, TH2 = range(12)
TILT_DOFS = (PX1, PY1, PX2, PY2)
#: Bearing-supported DOFs (all but the spins).
BEARING_DOFS = (X1, Y1, Z1, PX1, PY1, X2, Y2, Z2, PX2, PY2)

#: Default axial distance between the two bearings of each shaft [m] (not in the paper):
#: three face widths of the paper's set, a compact layout.
DEFAULT_BEARING_SPAN = 0.12

#: The allowed range of each number of :class:`Parameters3D`: the 6-DOF model's, plus the
#: diametral inertias, the bearings off the line of action and in tilt, and T1 >= 0 (this
#: model drives forward only): name -> (lo, hi, lo_open, hi_open, unit, allow_none).
RANGES_3D = {**PARAMETER_RANGES,
             "Jd1": PARAMETER_RANGES["J1"], "Jd2": PARAMETER_RANGES["J2"],
             "k_bearing_x": PARAMETER_RANGES["k_bearing_z"], "c_bearing_x": PARAMETER_RANGES["c_bearing_z"],
             "bearing_span": (0.0, 10.0, True, True, "m", False),
             "k_tilt": (0.0, 1e13, True, True, "N m/rad", True),
             "c_tilt": (0.0, 1e9, False, True, "N m s/rad", True),
             # the range that does not depend on the span; |e| <= bearing_span is checked after it
             "bearing_offset1": (-10.0, 10.0, False, False, "m", False),
             "bearing_offset2": (-10.0, 10.0, False, False, "m", False),
             "T1": (0.0, 1e7, True, True, "N m", False)}


@dataclass(frozen=True)
class Parameters3D:
    """Dynamic parameters of the 3-D model (SI units); the paper's values [1] as defaults.

    Parameters
    ----------
    m1, m2 : float
        Masses [kg] (paper: 42.2 kg each), in (0, 1e5).
    J1, J2 : float or None
        Polar moments of inertia [kg m^2], in (0, 1e4); None: the blank's,
        rho pi b (r_o^4 - r_i^4) / 2 (GearPair.blank_inertia).
    Jd1, Jd2 : float or None
        Diametral (tilting) moments of inertia about the body centre [kg m^2], in (0, 1e4);
        None: the blank annulus', m_b (3 (r_o^2 + r_i^2) + b^2) / 12 with m_b the blank
        mass (hollow cylinder about a diameter through its centre [8]).
    c_mesh : float
        Mesh damping along the tooth normal [N s/m] (paper: 250), in [0, 1e8).
    k_bearing, c_bearing : float
        Bearing stiffness [N/m] (paper: 5e8), in (0, 1e13), and damping [N s/m]
        (paper: 1.53e4), in [0, 1e9), along the line of action y.
    k_bearing_x, c_bearing_x, k_bearing_z, c_bearing_z : float or None
        The same off the line of action (x) and axially (z); None: the y values (the
        paper gives one value).
    bearing_span : float
        Axial distance L between the shaft's two bearings [m], in (0, 10). Used for the
        tilt defaults below, the range of the offsets and the per-bearing reactions.
    k_tilt, c_tilt : float or None
        Tilting stiffness [N m/rad], in (0, 1e13), and damping [N m s/rad], in [0, 1e9),
        of the bearing pair about its mid-span point, about x and y, the same for both
        gears; None: two bearings at +-L/2 from mid-span, each with half of k_bearing
        (c_bearing), k_tilt = k_bearing (L/2)^2, c_tilt = c_bearing (L/2)^2 (a rigid body
        on two springs; the rocking stiffness of Kahraman's model [7]).
    bearing_offset1, bearing_offset2 : float
        Axial position e [m] of the pinion's (the gear's) body centre relative to the
        mid-span of its two bearings, along +z, in [-bearing_span, bearing_span] (|e| > L/2:
        overhung beyond a bearing); 0: the gear midway. The bearings then sit at
        z_A = -L/2 - e and z_B = L/2 - e from the body centre, and the bearing stiffness
        about the body centre is the mid-span one transferred by e
        (:meth:`bearing_matrices`): the translations couple with the tilts.
    lock_tilt : bool
        True: the tilts are constrained to zero (their moments are carried by the
        constraint and reported as bearing moments). With mu = 0 the model then reduces
        to the paper's 6-DOF model plus the unexcited x motion.
    mu, error_amplitude, error_phase, contact_loss, T1, omega1, speed_bandwidth,
    speed_damping_ratio, friction_speed_scale :
        As in :class:`gearmodel.dynamics.DynamicParameters` (same ranges and meaning).
    """

    m1: float = PAPER_MASS
    m2: float = PAPER_MASS
    J1: float | None = None
    J2: float | None = None
    Jd1: float | None = None
    Jd2: float | None = None
    c_mesh: float = PAPER_MESH_DAMPING
    k_bearing: float = PAPER_BEARING_STIFFNESS
    c_bearing: float = PAPER_BEARING_DAMPING
    k_bearing_x: float | None = None
    c_bearing_x: float | None = None
    k_bearing_z: float | None = None
    c_bearing_z: float | None = None
    bearing_span: float = DEFAULT_BEARING_SPAN
    k_tilt: float | None = None
    c_tilt: float | None = None
    bearing_offset1: float = 0.0
    bearing_offset2: float = 0.0
    lock_tilt: bool = False
    mu: float = 0.05
    error_amplitude: float = 0.0
    error_phase: float = 0.0
    contact_loss: bool = True
    T1: float = PAPER_TORQUE
    omega1: float = PAPER_SPEED
    speed_bandwidth: float = 5.0
    speed_damping_ratio: float = 1.0
    friction_speed_scale: float = 0.01

    def __post_init__(self) -> None:
        check_fields(self, ("m1", "m2", "J1", "J2", "Jd1", "Jd2", "c_mesh", "k_bearing", "c_bearing",
                            "k_bearing_x", "c_bearing_x", "k_bearing_z", "c_bearing_z", "bearing_span", "k_tilt",
                            "c_tilt", "bearing_offset1", "bearing_offset2"), RANGES_3D)
        for name in ("bearing_offset1", "bearing_offset2"):
            e = getattr(self, name)
            if abs(e) > self.bearing_span:
                raise ValueError(f"{name}={e!r} m is outside the allowed range [-bearing_span, bearing_span] = "
                                 f"[{-self.bearing_span!r}, {self.bearing_span!r}] m")
        check_flag("lock_tilt", self.lock_tilt)
        check_flag("contact_loss", self.contact_loss)
        check_fields(self, ("mu", "error_amplitude", "error_phase", "T1", "omega1", "speed_bandwidth",
                            "speed_damping_ratio", "friction_speed_scale"), RANGES_3D)

    # ------------------------------------------------------------ resolved values
    def bearing_stiffness(self) -> np.ndarray:
        """Diagonal of the bearing stiffness per body about the bearings' mid-span point,
        (k_x, k_y, k_z, k_tilt, k_tilt, 0)."""
        kx = self.k_bearing if self.k_bearing_x is None else self.k_bearing_x
        kz = self.k_bearing if self.k_bearing_z is None else self.k_bearing_z
        kt = self.k_bearing * (0.5 * self.bearing_span) ** 2 if self.k_tilt is None else self.k_tilt
        return np.array([kx, self.k_bearing, kz, kt, kt, 0.0])

    def bearing_damping(self) -> np.ndarray:
        """Diagonal of the bearing damping per body about the bearings' mid-span point,
        (c_x, c_y, c_z, c_tilt, c_tilt, 0)."""
        cx = self.c_bearing if self.c_bearing_x is None else self.c_bearing_x
        cz = self.c_bearing if self.c_bearing_z is None else self.c_bearing_z
        ct = self.c_bearing * (0.5 * self.bearing_span) ** 2 if self.c_tilt is None else self.c_tilt
        return np.array([cx, self.c_bearing, cz, ct, ct, 0.0])

    def bearing_offsets(self) -> tuple:
        """(e1, e2) [m]: the body centres' axial offsets from their bearings' mid-span."""
        return self.bearing_offset1, self.bearing_offset2

    def bearing_matrices(self) -> tuple:
        """(K_b, C_b), each (12, 12): the bearing stiffness and damping about each body
        centre (docs/theory-3d.md section 2). The mid-span values of :meth:`bearing_stiffness`
        moved by the offset e of the body: with the mid-span point at -e e_z from the body
        centre its displacement is (x - e psi_y, y + e psi_x), so per body

            K[x, psi_y] = -k_x e,  K[y, psi_x] = k_y e,
            K[psi_x, psi_x] = k_tilt + k_y e^2,  K[psi_y, psi_y] = k_tilt + k_x e^2

        (symmetric; z and the spin unchanged), and C_b likewise. With k_tilt = k (L/2)^2
        this is the sum over two bearings of k/2 at z_A = -L/2 - e, z_B = L/2 - e; e = 0
        gives the diagonal of :meth:`bearing_stiffness` exactly."""
        out = []
        for diag in (self.bearing_stiffness(), self.bearing_damping()):
            m = np.zeros((N_DOF, N_DOF))
            for o, e in zip((0, 6), self.bearing_offsets()):
                d = diag.copy()
                d[3] = diag[3] + diag[1] * e * e      # psi_x: the y springs' lever
                d[4] = diag[4] + diag[0] * e * e      # psi_y: the x springs' lever
                m[o:o + 6, o:o + 6] = np.diag(d)
                if e != 0.0:   # (no signed zeros where there is no coupling)
                    m[o + 0, o + 4] = m[o + 4, o + 0] = -diag[0] * e
                    m[o + 1, o + 3] = m[o + 3, o + 1] = diag[1] * e
            out.append(m)
        return out[0], out[1]

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def replace(self, **changes) -> "Parameters3D":
        d = self.to_dict()
        d.update(changes)
        return Parameters3D(**d)

    def to_6dof(self):
        """The paper model's :class:`gearmodel.dynamics.DynamicParameters` with the shared
        values (x and tilt properties dropped)."""
        from ..dynamics import DynamicParameters
        return DynamicParameters(
            m1=self.m1, m2=self.m2, J1=self.J1, J2=self.J2, c_mesh=self.c_mesh, c_bearing=self.c_bearing,
            k_bearing=self.k_bearing, c_bearing_z=self.c_bearing_z, k_bearing_z=self.k_bearing_z, mu=self.mu,
            error_amplitude=self.error_amplitude, error_phase=self.error_phase, contact_loss=self.contact_loss,
            T1=self.T1, omega1=self.omega1, speed_bandwidth=self.speed_bandwidth,
            speed_damping_ratio=self.speed_damping_ratio, friction_speed_scale=self.friction_speed_scale)


def blank_inertias(gear) -> tuple:
    """(J1, J2, Jd1, Jd2) [kg m^2] of the blanks of ``gear`` (a GearPair): polar
    (GearPair.blank_inertia) and diametral about the centre, m_b (3 (r_o^2 + r_i^2) + b^2) / 12 [8]."""
    out = []
    for i in (1, 2):
        r_o, r_i, b = gear.pitch_radius(i), gear.bore_radius(i), gear.face_width
        out.append((gear.blank_inertia(i), gear.blank_mass(i) * (3.0 * (r_o ** 2 + r_i ** 2) + b ** 2) / 12.0))
    return out[0][0], out[1][0], out[0][1], out[1][1]


def resolve_inertias(params: Parameters3D, gear) -> tuple:
    """(J1, J2, Jd1, Jd2): the given values, or the blanks' (:func:`blank_inertias`)."""
    given = (params.J1, params.J2, params.Jd1, params.Jd2)
    if all(v is not None for v in given):
        return tuple(float(v) for v in given)
    if gear is None:
        raise ValueError("J1, J2, Jd1, Jd2 are None and the table carries no gear parameters; give them explicitly")
    blank = blank_inertias(gear)
    return tuple(float(b if v is None else v) for v, b in zip(given, blank))


def speed_loop_gains(params, J1: float, J2: float, rb1: float, rb2: float) -> tuple:
    """(k_s, c_s) of the speed-regulating load, as in gearmodel.dynamics: J_eq = J2 +
    J1 (r_b2/r_b1)^2, k_s = J_eq w_c^2, c_s = 2 zeta J_eq w_c, w_c = 2 pi speed_bandwidth."""
    j_eq = J2 + J1 * (rb2 / rb1) ** 2
    wc = 2.0 * math.pi * params.speed_bandwidth
    return j_eq * wc ** 2, 2.0 * params.speed_damping_ratio * j_eq * wc
