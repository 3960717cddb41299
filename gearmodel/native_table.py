"""The gear pair's mesh table as the native FMU carries it: ``resources/mesh_table.bin``.

One file serves both readers of a native FMU's table: the C model unit
(``fmu_src/native/gear_table.c``), which checks its size, its SHA-256 and its values before
use, and the Python tools that need the FMU's own :class:`~gearmodel.mesh_table.MeshTable`
(:func:`gearmodel.drivetrain.gear_info`, :mod:`gearmodel.sweep_fmu`), which rebuild the table
losslessly from it and check its content hash. A second copy of the table in the FMU (the
``.npz`` of the pythonfmu backend) would double what every importer unpacks at every
instantiation; libcosim does that for each execution (docs/drivetrain.md, "Examples and
benchmarks").

Layout (little-endian; ``gear_table.h`` states the same):

* ``b"GMTABLE5"``, u32 n_phase, u32 n_mu, u32 flags, u32 header_len;
* f64 z1, base_radius1, base_radius2, base_helix_angle, path_length, torque_nominal,
  n_computed (the phases the load-sharing model computed, before resampling),
  coast_phase_offset (:mod:`gearmodel.mesh_table`);
* f64 phase[n_phase], mu[n_mu];
* f64 k_mesh, fric_n, fric_l1, fric_l2 [n_mu][n_phase] of the drive flanks, then the same four
  of the coast flanks over the coast phase (``*_coast``);
* if flags bit 0 (:data:`HAS_NO_LOAD_TE`): f64 no_load_te, no_load_te_coast [n_mu][n_phase], the
  no-load transmission errors e_0 [m] of modified flanks; without it both are 0 (perfect
  flanks: every byte zero, so the rebuilt table is bit-identical);
* what the C code does not use: f64 ste, ste_coast [n_mu][n_phase], contact_length[n_phase],
  and the table's JSON header (:meth:`MeshTable.header` with its ``content_hash``, UTF-8,
  header_len bytes);
* the SHA-256 of all preceding bytes.

References
----------
.. [1] NIST FIPS 180-4, Secure Hash Standard (2015): SHA-256.
"""
from __future__ import annotations

import hashlib
import json
import struct

import numpy as np

from .mesh_table import MeshTable, computed_phase_count, table_from_bytes, table_from_parts

TABLE_FILE = "mesh_table.bin"
TABLE_MAGIC = b"GMTABLE5"
#: flags bit 0: the no-load transmission error rows are stored (else they are all 0).
HAS_NO_LOAD_TE = 1
#: The f64 scalars after the counts, in file order.
SCALARS = ("z1", "base_radius1", "base_radius2", "base_helix_angle", "path_length", "torque_nominal",
           "n_computed", "coast_phase_offset")
#: Byte offset of the first scalar.
SCALARS_OFFSET = 24
#: The rows the C code reads, in file order, and the rows only the Python readers need.
C_ROWS = ("k_mesh", "fric_n", "fric_l1", "fric_l2", "k_mesh_coast", "fric_n_coast", "fric_l1_coast",
          "fric_l2_coast")
NO_LOAD_ROWS = ("no_load_te", "no_load_te_coast")
PYTHON_ROWS = ("ste", "ste_coast")
#: The largest JSON header the readers accept [bytes] (the paper table's is about 1.6 kB).
MAX_HEADER = 1 << 20
_DIGEST = 32


def _all_zero(a: np.ndarray) -> bool:
    """Every byte of the float64 array zero (+0.0 only: -0.0 would not survive the rebuild)."""
    return not np.ascontiguousarray(a, dtype="<f8").view(np.uint64).any()


def native_table_bytes(table: MeshTable) -> bytes:
    """``table`` in the native format (module docstring)."""
    sc = table.scalars
    has_e0 = not all(_all_zero(getattr(table, name)) for name in NO_LOAD_ROWS)
    header = table.header()
    header["content_hash"] = table.content_hash
    meta = json.dumps(header, sort_keys=True).encode()
    values = {**{k: float(sc[k]) for k in SCALARS if k != "n_computed"},
              "n_computed": float(computed_phase_count(table))}
    body = [TABLE_MAGIC, struct.pack("<IIII", table.phase.size, table.mu.size, HAS_NO_LOAD_TE if has_e0 else 0,
                                     len(meta)),
            struct.pack("<8d", *(values[k] for k in SCALARS))]
    rows = ("phase", "mu", *C_ROWS, *(NO_LOAD_ROWS if has_e0 else ()), *PYTHON_ROWS, "contact_length")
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
    if not (2 <= n_phase <= 65536 and 1 <= n_mu <= 1024) or flags & ~HAS_NO_LOAD_TE or header_len > MAX_HEADER:
        raise ValueError(f"mesh table {source!r}: n_phase={n_phase}, n_mu={n_mu}, flags={flags}, "
                         f"header_len={header_len} are outside the format's ranges")
    n_rows = len(C_ROWS) + len(PYTHON_ROWS) + (len(NO_LOAD_ROWS) if flags & HAS_NO_LOAD_TE else 0)
    size = SCALARS_OFFSET + 8 * (len(SCALARS) + 2 * n_phase + n_mu + n_rows * n_mu * n_phase) + header_len + _DIGEST
    if len(raw) != size:
        raise ValueError(f"mesh table {source!r} has {len(raw)} bytes, expected {size} (truncated or damaged)")
    if hashlib.sha256(raw[:-_DIGEST]).digest() != raw[-_DIGEST:]:
        raise ValueError(f"mesh table {source!r} does not match its SHA-256 (damaged)")
    at = SCALARS_OFFSET + 8 * len(SCALARS)

    def take(count, shape):
        nonlocal at
        a = np.frombuffer(raw, dtype="<f8", count=count, offset=at).reshape(shape).astype(float)
        at += 8 * count
        return a

    grid = (n_mu, n_phase)
    data = {"phase": take(n_phase, (n_phase,)), "mu": take(n_mu, (n_mu,))}
    data.update({name: take(n_mu * n_phase, grid) for name in C_ROWS})
    if flags & HAS_NO_LOAD_TE:
        data.update({name: take(n_mu * n_phase, grid) for name in NO_LOAD_ROWS})
    else:
        data.update({name: np.zeros(grid) for name in NO_LOAD_ROWS})
    data.update({name: take(n_mu * n_phase, grid) for name in PYTHON_ROWS})
    data["contact_length"] = take(n_phase, (n_phase,))
    try:
        header = json.loads(raw[at:at + header_len].decode())
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"mesh table {source!r} has a corrupt header: {exc}") from None
    if not isinstance(header, dict):
        raise ValueError(f"mesh table {source!r} has a corrupt header: not a JSON object")
    return table_from_parts(header, data, source, expected_hash)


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
    raw = read_resource(table_file)
    source = f"{what}: resources/{table_file}"
    if raw[:7] == TABLE_MAGIC[:7]:
        return table_from_native_bytes(raw, source, expected_hash=expected)
    return table_from_bytes(raw, source=source, expected_hash=expected)
