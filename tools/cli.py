"""``quad-sitl``: the command-line front end.

Each subcommand is a function ``cmd_NAME`` below; ``build_parser`` lists them all with their
flags (``quad-sitl --help``). A user mistake (an ``InputError``: unknown parameter, value out
of range, bad file) prints one line and exits with status 2; anything else is a bug and shows
its traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path

from quad_sitl.autopilot.params import (
    SPECS,
    ParameterSet,
    format_param_file,
    listed,
    parse_assignments,
    read_param_file,
)
from quad_sitl.sitl.compiled import (
    BACKEND_HELP,
    INSTALL_HINT,
    SIM_BACKENDS,
    numba_available,
    require_numba,
)
from quad_sitl.sitl.errors import InputError
from quad_sitl.tools.child import ChildDiedError, FlightError

DISTURBANCES = {"none": 0, "step": 1, "sine": 2, "random": 3, "paper": 3}
EXIT_USAGE = 2


UserError = InputError  # a mistake of the user's, reported in one line without a traceback


def _load_params(args: argparse.Namespace) -> ParameterSet:
    values: dict[str, float | int] = {}
    if getattr(args, "params", None):
        values.update(read_param_file(args.params))
    if getattr(args, "disturbance", None):
        values["DIST_KIND"] = DISTURBANCES[args.disturbance]
    if getattr(args, "compensator", False):
        values.update({"COMP_XY": 1, "COMP_Z": 1, "COMP_ATT": 1})
    values.update(parse_assignments(getattr(args, "set", None) or []))
    return ParameterSet(values)


def _load_airframe(args: argparse.Namespace):
    from quad_sitl.sitl.airframe import Airframe, load_airframe

    return load_airframe(args.airframe) if getattr(args, "airframe", None) else Airframe()


def _add_common(p: argparse.ArgumentParser, airframe: bool = True) -> None:
    p.add_argument(
        "--set",
        action="append",
        metavar="NAME=VALUE",
        default=[],
        help="set a parameter (repeatable); see 'quad-sitl params --defaults'",
    )
    p.add_argument("--params", metavar="FILE", help="parameter file, MAVProxy 'NAME VALUE' format")
    if airframe:
        p.add_argument(
            "--airframe", metavar="FILE.toml", help="airframe file (default Luukkonen 2011)"
        )


def cmd_step(args: argparse.Namespace) -> int:
    from quad_sitl.autopilot.experiment import fly_step

    params = _load_params(args)
    af = _load_airframe(args)
    _warn_unstable(params, af)
    result = fly_step(args.axis, args.amplitude, args.duration, params, af, backend=args.backend)
    if args.plot:
        from quad_sitl.tools.plotting import plot_steps

        plot_steps([result], args.plot, f"step on {args.axis}, amplitude {args.amplitude:g}")
    summary = result.summary()
    if args.json:
        print(json.dumps({k: _json_num(v) for k, v in summary.items()}))
        return 0
    m = result.metrics
    unit = "m" if args.axis in ("x", "y", "z") else "rad"
    print(
        f"step {args.axis} {args.amplitude:g} {unit}, {args.duration:g} s simulated in "
        f"{result.wall_time_s:.2f} s ({summary['realtime_factor']:.0f}x real time)"
    )
    print(f"  steady-state error  {m.percent_error:8.3f} %")
    print(f"  settling time (2%)  {_fmt_s(m.settling_time_s)}")
    print(f"  overshoot           {m.overshoot_pct:8.2f} %")
    print(f"  rise time (10-90%)  {_fmt_s(m.rise_time_s)}")
    print(f"  RMS error           {m.rms_error:8.4f} {unit}")
    print(f"  RMS, second half    {m.steady_rms_error:8.4f} {unit}")
    print(f"  final value         {m.final_value:8.4f} {unit}")
    if args.plot:
        print(f"  plot                {args.plot}")
    return 0


def _warn_unstable(params: ParameterSet, af) -> None:
    from quad_sitl.autopilot.gains import Gains, Limits
    from quad_sitl.autopilot.linear import warnings_for
    from quad_sitl.autopilot.simulation import plant_airframe

    for w in warnings_for(Gains.from_params(params), Limits.from_params(params),
                          plant_airframe(params, af)):  # fmt: skip
        print(f"quad-sitl: warning: {w} (see 'quad-sitl poles')", file=sys.stderr)


def _fmt_s(v: float) -> str:
    return "   never (does not stay within 2 %)" if math.isnan(v) else f"{v:8.3f} s"


def _json_num(v):
    return None if isinstance(v, float) and not math.isfinite(v) else v


# The backend each headless command defaults to: the fastest in wall time, start-up included,
# measured with each (docs/performance.md). step's 8 s of flight cost less in Python than the
# second numba takes to import and load; the study's hundreds of flights are twice as fast
# compiled. poles simulates nothing, and tune and sweep fly the batch stepper.
FASTEST = {"step": "python", "reproduce": "compiled"}


def fastest_backend(command: str) -> str:
    """The backend ``command`` flies by default: ``FASTEST``'s, where it can run here."""
    backend = FASTEST[command]
    return backend if backend == "python" or numba_available() else "python"


def cmd_reproduce(args: argparse.Namespace) -> int:
    from quad_sitl.tools.study import (
        bound_markdown,
        markdown_table,
        run_study,
        seed_markdown,
        seed_rows,
        write_outputs,
    )

    base = _load_params(args).changed()
    af = _load_airframe(args)
    rows = run_study(base, backend=args.backend or fastest_backend("reproduce"), airframe=af)
    if numba_available():
        seeds = seed_rows(base=base, airframe=af)
        seed_text = seed_markdown(seeds) + "\n" + bound_markdown(seeds, base, airframe=af)
    else:  # 576 ten-second flights: the batch stepper's job, minutes in Python
        seed_text = f"The 16-seed table needs the compiled batch stepper: {INSTALL_HINT}\n"
    paths = write_outputs(rows, Path(args.out), seed_text)
    print(markdown_table([r.record() for r in rows]))
    print(seed_text)
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


def cmd_poles(args: argparse.Namespace) -> int:
    from quad_sitl.autopilot.gains import Gains, Limits
    from quad_sitl.autopilot.linear import cascade_poles
    from quad_sitl.autopilot.simulation import plant_airframe

    params = _load_params(args)
    af = plant_airframe(params, _load_airframe(args))
    poles = cascade_poles(Gains.from_params(params), Limits.from_params(params), af)
    mode = "error rate d(i - r_i)/dt" if params["ATT_D_MODE"] == 0 else "measured rate only"
    print(f"closed-loop poles of the linear cascade [rad/s], attitude D term on the {mode}:")
    unstable = [p.axis for p in poles.values() if not p.stable]
    for p in poles.values():
        print("  " + p.describe())
    from quad_sitl.autopilot.linear import loop_margins

    print("loop margins (open loop broken at each loop's input):")
    for m in loop_margins(Gains.from_params(params), Limits.from_params(params), af):
        print("  " + m.describe())
    if unstable:
        print(f"WARNING: unstable axes: {', '.join(unstable)}", file=sys.stderr)
        return 1
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    require_numba("quad-sitl bench")
    from quad_sitl.tools.bench import run_bench

    if args.sweep:
        from quad_sitl.tools.bench_sweep import run_sweep_bench

        return run_sweep_bench(args.sweep, args.cluster_samples, args.max_workers)
    sizes = _counts("--fleet-sizes", args.fleet_sizes)
    versus_sizes = _counts("--versus-fleet-sizes", args.versus_fleet_sizes)
    if args.rounds < 1:
        raise UserError(f"--rounds must be at least 1, got {args.rounds}")
    binary = None
    if args.arducopter:
        binary = Path(args.arducopter).resolve()
        if not (binary.is_file() and os.access(binary, os.X_OK)):
            raise UserError(f"--arducopter {args.arducopter}: not an executable file")
        if not (binary.parents[3] / "Tools/autotest/default_params/copter.parm").is_file():
            raise UserError(
                f"--arducopter {args.arducopter}: expected build/sitl/bin/arducopter "
                "in an ArduPilot source tree (its copter.parm is read from there)"
            )
    return run_bench(args.duration, args.backend, args.realtime_seconds, args.soak_hours, sizes,
                     arducopter=binary, only=args.only, rounds=args.rounds,
                     versus_sizes=versus_sizes)  # fmt: skip


def _counts(flag: str, text: str) -> tuple[int, ...]:
    """Vehicle counts like ``10,25``, each one that ``run --count`` takes."""
    from quad_sitl.tools.run import MAX_COUNT

    try:
        sizes = tuple(int(n) for n in text.split(","))
    except ValueError:
        raise UserError(f"{flag} {text!r}: expected counts like 10,25") from None
    if not all(1 <= n <= MAX_COUNT for n in sizes):
        raise UserError(f"{flag} {text!r}: each count must be in 1..{MAX_COUNT}")
    return sizes


def cmd_tune(args: argparse.Namespace) -> int:
    require_numba("quad-sitl tune")
    from quad_sitl.tools.tune import report, tune

    base = _load_params(args).changed()
    result = tune(args.axis, args.settling, args.overshoot, base,
                  max_evaluations=args.evaluations, airframe=_load_airframe(args))  # fmt: skip
    print(report(result, args.settling, args.overshoot, base))
    return 0


def cmd_sweep(args: argparse.Namespace) -> int:
    require_numba("quad-sitl sweep")
    from quad_sitl.tools import sweep_config
    from quad_sitl.tools.sweep import summary, sweep

    try:
        config = sweep_config.load(args.config)
        if args.samples is not None:
            config = sweep_config.with_samples(config, args.samples)
    except sweep_config.ConfigError as e:
        raise UserError(str(e)) from None
    out = Path(args.out or Path(args.config).with_suffix(".csv").name)
    try:
        result = sweep(config, out, scheduler=args.scheduler, resume=args.resume)
    except (FileNotFoundError, OSError) as e:
        raise UserError(str(e)) from None
    if result.interrupted:
        print(
            f"interrupted: {len(result.data['sample'])} of {config.samples} flights kept in "
            f"{out}; continue with: quad-sitl sweep {args.config} --out {out} --resume",
            file=sys.stderr,
        )
        return 130
    print(summary(config, result.data))
    rate = result.flown / result.wall_s if result.wall_s > 0 else math.inf
    print(f"\nflew {result.flown} flights in {result.wall_s:.1f} s ({rate:.0f} flights/s)")
    print(f"rows in {out}")
    if not args.no_plots:
        from quad_sitl.tools.sweep_plots import plot_histograms, plot_map

        stem = out.with_suffix("")
        print(f"wrote {plot_histograms(config, result.data, Path(f'{stem}_hist.png'))}")
        if config.report.map:
            path = Path(f"{stem}_map.png")
            plot_map(config, result.data, config.report.map, config.report.metric, path)
            print(f"wrote {path}")
    return 0


def cmd_selftest(args: argparse.Namespace) -> int:
    if args.fuzz is not None:
        from quad_sitl.tools.fuzz import report

        if not args.fuzz > 0:
            raise InputError(f"--fuzz takes a number of seconds > 0, got {args.fuzz}")
        corpus = Path(args.corpus) if args.corpus else None
        if corpus is not None and not corpus.is_dir():
            raise InputError(f"--corpus {corpus}: not a directory")
        return report(args.fuzz, corpus, args.jobs)
    from quad_sitl.tools.selftest import run_selftest

    return run_selftest()


def cmd_demo_lazy(args: argparse.Namespace) -> int:
    from quad_sitl.tools.demo import cmd_demo

    return cmd_demo(args)


def cmd_plot(args: argparse.Namespace) -> int:
    from quad_sitl.tools.tlog_plot import plot_mission, plot_tlog

    out = plot_tlog(args.log, args.out)
    print(f"wrote {out}")
    mission = plot_mission(args.log, out.with_name(out.stem + "_mission.png"))
    if mission is not None:
        print(f"wrote {mission}")
    return 0


def cmd_params(args: argparse.Namespace) -> int:
    names = listed(args.autopilot)
    if args.defaults:
        sys.stdout.write(
            format_param_file(
                {name: SPECS[name].default for name in names},
                header="quad-sitl default parameters (MAVProxy format: NAME VALUE)",
            )
        )
        return 0
    params = _load_params(args)
    sys.stdout.write(format_param_file({name: params[name] for name in names}))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="quad-sitl",
        description="Software-in-the-loop quadrotor flying the PD cascade of Gilbert & Varghese.",
    )
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("step", help="fly one step from hover and print its metrics")
    p.add_argument("--axis", required=True, choices=["x", "y", "z", "roll", "pitch", "yaw"])
    p.add_argument("--amplitude", type=float, required=True, help="m for x, y, z; rad otherwise")
    p.add_argument("--duration", type=float, default=8.0, help="simulated seconds (default 8)")
    p.add_argument(
        "--disturbance",
        choices=list(DISTURBANCES),
        help="'paper' is the paper's random disturbance (250 mg, 10 Hz)",
    )
    p.add_argument("--plot", metavar="FILE.png")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument(
        "--compensator",
        action="store_true",
        help="turn the robust compensator on in every loop (COMP_XY, COMP_Z, COMP_ATT = 1)",
    )
    p.add_argument(
        "--backend",
        choices=SIM_BACKENDS,
        default="python",
        help=BACKEND_HELP.replace(
            "default: compiled where numba is installed, else python",
            "default: python, which flies one step sooner than numba imports",
        ),
    )
    _add_common(p)
    p.set_defaults(func=cmd_step)

    p = sub.add_parser("run", help="start the MAVLink vehicle (real time)")
    from quad_sitl.tools.run import add_arguments, cmd_run

    add_arguments(p)
    _add_common(p)
    p.set_defaults(func=cmd_run, disturbance=None)

    p = sub.add_parser("view", help="live view in the browser: reference against response, gains")
    from quad_sitl.tools.view import add_arguments as add_view_arguments
    from quad_sitl.tools.view import cmd_view

    add_view_arguments(p)
    p.set_defaults(func=cmd_view)

    p = sub.add_parser("demo", help="start the vehicle and fly the paper's steps over MAVLink")
    p.add_argument("--step-duration", type=float, default=8.0, metavar="S")
    p.add_argument("--plot", default="demo_steps.png", metavar="FILE.png")
    p.set_defaults(func=cmd_demo_lazy)

    p = sub.add_parser("plot", help="reference against response from a .tlog")
    p.add_argument("log", metavar="LOG.tlog")
    p.add_argument("--out", metavar="FILE.png", help="default: LOG.png beside the log")
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser("tune", help="PD gains for a position axis that meet a specification")
    p.add_argument("--axis", required=True, choices=["x", "y", "z"])
    p.add_argument("--settling", type=float, required=True, metavar="S", help="2 %% settling, s")
    p.add_argument("--overshoot", type=float, required=True, metavar="P", help="percent")
    p.add_argument("--disturbance", choices=list(DISTURBANCES))
    p.add_argument("--evaluations", type=int, default=60, help="optimiser budget (default 60)")
    _add_common(p)
    p.set_defaults(func=cmd_tune)

    p = sub.add_parser("sweep", help="Monte Carlo campaign of step flights from a TOML file")
    p.add_argument("config", metavar="CONFIG.toml", help="campaign file (see the README)")
    p.add_argument("--out", metavar="FILE", help="rows, .csv or .parquet (default CONFIG.csv)")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a Dask scheduler (tcp://HOST:PORT), or local:N for N local workers; "
        "default: this process, on all cores",
    )
    p.add_argument("--resume", action="store_true", help="keep the finished rows of --out")
    p.add_argument("--samples", type=int, help="override [scenario] samples")
    p.add_argument("--no-plots", action="store_true", help="skip the figures")
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser("selftest", help="reliability figures: fuzz, flood, kill -9, signing")
    p.add_argument(
        "--fuzz",
        type=float,
        metavar="SECONDS",
        help="instead: coverage-guided fuzzing of the receive path (atheris) for SECONDS; "
        "prints executions, rate, coverage and crashes",
    )
    p.add_argument("--corpus", metavar="DIR", help="with --fuzz: seed corpus (default: the "
                   "repository's tests/fuzz_corpus)")  # fmt: skip
    p.add_argument("--jobs", type=int, default=1, metavar="N",
                   help="with --fuzz: fuzzing processes (default 1)")  # fmt: skip
    p.set_defaults(func=cmd_selftest)

    p = sub.add_parser("reproduce", help="run the paper's study: Figs. 3-6 and Table II")
    p.add_argument("--out", default="reproduce_out", metavar="DIR")
    p.add_argument(
        "--backend",
        choices=SIM_BACKENDS,
        default=None,
        help=BACKEND_HELP,
    )
    _add_common(p)
    p.set_defaults(func=cmd_reproduce, disturbance=None)

    p = sub.add_parser("poles", help="closed-loop poles of each axis of the linear cascade")
    _add_common(p)
    p.set_defaults(func=cmd_poles, disturbance=None)

    p = sub.add_parser("bench", help="every speed figure: headless, over MAVLink, batch")
    p.add_argument("--duration", type=float, default=20.0, help="simulated seconds per run")
    p.add_argument("--backend", choices=["all", *SIM_BACKENDS], default="all")
    p.add_argument(
        "--realtime-seconds",
        type=float,
        default=10.0,
        metavar="S",
        help="how long the 1x timing runs (default 10)",
    )
    p.add_argument(
        "--sweep",
        type=int,
        metavar="N",
        help="instead: sweep throughput, N ten-second flights embedded, then local clusters",
    )
    p.add_argument(
        "--soak-hours",
        type=float,
        default=0.25,
        metavar="H",
        help="simulated hours of the soak item, at full speed (default 0.25; 0 skips it)",
    )
    p.add_argument(
        "--fleet-sizes",
        default="10,25,50,100",
        metavar="N,N,...",
        help="vehicle counts of item 4, run --count N at 1x (default 10,25,50,100)",
    )
    p.add_argument(
        "--arducopter",
        metavar="PATH",
        help="ArduCopter SITL's build/sitl/bin/arducopter: measure it side by side (section V)",
    )
    p.add_argument(
        "--only",
        choices=["items", "versus"],
        help="one part alone: items 0-10, or versus (section V, issue 27's targets beside "
        "ArduCopter SITL's figures)",
    )
    p.add_argument(
        "--rounds",
        type=int,
        default=3,
        metavar="N",
        help="section V: rounds of the ready and flying figures, in turn (default 3)",
    )
    p.add_argument(
        "--versus-fleet-sizes",
        default="50,100,150,200,254",
        metavar="N,N,...",
        help="section V: run --count N hovering at 1x, until one does not hold "
        "(default 50,100,150,200,254)",
    )
    p.add_argument("--cluster-samples", type=int, default=8000, metavar="N")
    p.add_argument("--max-workers", type=int, default=4, metavar="N")
    p.set_defaults(func=cmd_bench)

    p = sub.add_parser("params", help="print parameters as a MAVProxy parameter file")
    p.add_argument("--defaults", action="store_true", help="print the defaults")
    p.add_argument("--autopilot", choices=["ardupilot", "px4"], default="ardupilot",
                   help="the list of that identity: ArduCopter's names, or PX4's")  # fmt: skip
    _add_common(p, airframe=False)  # parameters do not depend on the airframe
    p.set_defaults(func=cmd_params, disturbance=None)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except InputError as exc:  # ParameterError, ConfigError and the rest validate input
        print(f"quad-sitl: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except (ChildDiedError, FlightError) as exc:  # the demo's vehicle died or did not answer
        print(f"quad-sitl: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
