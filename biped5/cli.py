"""``biped5`` command line: ``walk`` runs the closed loop, ``config`` prints its settings,
``plot`` replots saved logs; the studies add their own subcommands."""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

from . import __version__
from .cli_options import add_study_settings_options, build_from_options, finite_positive, study_base, terrain_spec
from .contact import CONTACT_MODES
from .model import BODY_PUSH_POINTS
from .errors import EXIT_INTERRUPTED, EXIT_USAGE, Biped5Error, ConfigError
from .nmpc import BALANCE_MODES, MAX_DESIRED_SPEED, MODES


@dataclasses.dataclass(frozen=True)
class WalkOption:
    """A ``walk`` option and the config field it sets (section None: a WalkConfig field)."""

    flag: str
    section: str | None
    field: str
    help: str
    metavar: str | None = None
    type: type = float
    choices: tuple[str, ...] | None = None


WALK_OPTIONS = (
    WalkOption("--duration", None, "duration", "simulated time [s]", "S"),
    WalkOption("--mode", "nmpc", "mode", "foot placement: adaptive (eq. 8) or a fixed step",
               type=str, choices=MODES),
    WalkOption("--balance", "nmpc", "balance", "balance: static (the paper's: the CoM over the support area) or "
               "dynamic (the capture point within reach of a step; physical contact)", type=str, choices=BALANCE_MODES),
    WalkOption("--speed", "nmpc", "desired_speed", f"desired CoM speed [m/s], in (0, {MAX_DESIRED_SPEED:g}]", "M_S"),
    WalkOption("--horizon", "nmpc", "n_p", "prediction horizon n_p [control steps of dt]", "N", int),
    WalkOption("--control-horizon", "nmpc", "n_c", "control horizon n_c [control steps]", "N", int),
    WalkOption("--push-torque", None, "push_torque", "push on joint 1, the stance ankle [N m] (0: none)", "NM"),
    WalkOption("--push-start", None, "push_start", "push onset [s]", "S"),
    WalkOption("--push-duration", None, "push_duration", "push length [s]", "S"),
    WalkOption("--push-force", None, "push_force",
               "body push: a horizontal force at --push-point [N] (+ forward; 0: none)", "N"),
    WalkOption("--push-point", None, "push_point", "where the body push acts", type=str, choices=BODY_PUSH_POINTS),
    WalkOption("--push-margin", "nmpc", "push_margin",
               "unforeseen push on joint 1 the held torque keeps the feet in their cones under [N m] (0: off)", "NM"),
    WalkOption("--contact", "plant", "contact",
               "plant contact model: physical (wrench cone, impact rules) or ideal (pinned ankles)",
               type=str, choices=CONTACT_MODES),
    WalkOption("--terrain", "plant", "terrain", "the ground: flat, slope:DEG@X, step:H@X, stairs:RISE,RUN,N@X or "
               "points:X,H;X,H;... (x, heights [m]; + up; docs/usage.md)", "SPEC", terrain_spec),
    WalkOption("--mu", "plant", "friction_coefficient", "ground friction coefficient [-] (the plant's, which the NMPC plans with)", "MU"),
    WalkOption("--urdf", None, "urdf", "robot description (URDF, joints and frames as biped5.urdf's)", "PATH",
               str),
)


def port_number(text: str) -> int:
    """argparse type: a TCP port, 0 (a free one) to 65535."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"expected a port in [0, 65535] (0: a free one), got {value}")
    return value


def _base_config(args):
    from .config_io import config_from_log, load_config
    from .scenario import WalkConfig

    if args.config is not None and args.config_from is not None:
        raise ConfigError("--config and --config-from exclude each other: give one")
    if args.config is not None:
        return load_config(args.config)
    if args.config_from is not None:
        return config_from_log(args.config_from)
    return WalkConfig()


def walk_config(args):
    """The WalkConfig of the ``walk`` options: --config / --config-from (or the defaults),
    then each option given on the command line."""
    from .model import load_model

    config = _base_config(args)
    given = [o for o in WALK_OPTIONS if getattr(args, _dest(o)) is not None]
    values = {"nmpc": {}, "plant": {}, None: {}}
    for option in given:
        value = getattr(args, _dest(option))
        if option.field == "urdf":
            value = str(Path(value).resolve())
        values[option.section][option.field] = value
    if "n_p" in values["nmpc"] and "n_c" not in values["nmpc"] and values["nmpc"]["n_p"] < config.nmpc.n_c:
        values["nmpc"]["n_c"] = values["nmpc"]["n_p"]  # a short horizon shortens the control horizon
    config = build_from_options(
        lambda: dataclasses.replace(config, nmpc=dataclasses.replace(config.nmpc, **values["nmpc"]),
                                    plant=dataclasses.replace(config.plant, **values["plant"]), **values[None]),
        {option.field: option.flag for option in given})
    if config.urdf is not None:
        load_model(config.urdf)  # a wrong robot is refused now, not after the run
    return config


def _dest(option: WalkOption) -> str:
    return option.flag[2:].replace("-", "_")


def _check_outputs(args) -> None:
    from .outputs import check_distinct, check_output

    files = [("--log", args.log), ("--summary-json", args.summary_json), ("--record", args.record)]
    for option, path in files:
        check_output(path, option)
    check_output(args.plots, "--plots", folder=True)
    check_distinct([*files, ("--plots", args.plots)])


def _write(result, args) -> int:
    """Write every requested output, each on its own; the number that failed."""
    from .outputs import write_each
    from .scenario import write_outputs

    writers = []
    if args.log:
        writers.append(("--log", args.log, lambda: write_outputs(result, log_path=args.log)))
    if args.summary_json:
        writers.append(("--summary-json", args.summary_json, lambda: write_outputs(result, summary_path=args.summary_json)))
    if args.record:
        from .viz import record_html

        writers.append(("--record", args.record, lambda: record_html(result.log, args.record)))
    if args.plots:
        from .plots import plot_walk

        writers.append(("--plots", args.plots, lambda: plot_walk(result.log, args.plots)))
    return write_each(writers)


def _warn_versions(args, config) -> None:
    """--config-from reruns bit for bit only on the versions, the robot file and the
    numeric kernels (``biped5.numerics``) that made the log: say so when one differs."""
    from .log import WalkLog
    from .model import default_urdf_path
    from .numerics import KERNEL_KEYS, numeric_platform
    from .versions import file_sha256, software_versions

    meta = WalkLog.read_meta(args.config_from)
    urdf = config.urdf if config.urdf is not None else default_urdf_path()
    if meta.get("urdf_sha256") not in (None, file_sha256(urdf)):
        print(f"biped5: note: the robot file {urdf} changed since the log was made: the walk may differ",
              file=sys.stderr)
    logged, now = meta.get("versions"), software_versions()
    if logged is None:
        print("biped5: note: the log records no versions (made before biped5 recorded them): "
              "the walk may differ", file=sys.stderr)
    elif logged != now:
        print(f"biped5: note: the log was made with {logged}, this run uses {now}: the walk may differ",
              file=sys.stderr)
    made_on, here = meta.get("platform"), numeric_platform()
    if isinstance(made_on, dict):  # (logs made before the platform was recorded have none: no note)
        differs = [f"{key} {made_on.get(key)!r} there, {here[key]!r} here" for key in KERNEL_KEYS
                   if made_on.get(key) != here[key]]
        if differs:
            print(f"biped5: note: the log was made with other numeric kernels ({'; '.join(differs)}): the rerun "
                  "may differ in its last bits, and then in its gait (docs/model_choices.md C35)", file=sys.stderr)


def cmd_walk(args) -> int:
    from .scenario import run_walk

    config = walk_config(args)
    _check_outputs(args)
    if args.config_from is not None:
        _warn_versions(args, config)
    try:
        result = run_walk(config, progress=not args.quiet)
    except KeyboardInterrupt as error:
        partial = getattr(error, "partial_result", None)
        if partial is None or partial.log.n_samples == 0:
            print("biped5: interrupted before the first sample; nothing written", file=sys.stderr)
            return EXIT_INTERRUPTED
        failed = _write(partial, args)
        print(f"biped5: interrupted at t = {partial.log.t[-1]:.3f} s; partial outputs written"
              + (f" ({failed} failed)" if failed else ""), file=sys.stderr)
        return EXIT_INTERRUPTED
    except BaseException as error:  # a bug: keep what was simulated, then show it
        partial = getattr(error, "partial_result", None)
        if partial is not None:
            _write(partial, args)
            print(f"biped5: run stopped ({error!r}); partial outputs written", file=sys.stderr)
        raise
    failed = _write(result, args)
    s = result.summary
    status = f"fell at {s['fall_time']:.3f} s: {s['fall_reason']}" if s["fell"] else "walked"
    steps = ", ".join(f"{x:.3f}" for x in s["step_lengths"]) or "none"
    qps = s["qp_solves_per_iteration"]  # (None where no SQP iteration ran)
    rows = s.get("violated_rows") or {}
    worst = f" (most in {next(iter(rows))}: {next(iter(rows.values()))})" if rows else ""
    print(f"{config.nmpc.mode}, {config.plant.contact} contact: {status}; steps [m]: {steps}; "
          f"mean speed {s['mean_speed']:.3f} m/s; "
          f"NMPC median {s['nmpc_ms']['median']:.2f} ms, p99 {s['nmpc_ms']['p99']:.1f} ms; failed solves "
          f"{s['qp_failures']}, violated solves {s['violated_solves']}{worst}, soft rows broken in "
          f"{s['soft_violated_solves']}, QPs per SQP iteration {'n/a' if qps is None else f'{qps:.2f}'}")
    if not s.get("spec_limits_held", True):
        from .summary import spec_verdict

        print(spec_verdict(s))
    if args.view:
        from .viz import view_log

        return view_log(result.log)  # until Ctrl-C: 130
    return 1 if failed else 0


def cmd_config(args) -> int:
    from .config_io import config_to_toml

    sys.stdout.write(config_to_toml(walk_config(args)))
    return 0


def cmd_push_limit(args) -> int:
    from .outputs import check_output, write_text
    from .scenario import largest_survivable_push, study_config

    base, contact, settings = study_base(args)
    config = build_from_options(
        lambda: study_config(base, args.mode, contact, duration=args.duration, push_torque=args.sign * 1.0,
                             push_start=args.push_start, push_duration=args.push_duration),
        {"duration": "--duration", "push_start": "--push-start", "push_duration": "--push-duration"})
    check_output(args.json, "--json")
    best, runs = largest_survivable_push(config, args.high, args.tolerance)
    for magnitude, fell in runs:
        print(f"  {args.sign * magnitude:8.1f} N m: {'fell' if fell else 'walked'}")
    print(f"{args.mode}, {contact} contact: largest survived push {args.sign * best:.1f} N m "
          f"(onset {args.push_start} s, {args.push_duration} s long, within {args.tolerance} N m)")
    if args.json:
        report = {"mode": args.mode, "contact": contact, "config": settings,
                  "sign": args.sign, "push_start": args.push_start,
                  "push_duration": args.push_duration, "tolerance": args.tolerance, "high": args.high,
                  "largest_survived": args.sign * best,
                  "runs": [{"torque": args.sign * m, "fell": fell} for m, fell in runs]}
        write_text(args.json, json.dumps(report, indent=2))
    return 0


def cmd_plot(args) -> int:
    from .log import WalkLog
    from .outputs import check_output
    from .plots import plot_walk

    if args.labels is not None and len(args.labels) != len(args.logs):
        raise Biped5Error(f"--labels: {len(args.labels)} labels for {len(args.logs)} logs; give one per log")
    check_output(args.out, "--out", folder=True)
    logs = [WalkLog.read(path) for path in args.logs]
    for path in plot_walk(logs, args.out, labels=args.labels):
        print(path)
    return 0


def cmd_view(args) -> int:
    from .viz import view_log  # meshcat and its server: imported by this command only
    from .log import WalkLog

    return view_log(WalkLog.read(args.log), port=args.port, speed=args.speed, follow=args.follow)


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults shown after each help text, except where there is none to show."""

    def _get_help_string(self, action):
        if action.default is None or action.nargs == 0 or action.default == argparse.SUPPRESS:
            return action.help  # nothing to show, or a flag (its default is its absence)
        if isinstance(action.default, (list, tuple)):
            return f"{action.help} (default: {','.join(str(v) for v in action.default)})"
        return super()._get_help_string(action)


def _add_walk_options(parser: argparse.ArgumentParser) -> None:
    """The options shared by ``walk`` and ``config``, with the defaults of WalkConfig()."""
    from .scenario import WalkConfig

    defaults = WalkConfig()
    parser.add_argument("--config", type=Path, metavar="FILE.toml",
                        help="TOML file (WalkConfig keys, [nmpc] [sqp] [plant] tables); options below override it (default: none)")
    parser.add_argument("--config-from", type=Path, metavar="LOG.npz",
                        help="rerun a logged walk: its config (bit for bit on the same versions); options override it (default: none)")
    for option in WALK_OPTIONS:
        default = getattr(getattr(defaults, option.section) if option.section else defaults, option.field)
        shown = "the packaged model" if default is None else getattr(default, "spec", default)  # a Terrain by its spec
        parser.add_argument(option.flag, type=option.type, choices=option.choices, metavar=option.metavar,
                            help=f"{option.help} (default: {shown}, or the config file's)")


class _VersionAction(argparse.Action):
    """--version: the versions, on a second line the numeric kernels this process runs
    (``biped5.numerics``; read only when asked, since it loads numpy), for bug reports and
    for comparing machines, and on a third whether the compiled prediction kernel imports."""

    def __init__(self, option_strings, version: str, dest=argparse.SUPPRESS, default=argparse.SUPPRESS,
                 help="show the versions and the numeric kernels, then exit"):
        super().__init__(option_strings, dest, nargs=0, default=default, help=help)
        self.version = version

    def __call__(self, parser, namespace, values, option_string=None):
        from .numerics import numeric_platform

        from .kernel import available

        kernels = numeric_platform()
        simd = ", ".join(kernels["numpy_simd"]) or "baseline"
        prediction = "compiled (biped5/_kernel)" if available() else "python only (the compiled kernel did not build)"
        print(f"{self.version}\nnumeric kernels: {kernels['machine']}, {kernels['cpu']}, "
              f"OpenBLAS {kernels['blas_core']}, numpy SIMD {simd}\nprediction kernel: {prediction}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    from .versions import software_versions

    parser = argparse.ArgumentParser(prog="biped5", description=__doc__, formatter_class=HelpFormatter)
    libraries = ", ".join(f"{k} {v}" for k, v in software_versions().items() if k != "biped5")
    parser.add_argument("--version", action=_VersionAction, version=f"biped5 {__version__} ({libraries})")
    sub = parser.add_subparsers(dest="command", required=True)
    walk = sub.add_parser("walk", help="run the closed-loop NMPC walk", formatter_class=HelpFormatter)
    _add_walk_options(walk)
    walk.add_argument("--summary-json", type=Path, metavar="PATH.json", help="the run's figures, JSON (default: not written)")
    walk.add_argument("--log", type=Path, metavar="PATH.npz", help="every sample of the run, NPZ without pickle (default: not written)")
    walk.add_argument("--record", type=Path, metavar="PATH.html", help="self-contained Meshcat recording (default: not written)")
    walk.add_argument("--plots", type=Path, metavar="DIR", help="write the paper-style figures (PNG) here (default: not written)")
    walk.add_argument("--view", action="store_true", help="then watch it in Meshcat on 127.0.0.1 (Ctrl-C ends)")
    walk.add_argument("--quiet", action="store_true", help="no progress bar")
    walk.set_defaults(func=cmd_walk)
    config = sub.add_parser("config", help="print the effective walk config as TOML (same options as walk)",
                            formatter_class=HelpFormatter)
    _add_walk_options(config)
    config.set_defaults(func=cmd_config)
    limit = sub.add_parser("push-limit", help="bisection on the push magnitude a mode survives",
                           formatter_class=HelpFormatter)
    limit.add_argument("--mode", choices=MODES, default="adaptive", help="foot placement")
    limit.add_argument("--push-start", type=float, default=1.46, metavar="S", help="push onset [s]")
    limit.add_argument("--push-duration", type=float, default=0.2, metavar="S", help="push length [s]")
    limit.add_argument("--duration", type=float, default=3.5, metavar="S", help="each run's simulated time [s]")
    limit.add_argument("--high", type=finite_positive, default=1200.0, metavar="NM",
                       help="upper end of the bisection [N m]")
    limit.add_argument("--tolerance", type=finite_positive, default=25.0, metavar="NM", help="bisection resolution [N m]")
    limit.add_argument("--sign", type=float, choices=(1.0, -1.0), default=1.0, help="+1 forward, -1 backward push")
    add_study_settings_options(limit)
    limit.add_argument("--json", type=Path, metavar="PATH.json", help="the bisection's runs and result (default: not written)")
    limit.set_defaults(func=cmd_push_limit)
    plot = sub.add_parser("plot", help="replot saved logs (one, or several overlaid)", formatter_class=HelpFormatter)
    plot.add_argument("logs", nargs="+", metavar="LOG.npz", help="logs written by walk --log")
    plot.add_argument("--out", type=Path, default=Path("figs"), metavar="DIR", help="folder for the PNG figures")
    plot.add_argument("--labels", nargs="+", metavar="LABEL",
                      help="legend label of each log, in order (default: each log's mode, numbered when repeated)")
    plot.set_defaults(func=cmd_plot)
    view = sub.add_parser("view", help="serve a saved walk in Meshcat on 127.0.0.1 until Ctrl-C")
    view.add_argument("log", type=Path, metavar="LOG.npz", help="a log written by walk --log")
    view.add_argument("--port", type=port_number, default=0, metavar="N", help="HTTP port (0: a free one)")
    view.add_argument("--speed", type=finite_positive, default=1.0, metavar="S",
                      help="playback speed [simulated s per wall-clock s]")
    view.add_argument("--no-follow", dest="follow", action="store_false",
                      help="frame the whole walk instead of following the CoM")
    view.set_defaults(func=cmd_view)
    from .studies.cli import add_subcommands  # the only core import of the studies: their subcommands

    add_subcommands(sub)
    for command in sub.choices.values():  # every subcommand's help shows the defaults
        command.formatter_class = HelpFormatter
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one command; a refused input or output is one line on stderr and exit 2,
    Ctrl-C one line and exit 130, never a traceback."""
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except (Biped5Error, ValueError) as error:
        print(f"biped5: error: {error}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("biped5: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
