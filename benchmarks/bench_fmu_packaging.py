"""libcosim's fixed cost per execution (loading and unloading the FMUs) with the FMUs of this
checkout against those built by an earlier revision, side by side in one run.

    python benchmarks/bench_fmu_packaging.py [--base a2e99a5] [--rounds 15]

libcosim unpacks, loads and instantiates every FMU at every execution and deletes the unpacked
files at the end, so how an FMU is packed (number of files, bytes, deflated or stored) is part of
a short run's wall time. The base revision is checked out into a temporary git worktree and
builds its native drivetrain FMUs (motor, gear with shafts, load) there, in its own Python
process; this checkout builds its own. Both assemblies (the run-up example with the shafts in the
gear FMU, 0.4 s at 1e-3 s, as ``bench_drivetrain.py``) then run through this checkout's
``simulate_libcosim`` in interleaved rounds; for the base FMUs also with libcosimpy's own sample
reader (``real_samples_reader(direct=False)``), which the base revision used. The results of all
runners must be identical (else the script stops). The table gives medians: wall time, libcosim's stepping
(its ``simulate_until``), the rest (fixed cost), and each FMU's size and file count. Last line:
one JSON object with the headline figures.

Needs git and this repository's history (the base revision).
"""
import argparse
import json
import statistics
import sys
import tempfile
import time
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from bench_common import run_in_worktree  # noqa: E402
from gearmodel import drivetrain as dt, ssp  # noqa: E402
from gearmodel.fmu_build import build_fmu  # noqa: E402

T_RUN, STEP = 0.4, 1e-3
BUILD = """
import sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from gearmodel import drivetrain as dt
from gearmodel.fmu_build import build_fmu
out = Path(sys.argv[2])
dt.build_component_fmus(out)
build_fmu(out_dir=out / "gear")
"""


def build_base(rev: str, tmp: Path) -> Path:
    """The base revision's drivetrain FMUs, built in a worktree by that revision's code."""
    out = tmp / "base_fmus"
    run_in_worktree(rev, tmp, BUILD, str(out))
    return out


def assembly(out: Path):
    components = {m: out / f"{m}.fmu" for m in ("InductionMotor", "TorsionalSpringDamper", "InertiaLoad")}
    return dt.drivetrain_assembly(components, out / "gear" / "HelicalGearPair.fmu",
                                  dt.DrivetrainParameters(step=STEP, shafts="in-gear"))[0]


def packing(asm) -> str:
    parts = []
    for inst in asm.instances:
        with zipfile.ZipFile(inst.fmu) as z:
            parts.append(f"{inst.name} {Path(inst.fmu).stat().st_size / 1e6:.2f} MB/{len(z.namelist())} files")
    return ", ".join(parts)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--base", default="a2e99a5", help="git revision whose FMUs are compared (default a2e99a5)")
    parser.add_argument("--rounds", type=int, default=15, help="interleaved rounds (default 15, at least 5)")
    args = parser.parse_args()
    rounds = max(5, args.rounds)
    direct = ssp.real_samples_reader
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        base = assembly(build_base(args.base, tmp))
        dt.build_component_fmus(tmp / "now")
        build_fmu(out_dir=tmp / "now" / "gear")
        now = assembly(tmp / "now")
        runners = {f"FMUs of {args.base}, libcosimpy's reader": (base, False),
                   f"FMUs of {args.base}, direct reader": (base, True),
                   "FMUs of this checkout, direct reader": (now, True)}

        def run(asm, use_direct):
            ssp.real_samples_reader = lambda observer: direct(observer, direct=use_direct)
            timings = {}
            t0 = time.perf_counter()
            result = dt.simulate_libcosim(asm, T_RUN, STEP, timings=timings)
            return time.perf_counter() - t0, timings["run_s"], result

        try:
            first = {name: run(*spec)[2] for name, spec in runners.items()}
            reference = next(iter(first.values()))
            identical = all(all((r[n] == reference[n]).all() for n in reference.dtype.names) for r in first.values())
            if not identical:
                raise SystemExit("the runners' results differ: the FMUs are not the same model")
            walls = {name: [] for name in runners}
            stepping = {name: [] for name in runners}
            for r in range(rounds):
                for name, spec in runners.items():
                    wall, step_s, _ = run(*spec)
                    walls[name].append(wall)
                    stepping[name].append(step_s)
        finally:
            ssp.real_samples_reader = direct
        sizes = {name: packing(spec[0]) for name, spec in runners.items()}
    print(f"\nlibcosim, run-up example with the shafts in the gear FMU ({T_RUN} s at {STEP:g} s), "
          f"median of {rounds} interleaved rounds; results identical: {identical}")
    print(f"{'runner':>45} {'wall [ms]':>10} {'stepping [ms]':>14} {'fixed [ms]':>11} {'real-time factor':>17}  FMUs")
    summary = {}
    for name in runners:
        w, s = statistics.median(walls[name]), statistics.median(stepping[name])
        summary[name] = {"wall_ms": round(1e3 * w, 2), "fixed_ms": round(1e3 * (w - s), 2), "rtf": round(T_RUN / w, 2)}
        print(f"{name:>45} {1e3 * w:>10.1f} {1e3 * s:>14.1f} {1e3 * (w - s):>11.1f} {T_RUN / w:>17.2f}  {sizes[name]}")
    names = list(runners)
    print(json.dumps({"base": args.base, "identical": identical,
                      "fixed_ms_base": summary[names[0]]["fixed_ms"], "fixed_ms_now": summary[names[2]]["fixed_ms"],
                      "rtf_base": summary[names[0]]["rtf"], "rtf_now": summary[names[2]]["rtf"],
                      "runners": summary}))


if __name__ == "__main__":
    main()
