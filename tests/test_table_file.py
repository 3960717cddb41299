"""Mesh-table file: round trip, self-description, rejection of corrupt or mismatched files, the FMU
build's table cache (the ``table`` command: tests/test_cli.py)."""
import io
import json
import zipfile

import numpy as np
import pytest

from gearmodel.load_sharing import MeshOptions
from gearmodel.mesh_table import FORMAT_VERSION, load_table, mesh_stiffness_table, save_table, table_from_bytes


@pytest.fixture(scope="module")
def saved(tmp_path_factory):
    table = mesh_stiffness_table(options=MeshOptions(n_phase=64, mu_grid=(0.0, 0.1, 0.2)))
    path = tmp_path_factory.mktemp("tab") / "table.npz"
    digest = save_table(table, path)
    return table, path, digest


def test_round_trip_is_exact(saved):
    table, path, digest = saved
    back = load_table(path, expected_hash=digest)
    for name, arr in table.arrays().items():
        np.testing.assert_array_equal(getattr(back, name), arr)
    assert back.scalars == table.scalars and back.gear == table.gear and back.options == table.options
    assert back.content_hash == digest


def test_file_is_self_describing_without_pickle(saved):
    _, path, digest = saved
    with np.load(path, allow_pickle=False) as npz:
        header = json.loads(bytes(npz["meta"]).decode())
        assert all(npz[k].dtype != object for k in npz.files)
    assert header["format_version"] == FORMAT_VERSION
    assert header["units"]["k_mesh"] == "N/m"
    assert header["gear"]["z1"] == 31 and header["options"]["n_phase"] == 64
    assert header["content_hash"] == digest


def test_lookup_interpolates_and_refuses_extrapolation(saved):
    table, _, _ = saved
    # At grid nodes the lookup returns the stored values; between mu rows it is linear.
    got = table.lookup(table.phase[5], 0.1)["k_mesh"]
    assert got == pytest.approx(table.k_mesh[1, 5], rel=1e-14)
    mid = table.lookup(table.phase[5], 0.15)["k_mesh"]
    assert mid == pytest.approx(0.5 * (table.k_mesh[1, 5] + table.k_mesh[2, 5]), rel=1e-14)
    # Periodic in phase.
    assert table.lookup(1.0 + table.phase[3], 0.0)["k_mesh"] == pytest.approx(table.k_mesh[0, 3], rel=1e-14)
    with pytest.raises(ValueError, match=r"mu=0.3 is outside the table's range \[0, 0.2\]"):
        table.lookup(0.0, 0.3)


def _raw(path):
    return path.read_bytes()


def test_truncated_file_rejected(saved):
    _, path, _ = saved
    raw = _raw(path)
    with pytest.raises(ValueError, match="truncated or corrupt"):
        table_from_bytes(raw[: len(raw) // 2])


def test_modified_array_rejected(saved, tmp_path):
    _, path, _ = saved
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k].copy() for k in npz.files}
    data["k_mesh"][0, 0] *= 1.0001
    bad = tmp_path / "bad.npz"
    np.savez(bad, **data)
    with pytest.raises(ValueError, match="is corrupt: content hash"):
        load_table(bad)


def test_flipped_byte_rejected(saved):
    _, path, _ = saved
    raw = bytearray(_raw(path))
    raw[len(raw) // 3] ^= 0xFF
    with pytest.raises(ValueError):
        table_from_bytes(bytes(raw))


def test_wrong_version_and_foreign_files_rejected(saved, tmp_path):
    _, path, _ = saved
    with np.load(path, allow_pickle=False) as npz:
        data = {k: npz[k].copy() for k in npz.files}
    header = json.loads(bytes(data["meta"]).decode())
    header["format_version"] = 99
    data["meta"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    other = tmp_path / "v99.npz"
    np.savez(other, **data)
    with pytest.raises(ValueError, match="format_version 99 is not supported"):
        load_table(other)
    plain = tmp_path / "plain.npz"
    np.savez(plain, x=np.zeros(3))
    with pytest.raises(ValueError, match="no 'meta' header"):
        load_table(plain)
    with pytest.raises(ValueError, match="cannot be read"):
        load_table(tmp_path / "missing.npz")


def test_pickled_payload_rejected(tmp_path):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        arr = io.BytesIO()
        np.save(arr, np.array([{"a": 1}], dtype=object), allow_pickle=True)
        zf.writestr("meta.npy", arr.getvalue())
    with pytest.raises(ValueError):
        table_from_bytes(buf.getvalue())


def test_mismatched_expected_hash(saved):
    _, path, digest = saved
    with pytest.raises(ValueError, match="mismatched table"):
        load_table(path, expected_hash="0" * 64)


def test_table_arrays_are_read_only(saved):
    table, _, digest = saved
    with pytest.raises(ValueError):
        table.k_mesh[0, 0] = 1.0
    assert table.content_hash == digest


# ---------------------------------------------------------------------------- the FMU build's table cache
def _cache_file(cache):
    files = sorted(cache.glob("mesh_table_*.npz"))
    assert len(files) == 1
    return files[0]


def _doubled(table):
    """The same table with k_mesh doubled and a recomputed content hash (self-consistent)."""
    import dataclasses
    return dataclasses.replace(table, k_mesh=2.0 * table.k_mesh)


def test_table_cache_ignores_a_planted_table_in_a_shared_directory(tmp_path):
    """A cache directory others can write to is never read: a self-consistent table planted
    there under the cache key is not bundled."""
    from gearmodel.fmu_build import FmuConfig, mesh_table_for
    config = FmuConfig.from_dict({"table": {"n_phase": 32, "n_slices": 8}})
    cache = tmp_path / "cache"
    honest = mesh_table_for(config, cache)
    save_table(_doubled(honest), _cache_file(cache))          # planted under the same name
    cache.chmod(0o777)                                         # a shared, world-writable directory
    again = mesh_table_for(config, cache)
    np.testing.assert_array_equal(again.k_mesh, honest.k_mesh)


def test_table_cache_checks_that_the_cached_table_is_the_requested_one(tmp_path):
    """In a private directory a file under the key that records another gear set or other
    options is rebuilt, not used."""
    from gearmodel.fmu_build import FmuConfig, mesh_table_for
    config = FmuConfig.from_dict({"table": {"n_phase": 32, "n_slices": 8}})
    other = FmuConfig.from_dict({"table": {"n_phase": 32, "n_slices": 16}})
    cache = tmp_path / "cache"
    honest = mesh_table_for(config, cache)
    assert oct(cache.stat().st_mode & 0o777) == "0o700"
    wrong = mesh_table_for(other, tmp_path / "elsewhere")
    save_table(wrong, _cache_file(cache))                      # another request's table under the key
    again = mesh_table_for(config, cache)
    assert again.content_hash == honest.content_hash
