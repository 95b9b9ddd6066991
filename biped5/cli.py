"""``biped5`` command line: ``walk`` runs the closed loop, ``plot`` replots saved logs."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from .errors import Biped5Error


def _walk_config(args):
    from .scenario import WalkConfig, load_config

    config = load_config(args.config) if args.config else WalkConfig()
    top = {k: v for k, v in (("duration", args.duration), ("push_torque", args.push_torque),
                             ("push_start", args.push_start), ("push_duration", args.push_duration))
           if v is not None}
    nmpc = {k: v for k, v in (("mode", args.mode), ("desired_speed", args.speed), ("n_p", args.horizon),
                              ("n_c", args.control_horizon)) if v is not None}
    if args.control_horizon is None and args.horizon is not None and args.horizon < config.nmpc.n_c:
        nmpc["n_c"] = args.horizon
    plant = {k: v for k, v in (("contact", args.contact), ("friction_coefficient", args.mu)) if v is not None}
    if args.mu is not None:  # the ground's mu, known to the controller too
        nmpc["friction_coefficient"] = args.mu
    return dataclasses.replace(config, nmpc=dataclasses.replace(config.nmpc, **nmpc),
                               plant=dataclasses.replace(config.plant, **plant), **top)


def _write(result, args) -> None:
    from .scenario import write_outputs

    write_outputs(result, args.log, args.summary_json)
    if args.record:
        from .viz import record_html

        record_html(result.log, args.record)
    if args.plots:
        from .plots import plot_walk

        plot_walk(result.log, args.plots)


def cmd_walk(args) -> int:
    from .scenario import run_walk

    config = _walk_config(args)
    try:
        result = run_walk(config, progress=not args.quiet)
    except BaseException as error:
        partial = getattr(error, "partial_result", None)
        if partial is not None:
            _write(partial, args)
            print(f"run stopped at t = {partial.log.t[-1] if partial.log.n_samples else 0:.3f} s "
                  f"({error!r}); partial outputs written", file=sys.stderr)
        raise
    _write(result, args)
    s = result.summary
    status = f"fell at {s['fall_time']:.3f} s: {s['fall_reason']}" if s["fell"] else "walked"
    steps = ", ".join(f"{x:.3f}" for x in s["step_lengths"]) or "none"
    print(f"{config.nmpc.mode}, {config.plant.contact} contact: {status}; steps [m]: {steps}; "
          f"mean speed {s['mean_speed']:.3f} m/s; "
          f"NMPC median {s['nmpc_ms']['median']:.2f} ms; failed solves {s['qp_failures']}")
    return 0


def cmd_push_limit(args) -> int:
    from .nmpc import NmpcConfig
    from .plant import PlantConfig
    from .scenario import WalkConfig, largest_survivable_push

    config = WalkConfig(duration=args.duration, push_torque=args.sign * 1.0, push_start=args.push_start,
                        push_duration=args.push_duration, nmpc=NmpcConfig(mode=args.mode),
                        plant=PlantConfig(contact=args.contact))
    best, runs = largest_survivable_push(config, args.high, args.tolerance)
    for magnitude, fell in runs:
        print(f"  {args.sign * magnitude:8.1f} N m: {'fell' if fell else 'walked'}")
    print(f"{args.mode}, {args.contact} contact: largest survived push {args.sign * best:.1f} N m "
          f"(onset {args.push_start} s, {args.push_duration} s long, within {args.tolerance} N m)")
    return 0


def cmd_plot(args) -> int:
    from .log import WalkLog
    from .plots import plot_walk

    if args.labels is not None and len(args.labels) != len(args.logs):
        raise Biped5Error(f"--labels: {len(args.labels)} labels for {len(args.logs)} logs; give one per log")
    logs = []
    for path in args.logs:
        if not Path(path).is_file():
            raise Biped5Error(f"log file not found: {path}")
        logs.append(WalkLog.load(path))
    for path in plot_walk(logs, args.out, labels=args.labels):
        print(path)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="biped5", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    walk = sub.add_parser("walk", help="run the closed-loop NMPC walk")
    walk.add_argument("--config", type=Path, help="TOML file (WalkConfig keys, [nmpc] [sqp] [plant] tables)")
    walk.add_argument("--mode", choices=("adaptive", "fixed"))
    walk.add_argument("--push-torque", type=float, metavar="NM", help="push on joint 1 [N m] (0: none)")
    walk.add_argument("--push-start", type=float, metavar="S")
    walk.add_argument("--push-duration", type=float, metavar="S")
    walk.add_argument("--speed", type=float, metavar="M_S", help="desired CoM speed [m/s]")
    walk.add_argument("--duration", type=float, metavar="S", help="simulated time [s]")
    walk.add_argument("--horizon", type=int, metavar="N", help="prediction horizon n_p")
    walk.add_argument("--control-horizon", type=int, metavar="N", help="control horizon n_c")
    walk.add_argument("--contact", choices=("physical", "ideal"),
                      help="plant contact model: physical (wrench cone, impact rules; default) or ideal (pinned ankles)")
    walk.add_argument("--mu", type=float, metavar="MU", help="ground friction coefficient (plant and NMPC)")
    walk.add_argument("--summary-json", type=Path, metavar="PATH")
    walk.add_argument("--log", type=Path, metavar="PATH.npz")
    walk.add_argument("--record", type=Path, metavar="PATH.html", help="self-contained Meshcat recording")
    walk.add_argument("--plots", type=Path, metavar="DIR", help="write the paper-style figures here")
    walk.add_argument("--quiet", action="store_true", help="no progress bar")
    walk.set_defaults(func=cmd_walk)
    limit = sub.add_parser("push-limit", help="bisection on the push magnitude a mode survives")
    limit.add_argument("--mode", choices=("adaptive", "fixed"), default="adaptive")
    limit.add_argument("--push-start", type=float, default=1.46, metavar="S")
    limit.add_argument("--push-duration", type=float, default=0.2, metavar="S")
    limit.add_argument("--duration", type=float, default=3.5, metavar="S", help="each run's simulated time")
    limit.add_argument("--high", type=float, default=1200.0, metavar="NM", help="upper end of the bisection")
    limit.add_argument("--tolerance", type=float, default=25.0, metavar="NM")
    limit.add_argument("--sign", type=float, choices=(1.0, -1.0), default=1.0, help="+1 forward, -1 backward push")
    limit.add_argument("--contact", choices=("physical", "ideal"), default="physical", help="plant contact model")
    limit.set_defaults(func=cmd_push_limit)
    plot = sub.add_parser("plot", help="replot saved logs (one, or two overlaid)")
    plot.add_argument("logs", nargs="+", metavar="LOG.npz")
    plot.add_argument("--out", type=Path, default=Path("figs"))
    plot.add_argument("--labels", nargs="+", metavar="LABEL",
                      help="legend label of each log, in order (default: each log's mode, numbered when repeated)")
    plot.set_defaults(func=cmd_plot)
    from .studies.cli import add_subcommands  # bench, sweep, long-walk, mismatch

    add_subcommands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except (Biped5Error, ValueError) as error:
        print(f"biped5: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
