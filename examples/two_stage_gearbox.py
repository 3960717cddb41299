"""Two-stage gearbox: two HelicalGearPair FMUs, built from two gear configs (each with its
own mesh table), in one assembly and one process, run up from rest by an induction motor.

    python examples/two_stage_gearbox.py [--out DIR] [--time SECONDS]

Writes DIR/two_stage.png (speeds, torques, orbits y-z of both pinions) and prints the
steady-state speed ratio and power balance. About 15 s on a 2-core machine (native FMUs).
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


from gearmodel import drivetrain as dt  # noqa: E402
from gearmodel.cli_args import OneLineParser, number  # noqa: E402
from gearmodel.fmu_build import build_fmu  # noqa: E402

#: Stage 2: a coarser, wider set for the higher torque (the table's nominal torque is
#: stage 1's output torque, about 3.3 kN m).
STAGE2_CONFIG = {"gear": {"z1": 27, "z2": 90, "normal_module": 0.006, "helix_angle": 0.3, "face_width": 0.06},
                 "table": {"torque": 3300.0, "n_slices": 32, "n_phase": 128}}


def main():
    parser = OneLineParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="examples_out", help="output directory (default examples_out)")
    # the run-up from rest settles in about 0.2 s; the steady-state window is the last 0.1 s
    parser.add_argument("--time", type=number("time", 0.3, 100.0, unit="s", lo_open=False), default=0.6,
                        help="simulated time [s], >= 0.3 (default 0.6)")
    args = parser.parse_args()
    out = Path(args.out)
    components = dt.build_component_fmus(out / "fmus")
    gear1 = build_fmu(out_dir=out / "fmus" / "stage1")                     # the paper's gear set
    gear2 = build_fmu(STAGE2_CONFIG, out_dir=out / "fmus" / "stage2")
    params = dt.DrivetrainParameters()
    assembly, op, (g1, g2) = dt.two_stage_assembly(components, gear1, gear2, params)
    print(f"stage ratios {g1.ratio:.4f} x {g2.ratio:.4f} = {g1.ratio * g2.ratio:.4f}; designed operating point: "
          f"pinion {op['omega1']:.4g} rad/s at {op['T1']:.4g} N m, load {op['omega_load']:.4g} rad/s at "
          f"{op['T_out']:.5g} N m")
    res = dt.simulate(assembly, args.time, params.step, progress=True)
    ss = dt.steady_state(res, assembly, {"stage1": g1, "stage2": g2}, window=0.1)
    print(f"steady state (last 0.1 s): speed ratio {ss['ratio_measured']:.6f} (expected {ss['ratio']:.6f}, "
          f"error {ss['ratio_error']:.1e}); stage 1 {ss['stage1.ratio_measured']:.6f}, "
          f"stage 2 {ss['stage2.ratio_measured']:.6f}")
    print(f"power: motor {ss['P_em']:.1f} W = load {ss['P_load']:.1f} W + tooth friction {ss['P_friction']:.2f} W "
          f"+ shaft damping {ss['P_shaft_damping']:.3f} W + dE/dt {ss['dE_dt']:.3f} W; residual "
          f"{ss['residual']:.3f} W ({100 * ss['residual_rel_friction']:.2f} % of the friction loss); "
          f"efficiency {ss['efficiency']:.4f}")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = res["time"]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    ax[0, 0].plot(t, res["motor.w"], label="motor")
    ax[0, 0].plot(t, res["stage2.omega1"] * g1.ratio, label="stage-2 pinion x i1")
    ax[0, 0].plot(t, res["load.w"] * g1.ratio * g2.ratio, label="load x i1 i2")
    ax[0, 0].set(xlabel="time [s]", ylabel="speed referred to the motor [rad/s]", title="run-up")
    ax[0, 1].plot(t, res["shaft_in.tau"], label="input shaft")
    ax[0, 1].plot(t, res["shaft_mid.tau"], label="intermediate shaft")
    ax[0, 1].plot(t, res["shaft_out.tau"], label="output shaft")
    ax[0, 1].set(xlabel="time [s]", ylabel="torque [N m]", title="shaft torques")
    late = t >= t[-1] - 0.1
    for k, name in enumerate(("stage1", "stage2")):
        for j, part in ((1, "pinion"), (2, "gear")):
            y, z = res[f"{name}.y{j}"][late], res[f"{name}.z{j}"][late]
            ax[1, k].plot((y - y.mean()) * 1e9, (z - z.mean()) * 1e9, lw=0.6,
                          label=f"{part} (mean y {y.mean() * 1e6:.1f} µm, z {z.mean() * 1e6:.1f} µm)")
        ax[1, k].set(xlabel="y - mean [nm]", ylabel="z - mean [nm]", title=f"{name}: shaft-centre orbits, last 0.1 s")
        ax[1, k].axis("equal")
    for a in ax.flat:
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    out.mkdir(parents=True, exist_ok=True)
    fig.savefig(out / "two_stage.png", dpi=110)
    print(f"wrote {out / 'two_stage.png'}")


if __name__ == "__main__":
    main()
