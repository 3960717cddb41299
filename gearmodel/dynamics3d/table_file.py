"""Files of the 3-D mesh table (:class:`MeshTable3D`): a hashed ``.npz`` (no pickle) for the
library and the pythonfmu FMU, and the little-endian binary the native FMU reads.

The content hash is SHA-256 over the canonical JSON header (scalars, gear, options) and the
arrays' little-endian float64 bytes with their names and shapes, the scheme of
:mod:`gearmodel.mesh_table`. A file is read only if its stored hash matches its content
(and, when given, the expected hash of the build).

Native layout (``mesh_table_3d.bin``, the native FMU's only copy of the table: read by
fmu_src/native/helical_gear_pair_3d.c with bounds checks, and by :func:`table_from_native_bytes_3d`,
which rebuilds the table bit for bit): b"GMTAB3D2", u32 n_phase, u32 n_mu, u32 header_len,
f64 scalars (:data:`NATIVE_SCALARS`), f64 phase[n_phase], f64 mu[n_mu], f64 (n_mu, n_phase)
arrays in the order of :data:`gearmodel.dynamics3d.table3d.GRID_ARRAYS`, the table's JSON header
with its content hash (UTF-8, header_len bytes; not read by the C code), then the SHA-256 of all
preceding bytes (also compiled into the FMU's binary).
"""
from __future__ import annotations

import hashlib
import io
import json
import struct
import zipfile

import numpy as np

from ..mesh_table import content_hash_of, parse_table_header, read_table_file, verify_content_hash, write_npz_atomic
from .table3d import GRID_ARRAYS, MeshTable3D

NATIVE_MAGIC = b"GMTAB3D2"
#: Bytes before the scalars (magic and three u32); the bounds are those of the 6-DOF native
#: table (:mod:`gearmodel.native_table`, imported by the native functions below only: the
#: pythonfmu FMU, which bundles this module, reads the .npz).
NATIVE_SCALARS_OFFSET = 20
#: The scalars the native unit reads, in this order.
NATIVE_SCALARS = ("z1", "base_radius1", "base_radius2", "base_helix_angle", "path_length", "torque_nominal",
                  "face_width")
FORMAT = "gearmodel-mesh-table-3d/1"


def _header(table: MeshTable3D) -> dict:
    return {"format": FORMAT, "scalars": {k: float(v) for k, v in table.scalars.items()}, "gear": table.gear,
            "options": table.options}


def _arrays(table: MeshTable3D) -> dict:
    return {"phase": table.phase, "mu": table.mu, **{n: getattr(table, n) for n in GRID_ARRAYS}}


def table_hash(table: MeshTable3D) -> str:
    """The content hash of ``table`` (module docstring)."""
    return content_hash_of(_header(table), _arrays(table))


def save_table_3d(table: MeshTable3D, path) -> str:
    """Write ``table`` to ``path`` (.npz, no pickle) atomically; return its content hash."""
    header = _header(table)
    arrays = _arrays(table)
    digest = content_hash_of(header, arrays)
    header["content_hash"] = digest
    write_npz_atomic(path, header, arrays)
    return digest


def load_table_3d(path, expected_hash: str | None = None) -> MeshTable3D:
    """Read a table written by :func:`save_table_3d`. ValueError for a file that is not
    one, is corrupt (hash mismatch) or whose hash differs from ``expected_hash``."""
    path, raw = read_table_file(path, "3-D mesh table")
    try:
        with np.load(io.BytesIO(raw), allow_pickle=False) as z:
            data = {k: np.array(z[k]) for k in z.files}
        meta = bytes(data.pop("meta"))
    except (ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise ValueError(f"3-D mesh table {path!r} cannot be read: {exc}") from None
    header = parse_table_header(meta, f"3-D mesh table {path!r}")
    if header.get("format") != FORMAT:
        raise ValueError(f"3-D mesh table {path!r} is not of format {FORMAT}")
    stored = header.pop("content_hash", None)
    if set(data) != {"phase", "mu", *GRID_ARRAYS}:
        raise ValueError(f"3-D mesh table {path!r}: arrays {sorted(data)} are not those of the format")
    verify_content_hash(header, data, stored, expected_hash, f"3-D mesh table {path!r}")
    return MeshTable3D(scalars=header["scalars"], gear=header["gear"], options=header["options"], **data)


def native_table_bytes_3d(table: MeshTable3D) -> bytes:
    """``table`` in the native layout (module docstring), its SHA-256 appended."""
    from ..native_table import MAX_HEADER
    header = _header(table)
    header["content_hash"] = content_hash_of(header, _arrays(table))
    meta = json.dumps(header, sort_keys=True, separators=(",", ":")).encode()
    if len(meta) > MAX_HEADER:
        raise ValueError(f"the 3-D table's JSON header has {len(meta)} bytes; the format allows at most {MAX_HEADER}")
    body = [NATIVE_MAGIC, struct.pack("<III", table.phase.size, table.mu.size, len(meta)), _native_scalars(table)]
    for a in (table.phase, table.mu, *(getattr(table, n) for n in GRID_ARRAYS)):
        body.append(np.ascontiguousarray(a, dtype="<f8").tobytes())
    body.append(meta)
    data = b"".join(body)
    return data + hashlib.sha256(data).digest()


def _native_scalars(table: MeshTable3D) -> bytes:
    """The scalars the C unit reads (:data:`NATIVE_SCALARS`), little-endian float64; KeyError,
    TypeError or ValueError if the table lacks one or it is not a number."""
    return struct.pack(f"<{len(NATIVE_SCALARS)}d", *(float(table.scalars[k]) for k in NATIVE_SCALARS))


def table_from_native_bytes_3d(raw: bytes, source: str = "mesh_table_3d.bin",
                               expected_hash: str | None = None) -> MeshTable3D:
    """Rebuild the :class:`MeshTable3D` from a native table file's bytes (bit for bit the
    written one); ``ValueError`` for another format, a wrong size, a SHA-256 mismatch
    (damaged), a content hash that differs from the header's or from ``expected_hash``, or
    binary scalars that are not the header's."""
    from ..native_table import _DIGEST, RANGES, array_reader, check_scalars, check_sealed, grid_in_range
    raw = bytes(raw)
    if len(raw) < NATIVE_SCALARS_OFFSET + _DIGEST or raw[:8] != NATIVE_MAGIC:
        raise ValueError(f"3-D mesh table {source!r} is not a gearmodel native 3-D mesh table "
                         f"(format {NATIVE_MAGIC.decode()})")
    n_phase, n_mu, header_len = struct.unpack_from("<III", raw, 8)
    if not grid_in_range(n_phase, n_mu, header_len):
        raise ValueError(f"3-D mesh table {source!r}: n_phase={n_phase}, n_mu={n_mu}, header_len={header_len} are "
                         f"outside the format's ranges ({RANGES})")
    grid = n_mu * n_phase
    size = NATIVE_SCALARS_OFFSET + 8 * (len(NATIVE_SCALARS) + n_phase + n_mu + len(GRID_ARRAYS) * grid) \
        + header_len + _DIGEST
    check_sealed(raw, size, f"3-D mesh table {source!r}")
    take = array_reader(raw, NATIVE_SCALARS_OFFSET + 8 * len(NATIVE_SCALARS))
    data = {"phase": take(n_phase, (n_phase,)), "mu": take(n_mu, (n_mu,))}
    data.update({name: take(grid, (n_mu, n_phase)) for name in GRID_ARRAYS})
    header = parse_table_header(raw[take.at:take.at + header_len], f"3-D mesh table {source!r}")
    if header.get("format") != FORMAT:
        raise ValueError(f"3-D mesh table {source!r} has a corrupt header: not a {FORMAT} header")
    stored = header.pop("content_hash", None)
    verify_content_hash(header, data, stored, expected_hash, f"3-D mesh table {source!r}")
    table = MeshTable3D(scalars=header["scalars"], gear=header["gear"], options=header["options"], **data)
    # the C reader's scalars are the table's (the content hash covers the header's)
    try:
        written = _native_scalars(table)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"3-D mesh table {source!r}: its header lacks a number the C unit reads: {exc!r}") from None
    check_scalars(raw, NATIVE_SCALARS_OFFSET, written, NATIVE_SCALARS, f"3-D mesh table {source!r}")
    return table


def load_native_table_3d(path, expected_hash: str | None = None) -> MeshTable3D:
    """:func:`table_from_native_bytes_3d` of the file ``path``; ``ValueError`` if it cannot be read."""
    path, raw = read_table_file(path, "3-D mesh table")
    return table_from_native_bytes_3d(raw, path, expected_hash)
