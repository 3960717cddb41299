"""The gear FMU of a sweep, unpacked and read once per process and checked at every use, and
libcosim as the master of one operating point.

A sweep runs many points of one ``HelicalGearPair`` FMU. Each process (a serial sweep's, every
Dask worker) keeps, keyed by the SHA-256 of the FMU's bytes (:func:`open_gear_fmu`):

* the FMU unpacked - ``modelDescription.xml``, ``binaries/<this platform>/``, ``resources/``,
  and the archive itself as ``<sha256>.fmu`` for libcosim, which unpacks archives only - into
  a private directory (``tempfile.mkdtemp``: mode 0700, this user's) removed when the process
  exits;
* its model description, value references and start values, and its mesh table
  (``resources/<table_file>``, checked against the build's ``table_hash`` by
  :func:`gearmodel.native_table.fmu_table`, either backend's format; no pickle anywhere);
* ``fmpy`` ``FMU2Slave`` objects (the loaded shared library), reused point after point: each
  point instantiates and frees its own FMU instance.

Before every use (every point) the directory must still be a private directory of this user
and each unpacked file must still be the regular file written from the checked bytes: the same
inode, size, modification and status-change time. Nobody but this user (or root) can enter a
0700 directory, and a change of a file's content updates its status-change time, which only
root can set; an entry that fails the check is discarded and the FMU unpacked afresh from the
checked bytes. Bytes given with a digest (a Dask worker's) are refused (``ValueError``) unless
their SHA-256 is that digest.

The prepared model of a point (:meth:`GearFmu.model`) is the one
:func:`gearmodel.drivetrain.gear_info` forms - the FMU's start values updated by the point's
parameters, ``dynamics.prepare`` on the FMU's table - without reading the archive again.

:func:`run_point_libcosim` runs a point with libcosim (libcosimpy) instead of fmpy: the same
plan, start values, windows and metrics as :func:`gearmodel.sweep_point.run_point`, the
outputs recorded by libcosim's time-series observer, the communication step rounded to whole
nanoseconds (libcosim's time unit: a relative change of at most 0.5 ns / h, 5.6e-5 at the
highest speed of the default sweep).
"""
from __future__ import annotations

import atexit
import hashlib
import io
import json
import os
import shutil
import stat
import tempfile
import threading
import zipfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .sweep_point import (COLUMNS, RECORD, OperatingPoint, SteadyStateOptions, plan_point, static_mesh_force,
                          window_metrics)

_LOCK = threading.Lock()
_CACHE = {}     # SHA-256 of the FMU's bytes -> GearFmu
_ROOT = []      # the process's private directory, made on first use


def _private_root() -> Path:
    """The process's private directory (made on first use, removed at exit), checked."""
    if not _ROOT:
        _ROOT.append(Path(tempfile.mkdtemp(prefix="gearmodel-sweep-")))
        atexit.register(clear_cache)
    root = _ROOT[0]
    if not _is_private_dir(root):
        raise PermissionError(f"{root} is no longer a private directory of this user: the FMU is not unpacked there")
    return root


def _is_private_dir(path) -> bool:
    try:
        st = os.lstat(path)
    except OSError:
        return False
    posix = hasattr(os, "getuid")  # elsewhere (Windows) mkdtemp's ACLs are the OS's business
    return stat.S_ISDIR(st.st_mode) and not (posix and (st.st_uid != os.getuid() or st.st_mode & 0o077))


def clear_cache() -> None:
    """Forget every unpacked FMU of this process and remove its private directory."""
    with _LOCK:
        _CACHE.clear()
        for root in _ROOT:
            shutil.rmtree(root, ignore_errors=True)
        _ROOT.clear()


def _identity(st) -> tuple:
    return (st.st_ino, st.st_size, st.st_mtime_ns, st.st_ctime_ns)


_SLAVE_CLASS = []


def _direct_slave(**kwargs):
    """An ``fmpy.fmi2.FMU2Slave`` whose ``doStep`` and ``getReal`` call the FMU's functions
    straight through ctypes with arguments built once per instance: the same calls with the
    same values as fmpy's, without its per-call argument conversions and checks."""
    if not _SLAVE_CLASS:
        import ctypes

        from fmpy.fmi1 import FMICallException
        from fmpy.fmi2 import FMU2Slave

        class FMU2DirectSlave(FMU2Slave):   # fmpy picks the FMI version by the class name
            def instantiate(self, *args, **kw):
                super().instantiate(*args, **kw)
                self._comp = ctypes.c_void_p(self.component)
                self._do_step = self.dll["fmi2DoStep"]   # new function objects: fmpy's own keep their argtypes
                self._get_real = self.dll["fmi2GetReal"]
                self._do_step.restype = self._get_real.restype = ctypes.c_int
                self._refs = None

            def freeInstance(self):
                # the instance only: the shared library stays loaded for the pool's next point
                # (fmpy's freeInstance also unloads it)
                self.fmi2FreeInstance(self.component)

            def doStep(self, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint=1):
                status = self._do_step(self._comp, ctypes.c_double(currentCommunicationPoint),
                                       ctypes.c_double(communicationStepSize),
                                       ctypes.c_int(1 if noSetFMUStatePriorToCurrentPoint else 0))
                if status > 1:   # fmi2Discard, fmi2Error, fmi2Fatal raise, as in fmpy
                    raise FMICallException(function="fmi2DoStep", status=status)

            def getReal(self, vr):
                if self._refs is not vr:   # the arrays of the last reference list, rebuilt when it changes
                    self._refs, n = vr, len(vr)
                    self._vr = (ctypes.c_uint32 * n)(*vr)
                    self._values = (ctypes.c_double * n)()
                    self._n = ctypes.c_size_t(n)
                status = self._get_real(self._comp, self._vr, self._n, self._values)
                if status > 1:
                    raise FMICallException(function="fmi2GetReal", status=status)
                return list(self._values)

        _SLAVE_CLASS.append(FMU2DirectSlave)
    return _SLAVE_CLASS[0](**kwargs)


@dataclass(frozen=True)
class GearFmu:
    """A gear FMU unpacked in this process's private directory (module docstring)."""

    digest: str
    data: bytes = field(repr=False)
    folder: str
    archive: str
    md: object = field(repr=False)
    vr: dict = field(repr=False)
    start: dict = field(repr=False)
    table: object = field(repr=False)
    files: tuple = field(repr=False)
    _slaves: list = field(repr=False, default_factory=list, compare=False)

    def __post_init__(self):
        if len(self.digest) != 64 or hashlib.sha256(self.data).hexdigest() != self.digest:
            raise ValueError(f"digest={self.digest!r} is not the SHA-256 of the FMU's bytes")

    def intact(self) -> bool:
        """The directory is still private and every unpacked file the one written (module docstring)."""
        if not (_ROOT and _is_private_dir(_ROOT[0]) and _is_private_dir(self.folder)):
            return False
        for path, ident in self.files:
            try:
                st = os.lstat(path)
            except OSError:
                return False
            if not stat.S_ISREG(st.st_mode) or _identity(st) != ident:
                return False
        return True

    def model(self, parameters=None):
        """``dynamics.prepare`` for the FMU's start values updated by ``parameters``: the prepared
        model of :func:`gearmodel.drivetrain.gear_info` (the slave's own at initialization)."""
        from gearmodel import dynamics, fmu_build

        unknown = sorted(set(parameters or {}) - set(self.start))
        if unknown:
            raise ValueError(f"gear parameter(s) {unknown} are not parameters or inputs of the FMU")
        start = {**self.start, **{k: float(v) for k, v in (parameters or {}).items()}}
        kwargs = {k: start[k] for k in fmu_build.DYNAMIC_PARAMETERS}
        if start["omega1_start"] > 0:
            kwargs["omega1"] = start["omega1_start"]
        return dynamics.prepare(self.table, dynamics.DynamicParameters(**kwargs))

    @contextmanager
    def slave(self, instance_name: str):
        """An ``FMU2Slave`` (direct ``doStep``/``getReal``) of the unpacked FMU named
        ``instance_name``, taken from and returned to this entry's pool; the caller
        instantiates and frees the instance."""
        try:
            slave = self._slaves.pop()
        except IndexError:
            slave = _direct_slave(guid=self.md.guid, unzipDirectory=os.path.join(self.folder, "fmu"),
                                 modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=instance_name)
        slave.instanceName = instance_name
        try:
            yield slave
        finally:
            self._slaves.append(slave)


def _unpack(data: bytes, digest: str) -> GearFmu:
    from fmpy import platform, read_model_description

    from gearmodel import fmu_build
    from gearmodel.native_table import fmu_table, resource_reader

    folder = Path(tempfile.mkdtemp(prefix=digest[:16] + "-", dir=_private_root()))
    written = []
    archive = folder / f"{digest}.fmu"
    fd = os.open(archive, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o600)
    with os.fdopen(fd, "wb") as fh:
        fh.write(data)
    written.append(archive)
    unzipped = folder / "fmu"
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as zf:
            names = zf.namelist()
            keep = [m for m in names if m == "modelDescription.xml" or m.startswith(("resources/", f"binaries/{platform}/"))]
            for member in keep:
                if member.startswith("/") or ".." in Path(member).parts:
                    raise ValueError(f"archive member {member!r} points outside the FMU's directory: refused")
            for member in ("modelDescription.xml", f"resources/{fmu_build.BUILD_INFO_FILE}"):
                if member not in names:   # as gear_info's KeyError: check_points names the FMU
                    raise ValueError(f"not a complete HelicalGearPair FMU ({member!r} is missing)")
            zf.extractall(unzipped, members=keep)
            written += [unzipped / m for m in keep if not m.endswith("/")]
    except zipfile.BadZipFile:
        raise ValueError("the FMU's bytes are not a zip archive") from None
    info = json.loads((unzipped / "resources" / fmu_build.BUILD_INFO_FILE).read_text(encoding="utf-8"))
    table = fmu_table(info, resource_reader(unzipped), "the FMU")
    md = read_model_description(str(unzipped / "modelDescription.xml"))
    files = tuple((str(p), _identity(os.lstat(p))) for p in written)
    return GearFmu(digest=digest, data=data, folder=str(folder), archive=str(archive), md=md,
                   vr={v.name: v.valueReference for v in md.modelVariables},
                   start={v.name: float(v.start) for v in md.modelVariables if v.start is not None},
                   table=table, files=files)


def open_gear_fmu(fmu=None, data: bytes | None = None, digest: str | None = None) -> GearFmu:
    """The checked, unpacked gear FMU of a path ``fmu``, of an entry (checked again) or of
    ``data`` whose SHA-256 must be ``digest`` (module docstring)."""
    if isinstance(fmu, GearFmu):
        data, digest = fmu.data, fmu.digest
    elif fmu is not None:
        data = Path(fmu).read_bytes()
        digest = hashlib.sha256(data).hexdigest()
    elif not (isinstance(digest, str) and len(digest) == 64 and hashlib.sha256(data).hexdigest() == digest):
        raise ValueError(f"the FMU bytes this worker received do not have the SHA-256 {digest!r} the scheduler "
                         f"computed: refused")
    with _LOCK:
        entry = _CACHE.get(digest)
        if entry is None or not entry.intact():
            _CACHE.pop(digest, None)
            entry = _CACHE[digest] = _unpack(data, digest)
        return entry


def run_point_libcosim(fmu, point: OperatingPoint, options: SteadyStateOptions = SteadyStateOptions(),
                       index: int = 0, interrupted=None) -> dict:
    """:func:`gearmodel.sweep_point.run_point` with libcosim as the master (module docstring):
    one CSV row; ``step_s`` and ``simulated_time_s`` are libcosim's (whole nanoseconds).
    ``interrupted`` is checked after the settling and after every window. The execution has no
    worker threads (:func:`gearmodel.ssp.libcosim_execution`): the point steps on the calling
    thread, so points in parallel need no pinning."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimObserver import CosimObserver

    from gearmodel import dynamics
    from gearmodel.ssp import libcosim_execution

    gear = open_gear_fmu(fmu)
    pm = gear.model({"mu": point.mu, "omega1_start": point.speed})
    plan = plan_point(pm, point, options)
    h_ns = round(plan.h * 1e9)
    h, n_settle, n_win = h_ns * 1e-9, plan.n_settle, plan.n_win
    n_cap = int(options.max_time / h * (1.0 + 1e-12))
    stop = interrupted if interrupted is not None else (lambda: False)
    f_static = static_mesh_force(pm, point.torque)
    start = {"mu": point.mu, "omega1_start": point.speed, "max_internal_step": float(pm.h_max),
             "T1": point.torque, "T2": dynamics.mean_load_torque(pm, point.torque)}
    name = f"point{index}"
    execution, slaves, _ = libcosim_execution([(name, gear.archive, start)], [], h_ns, n_cap * h, name,
                                              descriptions={name: gear.md})
    idx = slaves[name]
    observer = CosimObserver.create_time_series(buffer_size=n_win + 1)   # the last window and one sample
    execution.add_observer(observer)
    refs = [gear.vr[k] for k in RECORD]
    for ref in refs:
        if not observer.start_time_series(idx, ref, CosimVariableType.REAL):
            raise RuntimeError(f"libcosim could not observe variable {ref}")

    def run_to(k):
        if not execution.simulate_until(k * h_ns):
            raise RuntimeError(f"libcosim failed before t={k * h!r} s: {execution.status()}")
        if stop():
            raise KeyboardInterrupt

    run_to(n_settle)
    k = n_settle
    rec = np.empty((n_win, len(RECORD)))
    previous, metrics, windows, converged = None, None, 0, False
    while k + n_win <= n_cap:   # max_time caps the point, as in run_point
        run_to(k + n_win)
        for j, ref in enumerate(refs):
            _, steps, values = observer.time_series_real_samples(idx, ref, from_step=k + 1, sample_count=n_win)
            if len(values) != n_win or steps[0] != k + 1 or steps[-1] != k + n_win:
                raise RuntimeError(f"libcosim recorded {len(values)} of {n_win} samples of {RECORD[j]}")
            rec[:, j] = values
        k += n_win
        metrics = window_metrics(rec, 0, n_win, h, pm.params.k_bearing, pm.params.c_bearing, f_static)
        windows += 1
        if previous is not None and all(abs(metrics[m] - previous[m]) <= options.tolerance * abs(metrics[m])
                                        for m in ("rms_dte_m", "F_peak_N")):
            converged = True
            break
        previous = metrics
    row = {"index": index, "speed_rad_s": point.speed, "torque_N_m": point.torque, "mu": point.mu,
           "mesh_frequency_Hz": 1.0 / plan.t_mesh, "step_s": h, "settle_time_s": n_settle * h,
           "simulated_time_s": k * h, "windows": windows, "converged": int(converged), **metrics}
    return {c: row[c] for c in COLUMNS}


#: The masters of a sweep point: ``"fmpy"`` (direct FMI calls; the default, the faster) and ``"libcosim"``.
MASTERS = ("fmpy", "libcosim")


def check_master(master) -> str:
    if master not in MASTERS:
        raise ValueError(f"master={master!r} is not one of {', '.join(MASTERS)}")
    return master

