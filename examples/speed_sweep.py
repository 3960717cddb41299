"""Speed sweep of the gear FMU on a local Dask cluster: resonance curves of the paper's pair.

    python examples/speed_sweep.py [--out DIR] [--points N] [--workers N] [--resume | --overwrite]

The same as ``gearmodel sweep --out DIR --points N --workers N``: writes DIR/sweep.csv
(one row per pinion speed, appended as each finishes; an existing one is kept unless
--resume continues it or --overwrite replaces it) and DIR/resonance.png (RMS of the DTE
fluctuation, dynamic factor, RMS bearing forces over the mesh frequency). The mesh mode of the paper
case (about 2.6 kHz) is reached near 520 rad/s. 24 points take about 10 s on 2 cores (native FMU).
"""
import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from gearmodel import sweep  # noqa: E402
from gearmodel.fmu_build import build_fmu  # noqa: E402


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="examples_out", help="output directory (default examples_out)")
    parser.add_argument("--points", type=int, default=24, help="pinion speeds from 20 to 700 rad/s (default 24)")
    parser.add_argument("--workers", type=int, default=2, help="Dask worker processes (default 2)")
    again = parser.add_mutually_exclusive_group()
    again.add_argument("--resume", action="store_true", help="continue an interrupted run in --out")
    again.add_argument("--overwrite", action="store_true", help="replace the sweep.csv in --out")
    args = parser.parse_args()
    out = Path(args.out)
    fmu = build_fmu(out_dir=out / "fmus")
    points = sweep.grid(np.linspace(20.0, 700.0, args.points), torques=[1000.0], mus=[0.05])
    if (out / "sweep.csv").exists() and not (args.resume or args.overwrite):
        parser.error(f"{out / 'sweep.csv'} exists: --resume continues it, --overwrite replaces it")
    rows = sweep.sweep(fmu, points, out / "sweep.csv", workers=args.workers, resume=args.resume,
                       overwrite=args.overwrite)
    sweep.plot(rows, out / "resonance.png")
    peak = max(rows, key=lambda r: r["dynamic_factor"])
    print(f"wrote {out / 'sweep.csv'} and {out / 'resonance.png'}; largest dynamic factor "
          f"{peak['dynamic_factor']:.2f} at {peak['speed_rad_s']:.1f} rad/s "
          f"(mesh frequency {peak['mesh_frequency_Hz']:.0f} Hz)")


if __name__ == "__main__":
    main()
