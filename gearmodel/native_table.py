"""The gear pair's mesh table as the native FMU carries it: ``resources/mesh_table.bin``.

One file serves both readers of a native FMU's table: the C model unit
(``fmu_src/native/gear_table.c``), which checks its size, its SHA-256 and its values before
use, and the Python tools that need the FMU's own :class:`~gearmodel.mesh_table.MeshTable`
(:func:`gearmodel.drivetrain.gear_info`, :mod:`gearmodel.sweep_fmu`), which rebuild the table
from it and check its content hash. What the readers can form exactly is left out (the coast
rows of symmetric teeth, the zero no-load errors of perfect flanks; flags say so), and the FMU
carries no second copy of the table (the ``.npz`` of the pythonfmu backend): libcosim unpacks
the FMU for each execution, fmpy's simulate_fmu for each run (docs/drivetrain.md, "Examples and
benchmarks"). The rebuilt table is bit for bit the written one.

Layout (little-endian; ``gear_table.h`` states the same):

* ``b"GMTABLE5"``, u32 n_phase, u32 n_mu, u32 flags, u32 header_len;
* f64 z1, base_radius1, base_radius2, base_helix_angle, path_length, torque_nominal,
  n_computed (the phases the load-sharing model computed, before resampling),
  coast_phase_offset (:mod:`gearmodel.mesh_table`);
* f64 phase[n_phase], mu[n_mu];
* f64 k_mesh, fric_n, fric_l1, fric_l2 [n_mu][n_phase] of the drive flanks;
* if flags bit 1 (:data:`HAS_COAST_ROWS`): the same four of the coast flanks over the coast phase
  (``*_coast``); without it the teeth are symmetric and the coast rows are the mirror of the
  drive rows (:func:`gearmodel.mesh_table.coast_rows`: the same k, the friction factors
  negated, exact), which the readers form;
* if flags bit 0 (:data:`HAS_NO_LOAD_TE`): f64 no_load_te, no_load_te_coast [n_mu][n_phase], the
  no-load transmission errors e_0 [m] of modified flanks; without it both are 0 (perfect
  flanks);
* what the C code does not use: f64 ste [n_mu][n_phase], ste_coast (with the coast rows only),
  contact_length[n_phase], and the table's JSON header (:meth:`MeshTable.header` with its
  ``content_hash``, UTF-8, header_len bytes);
* the SHA-256 of all preceding bytes.

References
----------
.. [1] NIST FIPS 180-4, Secure Hash Standard (2015): SHA-256.
"""
from __future__ import annotations

import hashlib
import json
import struct
import zipfile
from pathlib import Path

import numpy as np

from .mesh_table import (MAX_TABLE_BYTES, MeshTable, coast_rows, computed_phase_count, parse_table_header,
                         table_from_bytes, table_from_parts)

TABLE_FILE = "mesh_table.bin"
TABLE_MAGIC = b"GMTABLE5"
#: flags bit 0: the no-load transmission error rows are stored (else they are all 0).
HAS_NO_LOAD_TE = 1
#: flags bit 1: the coast rows are stored (else they are the mirror of the drive rows).
HAS_COAST_ROWS = 2
#: The f64 scalars after the counts, in file order.
SCALARS = ("z1", "base_radius1", "base_radius2", "base_helix_angle", "path_length", "torque_nominal",
           "n_computed", "coast_phase_offset")
#: Byte offset of the first scalar.
SCALARS_OFFSET = 24
#: The rows the C code reads, in file order (the coast ones and the no-load errors if flagged),
#: and the rows only the Python readers need.
DRIVE_ROWS = ("k_mesh", "fric_n", "fric_l1", "fric_l2")
COAST_ROWS = tuple(name + "_coast" for name in DRIVE_ROWS)
NO_LOAD_ROWS = ("no_load_te", "no_load_te_coast")
#: The drive rows that the coast rows of symmetric teeth mirror (with ste).
MIRRORED = (*DRIVE_ROWS, "ste")
#: The bounds of the native table files (this one and the 3-D model's,
#: :mod:`gearmodel.dynamics3d.table_file`), as the C readers check them: phases, friction
#: coefficients, grid points n_mu * n_phase, and the JSON header [bytes] (the paper table's is
#: about 1.6 kB).
MAX_PHASE, MAX_MU, MAX_GRID = 65536, 1024, 4_000_000
MAX_HEADER = 1 << 20
_DIGEST = 32


def grid_in_range(n_phase: int, n_mu: int, header_len: int) -> bool:
    """Whether a native table file's counts are within the formats' bounds."""
    return 2 <= n_phase <= MAX_PHASE and 1 <= n_mu <= MAX_MU and n_phase * n_mu <= MAX_GRID \
        and header_len <= MAX_HEADER


RANGES = f"2..{MAX_PHASE} phases, 1..{MAX_MU} mu, at most {MAX_GRID} grid points, a header of at most {MAX_HEADER} bytes"


def check_sealed(raw: bytes, size: int, what: str) -> None:
    """ValueError naming ``what`` unless ``raw`` has ``size`` bytes and ends with the SHA-256 of
    the bytes before it."""
    if len(raw) != size:
        raise ValueError(f"{what} has {len(raw)} bytes, expected {size} (truncated or damaged)")
    if hashlib.sha256(raw[:-_DIGEST]).digest() != raw[-_DIGEST:]:
        raise ValueError(f"{what} does not match its SHA-256 (damaged)")


def array_reader(raw: bytes, at: int):
    """``take(count, shape) -> float64 array``: the little-endian f64 arrays of ``raw`` one after
    the other from byte ``at`` (``take.at``: the byte after the last one taken)."""
    def take(count, shape):
        a = np.frombuffer(raw, dtype="<f8", count=count, offset=take.at).reshape(shape).astype(float)
        take.at += 8 * count
        return a
    take.at = at
    return take


def _same_bytes(a, b) -> bool:
    """Bit for bit equal float64 arrays (a -0.0 is not a +0.0: it would not survive the rebuild)."""
    return np.ascontiguousarray(a, dtype="<f8").tobytes() == np.ascontiguousarray(b, dtype="<f8").tobytes()


def _layout(flags: int) -> tuple:
    """The (n_mu, n_phase) rows of a file with ``flags``, in file order."""
    return (*DRIVE_ROWS, *(COAST_ROWS if flags & HAS_COAST_ROWS else ()),
            *(NO_LOAD_ROWS if flags & HAS_NO_LOAD_TE else ()),
            "ste", *(("ste_coast",) if flags & HAS_COAST_ROWS else ()))


def raw_scalars(table: MeshTable) -> bytes:
    """The eight f64 gear scalars of the file (:data:`SCALARS`) of ``table``."""
    values = {**{k: float(table.scalars[k]) for k in SCALARS if k != "n_computed"},
              "n_computed": float(computed_phase_count(table))}
    return struct.pack("<8d", *(values[k] for k in SCALARS))


def native_table_bytes(table: MeshTable) -> bytes:
    """``table`` in the native format (module docstring)."""
    mirror = coast_rows({name: getattr(table, name) for name in MIRRORED})
    flags = (0 if all(_same_bytes(getattr(table, name), np.zeros(table.k_mesh.shape)) for name in NO_LOAD_ROWS)
             else HAS_NO_LOAD_TE)
    if not all(_same_bytes(getattr(table, name), row) for name, row in mirror.items()):
        flags |= HAS_COAST_ROWS
    header = table.header()
    header["content_hash"] = table.content_hash
    meta = json.dumps(header, sort_keys=True).encode()
    if len(meta) > MAX_HEADER:
        raise ValueError(f"the table's JSON header has {len(meta)} bytes; the format allows at most {MAX_HEADER}")
    body = [TABLE_MAGIC, struct.pack("<IIII", table.phase.size, table.mu.size, flags, len(meta)), raw_scalars(table)]
    rows = ("phase", "mu", *_layout(flags), "contact_length")
    body += [np.ascontiguousarray(getattr(table, name), dtype="<f8").tobytes() for name in rows]
    body.append(meta)
    data = b"".join(body)
    return data + hashlib.sha256(data).digest()


def table_from_native_bytes(raw: bytes, source: str = TABLE_FILE, expected_hash: str | None = None) -> MeshTable:
    """Rebuild the :class:`MeshTable` from a native table file's bytes; ``ValueError`` for
    another format, a wrong size, a SHA-256 mismatch (damaged), or a content hash that differs
    from the header's or from ``expected_hash``."""
    raw = bytes(raw)
    if len(raw) < SCALARS_OFFSET + _DIGEST or raw[:8] != TABLE_MAGIC:
        raise ValueError(f"mesh table {source!r} is not a gearmodel native mesh table (format {TABLE_MAGIC.decode()})")
    n_phase, n_mu, flags, header_len = struct.unpack_from("<IIII", raw, 8)
    if not grid_in_range(n_phase, n_mu, header_len) or flags & ~(HAS_NO_LOAD_TE | HAS_COAST_ROWS):
        raise ValueError(f"mesh table {source!r}: n_phase={n_phase}, n_mu={n_mu}, flags={flags}, "
                         f"header_len={header_len} are outside the format's ranges ({RANGES}, flags "
                         f"{HAS_NO_LOAD_TE | HAS_COAST_ROWS} at most)")
    rows = _layout(flags)
    size = SCALARS_OFFSET + 8 * (len(SCALARS) + 2 * n_phase + n_mu + len(rows) * n_mu * n_phase) + header_len + _DIGEST
    check_sealed(raw, size, f"mesh table {source!r}")
    take = array_reader(raw, SCALARS_OFFSET + 8 * len(SCALARS))
    grid = (n_mu, n_phase)
    data = {"phase": take(n_phase, (n_phase,)), "mu": take(n_mu, (n_mu,))}
    data.update({name: take(n_mu * n_phase, grid) for name in rows})
    data["contact_length"] = take(n_phase, (n_phase,))
    if not flags & HAS_NO_LOAD_TE:
        data.update({name: np.zeros(grid) for name in NO_LOAD_ROWS})
    if not flags & HAS_COAST_ROWS:
        data.update(coast_rows({name: data[name] for name in MIRRORED}))
    header = parse_table_header(raw[take.at:take.at + header_len], f"mesh table {source!r}")
    table = table_from_parts(header, data, source, expected_hash)
    # the C reader's gear scalars are those of the table (the content hash covers the header's)
    check_scalars(raw, SCALARS_OFFSET, raw_scalars(table), SCALARS, f"mesh table {source!r}")
    return table


def check_scalars(raw: bytes, offset: int, expected: bytes, names, what: str) -> None:
    """ValueError naming ``what`` and the scalars ``names`` whose f64 at ``offset`` of ``raw``
    differ from ``expected`` (compared as bytes: a -0.0 is not a 0.0 to the C reader's bits)."""
    bad = [k for i, k in enumerate(names) if raw[offset + 8 * i:offset + 8 * i + 8] != expected[8 * i:8 * i + 8]]
    if bad:
        raise ValueError(f"{what}: the binary gear scalars {bad} differ from the table's")


def resource_reader(fmu):
    """``read_resource(name) -> bytes`` for :func:`fmu_table`: a file of the ``resources/`` of an
    FMU, given as its open ``zipfile.ZipFile`` or its unpacked folder; a file larger than
    :data:`gearmodel.mesh_table.MAX_TABLE_BYTES` is refused (ValueError) before it is read."""
    def size_checked(name, size):
        if size > MAX_TABLE_BYTES:
            raise ValueError(f"resources/{name} has {size} bytes, more than any table ({MAX_TABLE_BYTES} at most)")

    if isinstance(fmu, zipfile.ZipFile):
        def read_member(name):
            size_checked(name, fmu.getinfo(f"resources/{name}").file_size)
            return fmu.read(f"resources/{name}")
        return read_member

    def read_file(name):
        path = Path(fmu) / "resources" / name
        size_checked(name, path.stat().st_size)
        return path.read_bytes()
    return read_file


def fmu_table(info: dict, read_resource, what: str) -> MeshTable:
    """The mesh table of a built HelicalGearPair FMU (either backend) from its build information
    ``info`` (``resources/gearpair_build.json``) and ``read_resource(name) -> bytes`` (a file of
    its ``resources/``): ``table_file`` must be a plain file name inside resources/ (as the
    slave checks it), the table is read in its format (native or ``.npz``) and checked against
    the build's ``table_hash``. ``what`` names the FMU in the errors."""
    table_file = info.get("table_file") if isinstance(info, dict) else None
    if not (isinstance(table_file, str) and table_file not in ("", ".", "..")
            and not any(c in table_file for c in "/\\\0")):
        raise ValueError(f"{what}: table_file={table_file!r} in its build information is not a plain file name "
                         "inside resources/")
    expected = info.get("table_hash")
    if not isinstance(expected, str):
        raise ValueError(f"{what}: table_hash={expected!r} in its build information is not a content hash")
    source = f"{what}: resources/{table_file}"
    try:
        raw = read_resource(table_file)
    except (OSError, KeyError, ValueError) as exc:   # a missing member (zipfile: KeyError) or file, too large
        raise ValueError(f"mesh table {source!r} cannot be read: {exc}") from None
    if raw[:7] == TABLE_MAGIC[:7]:
        return table_from_native_bytes(raw, source, expected_hash=expected)
    return table_from_bytes(raw, source=source, expected_hash=expected)
