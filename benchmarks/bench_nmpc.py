"""Benchmark: NMPC solve time, SQP (ProxQP) and RTI against SciPy SLSQP, same process.

States are recorded from the undisturbed walk (both phases); each solver starts from the
same warm start the controller would use. Prints a table; not a test.
Run: python benchmarks/bench_nmpc.py [n_states]
"""

import statistics
import sys
import time

import numpy as np

from biped5 import NmpcConfig, SqpSettings, WalkConfig, run_walk
from biped5.model import load_model
from biped5.nmpc import HorizonProblem
from biped5.plant import PlantState
from biped5.slsqp import solve_slsqp
from biped5.sqp import SqpSolver


def recorded_states(n: int):
    result = run_walk(WalkConfig(duration=1.2))
    log = result.log
    picks = np.linspace(0, len(log.nmpc_time) - 1, n).astype(int)
    states = []
    for k in picks:
        i = int(np.searchsorted(log.t, log.nmpc_time[k]))
        anchor = None
        if log.phase[i] == 0:
            anchor = log.points[i, 5] - log.points[i, 0]
        states.append((PlantState(log.t[i], int(log.phase[i]), log.q[i], log.v[i], log.stance_ankle_x[i], anchor,
                                  int(log.stance_leg[i])), result.controller.reports[k].U))
    return states, log


def main(n: int = 20) -> None:
    biped = load_model()
    states, log = recorded_states(n)
    problem = HorizonProblem(biped, NmpcConfig())
    sqp, rti = SqpSolver(problem), SqpSolver(problem, SqpSettings(max_iterations=1, rti=True))
    times = {"sqp": [], "rti": [], "slsqp": []}
    diffs = []
    for state, plan in states:
        problem.set_state(state)
        guess = np.vstack((plan.reshape(-1, 5)[1:], plan.reshape(-1, 5)[-1:])).ravel()
        a = sqp.solve(guess)
        b = rti.solve(guess)
        c = solve_slsqp(problem, guess)
        times["sqp"].append(a.wall_ms)
        times["rti"].append(b.wall_ms)
        times["slsqp"].append(c.wall_ms)
        ma, mc = sqp.merit(problem.evaluate(a.U)), sqp.merit(problem.evaluate(c.U))
        diffs.append(abs(ma - mc) / max(1.0, abs(mc)))
    print(f"{len(states)} states from the walk (phases: {sorted(set(s.phase for s, _ in states))})")
    print(f"{'solver':8s} {'median ms':>10s} {'p95 ms':>8s} {'max ms':>8s}")
    for name, values in times.items():
        print(f"{name:8s} {statistics.median(values):10.2f} {np.percentile(values, 95):8.2f} {max(values):8.2f}")
    print(f"speedup SQP vs SLSQP (median/median): {statistics.median(times['slsqp']) / statistics.median(times['sqp']):.2f}x")
    print(f"optimum relative merit difference: median {statistics.median(diffs):.2e}, max {max(diffs):.2e}")
    wall = time.perf_counter()
    run_walk(WalkConfig(duration=1.0))
    wall = time.perf_counter() - wall
    print(f"closed loop: 1.0 s simulated in {wall:.2f} s wall (real-time factor {1.0 / wall:.2f})")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20)
