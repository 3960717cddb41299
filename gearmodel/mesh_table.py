"""The friction-modulated mesh-stiffness table: container, file format and lookup.

A :class:`MeshTable` holds, over one mesh cycle (one transverse base pitch of pinion
roll, i.e. a pinion rotation of 2 pi / z1) and over a grid of friction coefficients,
everything the bending-torsion-axial dynamics needs from the quasi-static mesh model:

* ``k_mesh``   effective mesh stiffness along the tooth normal (in the plane of action,
  inclined by beta_b to the transverse plane) with the friction bending effect [N/m];
* ``ste``      quasi-static transmission error along the tooth normal at the nominal
  torque [m];
* ``fric_n``   Sigma s_i N_i / F                 [-]
* ``fric_l1``  Sigma s_i N_i l_i / F             [m]   (l_i = rho1_i, pinion arm)
* ``fric_l2``  Sigma s_i N_i (D - l_i) / F       [m]   (D = T1T2, gear arm)
* ``no_load_te`` e_0, the effective no-load transmission error along the tooth normal of
  a gear set with flank modifications or misalignment [m]: the mesh law is
  F = k_mesh (delta - e_0) (docs/theory-microgeometry.md section 3), so that k_mesh is
  the stiffness of the contacts in touch and STE = e_0 + F / k_mesh at the nominal
  torque; exactly 0 for perfect flanks.

with N_i the normal force of contact i, F = Sigma N_i, and s_i = +1 where the contact
lies beyond the pitch point (recess, rho1 > rho_C), -1 before it (approach). With
s_i = +1 the friction force on both teeth points toward their tips and the friction
torque on the pinion opposes its rotation (docs/theory.md, "Friction").

Coast flanks. The same rows for the coast flanks (``k_mesh_coast``, ``ste_coast``,
``fric_*_coast``, ``no_load_te_coast``) over the coast mesh phase phi_c = coast_phase_offset - theta1 / pitch
(mod 1; the scalar ``coast_phase_offset`` is for the teeth without backlash allowance).
For symmetric teeth the half-turn R about the line of centres (through the mid-face)
maps the pair onto itself with the coast flanks onto the drive flanks, theta1 onto
2 theta_s - theta1 (theta_s: a pinion tooth centred on the line of centres) and the face
onto itself reversed; the coast contact at theta1 is therefore the drive contact at
phase phi_c, and its stiffness, STE and load sharing are the drive rows at phi_c
exactly (:func:`coast_rows`, docs/theory-dynamics.md section 2a); so is the no-load
error, e_0,c(phi_c) = e_0(phi_c) (material removed from the coast flanks widens the
backlash: coast contact at delta - e < -j_bn - e_0,c). The friction rows
carry the sign of the mesh law (which takes the coast force F as negative):
fric_*_coast(phi_c) = -fric_*(phi_c), so the friction forces are mu' F w in both zones.

The table is stored as one ``.npz`` file (``allow_pickle=False``): numeric arrays plus a
JSON header (``meta``) with the gear parameters, model options, units, a format
version and a SHA-256 content hash over the arrays and the header. Loading needs only
numpy.

The build (:func:`gearmodel.mesh_table.mesh_stiffness_table`) lives in the same module
as the container so that the FMU runtime can import the container alone: the build
imports the physics modules lazily.

References
----------
.. [1] The reference paper (shared/paper), eqs. of motion: friction sums
   Sigma sgn(xi_i) mu_i N_i, arms l_i and D - l_i.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import os
import tempfile
import zipfile
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from .fmu_contract import PAPER_TORQUE

FORMAT_NAME = "gearmodel-mesh-table"
FORMAT_VERSION = 3

#: Arrays of shape (n_mu, n_phase).
DRIVE_ARRAYS = ("k_mesh", "ste", "fric_n", "fric_l1", "fric_l2", "no_load_te")
#: The coast-flank rows, (n_mu, n_phase) over the coast phase (module docstring).
COAST_ARRAYS = tuple(name + "_coast" for name in DRIVE_ARRAYS)
GRID_ARRAYS = DRIVE_ARRAYS + COAST_ARRAYS
#: Arrays of shape (n_phase,).
PHASE_ARRAYS = ("contact_length",)

UNITS = MappingProxyType({
    "phase": "1 (fraction of one mesh cycle)",
    "mu": "1",
    "k_mesh": "N/m",
    "ste": "m",
    "fric_n": "1",
    "fric_l1": "m",
    "fric_l2": "m",
    "contact_length": "m",
    "no_load_te": "m",
    **{name + "_coast": unit for name, unit in (("k_mesh", "N/m"), ("ste", "m"), ("fric_n", "1"),
                                                ("fric_l1", "m"), ("fric_l2", "m"), ("no_load_te", "m"))},
})

#: Scalars every table carries (SI units).
SCALARS = ("z1", "z2", "base_radius1", "base_radius2", "base_helix_angle", "path_length",
           "torque_nominal", "normal_force_nominal", "rho_pitch", "coast_phase_offset")
#: Scalars a table may carry: backlash_limit [m], the gear set's largest backlash
#: (GearPair.backlash_limit; tables saved before it existed lack it).
OPTIONAL_SCALARS = ("backlash_limit",)


@dataclass(frozen=True)
class MeshTable:
    """Mesh-stiffness table over one mesh cycle and a grid of friction coefficients.

    Attributes
    ----------
    phase : ndarray (n_phase,)
        Mesh phase in [0, 1): pinion roll in transverse base pitches past the
        reference position (a tooth pair entering contact at the front face).
    mu : ndarray (n_mu,)
        Friction coefficients, strictly increasing, starting at 0.
    k_mesh, ste, fric_n, fric_l1, fric_l2 : ndarray (n_mu, n_phase)
        See the module docstring.
    k_mesh_coast, ste_coast, fric_n_coast, fric_l1_coast, fric_l2_coast : ndarray or None
        The coast-flank rows over the coast phase; None: :func:`coast_rows` of the drive
        rows (symmetric teeth).
    no_load_te, no_load_te_coast : ndarray (n_mu, n_phase) or None
        The effective no-load transmission error e_0 [m] of the drive and coast flanks
        (module docstring); None: 0 (perfect flanks) and, for the coast row, the drive
        row (the mirror).
    contact_length : ndarray (n_phase,)
        Total length of the contact lines [m].
    scalars : dict
        ``SCALARS``: z1, z2, base radii [m], base helix angle [rad], path length
        D = T1T2 [m], nominal pinion torque [N m], nominal normal force [N], roll
        distance of the pitch point rho_C [m], coast_phase_offset [-] (module docstring).
    gear : dict
        Gear parameters (``GearPair.to_dict()``), SI units.
    options : dict
        Model options used to build the table.
    """

    phase: np.ndarray
    mu: np.ndarray
    k_mesh: np.ndarray
    ste: np.ndarray
    fric_n: np.ndarray
    fric_l1: np.ndarray
    fric_l2: np.ndarray
    contact_length: np.ndarray
    scalars: dict
    gear: dict = field(default_factory=dict)
    options: dict = field(default_factory=dict)
    k_mesh_coast: np.ndarray | None = None
    ste_coast: np.ndarray | None = None
    fric_n_coast: np.ndarray | None = None
    fric_l1_coast: np.ndarray | None = None
    fric_l2_coast: np.ndarray | None = None
    no_load_te: np.ndarray | None = None
    no_load_te_coast: np.ndarray | None = None

    def __post_init__(self) -> None:
        phase = np.ascontiguousarray(self.phase, dtype=float)
        mu = np.ascontiguousarray(self.mu, dtype=float)
        if phase.ndim != 1 or phase.size < 2:
            raise ValueError(f"phase must be a 1-D array of >= 2 points, got shape {phase.shape}")
        if not np.all(np.isfinite(phase)) or phase[0] < 0 or phase[-1] >= 1 or np.any(np.diff(phase) <= 0):
            raise ValueError("phase must be finite, strictly increasing, within [0, 1)")
        if mu.ndim != 1 or mu.size < 1 or not np.all(np.isfinite(mu)) or mu[0] != 0.0 \
                or np.any(np.diff(mu) <= 0):
            raise ValueError("mu must be a 1-D, finite, strictly increasing grid starting at 0")
        object.__setattr__(self, "phase", phase)
        object.__setattr__(self, "mu", mu)
        if self.no_load_te is None:  # perfect flanks
            object.__setattr__(self, "no_load_te", np.zeros((mu.size, phase.size)))
        if self.no_load_te_coast is None:
            object.__setattr__(self, "no_load_te_coast", np.asarray(self.no_load_te, dtype=float))
        coast_given = [name for name in COAST_ARRAYS if name != "no_load_te_coast"]
        if any(getattr(self, name) is None for name in coast_given):
            if not all(getattr(self, name) is None for name in coast_given):
                raise ValueError(f"give all of {tuple(coast_given)} or none (none: mirrored from the drive rows)")
            mirrored = coast_rows({name: np.asarray(getattr(self, name), dtype=float) for name in DRIVE_ARRAYS})
            for name, value in mirrored.items():
                object.__setattr__(self, name, value)
        for name in GRID_ARRAYS:
            a = np.ascontiguousarray(getattr(self, name), dtype=float)
            if a.shape != (mu.size, phase.size):
                raise ValueError(f"{name} must have shape (n_mu, n_phase)=({mu.size}, {phase.size}), "
                                 f"got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} contains NaN or inf")
            object.__setattr__(self, name, a)
        cl = np.ascontiguousarray(self.contact_length, dtype=float)
        if cl.shape != phase.shape or not np.all(np.isfinite(cl)):
            raise ValueError(f"contact_length must be finite with shape {phase.shape}")
        object.__setattr__(self, "contact_length", cl)
        for name in ("phase", "mu", "contact_length", *GRID_ARRAYS):
            # a frozen table: its own read-only copies, which cannot change under its content hash
            arr = getattr(self, name).copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if np.any(self.k_mesh <= 0) or np.any(self.k_mesh_coast <= 0):
            raise ValueError("k_mesh and k_mesh_coast must be positive everywhere")
        missing = [k for k in SCALARS if k not in self.scalars]
        if missing:
            raise ValueError(f"scalars is missing {missing}")
        for k in SCALARS + tuple(k for k in OPTIONAL_SCALARS if k in self.scalars):
            v = self.scalars[k]
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise ValueError(f"scalar {k}={v!r} must be a finite number")
        if "backlash_limit" in self.scalars and not self.scalars["backlash_limit"] > 0:
            raise ValueError(f"scalar backlash_limit={self.scalars['backlash_limit']!r} must be positive")

    # ------------------------------------------------------------------ lookup
    @property
    def n_phase(self) -> int:
        return self.phase.size

    @property
    def angular_pitch(self) -> float:
        """Pinion rotation per mesh cycle, 2 pi / z1 [rad]."""
        return 2.0 * math.pi / self.scalars["z1"]

    @property
    def mu_max(self) -> float:
        return float(self.mu[-1])

    def mesh_phase(self, theta1) -> np.ndarray:
        """Mesh phase in [0, 1) from the pinion rotation angle theta1 [rad]."""
        return np.mod(np.asarray(theta1, dtype=float) / self.angular_pitch, 1.0)

    def lookup(self, phase, mu: float) -> dict:
        """Interpolate all grid arrays at ``phase`` (periodic, linear) and ``mu`` (linear).

        ``mu`` must lie within the table's grid [0, mu_max]: extrapolation is refused.
        Returns a dict with keys ``GRID_ARRAYS`` (arrays shaped like ``phase``).
        """
        mu = float(mu)
        if not (0.0 <= mu <= self.mu_max) or not math.isfinite(mu):
            raise ValueError(f"mu={mu!r} is outside the table's range [0, {self.mu_max}]")
        wts = self.mu_weights(mu)
        return {name: self.interp_phase(self.row(name, wts), phase) for name in GRID_ARRAYS}

    def mu_weights(self, mu: float) -> tuple:
        """(i, w): row index and weight for linear interpolation in mu."""
        if self.mu.size == 1:
            return 0, 0.0
        i = int(np.clip(np.searchsorted(self.mu, mu, side="right") - 1, 0, self.mu.size - 2))
        w = (mu - self.mu[i]) / (self.mu[i + 1] - self.mu[i])
        return i, w

    def row(self, name: str, weights: tuple) -> np.ndarray:
        """One (n_phase,) row of ``name`` interpolated in mu with ``weights``."""
        a = getattr(self, name)
        i, w = weights
        if self.mu.size == 1:
            return a[0]
        return (1.0 - w) * a[i] + w * a[i + 1]

    def interp_phase(self, values: np.ndarray, phase) -> np.ndarray:
        """Periodic linear interpolation of a (n_phase,) row at ``phase``."""
        return np.interp(np.mod(phase, 1.0), self.phase, values, period=1.0)

    # ------------------------------------------------------------------ identity
    def header(self) -> dict:
        """The JSON header written with the arrays (without the hash)."""
        return {
            "format": FORMAT_NAME,
            "format_version": FORMAT_VERSION,
            "units": dict(UNITS),
            "scalars": self.scalars,
            "gear": self.gear,
            "options": self.options,
        }

    def arrays(self) -> dict:
        out = {"phase": self.phase, "mu": self.mu, "contact_length": self.contact_length}
        for name in GRID_ARRAYS:
            out[name] = getattr(self, name)
        return out

    @property
    def content_hash(self) -> str:
        """SHA-256 over the canonical JSON header and the arrays' bytes (little-endian float64)."""
        return content_hash_of(self.header(), self.arrays())


def coast_rows(drive: dict) -> dict:
    """The coast-flank rows of symmetric teeth from the drive rows ``drive`` (name -> array
    over the phase): the same stiffness and STE, the friction factors negated, all over the
    coast phase (module docstring; exact by the half-turn symmetry R)."""
    out = {}
    for name in (n for n in DRIVE_ARRAYS if n in drive):
        sign = -1.0 if name.startswith("fric_") else 1.0
        out[name + "_coast"] = sign * np.asarray(drive[name], dtype=float)
    return out


def coast_phase_offset(gear) -> float:
    """phi_c0 in phi_c = phi_c0 - theta1 / pitch (mod 1) for teeth without backlash allowance.

    R maps the pinion angle theta1 onto 2 theta_s - theta1 (module docstring). At mid-face
    the drive flank passes the pitch point C at the phase phi_C = (rho_C - rho_A + b/2
    tan beta_b) / p_bt (the slice contact rho1 = rho_A + phi p_bt - s tan beta_b of
    :func:`gearmodel.load_sharing.contact_grid`), and the tooth is centred on the line of
    centres half its operating-circle thickness s_w1 later (the drive flank leads), so
    phi_c0 = 2 theta_s / pitch = 2 phi_C + s_w1 / p_w (p_w = 2 pi r_w1 / z1). A backlash
    allowance that thins the pinion by Delta s shifts it by -Delta s / p_w (the dynamics
    take half the circumferential backlash, :func:`gearmodel.dynamics.prepare`).
    """
    phi_c = (gear.rho_pitch - gear.rho_start + 0.5 * gear.face_width * math.tan(gear.base_helix_angle)) \
        / gear.transverse_base_pitch
    p_w = gear.transverse_base_pitch / math.cos(gear.working_pressure_angle)
    return float((2.0 * phi_c + gear.working_tooth_thickness(1) / p_w) % 1.0)


def content_hash_of(header: dict, arrays: dict) -> str:
    """SHA-256 (hex) of a table file's content: the canonical JSON of ``header`` (sorted keys,
    no spaces), then per array in name order its name, its shape and its little-endian
    float64 bytes. The scheme of both the 6-DOF and the 3-D table files."""
    h = hashlib.sha256()
    h.update(json.dumps(header, sort_keys=True, separators=(",", ":")).encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name], dtype="<f8")
        h.update(name.encode())
        h.update(str(a.shape).encode())
        h.update(a.tobytes())
    return h.hexdigest()


def verify_content_hash(header: dict, arrays: dict, stored, expected_hash: str | None, what: str) -> str:
    """The content hash (:func:`content_hash_of`) of a table read from a file, ``what`` naming
    it in the errors: ValueError if it differs from the hash ``stored`` in the file (corrupt)
    or, when given, from ``expected_hash`` (another table)."""
    digest = content_hash_of(header, arrays)
    if stored != digest:
        raise ValueError(f"{what} is corrupt: content hash {digest[:12]} does not match the stored {str(stored)[:12]}")
    if expected_hash is not None and digest != expected_hash:
        raise ValueError(f"{what} has hash {digest[:12]}, expected {expected_hash[:12]} (mismatched table)")
    return digest


def save_table(table: MeshTable, path) -> str:
    """Write ``table`` to ``path`` (.npz, no pickle). Returns the content hash."""
    header = table.header()
    digest = table.content_hash
    header["content_hash"] = digest
    write_npz_atomic(path, header, table.arrays())
    return digest


def write_npz_atomic(path, header: dict, arrays: dict) -> None:
    """Write ``header`` (JSON, as the uint8 array ``meta``) and ``arrays`` (as little-endian
    float64) to the ``.npz`` file ``path`` (no pickle), atomically: the file appears complete
    under its name or not at all."""
    arrays = {k: np.ascontiguousarray(v, dtype="<f8") for k, v in arrays.items()}
    meta = np.frombuffer(json.dumps(header, sort_keys=True).encode(), dtype=np.uint8)
    path = os.fspath(path)
    # A unique temporary file beside the target: concurrent writers (parallel builds of the
    # same cache key) never share it, and no half-written table is left under the final name.
    fd, tmp = tempfile.mkstemp(prefix=os.path.basename(path) + ".", suffix=".tmp",
                               dir=os.path.dirname(os.path.abspath(path)))
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, meta=meta, **arrays)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def load_table(path, expected_hash: str | None = None) -> MeshTable:
    """Read a table written by :func:`save_table`.

    Raises ``ValueError`` for a file that is not a table, truncated or corrupt
    (hash mismatch), of another format version, or whose hash differs from
    ``expected_hash``.
    """
    path, raw = read_table_file(path, "mesh table")
    return table_from_bytes(raw, source=path, expected_hash=expected_hash)


#: The largest table file the readers load [bytes]: above any table the formats allow (the
#: native ones at most about 0.4 GB, :mod:`gearmodel.native_table`), checked before reading.
MAX_TABLE_BYTES = 1 << 30


def read_table_file(path, what: str) -> tuple:
    """``(path as str, its bytes)``; ValueError naming ``what`` and the path if it cannot be read
    or is larger than :data:`MAX_TABLE_BYTES`."""
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > MAX_TABLE_BYTES:
                raise ValueError(f"{what} {path!r} has {size} bytes, more than any table "
                                 f"({MAX_TABLE_BYTES} at most): not a table file")
            return path, fh.read()
    except OSError as exc:
        raise ValueError(f"{what} {path!r} cannot be read: {exc}") from None


def table_from_bytes(raw: bytes, source: str = "<bytes>", expected_hash: str | None = None) -> MeshTable:
    """Parse the bytes of a ``.npz`` table (see :func:`load_table`)."""
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except (zipfile.BadZipFile, ValueError, OSError, EOFError, KeyError) as exc:
        raise ValueError(f"mesh table {source!r} is not a readable .npz file "
                         f"(truncated or corrupt?): {exc}") from None
    if "meta" not in data:
        raise ValueError(f"mesh table {source!r} has no 'meta' header: not a gearmodel table")
    header = parse_table_header(bytes(data.pop("meta")), f"mesh table {source!r}")
    return table_from_parts(header, data, source, expected_hash)


def parse_table_header(raw: bytes, what: str) -> dict:
    """A table file's JSON header: a JSON object whose ``scalars``, ``gear`` and ``options`` are
    objects; ValueError naming ``what`` for anything else (undecodable, not JSON, nested
    beyond the parser's depth, fields missing or of another type)."""
    try:
        header = json.loads(raw.decode())
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"{what} has a corrupt header: {exc}") from None
    if not isinstance(header, dict):
        raise ValueError(f"{what} has a corrupt header: not a JSON object")
    bad = [k for k in ("scalars", "gear", "options") if not isinstance(header.get(k), dict)]
    if bad:
        raise ValueError(f"{what} has a corrupt header: {bad} missing or not objects")
    return header


def table_from_parts(header: dict, data: dict, source: str, expected_hash: str | None = None) -> MeshTable:
    """The table of a file's JSON ``header`` (with its ``content_hash``) and arrays ``data``
    (name -> array), as read from a ``.npz`` or a native FMU's table file
    (:mod:`gearmodel.native_table`): ``ValueError`` for another format or version, other
    arrays, or a content hash that differs from the stored one or from ``expected_hash``."""
    header = dict(header)
    if header.get("format") != FORMAT_NAME:
        raise ValueError(f"mesh table {source!r}: format {header.get('format')!r} is not {FORMAT_NAME!r}")
    if header.get("format_version") != FORMAT_VERSION:
        raise ValueError(f"mesh table {source!r}: format_version {header.get('format_version')!r} "
                         f"is not supported (this code reads version {FORMAT_VERSION})")
    stored = header.pop("content_hash", None)
    expected_arrays = {"phase", "mu", *GRID_ARRAYS, *PHASE_ARRAYS}
    if set(data) != expected_arrays:
        raise ValueError(f"mesh table {source!r}: arrays {sorted(data)} differ from {sorted(expected_arrays)}")
    verify_content_hash(header, data, stored, expected_hash, f"mesh table {source!r}")
    table = MeshTable(scalars=header["scalars"], gear=header["gear"], options=header["options"], **data)
    return table


def mesh_stiffness_table(gear=None, options=None, torque: float = PAPER_TORQUE) -> MeshTable:
    """Build the friction-modulated mesh-stiffness table of ``gear`` at pinion torque ``torque``.

    Parameters
    ----------
    gear : GearPair, default the paper's gear set
    options : MeshOptions, default ``MeshOptions()`` (64 slices, 256 phases, mu grid 0..0.3)
    torque : nominal pinion torque T1 [N m] at which the nonlinear Hertz law is
        linearised (the paper's 1000 N m).

    The stiffness is the secant stiffness at the nominal load along the tooth normal (with
    flank modifications: of the contacts in touch, about the no-load error ``no_load_te``);
    each mu row is solved with its own load sharing (friction changes both the
    compliance of each slice and the torque balance), see :mod:`gearmodel.load_sharing`.
    """
    from .geometry import GearPair
    from .load_sharing import MeshOptions, contact_grid, path_compliance, solve_load_sharing

    gear = GearPair() if gear is None else gear
    options = MeshOptions() if options is None else options
    if not (math.isfinite(torque) and torque > 0):
        raise ValueError(f"torque={torque!r} N m must be finite and > 0")
    phase = np.arange(options.n_phase) / options.n_phase
    grid = contact_grid(gear, phase, options.n_slices)
    comp = path_compliance(gear, options)
    sol = solve_load_sharing(gear, grid, comp, torque, options.mu_grid, options)
    if "k_contact_n" in sol:
        # flank modifications or misalignment: the stiffness of the contacts in touch and the
        # effective no-load error e_0 = STE - F / k_contact (docs/theory-microgeometry.md section 3)
        k_mesh = sol["k_contact_n"]
        no_load_te = sol["ste"] - sol["normal_force"] / k_mesh
    else:
        k_mesh, no_load_te = sol["k_n"], np.zeros_like(sol["k_n"])
    scalars = {
        "z1": gear.z1,
        "z2": gear.z2,
        "base_radius1": gear.base_radius1,
        "base_radius2": gear.base_radius2,
        "base_helix_angle": gear.base_helix_angle,
        "path_length": gear.path_length,
        "torque_nominal": float(torque),
        "normal_force_nominal": float(torque / (gear.base_radius1 * math.cos(gear.base_helix_angle))),
        "rho_pitch": gear.rho_pitch,
        "coast_phase_offset": coast_phase_offset(gear),
        "backlash_limit": gear.backlash_limit,
    }
    opts = options.to_dict()
    opts["torque"] = float(torque)
    return MeshTable(phase=phase, mu=np.asarray(options.mu_grid), k_mesh=k_mesh, ste=sol["ste"],
                     fric_n=sol["fric_n"], fric_l1=sol["fric_l1"], fric_l2=sol["fric_l2"], no_load_te=no_load_te,
                     contact_length=gear.total_contact_length(phase), scalars=scalars,
                     gear=gear.to_dict(), options=opts)


def resample_table(table: MeshTable, n_phase: int) -> MeshTable:
    """The table on a finer uniform phase grid of ``n_phase`` points, each row interpolated
    by a periodic cubic spline through the computed points (de Boor [2]).

    Why: the dynamics interpolate the table linearly in phase, and the slope jumps of that
    piecewise-linear k_e(phase) at the computed points carry harmonics that a fixed-step
    integrator folds onto the lightly damped mesh mode; the spline keeps every computed
    point and every row's mean (exactly, on a uniform grid) and makes the slope continuous,
    so that fewer sub-steps reach the same accuracy (benchmarks/study_smooth_table.py:
    0.046 % of the DTE fluctuation RMS at 40 sub-steps per ms against 0.25 % unsmoothed;
    peak-to-peak of k_mesh +0.06 %). The options record ``resample`` = {"method",
    "from_n_phase"}; the dynamics take their table-resolution step limit from the computed
    grid (:func:`gearmodel.dynamics.prepare`). scipy is imported here only.

    References: [2] C. de Boor, A Practical Guide to Splines, rev. ed., Springer 2001, ch. IV
    (cubic spline interpolation, periodic end conditions).
    """
    from scipy.interpolate import CubicSpline

    n_phase = int(n_phase)
    n_src = table.phase.size
    if not (n_src <= n_phase <= 1 << 16):
        raise ValueError(f"n_phase={n_phase} must be in [{n_src}, 65536] (at least the table's {n_src} phases)")
    if "resample" in table.options:
        raise ValueError("the table is already resampled; resample the computed table")
    x = np.append(table.phase, table.phase[0] + 1.0)
    fine = np.arange(n_phase) / n_phase

    def spline(rows):
        rows = np.atleast_2d(rows)
        ext = np.concatenate([rows, rows[:, :1]], axis=1)
        return CubicSpline(x, ext, axis=1, bc_type="periodic")(fine)

    grids = {name: spline(getattr(table, name)) for name in GRID_ARRAYS}
    options = dict(table.options)
    options["resample"] = {"method": "periodic cubic spline", "from_n_phase": n_src}
    return MeshTable(phase=fine, mu=table.mu, contact_length=spline(table.contact_length)[0],
                     scalars=dict(table.scalars), gear=dict(table.gear), options=options, **grids)


def computed_phase_count(table: MeshTable) -> int:
    """The number of phases the load-sharing model computed (before any resampling)."""
    return int(table.options.get("resample", {}).get("from_n_phase", table.phase.size))
