"""Speed of the native HelicalGearPair FMU of this checkout against the one an earlier revision
builds, side by side in one run.

    python benchmarks/bench_native_stepper.py [--base e7ddd15] [--rounds 9]

The base revision is checked out into a temporary git worktree and builds its native gear FMU
(the paper case) there, in its own Python process; this checkout builds its own. Both run the
paper case for 1 s at a 1 ms communication step, at the FMUs' default internal step, in
interleaved rounds (every round runs every case once, so a change of the shared machine's load
hits all cases alike), in the two hosts of issue 9's criteria:

* ``C host``          tests/native/host.c (dlopen, no Python; the wall time of its stepping
                      loop, as it reports it: first step with its propagator included);
* ``FMU2Slave loop``  fmpy's FMU2Slave: one doStep and one getReal of all Real outputs per step
                      (the loop is timed; instantiation and initialization are not).

The C host's final theta1, omega1 and F_mesh (printed with 17 digits) must be the same for
both FMUs (else the script stops): a change that only makes the stepper faster gives the same
bits. The table gives medians of the wall time and the real-time factor (simulated / wall
time); the last line is one JSON object with the headline figures.

Needs git, this repository's history (the base revision) and a C compiler.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from fmpy import extract, read_model_description  # noqa: E402

from bench_common import c_host, compile_c_host, fmpy_loop, interleaved_medians, run_in_worktree  # noqa: E402
from gearmodel.fmu_build import build_fmu  # noqa: E402
from gearmodel.fmu_native import find_compiler  # noqa: E402

STOP_TIME, STEP = 1.0, 1e-3   # s: tests/native/host.c's run
BUILD = """
import sys
from pathlib import Path
sys.path.insert(0, sys.argv[1])
from gearmodel.fmu_build import build_fmu
print(build_fmu(out_dir=Path(sys.argv[2]), cache_dir=Path(sys.argv[3]), backend="native"))
"""


def build_base(rev: str, tmp: Path) -> Path:
    """The base revision's native gear FMU, built in a worktree by that revision's code."""
    out = run_in_worktree(rev, tmp, BUILD, str(tmp / "base_fmu"), str(tmp / "base_cache"))
    return Path(out.strip().splitlines()[-1])


def c_host_finals(exe: Path, unzip: str, finals: dict, name: str) -> float:
    """:func:`bench_common.c_host`'s wall time; the host's final outputs' digits into
    ``finals[name]``."""
    wall, out = c_host(exe, unzip)
    finals[name] = tuple(re.findall(r"^(?:theta1|omega1|F_mesh) = (\S+)$", out, re.M))
    return wall


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--base", default="e7ddd15", help="base git revision (default e7ddd15)")
    parser.add_argument("--rounds", type=int, default=9, help="interleaved rounds, medians reported (>= 5)")
    args = parser.parse_args(argv)
    if args.rounds < 5:
        parser.error("--rounds must be >= 5")
    cc = find_compiler()
    if cc is None:
        print("bench_native_stepper: no C compiler found (set CC)", file=sys.stderr)
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        fmus = {"base " + args.base: build_base(args.base, tmp),
                "this checkout": build_fmu(out_dir=tmp / "now", cache_dir=tmp / "cache", backend="native")}
        exe = compile_c_host(cc, tmp / "host")
        cases, finals = {}, {}
        for i, (name, path) in enumerate(fmus.items()):
            unzip = extract(str(path), unzipdir=str(tmp / f"unzip{i}"))
            md = read_model_description(str(path))
            cases[(name, "C host")] = lambda u=unzip, n=name: c_host_finals(exe, u, finals, n)
            cases[(name, "FMU2Slave loop")] = lambda m=md, u=unzip: fmpy_loop(m, u, int(round(STOP_TIME / STEP)), STEP)
        med = interleaved_medians(cases, args.rounds)
    if any(len(v) != 3 for v in finals.values()) or len(set(finals.values())) != 1:
        print(f"bench_native_stepper: the FMUs' final outputs differ: {finals}", file=sys.stderr)
        return 1
    print(f"native HelicalGearPair FMU, paper case: {STOP_TIME:g} s at {STEP:g} s, median of {args.rounds} "
          f"interleaved rounds; final theta1, omega1, F_mesh identical: {', '.join(next(iter(finals.values())))}")
    print(f"{'FMU':<20} {'host':<16} {'wall [ms]':>10} {'real-time factor':>17}")
    for (name, host), t in med.items():
        print(f"{name:<20} {host:<16} {1e3 * t:>10.3f} {STOP_TIME / t:>16.1f}x")
    base, now = list(fmus)
    rtf = {f"rtf_{'base' if name == base else 'now'}_{host.replace(' ', '_').replace('FMU2Slave_loop', 'fmpy_loop')}":
           round(STOP_TIME / t, 2) for (name, host), t in med.items()}
    for host in ("C host", "FMU2Slave loop"):
        rtf[f"speedup_{host.replace(' ', '_').replace('FMU2Slave_loop', 'fmpy_loop')}"] = round(
            med[(base, host)] / med[(now, host)], 3)
    rtf["base"] = args.base
    print(json.dumps(rtf, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
