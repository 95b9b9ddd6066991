"""The studies' subcommands: ``biped5 sweep``, ``long-walk``, ``mismatch``, ``draws`` and ``bench``.

``biped5.cli`` calls ``add_subcommands`` on its subparsers, and that is the one edge between
the two: the options both take are in ``biped5.cli_options``; the studies import only public
biped5 API, and nothing else of the core package imports from here.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
import time
from pathlib import Path

from ..cli_options import add_study_settings_options, build_from_options, finite_positive, study_base
from ..errors import EXIT_INTERRUPTED, ConfigError
from ..nmpc import MODES
from ..outputs import check_output
from . import bench
from .draws import DEFAULT_DRAWS, DEFAULT_SPACING, draw_configs, draws_markdown, run_draw, tally
from .executor import make_executor, run_parallel
from .long_walk import long_walk_report
from .mismatch import MISMATCH_CASES, MismatchCase, mismatch_markdown, mismatch_record, run_mismatch_case
from .push_sweep import (AFTER_PUSH, GRIDS, MAGNITUDE_UNITS, PUSH_DURATION, PUSH_KINDS, GaitCycle, build_cases, format_signed, measure_gait,
                         run_sweep, sweep_markdown)
from .writers import write_json, write_text


def add_subcommands(sub) -> None:
    """Register every study's subcommand on the ``biped5`` CLI's subparsers."""
    add_bench_subcommand(sub)
    add_study_subcommands(sub)


# ------------------------------------------------------------ sweep, long walk, mismatch
def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _modes(text: str) -> list[str]:
    modes = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise argparse.ArgumentTypeError(f"modes must be from {MODES}, got {text!r}")
    return modes


def _add_parallel_options(parser) -> None:
    parser.add_argument("--workers", type=int, default=2, metavar="N", help="local worker processes")
    parser.add_argument("--dask", metavar="ADDRESS", help="run on a Dask scheduler at ADDRESS, or 'local' for a LocalCluster (default: local processes, --workers)")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _check_workers(args) -> None:
    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")


def cmd_sweep(args) -> int:
    _check_workers(args)
    magnitudes, n_dsp, n_ssp = GRIDS[args.grid]
    magnitudes = args.magnitudes if args.magnitudes is not None else list(magnitudes)
    n_dsp = args.dsp_onsets if args.dsp_onsets is not None else n_dsp
    n_ssp = args.ssp_onsets if args.ssp_onsets is not None else n_ssp
    if n_dsp < 0 or n_ssp < 0 or n_dsp + n_ssp == 0 or any(t == 0 or not math.isfinite(t) for t in magnitudes):
        raise ConfigError("need at least one onset and non-zero finite magnitudes")
    out = Path(args.out)
    json_path, csv_path, png_path = (args.json or out / "sweep.json", args.csv or out / "sweep.csv",
                                     args.png or out / "sweep.png")
    for option, path in (("--json", json_path), ("--csv", csv_path), ("--png", png_path), ("--markdown", args.markdown)):
        check_output(path, option)
    base, contact, settings = study_base(args)
    done: list[dict] = []
    gaits = None
    if args.resume and Path(json_path).is_file():
        try:
            previous = json.loads(Path(json_path).read_text())
        except (json.JSONDecodeError, UnicodeDecodeError) as error:
            raise ConfigError(f"--resume: {json_path} is not a sweep's JSON ({error})") from None
        earlier = previous.get("meta", {}).get("contact", "ideal")  # sweeps before contact modes: ideal
        if earlier != contact:
            raise ConfigError(f"--resume: {json_path} holds a '{earlier}' contact sweep, not '{contact}'")
        if previous.get("meta", {}).get("config") != json.loads(json.dumps(settings)):
            raise ConfigError(f"--resume: {json_path} was swept with other settings (--config) than these")
        done = [r for r in previous.get("cases", []) if not r.get("error")]
        gaits = previous.get("gait")
    with make_executor(args.dask, args.workers) as executor:
        if not gaits or any(m not in gaits for m in args.modes):
            print(f"measuring the undisturbed gait cycle ({', '.join(args.modes)}) ...", file=sys.stderr)
            cycles = run_parallel(functools.partial(_gait_or_error, contact=contact, base=base), list(args.modes),
                                  executor, progress=False)
            errors = [c["error"] for c in cycles if c.get("error")]
            if errors:
                raise ConfigError("; ".join(errors))
            gaits = {c["mode"]: {k: c[k] for k in ("mode", "impact", "liftoff", "next_impact", "step_length")} for c in cycles}
        gaits = {m: gaits[m] for m in args.modes}
        for mode, g in gaits.items():
            cycle = GaitCycle(**g)
            print(f"{mode}: cycle {cycle.impact:.3f} -> {cycle.next_impact:.3f} s (period {cycle.period:.3f} s, "
                  f"DSP {cycle.dsp_fraction:.0%}), onsets {cycle.onsets(n_dsp, n_ssp)}", file=sys.stderr)
        cases = build_cases(gaits, magnitudes, n_dsp, n_ssp, args.after, args.push_duration, contact, base, args.push)
        meta = {"kind": "biped5 push sweep", "contact": contact, "config": settings, "grid": args.grid,
                "kind": args.push, "magnitudes": magnitudes, "dsp_onsets": n_dsp,
                "ssp_onsets": n_ssp, "push_duration": args.push_duration, "after_push": args.after,
                "gait": gaits, "executor": "dask " + args.dask if args.dask else f"processes x{args.workers}"}
        start = time.perf_counter()
        try:
            report = run_sweep(cases, executor, json_path, csv_path, png_path, meta, not args.quiet, done)
        except KeyboardInterrupt:
            print(f"biped5: interrupted; partial results in {json_path}, {csv_path}", file=sys.stderr)
            return EXIT_INTERRUPTED
    print(f"{report['n_done']}/{report['n_cases']} cases in {time.perf_counter() - start:.0f} s wall: "
          f"{json.dumps(report['counts'])}")
    for mode, phases in report["max_survivable"].items():
        cells = ", ".join(f"{label}: {format_signed(v['negative'])}/{format_signed(v['positive'])}" for label, v in phases.items())
        print(f"largest survivable push (negative/positive) [{MAGNITUDE_UNITS[args.push]}], {mode}: {cells}")
    if args.markdown:
        write_text(Path(args.markdown), sweep_markdown(report))
    print(f"wrote {json_path}, {csv_path}, {png_path}" + (f", {args.markdown}" if args.markdown else ""))
    return 0


def _gait_or_error(mode: str, contact: str = "physical", base=None) -> dict:
    try:
        return measure_gait(mode, contact=contact, base=base)
    except Exception as error:
        return {"mode": mode, "error": f"{mode}: {type(error).__name__}: {error}"}


def cmd_long_walk(args) -> int:
    from ..scenario import run_walk, study_config

    base, contact, settings = study_base(args)
    config = build_from_options(lambda: study_config(base, args.mode, contact, duration=args.duration),
                                {"duration": "--duration"})
    check_output(args.json, "--json")
    check_output(args.log, "--log")
    start = time.perf_counter()

    def save(result) -> dict:
        report = {"kind": "biped5 long walk", "mode": args.mode, "contact": contact,
                  "config": settings,
                  **long_walk_report(result.summary, result.log, args.skip_steps), "wall_s": time.perf_counter() - start}
        if args.json:
            write_json(Path(args.json), report)
        if args.log:
            result.log.save(args.log)
        return report

    try:
        result = run_walk(config, progress=not args.quiet)
    except KeyboardInterrupt as error:
        save(error.partial_result)
        print("biped5: interrupted; partial results written", file=sys.stderr)
        return EXIT_INTERRUPTED
    report = save(result)
    status = f"fell at {report['fall_time']:.3f} s ({report['fall_reason']})" if report["fell"] else "did not fall"
    L, T = report["step_length"], report["step_period"]
    print(f"{args.mode}, {args.duration:g} s: {status}; {report['n_steps']} steps")
    if L["n"]:
        print(f"step length [m]: mean {L['mean']:.4f} std {L['std']:.4f} min {L['min']:.4f} max {L['max']:.4f}")
    if T["n"]:
        print(f"step period [s]: mean {T['mean']:.4f} std {T['std']:.4f} min {T['min']:.4f} max {T['max']:.4f}")
    print(f"mean speed {report['mean_speed']:.3f} m/s; wall {report['wall_s']:.0f} s")
    return 0


def cmd_mismatch(args) -> int:
    _check_workers(args)
    check_output(args.json, "--json")
    check_output(args.markdown, "--markdown")
    base, contact, settings = study_base(args)
    cases = [MismatchCase(name, mode, mass, inertia, args.duration, contact, base)
             for name, mass, inertia in MISMATCH_CASES for mode in args.modes]
    records: list[dict] = []

    def save() -> None:
        report = {"kind": "biped5 model mismatch", "duration": args.duration,
                  "config": settings,
                  "note": "plant: modified model; controller: nominal model", "n_cases": len(cases),
                  "n_done": len(records), "cases": sorted(records, key=lambda r: (r["name"], r["mode"]))}
        if args.json:
            write_json(Path(args.json), report)
        if args.markdown:
            write_text(Path(args.markdown), mismatch_markdown(records))

    with make_executor(args.dask, args.workers) as executor:
        try:
            run_parallel(run_mismatch_case, cases, executor, on_result=lambda r: (records.append(r), save()),
                         progress=not args.quiet, desc="mismatch",
                         error_record=lambda case, message: {**mismatch_record(case), "error": message})
        except KeyboardInterrupt:
            save()
            print("biped5: interrupted; partial results written", file=sys.stderr)
            return EXIT_INTERRUPTED
    save()
    print(mismatch_markdown(records), end="")
    return 0


def cmd_draws(args) -> int:
    from ..scenario import study_config

    _check_workers(args)
    check_output(args.json, "--json")
    check_output(args.markdown, "--markdown")
    base, contact, settings = study_base(args)
    mode = args.mode or (base.nmpc.mode if base is not None else MODES[0])
    config = build_from_options(lambda: study_config(base, mode, contact, duration=args.duration),
                                {"duration": "--duration"})
    draws = build_from_options(lambda: draw_configs(config, args.draws, args.spacing),
                               {"draws": "--draws", "spacing": "--spacing"})
    records: list[dict] = []

    def save() -> dict:
        summary = tally(records)
        report = {"kind": "biped5 draws", "mode": mode, "contact": contact, "duration": args.duration,
                  "config": settings, "spacing": args.spacing, "n_draws": len(draws), "n_done": len(records),
                  "tally": summary, "draws": sorted(records, key=lambda r: r["index"])}
        if args.json:
            write_json(Path(args.json), report)
        if args.markdown:
            write_text(Path(args.markdown), draws_markdown(records, summary))
        return summary

    with make_executor(args.dask, args.workers) as executor:
        try:
            run_parallel(run_draw, draws, executor, on_result=lambda r: (records.append(r), save()),
                         progress=not args.quiet, desc="draws",
                         error_record=lambda draw, message: {"index": draw.index, "hip_x_offset": draw.offset,
                                                             "error": message})
        except KeyboardInterrupt:
            save()
            print("biped5: interrupted; partial results written", file=sys.stderr)
            return EXIT_INTERRUPTED
    print(draws_markdown(records, save()), end="")
    return 0


def add_study_subcommands(sub) -> None:
    """Register ``biped5 sweep``, ``long-walk``, ``mismatch`` and ``draws``."""
    sweep = sub.add_parser("sweep", help="push-recovery envelope: torque x onset phase x mode",
                           description="Each case is a full closed-loop run with a push on joint 1; onsets "
                                       "are spread over one gait cycle (1st to 2nd impact) of each mode's "
                                       "undisturbed walk.")
    sweep.add_argument("--grid", choices=tuple(GRIDS), default="small",
                       help="small: 3 magnitudes x 2 onsets (minutes); paper: +-100..600 (N m or N) x 8 onsets")
    sweep.add_argument("--push", choices=PUSH_KINDS, default="torque",
                       help="the push: a torque on joint 1 (the paper's) or a horizontal force at the torso's CoM")
    sweep.add_argument("--magnitudes", type=_floats, metavar="M1,M2,...", help="override the grid's magnitudes, [N m] for a torque push, [N] for a force push; a list that starts negative needs =, as in --magnitudes=-200,100 (default: the grid's)")
    sweep.add_argument("--dsp-onsets", type=int, metavar="N", help="onsets inside the DSP (default: the grid's)")
    sweep.add_argument("--ssp-onsets", type=int, metavar="N", help="onsets inside the SSP (default: the grid's)")
    sweep.add_argument("--modes", type=_modes, default=list(MODES), metavar="M1,M2", help="modes to sweep")
    sweep.add_argument("--push-duration", type=finite_positive, default=PUSH_DURATION, metavar="S", help="push length [s]")
    sweep.add_argument("--after", type=finite_positive, default=AFTER_PUSH, metavar="S", help="simulated time after the push ends [s]")
    sweep.add_argument("--out", type=Path, default=Path("out/sweep"), metavar="DIR",
                       help="default folder of the outputs (sweep.json, sweep.csv, sweep.png)")
    sweep.add_argument("--json", type=Path, metavar="PATH", help="every case and the tables (default: OUT/sweep.json)")
    sweep.add_argument("--csv", type=Path, metavar="PATH", help="one row per case (default: OUT/sweep.csv)")
    sweep.add_argument("--png", type=Path, metavar="PATH", help="the envelope heat map (default: OUT/sweep.png)")
    sweep.add_argument("--markdown", type=Path, metavar="PATH",
                       help="largest survivable push per onset, markdown table (default: not written)")
    sweep.add_argument("--resume", action="store_true", help="keep the finished cases of an existing --json file")
    add_study_settings_options(sweep)
    _add_parallel_options(sweep)
    sweep.set_defaults(func=cmd_sweep)

    long = sub.add_parser("long-walk", help="long undisturbed walk: spread of step length and period")
    long.add_argument("--duration", type=finite_positive, default=60.0, metavar="S", help="simulated time [s]")
    long.add_argument("--mode", choices=MODES, default="adaptive", help="foot placement")
    long.add_argument("--skip-steps", type=int, default=2, metavar="N", help="start-up steps left out of 'steady'")
    long.add_argument("--json", type=Path, metavar="PATH", help="the statistics (default: not written)")
    long.add_argument("--log", type=Path, metavar="PATH.npz", help="the walk's log (default: not written)")
    long.add_argument("--quiet", action="store_true", help="no progress bar")
    add_study_settings_options(long)
    long.set_defaults(func=cmd_long_walk)

    mismatch = sub.add_parser("mismatch", help="plant model != controller model (torso mass, inertias)")
    mismatch.add_argument("--duration", type=finite_positive, default=6.0, metavar="S", help="simulated time of each run [s]")
    mismatch.add_argument("--modes", type=_modes, default=list(MODES), metavar="M1,M2", help="modes to run")
    mismatch.add_argument("--json", type=Path, metavar="PATH", help="every case (default: not written)")
    mismatch.add_argument("--markdown", type=Path, metavar="PATH", help="the table (default: not written)")
    add_study_settings_options(mismatch)
    _add_parallel_options(mismatch)
    mismatch.set_defaults(func=cmd_mismatch)

    draws = sub.add_parser("draws", help="one walk from postures 0.1 mm apart: its result, or one draw of a chaotic loop?",
                           description="Runs one walk (--config's settings, --mode, --duration) from initial hip "
                                       "x offsets 0, +s, -s, +2s, ... (s = --spacing) and tallies the draws: how "
                                       "many walk, how many hold every SPEC bound, steps, violated solves, NMPC time.")
    draws.add_argument("--draws", type=int, default=DEFAULT_DRAWS, metavar="N", help="number of draws")
    draws.add_argument("--spacing", type=float, default=DEFAULT_SPACING, metavar="M",
                       help="spacing of the initial hip x offsets [m]")
    draws.add_argument("--duration", type=finite_positive, default=10.0, metavar="S", help="simulated time of each draw [s]")
    draws.add_argument("--mode", choices=MODES, help="foot placement (default: the config file's, else adaptive)")
    draws.add_argument("--json", type=Path, metavar="PATH", help="every draw and the tally (default: not written)")
    draws.add_argument("--markdown", type=Path, metavar="PATH", help="the table (default: not written)")
    add_study_settings_options(draws)
    _add_parallel_options(draws)
    draws.set_defaults(func=cmd_draws)


# ------------------------------------------------------------------------------ bench
def cmd_bench(args) -> int:
    check_output(args.json, "--json")
    result = bench.run_benchmark(states=args.states, quick=args.quick, progress=not args.quiet,
                                 record_duration=args.record_duration, slsqp_tol=args.slsqp_tol,
                                 qp_backends=args.qp or ())
    print(bench.format_table(result))
    if args.json is not None:
        print(f"wrote {bench.write_result(result, args.json)}")
    return 0


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def _qp_backend(text: str) -> str:
    """An installed QP backend name (argparse type of --qp)."""
    try:
        return bench.check_qp_backends([text])[0]
    except ValueError as error:
        raise argparse.ArgumentTypeError(str(error)) from None


def add_bench_subcommand(sub) -> None:
    """Register ``biped5 bench`` on the CLI's subparsers."""
    parser = sub.add_parser("bench", help="NMPC speed: SQP, RTI vs SLSQP, QP backends, real time, horizon "
                                          "scaling, profile",
                            description=bench.__doc__.split("\n\n")[0])
    parser.add_argument("--states", type=_positive_int, default=30, metavar="N",
                        help="number of recorded states for the solver comparison")
    parser.add_argument("--quick", action="store_true",
                        help="small run (few states, short walks, no n_p = 40, n_c = n_p only up to 10)")
    parser.add_argument("--json", type=Path, metavar="PATH", help="write every figure as JSON here (default: not written)")
    parser.add_argument("--record-duration", type=finite_positive, metavar="S",
                        help="simulated time of the walk the states are recorded from (default 3 s, quick 0.5 s)")
    parser.add_argument("--slsqp-tol", type=finite_positive, metavar="FTOL",
                        help="SLSQP ftol (default: the SQP's tolerance mapped into SLSQP's units per state)")
    parser.add_argument("--qp", nargs="+", type=_qp_backend, metavar="NAME",
                        help="also replay the SQP's recorded QPs on these backends (proxqp, and daqp, piqp when "
                             "installed: pip install biped5[bench]); ProxQP cold and warm always run (default: none more)")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.set_defaults(func=cmd_bench)
