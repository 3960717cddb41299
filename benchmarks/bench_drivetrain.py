"""Real-time factor of the drivetrain co-simulations, each master side by side in one run:
the run-up example (motor, 2 shafts, gear FMU, load; paper gear set; 0.4 s from rest, as
examples/drivetrain.py) and the two-stage gearbox (0.6 s from rest, as
examples/two_stage_gearbox.py), native FMUs.

    python benchmarks/bench_drivetrain.py [--runs 5]

Runners (each an assembly of the same FMUs, same start):

* today's setup: the library's fmpy master, Jacobi coupling, h = 5e-5 s (the longest
  stable step of that coupling with margin); libcosim on the SSP archive at the same step;
  fmpy.ssp on it (run-up only);
* libcosim on the assembly itself (``simulate_libcosim``, Jacobi: libcosim has no other
  coupling), h = 5e-5 s;
* the fmpy master with the feedthrough resolved (``coupling="jacobi-feedthrough"``) at
  h = 1.25e-4 s, the step at which its coupling error is at most today's
  (docs/drivetrain.md);
* the gear FMU carrying both shafts (``shafts="in-gear"``: motor, gear, load; three FMUs),
  plain Jacobi at h = 1e-3 s and 2.5e-4 s (the accuracy of a run-up transient,
  docs/drivetrain.md), with libcosim and with the fmpy master; also over 4 s (the
  run-up and 3.6 s of steady running), over which the fixed cost of loading the FMUs is spread
  as in minutes of operation.

Real-time factor = simulated time / wall-clock time (libcosim's convention: > 1 is faster
than real time). Each round runs every runner once, in turn (interleaved, so that the
shared machine's load affects all alike); the table shows the median over ``--runs`` rounds
(at least 5). Timed: instantiation, initialization and the run; not timed: the FMU builds
and the assembly's design (``drivetrain_assembly``). The FMUs' extraction is cached per
process (``gearmodel.cosim.unzipped``), so only the first round pays for it. Each runner's
steady state (last 0.1 s) is printed with it: the speed-ratio error and the power-balance
residual in % of the friction loss (steady_state: over whole mesh periods). A second table
gives libcosim's stepping alone (its ``simulate_until`` call, ``simulate_libcosim(timings=)``):
libcosim loads and unloads every FMU per execution (unpacking it into a directory of its own),
about 11-20 ms for the three FMUs here, which a 0.4 s run cannot spread
(``bench_fmu_packaging.py``). The last line is one
JSON object: ``rtf_libcosim``, ``rtf_fmpy_master`` (the 0.4 s run-up with the shafts in the gear
FMU, libcosim and the fmpy master, everything timed), ``rtf_two_stage`` (the two-stage gearbox,
fmpy master, resolved feedthrough), ``rtf_libcosim_stepping`` (the run-up, libcosim's stepping
alone), ``rtf_libcosim_4s``, ``rtf_fmpy_master_4s`` (4 s, everything timed),
``rtf_libcosim_shaft_fmus``, ``rtf_fmpy_master_shaft_fmus`` (the run-up with shaft FMUs) and every
runner's figure.
"""
import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from gearmodel import drivetrain as dt, ssp  # noqa: E402
from gearmodel.fmu_build import build_fmu  # noqa: E402

T_RUNUP, T_TWO_STAGE, T_LONG, WINDOW = 0.4, 0.6, 4.0, 0.1
STAGE2 = {"gear": {"z1": 27, "z2": 90, "normal_module": 0.006, "helix_angle": 0.3, "face_width": 0.06},
          "table": {"torque": 3300.0, "n_slices": 32, "n_phase": 128}}   # examples/two_stage_gearbox.py
H_TODAY, H_FEEDTHROUGH, H_IN_GEAR, H_IN_GEAR_FINE = 5e-5, 1.25e-4, 1e-3, 2.5e-4


def runners(tmp: Path) -> dict:
    """name -> (simulated time, run(timings), steady-state check(result)); the libcosim runners on
    the in-gear assembly put their stepping time into the dict ``timings``, the others ignore it."""
    components = dt.build_component_fmus(tmp)
    gear = build_fmu(out_dir=tmp / "gear")
    gear2 = build_fmu(STAGE2, out_dir=tmp / "gear2")
    out = {}
    for label, h, coupling in (("jacobi", H_TODAY, "jacobi"), ("feedthrough", H_FEEDTHROUGH, "jacobi-feedthrough")):
        params = dt.DrivetrainParameters(step=h, coupling=coupling)
        asm, _, info = dt.drivetrain_assembly(components, gear, params)
        two, _, (g1, g2) = dt.two_stage_assembly(components, gear, gear2, params)
        check1 = (lambda a, i: lambda r: dt.steady_state(r, a, {"gear": i}, WINDOW))(asm, info)
        check2 = (lambda a, i1, i2: lambda r: dt.steady_state(r, a, {"stage1": i1, "stage2": i2}, WINDOW))(two, g1, g2)
        out[f"run-up, fmpy master, {label}, h={h:g}"] = (
            T_RUNUP, (lambda a, h, c: lambda timings: dt.simulate(a, T_RUNUP, h, coupling=c))(asm, h, coupling), check1)
        out[f"two-stage, fmpy master, {label}, h={h:g}"] = (
            T_TWO_STAGE, (lambda a, h, c: lambda timings: dt.simulate(a, T_TWO_STAGE, h, coupling=c))(two, h, coupling), check2)
        if coupling == "jacobi":
            archive = ssp.write_ssp(asm, tmp / "drivetrain.ssp", T_RUNUP, h)
            out[f"run-up, libcosim, jacobi, h={h:g}"] = (
                T_RUNUP, (lambda a, h: lambda timings: dt.simulate_libcosim(a, T_RUNUP, h))(asm, h), check1)
            out[f"run-up, libcosim on SSP, jacobi, h={h:g}"] = (
                T_RUNUP, (lambda a, h: lambda timings: ssp.run_libcosim(a, T_RUNUP, h))(archive, h), check1)
            out[f"run-up, fmpy.ssp, jacobi, h={h:g}"] = (
                T_RUNUP, (lambda a, h: lambda timings: ssp.run_fmpy(a, T_RUNUP, h))(archive, h), check1)
            out[f"two-stage, libcosim, jacobi, h={h:g}"] = (
                T_TWO_STAGE, (lambda a, h: lambda timings: dt.simulate_libcosim(a, T_TWO_STAGE, h))(two, h), check2)
    # the gear FMU carrying both shafts: three FMUs, plain Jacobi (libcosim's only order); at
    # 2.5e-4 s a violent run-up is followed to about 1 % (docs/drivetrain.md, "Accuracy"); over
    # T_LONG (the run-up and steady running) the fixed cost of loading the FMUs is spread as in
    # minutes of operation. The libcosim runners report their stepping time into ``timings``.
    for label, h, t_sim in (("run-up", H_IN_GEAR, T_RUNUP), ("run-up", H_IN_GEAR_FINE, T_RUNUP),
                            ("run-up + steady", H_IN_GEAR, T_LONG)):
        asm, _, info = dt.drivetrain_assembly(components, gear, dt.DrivetrainParameters(step=h, shafts="in-gear"))
        check = (lambda a, i: lambda r: dt.steady_state(r, a, {"gear": i}, WINDOW))(asm, info)
        out[f"{label}, fmpy master, shafts in gear, h={h:g}"] = (
            t_sim, (lambda a, h, t: lambda timings: dt.simulate(a, t, h))(asm, h, t_sim), check)
        out[f"{label}, libcosim, shafts in gear, h={h:g}"] = (
            t_sim, (lambda a, h, t: lambda timings: dt.simulate_libcosim(a, t, h, timings=timings))(asm, h, t_sim),
            check)
    return out


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="interleaved rounds (default 5, at least 5)")
    args = parser.parse_args()
    rounds = max(5, args.runs)
    with tempfile.TemporaryDirectory() as tmp:
        todo = runners(Path(tmp))
        walls = {name: [] for name in todo}
        stepping = {name: [] for name in todo}
        checks = {}
        for r in range(rounds):
            for name, (_, run, check) in todo.items():
                timings = {}
                t0 = time.perf_counter()
                res = run(timings)
                walls[name].append(time.perf_counter() - t0)
                if "run_s" in timings:
                    stepping[name].append(timings["run_s"])
                if r == 0:
                    checks[name] = check(res)
            print(f"  round {r + 1}/{rounds} done", flush=True)
    print(f"\ndrivetrain co-simulation, native FMUs, median of {rounds} interleaved rounds")
    print(f"{'runner':>56} {'simulated [s]':>13} {'wall [s]':>9} {'real-time factor':>17} "
          f"{'ratio error':>12} {'residual [% of friction]':>25}")
    rtf = {}
    for name, w in walls.items():
        t_sim = todo[name][0]
        m = statistics.median(w)
        rtf[name] = t_sim / m
        ss = checks[name]
        print(f"{name:>56} {t_sim:>13.2f} {m:>9.3f} {rtf[name]:>17.2f} {ss['ratio_error']:>12.1e} "
              f"{100 * ss['residual_rel_friction']:>25.3f}")
    print("\nlibcosim's stepping alone (its simulate_until call: initialization and the steps, without "
          "loading and unloading the FMUs, libcosim's own real-time factor):")
    rtf_stepping = {}
    for name, w in stepping.items():
        if w:
            rtf_stepping[name] = todo[name][0] / statistics.median(w)
            print(f"{name:>56} {todo[name][0]:>13.2f} {statistics.median(w):>9.3f} {rtf_stepping[name]:>17.2f}")
    summary = {"rtf_libcosim": rtf[f"run-up, libcosim, shafts in gear, h={H_IN_GEAR:g}"],
               "rtf_fmpy_master": rtf[f"run-up, fmpy master, shafts in gear, h={H_IN_GEAR:g}"],
               "rtf_two_stage": rtf[f"two-stage, fmpy master, feedthrough, h={H_FEEDTHROUGH:g}"],
               "rtf_libcosim_shaft_fmus": rtf[f"run-up, libcosim, jacobi, h={H_TODAY:g}"],
               "rtf_fmpy_master_shaft_fmus": rtf[f"run-up, fmpy master, feedthrough, h={H_FEEDTHROUGH:g}"],
               "rtf_libcosim_stepping": rtf_stepping[f"run-up, libcosim, shafts in gear, h={H_IN_GEAR:g}"],
               "rtf_libcosim_4s": rtf[f"run-up + steady, libcosim, shafts in gear, h={H_IN_GEAR:g}"],
               "rtf_fmpy_master_4s": rtf[f"run-up + steady, fmpy master, shafts in gear, h={H_IN_GEAR:g}"],
               "runners": rtf, "runners_libcosim_stepping": rtf_stepping}
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
