"""The native FMU's mesh-table file (gearmodel.native_table): the one table both the C model
unit and the Python tools read. Exact round trips (the rebuilt table's content hash is the
build's), the size the format states, and damaged or foreign files refused. The C reader's side
of the same files: tests/test_fmu_native_c.py and the conformance program."""
import dataclasses
import hashlib
import json
import struct
import zipfile

import numpy as np
import pytest

from gearmodel import native_table as nt
from gearmodel.load_sharing import MeshOptions
from gearmodel.mesh_table import mesh_stiffness_table


@pytest.fixture(scope="module")
def table():
    return mesh_stiffness_table(options=MeshOptions(n_phase=64, mu_grid=(0.0, 0.1, 0.2)))


def _size(n_phase, n_mu, rows, header_len):
    """The file size the layout of the module docstring gives (counted here, not by the writer)."""
    return 24 + 8 * (8 + 2 * n_phase + n_mu + rows * n_mu * n_phase) + header_len + 32


def _assert_same(back, table):
    for name, arr in table.arrays().items():
        a, b = np.asarray(getattr(back, name)), np.asarray(arr)
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), name   # bit for bit (signs of zeros too)
    assert back.scalars == table.scalars and back.gear == table.gear and back.options == table.options
    assert back.content_hash == table.content_hash


def test_symmetric_perfect_flanks_round_trip_exactly_without_the_coast_and_zero_rows(table):
    raw = nt.native_table_bytes(table)
    n_phase, n_mu, flags, header_len = struct.unpack_from("<IIII", raw, 8)
    assert raw[:8] == b"GMTABLE5" and (n_phase, n_mu, flags) == (64, 3, 0)
    assert len(raw) == _size(64, 3, 4 + 1, header_len)   # the 4 drive rows for C and ste: no coast, no e_0 rows
    assert hashlib.sha256(raw[:-32]).digest() == raw[-32:]
    header = json.loads(raw[-32 - header_len:-32].decode())
    assert header["content_hash"] == table.content_hash and header["gear"]["z1"] == 31
    _assert_same(nt.table_from_native_bytes(raw, expected_hash=table.content_hash), table)


@pytest.mark.parametrize("e0", ["ripple", "negative zero"])
def test_no_load_errors_are_stored_when_any_byte_is_not_zero(table, e0):
    """Modified flanks (a no-load error ripple) store both e_0 rows; so does an all -0.0 row,
    which is numerically zero but would come back as +0.0 (another content hash)."""
    shape = table.k_mesh.shape
    if e0 == "ripple":
        row = 2e-6 * np.sin(2 * np.pi * np.arange(shape[1]) / shape[1]) * np.ones((shape[0], 1))
    else:
        row = np.full(shape, -0.0)
    modified = dataclasses.replace(table, no_load_te=row, no_load_te_coast=row[:, ::-1].copy())
    raw = nt.native_table_bytes(modified)
    _, _, flags, header_len = struct.unpack_from("<IIII", raw, 8)
    assert flags == nt.HAS_NO_LOAD_TE and len(raw) == _size(64, 3, 4 + 2 + 1, header_len)
    _assert_same(nt.table_from_native_bytes(raw), modified)


@pytest.mark.parametrize("change", ["k_mesh_coast", "fric_n_coast", "ste_coast", "negative zero"])
def test_coast_rows_are_stored_unless_they_are_the_exact_mirror(table, change):
    """Asymmetric teeth (any coast row other than coast_rows of the drive rows, in one bit: a
    fric_n_coast of +0.0 where the mirror of fric_n = 0.0 is -0.0) store the four coast rows for
    C and ste_coast; the rebuilt table is the written one."""
    coast = {name: np.array(getattr(table, name)) for name in
             ("k_mesh_coast", "ste_coast", "fric_n_coast", "fric_l1_coast", "fric_l2_coast")}
    if change == "negative zero":
        fric_n = np.array(table.fric_n)
        fric_n[0, :] = 0.0                      # mu = 0: no friction; its mirror is -0.0
        coast["fric_n_coast"][0, :] = 0.0
        modified = dataclasses.replace(table, fric_n=fric_n, **coast)
    else:
        coast[change] *= 1.01
        modified = dataclasses.replace(table, **coast)
    raw = nt.native_table_bytes(modified)
    _, _, flags, header_len = struct.unpack_from("<IIII", raw, 8)
    assert flags == nt.HAS_COAST_ROWS and len(raw) == _size(64, 3, 4 + 4 + 2, header_len)
    _assert_same(nt.table_from_native_bytes(raw), modified)


def _resealed(raw: bytes, at: int, fmt: str, value) -> bytes:
    data = bytearray(raw)
    struct.pack_into(fmt, data, at, value)
    data[-32:] = hashlib.sha256(bytes(data[:-32])).digest()
    return bytes(data)


def test_damaged_or_foreign_files_are_refused(table):
    raw = nt.native_table_bytes(table)
    flipped = bytearray(raw)
    flipped[len(raw) // 2] ^= 0x10
    cases = [
        (raw[:-1], "expected"),                                      # truncated
        (raw + b"\0", "expected"),                                   # one byte appended
        (bytes(flipped), "does not match its SHA-256"),             # a byte changed, the seal not
        (b"GMTABLE4" + raw[8:], "not a gearmodel native mesh table"),
        (b"PK\3\4" + raw[4:], "not a gearmodel native mesh table"),
        (_resealed(raw, 16, "<I", 4), "outside the format's ranges"),          # unknown flag
        (_resealed(raw, 20, "<I", nt.MAX_HEADER + 1), "outside the format's ranges"),
        (_resealed(raw, 8, "<I", 1), "outside the format's ranges"),           # one phase
        (_resealed(raw, 16, "<I", 1), "expected"),                   # claims e_0 rows it lacks
        (_resealed(raw, 16, "<I", 2), "expected"),                   # claims coast rows it lacks
        (_resealed(raw, nt.SCALARS_OFFSET, "<d", 32.0), r"binary gear scalars \['z1'\]"),   # not the header's z1
    ]
    for data, message in cases:
        with pytest.raises(ValueError, match=message):
            nt.table_from_native_bytes(data)
    with pytest.raises(ValueError, match="expected 0123456789ab"):
        nt.table_from_native_bytes(raw, expected_hash="0123456789ab" + "0" * 52)
    # a resealed change of an array: the SHA-256 is right, the header's content hash is not
    forged = _resealed(raw, nt.SCALARS_OFFSET + 8 * (len(nt.SCALARS) + 64 + 3), "<d", 1.0)
    with pytest.raises(ValueError, match="corrupt: content hash"):
        nt.table_from_native_bytes(forged)


def test_a_negative_zero_in_the_binary_scalars_is_refused(table):
    """The C reader takes the binary scalars' bits: a -0.0 where the header has 0.0 is a
    different file, refused as a forged scalar (the comparison is by bytes, not by value)."""
    zero = dataclasses.replace(table, scalars={**table.scalars, "coast_phase_offset": 0.0})
    raw = nt.native_table_bytes(zero)
    _assert_same(nt.table_from_native_bytes(raw), zero)
    at = nt.SCALARS_OFFSET + 8 * nt.SCALARS.index("coast_phase_offset")
    with pytest.raises(ValueError, match=r"binary gear scalars \['coast_phase_offset'\]"):
        nt.table_from_native_bytes(_resealed(raw, at, "<d", -0.0))


def test_table_files_larger_than_any_table_are_refused_before_reading(table, tmp_path, monkeypatch):
    """The readers look at a file's (or an FMU member's) size before they read it: above
    MAX_TABLE_BYTES it is refused with its size named (the bound lowered here to the size of
    a real table file less one byte)."""
    from gearmodel import mesh_table

    raw = nt.native_table_bytes(table)
    path = tmp_path / "resources" / nt.TABLE_FILE
    path.parent.mkdir()
    path.write_bytes(raw)
    with zipfile.ZipFile(tmp_path / "t.fmu", "w") as zf:
        zf.write(path, f"resources/{nt.TABLE_FILE}")
    assert nt.resource_reader(tmp_path)(nt.TABLE_FILE) == raw
    monkeypatch.setattr(mesh_table, "MAX_TABLE_BYTES", len(raw) - 1)
    monkeypatch.setattr(nt, "MAX_TABLE_BYTES", len(raw) - 1)
    with pytest.raises(ValueError, match=f"has {len(raw)} bytes"):
        mesh_table.read_table_file(path, "mesh table")
    with pytest.raises(ValueError, match=f"has {len(raw)} bytes"):
        nt.resource_reader(tmp_path)(nt.TABLE_FILE)
    with zipfile.ZipFile(tmp_path / "t.fmu") as zf, pytest.raises(ValueError, match=f"has {len(raw)} bytes"):
        nt.resource_reader(zf)(nt.TABLE_FILE)


def test_native_fmu_carries_one_table_that_both_readers_take(native_fmu):
    """The native FMU ships resources/mesh_table.bin alone (no .npz copy); the Python readers'
    fmu_table rebuilds from it the table whose content hash the build recorded."""
    with zipfile.ZipFile(native_fmu) as zf:
        resources = sorted(n for n in zf.namelist() if n.startswith("resources/"))
        info = json.loads(zf.read("resources/gearpair_build.json"))
        rebuilt = nt.fmu_table(info, lambda name: zf.read(f"resources/{name}"), "HelicalGearPair.fmu")
        raw = zf.read("resources/mesh_table.bin")
    assert resources == ["resources/gearpair_build.json", "resources/mesh_table.bin"]
    assert info["table_file"] == "mesh_table.bin" and rebuilt.content_hash == info["table_hash"]
    assert hashlib.sha256(raw[:-32]).hexdigest() == info["native_table_sha256"]
    for bad, message in (({**info, "table_file": "../mesh_table.bin"}, "not a plain file name"),
                         ({**info, "table_hash": None}, "not a content hash")):
        with pytest.raises(ValueError, match=message):
            nt.fmu_table(bad, lambda name: raw, "HelicalGearPair.fmu")

    def missing(name):
        raise KeyError(f"There is no item named 'resources/{name}' in the archive")
    with pytest.raises(ValueError, match="mesh_table.bin' cannot be read"):
        nt.fmu_table(info, missing, "HelicalGearPair.fmu")
