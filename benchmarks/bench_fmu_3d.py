"""Real-time factor of the 3-D gear-pair FMU (HelicalGearPair3D), native and pythonfmu.

Both FMUs of the paper case (default table, start values: the library's h_max as internal
step) are run in an fmpy FMU2Slave loop at 1 ms communication steps, and the native one
also by a plain C host (tests/native/host.c: dlopen, no Python; 1 s simulated, the
stepping loop timed by the host itself); ROUNDS interleaved rounds (native, pythonfmu,
native C host, native, ...), each a fresh instance simulating SIM_NATIVE, SIM_PYTHON and
1 s; the table gives the median wall time per simulated second and the
real-time factor (simulated / wall time; > 1 is faster than real time). Target of issue 12:
native >= 50. The last line is one JSON object.

    python benchmarks/bench_fmu_3d.py [--rounds N]
"""
from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmpy import extract, read_model_description  # noqa: E402

from bench_common import fmpy_loop  # noqa: E402
from gearmodel.dynamics3d.fmu_build import build_native_3d, build_pythonfmu_3d  # noqa: E402
from gearmodel.fmu_native import find_compiler  # noqa: E402

HOST_C = Path(__file__).resolve().parent.parent / "tests" / "native" / "host.c"

STEP = 1e-3
SIM_NATIVE, SIM_PYTHON = 2.0, 0.1


def run(path: Path, unzip: str, sim: float) -> float:
    """Wall time [s] of ``sim`` simulated seconds at STEP (reading F_mesh, F_bearing_y1, x1)."""
    md = read_model_description(str(path))
    vr = [v.valueReference for v in md.modelVariables if v.name in ("F_mesh", "F_bearing_y1", "x1")]
    return fmpy_loop(md, unzip, int(round(sim / STEP)), STEP, vr)


def compile_host(out_dir: Path) -> Path | None:
    """tests/native/host.c compiled (cc -std=c99 -O2, as tests/test_fmu_native_c.py), or None without a compiler."""
    cc = find_compiler()
    if cc is None:
        return None
    exe = out_dir / "host"
    subprocess.run([cc, "-std=c99", "-O2", "-o", str(exe), str(HOST_C), "-ldl", "-lm"], check=True)
    return exe


def run_c_host(exe: Path, unzip: str, model_identifier: str) -> float:
    """Wall time [s] per simulated second of the C host's stepping loop (its last line: JSON)."""
    proc = subprocess.run([str(exe), unzip, model_identifier], capture_output=True, text=True, check=True)
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    return result["wall_s"] / result["sim_s"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        fmus = {"native": build_native_3d(None, Path(tmp) / "native"),
                "pythonfmu": build_pythonfmu_3d(None, Path(tmp) / "python")}
        unzip = {k: str(extract(str(p), unzipdir=str(Path(tmp) / f"u_{k}"))) for k, p in fmus.items()}
        sims = {"native": SIM_NATIVE, "pythonfmu": SIM_PYTHON}
        per_second = {k: [] for k in fmus}
        host = compile_host(Path(tmp))
        identifier = read_model_description(str(fmus["native"])).coSimulation.modelIdentifier
        if host is not None:
            per_second["native_c_host"] = []
        for _ in range(args.rounds):
            for k in fmus:
                per_second[k].append(run(fmus[k], unzip[k], sims[k]) / sims[k])
            if host is not None:
                per_second["native_c_host"].append(run_c_host(host, unzip["native"], identifier))
    print(f"{'backend':<14} {'rounds':>6} {'wall per sim s':>15} {'real-time factor':>17}")
    result = {"step_s": STEP, "rounds": args.rounds}
    for k, v in per_second.items():
        med = statistics.median(v)
        print(f"{k:<14} {len(v):>6} {med:>13.4f} s {1.0 / med:>17.1f}")
        result[f"{k}_realtime_factor"] = 1.0 / med
    result["native_target_50x_met"] = result["native_realtime_factor"] >= 50.0
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())
