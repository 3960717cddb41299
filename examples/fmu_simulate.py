"""Simulate the HelicalGearPair FMU with fmpy: a 20 % step of the drive torque.

    gearmodel build-fmu && python examples/fmu_simulate.py [FMU] [--plot FILE.png]

FMU defaults to dist/HelicalGearPair.fmu (what ``gearmodel build-fmu`` and ``python
build_fmu.py`` write), else results/fmu/HelicalGearPair.fmu (the main job's, ``gearmodel run``).
"""
import argparse
import os
import sys

import numpy as np

#: Where the FMU is looked for without an argument: build-fmu's default, then the main job's.
DEFAULT_FMUS = ("dist/HelicalGearPair.fmu", "results/fmu/HelicalGearPair.fmu")


def _fail(message: str) -> int:
    sys.stderr.write(f"fmu_simulate.py: error: {message}\n")
    return 2


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("fmu", nargs="?", default=None,
                        help=f"the FMU (default: the first of {', '.join(DEFAULT_FMUS)} that exists)")
    parser.add_argument("--plot", metavar="FILE", help="save a plot of omega1 and F_mesh [PNG]")
    args = parser.parse_args(argv)
    if args.fmu is None:
        args.fmu = next((p for p in DEFAULT_FMUS if os.path.isfile(p)), None)
        if args.fmu is None:
            return _fail(f"no FMU at {' or '.join(DEFAULT_FMUS)}: build it with `gearmodel build-fmu` "
                         "(writes dist/HelicalGearPair.fmu; or `python build_fmu.py`), or pass its path")
    if not os.path.isfile(args.fmu):
        return _fail(f"no FMU at {args.fmu}: build one with `gearmodel build-fmu --out DIR` (writes "
                     "DIR/HelicalGearPair.fmu) and pass that path")
    try:
        from fmpy import read_model_description, simulate_fmu
    except ImportError:
        return _fail("fmpy is not installed: pip install \".[fmu]\"")
    start = {v.name: float(v.start) for v in read_model_description(args.fmu).modelVariables
             if v.causality == "input"}
    T1, T2 = start["T1"], start["T2"]         # the build's steady operating point [N m]
    signal = np.array([(0.0, T1, T2), (0.02, T1, T2), (0.02, 1.2 * T1, T2), (0.1, 1.2 * T1, T2)],
                      dtype=[("time", float), ("T1", float), ("T2", float)])
    res = simulate_fmu(args.fmu, stop_time=0.1, output_interval=1e-3, input=signal,
                       output=["theta1", "omega1", "F_mesh", "dte", "k_mesh"], debug_logging=True)
    print(f"{'t [s]':>7} {'omega1 [rad/s]':>15} {'F_mesh [N]':>12} {'dte [µm]':>10} {'k_mesh [N/µm]':>14}")
    for row in res[::10]:
        print(f"{row['time']:7.3f} {row['omega1']:15.4f} {row['F_mesh']:12.1f} {row['dte'] * 1e6:10.4f} "
              f"{row['k_mesh'] * 1e-6:14.2f}")
    if args.plot:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, (a, b) = plt.subplots(2, 1, sharex=True, figsize=(7, 5))
        a.plot(res["time"], res["omega1"]); a.set_ylabel("omega1 [rad/s]")
        b.plot(res["time"], res["F_mesh"] * 1e-3); b.set_ylabel("F_mesh [kN]"); b.set_xlabel("t [s]")
        fig.tight_layout(); fig.savefig(args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
