"""What evaluating the full step with derivatives buys (choice C38), in one process (a script).

Usage: python benchmarks/bench_line_search.py [--states N] [--repeat R] [--record-duration S] [--json PATH]

Records the undisturbed walk (3 s), picks N of its control steps (``bench.pick_states``) and
solves each R times with ``SqpSettings(full_step_derivatives=False)`` (every line-search
trial without derivatives, the accepted point evaluated again: the baseline) and with
``True`` (the default), alternating the two, from the controller's own warm start. Prints
the median solve time [ms] per phase, the evaluations per solve, their ratios, and the
largest difference between the two plans [N m].
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

try:
    import biped5  # noqa: F401
except ImportError:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from biped5.model import load_model  # noqa: E402
from biped5.nmpc import HorizonProblem, NmpcConfig  # noqa: E402
from biped5.sqp import SqpSettings, SqpSolver  # noqa: E402
from biped5.state import Phase  # noqa: E402
from biped5.studies import bench  # noqa: E402

SETTINGS = {"baseline": False, "full_step_derivatives": True}


def measure(states, repeat: int) -> dict:
    """Per setting: solve times [ms] and evaluations per solve; and the plans' largest difference."""
    problem = HorizonProblem(load_model(), NmpcConfig())
    solvers = {name: SqpSolver(problem, SqpSettings(full_step_derivatives=flag)) for name, flag in SETTINGS.items()}
    problem.set_state(states[0].state)
    for solver in solvers.values():  # warm-up (not timed): workspaces, code paths
        solver.solve(states[0].guess)
    rows = {name: [] for name in SETTINGS}
    plan_diff = 0.0
    for r in range(repeat):
        for s in states:
            problem.set_state(s.state)
            plans = {}
            for name in (list(SETTINGS) if r % 2 == 0 else list(SETTINGS)[::-1]):
                start = time.perf_counter()
                report = solvers[name].solve(s.guess)
                rows[name].append((s.state.phase, 1e3 * (time.perf_counter() - start), report.evaluations))
                plans[name] = report.U
            plan_diff = max(plan_diff, float(np.max(np.abs(plans["baseline"] - plans["full_step_derivatives"]))))
    out = {"states": len(states), "repeat": repeat, "plan_max_diff_Nm": plan_diff}
    for name, values in rows.items():
        phase, ms, evaluations = (np.array(column) for column in zip(*values))
        out[name] = {"median_ms": float(np.median(ms)), "evaluations_per_solve": float(evaluations.mean()),
                     **{f"median_ms_{p.name}": float(np.median(ms[phase == p])) for p in Phase if np.any(phase == p)}}
    return out


def format_result(result: dict) -> list[str]:
    base, new = result["baseline"], result["full_step_derivatives"]
    lines = ["| setting | median [ms] | DSP median | SSP median | evaluations per solve |", "|---|---|---|---|---|"]
    for name in SETTINGS:
        r = result[name]
        lines.append(f"| {name} | {r['median_ms']:.1f} | {r.get('median_ms_DSP', float('nan')):.1f} | "
                     f"{r.get('median_ms_SSP', float('nan')):.1f} | {r['evaluations_per_solve']:.1f} |")
    lines.append(f"\nbaseline / full_step_derivatives: median {base['median_ms'] / new['median_ms']:.2f}x, "
                 f"evaluations {base['evaluations_per_solve'] / new['evaluations_per_solve']:.2f}x; "
                 f"plans differ by at most {result['plan_max_diff_Nm']:.1e} N m "
                 f"({result['states']} states x {result['repeat']})")
    return lines


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--states", type=int, default=30, help="recorded states to solve (default 30)")
    parser.add_argument("--repeat", type=int, default=3, help="solves of each state per setting (default 3)")
    parser.add_argument("--record-duration", type=float, default=3.0, metavar="S", help="walk to record from [s]")
    parser.add_argument("--json", type=Path, metavar="PATH", help="write the figures as JSON here")
    args = parser.parse_args(argv)
    if args.states < 1 or args.repeat < 1 or not 0 < args.record_duration <= 60:
        parser.error("--states and --repeat must be >= 1, --record-duration in (0, 60] s")
    recording = bench.record_states(args.record_duration)
    result = measure(bench.pick_states(recording.states, args.states), args.repeat)
    print("\n".join(format_result(result)))
    if args.json is not None:
        print(f"wrote {bench.write_result(result, args.json)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
