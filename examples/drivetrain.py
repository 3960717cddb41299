"""Drivetrain co-simulation: induction motor -> input shaft -> gear FMU -> output shaft -> load,
run up from rest, two ways: the library's fixed-step master on fmpy, and an SSP archive of
the same assembly run by fmpy.ssp and by libcosim; then the same drivetrain with the shafts
carried by the gear FMU (three FMUs) at a 20x longer communication step, with libcosim and
the master.

    python examples/drivetrain.py [--out DIR] [--time SECONDS]

Prints how far the runs differ and the steady-state checks (speed ratio, power balance
with the tooth-friction loss); writes DIR/drivetrain.ssp and DIR/drivetrain.png (speeds,
torques, dynamic transmission error). About 15 s on a 2-core machine (native FMUs).
"""
import sys
import threading
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import numpy as np  # noqa: E402

from gearmodel import drivetrain as dt, ssp  # noqa: E402
from gearmodel.cli_args import OneLineParser, number  # noqa: E402
from gearmodel.fmu_build import build_fmu  # noqa: E402


def with_progress(run, label, stream=None, every=5.0):
    """``run(progress)``: with tqdm's bar (progress=True) on a terminal; elsewhere (a log, CI,
    a pipe) without it, printing one line to ``stream`` every ``every`` seconds instead."""
    stream = sys.stderr if stream is None else stream
    if stream.isatty():
        return run(True)
    t0 = time.perf_counter()
    done = threading.Event()

    def heartbeat():
        while not done.wait(every):
            print(f"{label}: running, {time.perf_counter() - t0:.0f} s", file=stream, flush=True)

    beat = threading.Thread(target=heartbeat, daemon=True)
    beat.start()
    try:
        return run(False)
    finally:
        done.set()
        beat.join()


def main():
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="examples_out", help="output directory (default examples_out)")
    # the run-up from rest settles in about 0.2 s; the steady-state window is the last 0.1 s
    parser.add_argument("--time", type=number("time", 0.3, 100.0, unit="s", lo_open=False), default=0.4,
                        help="simulated time [s], >= 0.3 (default 0.4)")
    args = parser.parse_args()
    out = Path(args.out)
    components = dt.build_component_fmus(out / "fmus")
    gear = build_fmu(out_dir=out / "fmus")                  # the paper's gear set
    params = dt.DrivetrainParameters()                       # operating point 31.56 rad/s, 1000 N m
    assembly, op, info = dt.drivetrain_assembly(components, gear, params)
    h, T = params.step, args.time
    archive = ssp.write_ssp(assembly, out / "drivetrain.ssp", stop_time=T, step=h)
    print(f"assembly: {', '.join(i.name for i in assembly.instances)}; SSP archive {archive}")

    t0 = time.perf_counter()
    master = with_progress(lambda progress: dt.simulate(assembly, T, h, progress=progress), "master loop")
    wall = time.perf_counter() - t0
    print(f"master loop: {T} s simulated in {wall:.2f} s wall clock (real-time factor {T / wall:.3f})")
    by_fmpy = ssp.run_fmpy(archive, T, h)
    by_cosim = ssp.run_libcosim(archive, T, h)
    zero = dt.simulate(assembly, T, h, initial_inputs="zero")
    common = [n for n in by_fmpy.dtype.names if n != "time" and n in zero.dtype.names]
    same = all(np.array_equal(zero[n][1:], by_fmpy[n]) for n in common)
    print(f"master with fmpy.ssp's zero initial inputs == fmpy.ssp run: {same}")
    worst = max(np.max(np.abs(master[n][1:] - by_cosim[n])) / np.ptp(by_cosim[n])
                for n in by_cosim.dtype.names if n != "time" and np.ptp(by_cosim[n]) > 0)
    print(f"master vs libcosim: largest difference {worst:.2e} of a signal's range")

    for label, res in (("master", master), ("fmpy.ssp", by_fmpy), ("libcosim", by_cosim)):
        ss = dt.steady_state(res, assembly, {"gear": info}, window=0.1)
        print(f"{label:9s} steady state: motor {ss['omega_motor']:.6f} rad/s (designed {op['omega1']:.6g}), "
              f"speed ratio error {ss['ratio_error']:.1e}, P_em {ss['P_em']:.2f} W, P_load {ss['P_load']:.2f} W, "
              f"tooth friction {ss['P_friction']:.3f} W (quasi-static {op['P_friction_quasi_static']:.3f} W), "
              f"residual {ss['residual']:.3f} W = {100 * ss['residual_rel_friction']:.2f} % of the friction loss")

    # the shafts in the gear FMU: motor, gear, load; stable to ~6e-3 s, run at 1e-3 s
    fast = dt.DrivetrainParameters(step=1e-3, shafts="in-gear")
    asm3, _, info3 = dt.drivetrain_assembly(components, gear, fast)
    runs3 = {}
    for label, run in (("master", lambda: dt.simulate(asm3, T, fast.step)),
                       ("libcosim", lambda: dt.simulate_libcosim(asm3, T, fast.step))):
        t0 = time.perf_counter()
        runs3[label] = run()
        wall = time.perf_counter() - t0
        ss = dt.steady_state(runs3[label], asm3, {"gear": info3}, window=0.1)
        print(f"shafts in the gear FMU, {label}, h = {fast.step:g} s: real-time factor {T / wall:.1f}, speed ratio "
              f"error {ss['ratio_error']:.1e}, residual {100 * ss['residual_rel_friction']:.3f} % of the friction loss")
    k = int(round(fast.step / h))
    worst = {n: np.max(np.abs(runs3["master"][a][1:] - master[b][k::k])) / np.ptp(master[b])
             for n, a, b in (("motor speed", "motor.w", "motor.w"), ("T1", "gear.tau_in", "shaft_in.tau"),
                             ("mesh force", "gear.F_mesh", "gear.F_mesh"))}
    print("  its largest difference from the shaft-FMU run during the run-up (the coupling error at the longer step): "
          + ", ".join(f"{n} {100 * v:.1f} %" for n, v in worst.items()) + " of the range")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = master["time"]
    fig, ax = plt.subplots(3, 1, figsize=(9, 9), sharex=True)
    ax[0].plot(t, master["motor.w"], label="motor")
    ax[0].plot(t, master["gear.omega1"], lw=0.7, label="pinion")
    ax[0].plot(t, master["gear.omega2"] * info.ratio, label="gear x i")
    ax[0].plot(t, master["load.w"] * info.ratio, "--", label="load x i")
    ax[0].plot(runs3["master"]["time"], runs3["master"]["motor.w"], ":", label="motor, shafts in gear FMU, h = 1 ms")
    ax[0].set_ylabel("speed [rad/s]")
    ax[1].plot(t, master["motor.tau_em"], label="motor (electromagnetic)")
    ax[1].plot(t, master["shaft_in.tau"], label="input shaft = T1")
    ax[1].plot(t, master["shaft_out.tau"] / info.ratio, label="output shaft = T2, / i")
    ax[1].plot(t, master["load.tau_load"] / info.ratio, "--", label="load torque / i")
    ax[1].plot(runs3["master"]["time"], runs3["master"]["gear.tau_in"], ":", label="T1, shafts in gear FMU, h = 1 ms")
    ax[1].set_ylabel("torque [N m]")
    ax[2].plot(t, master["gear.dte"] * 1e6, lw=0.6, label="master")
    ax[2].plot(by_cosim["time"], by_cosim["gear.dte"] * 1e6, lw=0.6, ls="--", label="SSP, libcosim")
    ax[2].set_ylabel("dynamic transmission error [µm]")
    ax[2].set_xlabel("time [s]")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.suptitle("Drivetrain run-up: induction motor, shafts, helical gear FMU, pump load")
    fig.tight_layout()
    fig.savefig(out / "drivetrain.png", dpi=110)
    print(f"wrote {out / 'drivetrain.png'}")


if __name__ == "__main__":
    main()
