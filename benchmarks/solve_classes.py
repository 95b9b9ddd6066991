"""Where the closed loop's NMPC time goes, by the part of the gait each solve starts in
(a script, not a test; issue 10's profile by cause rather than by function).

Usage: python benchmarks/solve_classes.py [--duration S] [--speed M_S] [--config FILE.toml] [--json PATH]

Runs the undisturbed walk (``run_walk(WalkConfig(duration, speed))``; with ``--config``,
the walk's settings file, as ``biped5 walk --config`` reads it, under the duration and
speed given) and sorts every
solve by the measured state it starts from: double support; single support with the
swing ankle behind the stance ankle (V = 1) near the ground, rising, or above the
backed-off swing-height bound h_m - backoff (the rows there cannot all hold: C17); with
it past the stance ankle (V = 2) in the swing or near the ground before touchdown. For
each class: solves, their share of the NMPC wall time, median wall [ms] and SQP
iterations, solves at the iteration cap, solves that end with a violated row and, in
single support, solved plans whose horizon crosses a predicted touchdown.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

try:
    import biped5  # noqa: F401
except ImportError:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from biped5.config_io import load_config  # noqa: E402
from biped5.errors import Biped5Error  # noqa: E402
from biped5.nmpc import NmpcConfig  # noqa: E402
from biped5.scenario import WalkConfig, run_walk  # noqa: E402
from biped5.state import Phase  # noqa: E402
from biped5.studies.bench import sample_after_solve  # noqa: E402

#: swing-ankle height below which a single-support state counts as near the ground [m]
NEAR_GROUND = 0.03
#: a solve that ends with a summed violation above this kept a row violated [-]
VIOLATED = 1e-6
CLASSES = ("DSP", "SSP V=1 near the ground", "SSP V=1 rising", "SSP V=1 above h_m - backoff",
           "SSP V=2 swing", "SSP V=2 near the ground")


def solve_class(phase: int, height: float, ahead: float, cap: float) -> str:
    """The class of a solve from its measured phase, swing-ankle height [m] and position
    ahead of the stance ankle [m]; cap = h_m - backoff [m]."""
    if phase == Phase.DSP:
        return CLASSES[0]
    if ahead < 0:
        return CLASSES[1] if height < NEAR_GROUND else CLASSES[3] if height > cap else CLASSES[2]
    return CLASSES[5] if height < NEAR_GROUND else CLASSES[4]


def measure(duration: float, speed: float | None = None, base: WalkConfig = WalkConfig()) -> dict:
    """The solve classes of ``base`` walked for ``duration`` [s] at ``speed`` [m/s] (None:
    base's own)."""
    nmpc = base.nmpc if speed is None else dataclasses.replace(base.nmpc, desired_speed=speed)
    config = dataclasses.replace(base, duration=duration, nmpc=nmpc)
    start = time.perf_counter()
    result = run_walk(config)
    wall = time.perf_counter() - start
    log, reports = result.log, result.controller.reports
    cap = config.nmpc.swing_height_max - config.nmpc.swing_height_backoff
    cap_iterations = config.sqp.max_iterations
    predictor = result.controller.problem.predictor
    rows = []
    for k in range(len(log.nmpc_time)):
        i = sample_after_solve(log, k)
        if i is None:
            continue
        phase = int(log.nmpc_phase[k])
        swing, stance = log.points[i, 5], log.points[i, 0]
        lands = (phase == Phase.SSP and predictor.rollout(phase, log.q[i], log.v[i], reports[k].U, derivatives=False,
                                                          stance_ankle_x=float(log.stance_ankle_x[i])).impact is not None)
        rows.append((solve_class(phase, float(swing[1]), float(swing[0] - stance[0]), cap),
                     reports[k].wall_ms, reports[k].iterations, reports[k].violation, lands))
    total = sum(r[1] for r in rows)
    classes = {}
    for name in CLASSES:
        mine = [r for r in rows if r[0] == name]
        if not mine:
            continue
        ms = np.array([r[1] for r in mine])
        iterations = np.array([r[2] for r in mine])
        classes[name] = {"solves": len(mine), "time_share": float(ms.sum() / total),
                         "median_ms": float(np.median(ms)), "median_iterations": float(np.median(iterations)),
                         "at_iteration_cap": int(np.sum(iterations >= cap_iterations)),
                         "ended_violated": int(sum(r[3] > VIOLATED for r in mine)),
                         "plan_lands": int(sum(r[4] for r in mine))}
    return {"duration": duration, "speed": config.nmpc.desired_speed, "fell": bool(result.summary["fell"]),
            "wall_s": wall, "nmpc_s": total / 1e3, "solves": len(rows), "unmatched_solves": len(reports) - len(rows),
            "classes": classes}


def format_table(r: dict) -> str:
    lines = [f"{r['solves']} solves, NMPC {r['nmpc_s']:.1f} s of {r['wall_s']:.1f} s wall "
             f"({r['duration']} s walk at {r['speed']} m/s{', fell' if r['fell'] else ''}):", "",
             "| class | solves | time share | median [ms] | median SQP it. | at cap | ended violated | plan lands |",
             "|---|---|---|---|---|---|---|---|"]
    for name in (name for name in CLASSES if name in r["classes"]):  # (JSON may sort the keys)
        c = r["classes"][name]
        lines.append(f"| {name} | {c['solves']} | {100 * c['time_share']:.0f} % | {c['median_ms']:.0f} | "
                     f"{c['median_iterations']:.0f} | {c['at_iteration_cap']} | {c['ended_violated']} | "
                     f"{c['plan_lands'] if name != CLASSES[0] else '-'} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=4.0, help="simulated time [s]")
    parser.add_argument("--speed", type=float, help="desired CoM speed [m/s] (default: the config's, "
                        f"{NmpcConfig().desired_speed} without one)")
    parser.add_argument("--config", type=Path, help="the walk's settings file (biped5 walk --config)")
    parser.add_argument("--json", type=Path, help="also write the figures to this JSON file")
    args = parser.parse_args(argv)
    if not 0 < args.duration <= 600:
        parser.error(f"--duration must be in (0, 600] s, got {args.duration}")
    try:
        base = load_config(args.config) if args.config else WalkConfig()
        result = measure(args.duration, args.speed, base)
    except (Biped5Error, ValueError) as error:
        parser.error(str(error))
    print(format_table(result))
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
