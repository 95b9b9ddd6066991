"""Benchmarks: NMPC speed against SLSQP and against real time (issues 5 and 10).

``biped5 bench`` (``run_benchmark``) measures, in one process and one run:

1. the solve time per control step on states recorded from a closed-loop walk (both
   phases), each solver starting from the warm start the controller used there (the
   previous plan shifted by one move): full-convergence SQP on ProxQP, real-time
   iteration (one QP, full step) and SciPy SLSQP on the same penalty NLP with the same
   analytical derivatives and the same termination tolerance (SQP's relative merit
   tolerance mapped into SLSQP's objective units at the SQP's optimum); the optima are
   compared on the exact l-infinity merit;
2. the QPs of every SQP iteration of those solves (``SqpSolver.last_qp``), replayed on
   ProxQP cold (a new workspace per QP), ProxQP warm (one workspace per QP size reused
   along the sequence, as in the controller) and on each backend named with ``--qp``
   (``biped5.qp_backends``: DAQP, PIQP when installed): time, iterations, failures and
   the torque difference to ProxQP cold [N m];
3. the closed-loop wall time of the paper scenario and its real-time factor;
4. the SQP time per solve against the horizon (n_p in {5, 10, 20, 40}, n_c = 3, and
   n_c = n_p up to 20), with the split of each solve (from a second, profiled pass);
5. a cProfile split of a batch of SQP solves into dynamics, rollout and sensitivities,
   outputs and constraints, QP assembly, QP solve and the rest.

Nothing here is asserted against a time: speed is measured, not tested. Only public API
is used: the QPs are collected through ``SqpSolver``'s ``on_qp`` hook (``QpRecorder``),
and the time split comes from cProfile, grouped by module file.
"""

from __future__ import annotations

import cProfile
import dataclasses
import platform
import pstats
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from ..controller import shift_plan
from ..nmpc import HorizonProblem, NmpcConfig
from ..qp import BACKENDS, QpProblem, QpSolution, QpWorkspace
from ..sqp import TORQUE_SCALE, SolveStatus, SqpSettings, SqpSolver, objective_scale
from ..state import Phase, PlantState
from .writers import write_json

HORIZONS = (5, 10, 20, 40)
#: Largest n_p the bench runs with n_c = n_p.
FULL_HORIZON_MAX = 20
#: SQP iteration cap for n_p >= 20 in the full run (there the QPs are elastic, with many slacks,
#: and slow: see ``measure_horizon``).
LONG_HORIZON_ITERATIONS = 5


@dataclasses.dataclass(frozen=True)
class RecordedState:
    """One control step of a recorded walk: the measured state and the controller's warm
    start there (flattened: the recording's problem's n_u, 5 n_c moves and what follows)."""

    index: int
    state: PlantState
    guess: np.ndarray
    closed_loop_ms: float


@dataclasses.dataclass(frozen=True)
class Recording:
    states: list[RecordedState]
    n_c: int
    simulated_s: float
    wall_s: float
    fell: bool


def _bar(iterable, progress: bool, desc: str, total: int | None = None):
    if not progress:
        return iterable
    from tqdm import tqdm

    return tqdm(iterable, desc=desc, total=total, leave=False, file=sys.stderr)


def sample_after_solve(log, k: int) -> int | None:
    """Index of the log sample recorded right after solve k: the state that solve started
    from (same time, same phase), or None if the log holds none (cannot happen with
    ``Plant.simulate``)."""
    t = log.nmpc_time[k]
    i = int(np.searchsorted(log.t, t))
    if i >= log.n_samples or log.t[i] != t or log.phase[i] != log.nmpc_phase[k]:
        return None
    return i


def record_states(duration: float, progress: bool = False) -> Recording:
    """Run the undisturbed walk ``run_walk(WalkConfig(duration=duration))`` and return the
    controller's problem state and warm start at every control step."""
    from ..scenario import WalkConfig, run_walk

    config = WalkConfig(duration=duration)
    start = time.perf_counter()
    result = run_walk(config, progress=progress)
    wall = time.perf_counter() - start
    log, reports = result.log, result.controller.reports
    n_c = config.nmpc.n_c
    plan = np.zeros(result.controller.problem.n_u)  # replays NmpcController's warm start exactly
    states = []
    for k in range(len(log.nmpc_time)):
        guess = shift_plan(plan, n_c)
        report = reports[k]
        failed = report.status == SolveStatus.FAILED or not np.all(np.isfinite(report.U))
        plan = guess if failed else report.U.copy()
        i = sample_after_solve(log, k)
        if i is None:
            continue
        phase = int(log.phase[i])
        anchor = log.points[i, 5] - log.points[i, 0] if phase == Phase.DSP else None
        state = PlantState(float(log.t[i]), phase, log.q[i].copy(), log.v[i].copy(),
                           float(log.stance_ankle_x[i]), anchor, int(log.stance_leg[i]))
        states.append(RecordedState(k, state, guess, float(report.wall_ms)))
    fell = bool(result.summary["fell"])
    simulated = float(result.summary["fall_time"]) if fell else duration
    return Recording(states, n_c, simulated, wall, fell)


def pick_states(states: list[RecordedState], n: int) -> list[RecordedState]:
    """n states, as evenly split between the phases as the recording allows, each phase's
    share spread evenly over its control steps (in time order)."""
    by_phase = {p: [s for s in states if s.state.phase == p] for p in Phase}
    n = min(n, len(states))
    share = {p: 0 for p in by_phase}
    for _ in range(n):  # round-robin over the phases that still have states left
        open_phases = [p for p in by_phase if share[p] < len(by_phase[p])]
        p = min(open_phases, key=lambda p: (share[p], p))
        share[p] += 1
    picked = []
    for p, pool in by_phase.items():
        if share[p]:
            picked += [pool[int(i)] for i in np.unique(np.linspace(0, len(pool) - 1, share[p]).round().astype(int))]
    return sorted(picked, key=lambda s: s.index)


def adapt_guess(guess: np.ndarray, n_c: int, n_u: int | None = None) -> np.ndarray:
    """A warm start of n_c moves (and n_u - 5 n_c entries after them: the after-impact
    ankle torque) from one of another length: the moves truncated or the last held, the
    entries after them kept (or zero-padded / truncated to the count n_u asks for)."""
    guess = np.asarray(guess, float).ravel()
    moves, tail = guess[: 5 * (guess.size // 5)].reshape(-1, 5), guess[5 * (guess.size // 5):]
    if n_c <= len(moves):
        moves = moves[:n_c]
    else:
        moves = np.vstack((moves, np.repeat(moves[-1:], n_c - len(moves), axis=0)))
    n_tail = tail.size if n_u is None else n_u - 5 * n_c
    tail = np.concatenate((tail, np.zeros(max(0, n_tail - tail.size))))[:n_tail]
    return np.concatenate((moves.ravel(), tail))


def stats_ms(values) -> dict[str, float]:
    """median, p95, p99, max, mean (and count) of a list of times [ms]."""
    a = np.asarray(values, float)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max()), "mean": float(a.mean()), "n": int(a.size)}


def slsqp_tolerance(solver: SqpSolver, phi: float) -> float:
    """SQP's stopping tolerance (predicted merit decrease <= tol (1 + |phi|)) expressed in
    the units of SLSQP's ftol (its objective is the merit times ``objective_scale(mu)``),
    phi the merit where the SQP stopped: the same test at the optimum (an ftol taken from
    the warm start's merit, which holds mu times its violation, would be far looser, and
    SLSQP would stop well above the SQP's merit; the bench reports both merits)."""
    mu = solver.problem.config.constraint_penalty
    return solver.settings.tolerance * (1.0 + abs(phi)) * objective_scale(mu)


# ------------------------------------------------------------------ 2. QP replay
@dataclasses.dataclass(frozen=True)
class RecordedQp:
    """The QP of one SQP iteration (``SqpSolver.last_qp``) and the solution the solve used
    (warm-started, with the solver's own workspace options)."""

    problem: QpProblem
    solution: QpSolution
    state_index: int  # RecordedState.index of the solve
    phase: int
    n_u: int  # torque variables: x[:n_u] * TORQUE_SCALE [N m]


class QpRecorder:
    """An ``SqpSolver`` ``on_qp`` hook that keeps every SQP iteration's QP (the QP whose
    solution gave the step) with its QP solution, in ``recorded``."""

    def __init__(self) -> None:
        self.recorded: list[tuple[QpProblem, QpSolution]] = []

    def __call__(self, qp: QpProblem, solution: QpSolution) -> None:
        self.recorded.append((qp, solution))


def recording_solver(problem: HorizonProblem, settings: SqpSettings = SqpSettings()) -> tuple[SqpSolver, QpRecorder]:
    """An SqpSolver whose every SQP iteration's QP lands in the returned recorder."""
    recorder = QpRecorder()
    return SqpSolver(problem, settings, on_qp=recorder), recorder


def record_qps(biped, states: list[RecordedState], nmpc: NmpcConfig = NmpcConfig(),
               settings: SqpSettings = SqpSettings()) -> list[RecordedQp]:
    """Solve the states in order with one (recording) SQP solver, as the controller would
    (workspaces warm across SQP iterations and states); return every iteration's QP."""
    problem = HorizonProblem(biped, nmpc)
    solver, recorder = recording_solver(problem, settings)
    out = []
    for rec in states:
        problem.set_state(rec.state)
        recorder.recorded.clear()
        solver.solve(rec.guess)
        out += [RecordedQp(qp, solution, rec.index, rec.state.phase, problem.n_u) for qp, solution in recorder.recorded]
    return out


def known_qp_backends() -> dict[str, str]:
    """Every QP backend name ``--qp`` accepts, with "installed" or why not."""
    from .. import qp_backends  # registers the optional backends that import

    names = {name: "installed" for name in BACKENDS}
    for name, package in qp_backends.OPTIONAL.items():
        names.setdefault(name, f"not installed (pip install {package}, or biped5[bench])")
    return dict(sorted(names.items()))


def check_qp_backends(names) -> list[str]:
    """The backend names, deduplicated in order; ValueError naming the bad one otherwise."""
    known = known_qp_backends()
    out = []
    for name in names:
        if name not in known:
            raise ValueError(f"unknown QP backend {name!r}; known: {', '.join(known)}")
        if known[name] != "installed":
            raise ValueError(f"QP backend {name!r} is {known[name]}")
        if name not in out:
            out.append(name)
    return out


#: The cold reference is checked against a cold solve at this times its tolerance.
REFERENCE_TIGHTENING = 1e-2


def _torque_diff(a: QpSolution, b: QpSolution, n_u: int) -> float:
    """max |x_a - x_b| over the torque variables [N m]."""
    return float(TORQUE_SCALE * np.max(np.abs(a.x[:n_u] - b.x[:n_u])))


def _timed_solve(backend, problem: QpProblem, warm_start: bool = True):
    start = time.perf_counter()
    solution = backend.solve_problem(problem, warm_start=warm_start)
    return solution, 1e3 * (time.perf_counter() - start)


def replay_qps(records: list[RecordedQp], backends=(), eps_abs: float = SqpSettings().qp_eps_abs,
               progress: bool = False) -> dict[str, Any]:
    """The recorded QPs on ProxQP cold, ProxQP warm and each named backend.

    ProxQP cold: a new workspace per QP (construction not timed); the reference.
    ProxQP warm: one workspace per QP size (n, n_in), reused along the recorded sequence
    and warm-started from its previous solution, as the controller's solver does (but
    with ``QpWorkspace``'s default iteration caps). A named backend: one instance per QP
    size, reused, ``warm_start=True`` (what that means is the backend's: DAQP keeps its
    working set, PIQP ignores it). Every backend gets ``eps_abs``. The QPs of one record
    are solved by all backends one after the other (machine noise hits them alike).

    Returns per backend: solve_ms stats [ms], iterations (median, max), failures, and
    torque_diff (max, p95) [N m] = max |x[:n_u] - x_cold[:n_u]| * TORQUE_SCALE over the
    QPs both solved, and torque_diff_tight the same against ProxQP cold at
    REFERENCE_TIGHTENING * eps_abs (which solver is closer to the exact answer);
    ``in_solver``: the torque difference to ProxQP cold of the solutions the SQP used;
    ``cold_reference_error``: ProxQP cold at eps_abs against ProxQP cold at
    REFERENCE_TIGHTENING * eps_abs, the resolution of every torque_diff [N m].
    """
    names = ["proxqp_cold", "proxqp_warm"] + [name for name in check_qp_backends(backends) if name != "proxqp"]
    instances: dict[str, dict[tuple[int, int], Any]] = {name: {} for name in names[1:]}
    factories = {"proxqp_warm": QpWorkspace, **{name: BACKENDS[name] for name in names[2:]}}
    times = {name: [] for name in names}
    iterations = {name: [] for name in names}
    failures = {name: 0 for name in names}
    diffs = {name: [] for name in names}
    tight_diffs = {name: [] for name in names}
    in_solver, reference_error = [], []
    for rec in _bar(records, progress, "QP replay"):
        qp = rec.problem
        cold, ms = _timed_solve(QpWorkspace(qp.n, qp.n_in, eps_abs=eps_abs), qp)
        times["proxqp_cold"].append(ms)
        solutions = {"proxqp_cold": cold}
        for name in names[1:]:
            key = (qp.n, qp.n_in)
            if key not in instances[name]:
                instances[name][key] = factories[name](qp.n, qp.n_in, eps_abs=eps_abs)
            solutions[name], ms = _timed_solve(instances[name][key], qp)
            times[name].append(ms)
        if rec.solution.solved and cold.solved:
            in_solver.append(_torque_diff(rec.solution, cold, rec.n_u))
        tight = QpWorkspace(qp.n, qp.n_in, eps_abs=REFERENCE_TIGHTENING * eps_abs).solve_problem(qp)
        if tight.solved and cold.solved:
            reference_error.append(_torque_diff(cold, tight, rec.n_u))
        for name, solution in solutions.items():
            if not solution.solved:
                failures[name] += 1
                continue
            iterations[name].append(solution.iterations)
            if cold.solved:
                diffs[name].append(_torque_diff(solution, cold, rec.n_u))
            if tight.solved:
                tight_diffs[name].append(_torque_diff(solution, tight, rec.n_u))

    def summary(values):
        return {"max": float(np.max(values)), "p95": float(np.percentile(values, 95))} if values else None

    sizes = sorted({(r.problem.n, r.problem.n_in) for r in records})
    return {
        "qps": len(records), "eps_abs": eps_abs,
        "variables": sorted({n for n, _ in sizes}), "rows": [min(m for _, m in sizes), max(m for _, m in sizes)],
        "elastic": int(sum(r.problem.n > r.n_u for r in records)),
        "backends": {name: {"solve_ms": stats_ms(times[name]), "failures": failures[name],
                            "iterations": ({"median": float(np.median(iterations[name])),
                                            "max": int(np.max(iterations[name]))} if iterations[name] else None),
                            "torque_diff": summary(diffs[name]), "torque_diff_tight": summary(tight_diffs[name])}
                     for name in names},
        "in_solver": {"torque_diff": summary(in_solver), "failures": int(sum(not r.solution.solved for r in records))},
        "cold_reference_error": summary(reference_error),
    }


# ------------------------------------------------------------------ 1. solvers
def measure_solvers(biped, states: list[RecordedState], nmpc: NmpcConfig = NmpcConfig(),
                    slsqp_tol: float | None = None, progress: bool = False) -> dict[str, Any]:
    """SQP, RTI and SLSQP on each state from the same warm start; times [ms] and optima."""
    from ..slsqp import solve_slsqp

    problem = HorizonProblem(biped, nmpc)
    sqp = SqpSolver(problem, SqpSettings())
    rti = SqpSolver(problem, SqpSettings(max_iterations=1, rti=True))
    # the same SQP on the Python kernel, the compiled one's reference (when it is compiled)
    reference = None
    if nmpc.kernel != "python":
        reference = SqpSolver(HorizonProblem(biped, dataclasses.replace(nmpc, kernel="python")), SqpSettings())
    limit = nmpc.torque_limit
    # Warm-up (not timed): creates the ProxQP workspaces and touches every code path once.
    warm = states[0]
    for solver in (sqp, rti, reference):
        if solver is not None:
            solver.problem.set_state(warm.state)
            solver.solve(warm.guess)
    rows = []
    for rec in _bar(states, progress, "solvers (SQP, RTI, SLSQP)"):
        kernel_row = {}
        if reference is not None:
            reference.problem.set_state(rec.state)
            t0 = time.perf_counter()
            plan = reference.solve(rec.guess).U
            kernel_row = {"sqp_python_kernel_ms": 1e3 * (time.perf_counter() - t0), "kernel_plan": plan}
        problem.set_state(rec.state)
        phi0 = sqp.merit(problem.evaluate(np.clip(rec.guess, -limit, limit)))
        t0 = time.perf_counter()
        a = sqp.solve(rec.guess)
        t1 = time.perf_counter()
        if reference is not None:  # the two kernels' plans [N m]
            kernel_row["kernel_plan_diff"] = float(np.max(np.abs(kernel_row.pop("kernel_plan") - a.U)))
        b = rti.solve(rec.guess)
        t2 = time.perf_counter()
        merit_sqp = sqp.merit(problem.evaluate(a.U, derivatives=False))
        tol = slsqp_tol if slsqp_tol is not None else slsqp_tolerance(sqp, merit_sqp)
        t3 = time.perf_counter()
        c = solve_slsqp(problem, rec.guess, tolerance=tol)
        t4 = time.perf_counter()
        merit_slsqp = sqp.merit(problem.evaluate(c.U, derivatives=False))
        merit_rti = sqp.merit(problem.evaluate(b.U, derivatives=False))
        rows.append({
            "phase": rec.state.phase, "t": rec.state.t,
            "sqp_ms": 1e3 * (t1 - t0), "rti_ms": 1e3 * (t2 - t1), "slsqp_ms": 1e3 * (t4 - t3),
            "sqp_iterations": a.iterations, "sqp_qp_iterations": a.qp_iterations, "sqp_evaluations": a.evaluations,
            "sqp_status": a.status, "slsqp_status": c.status,
            "slsqp_iterations": c.iterations, "merit_sqp": merit_sqp, "merit_slsqp": merit_slsqp,
            "merit_rti": merit_rti, "merit_start": phi0,
            "rel_diff": abs(merit_sqp - merit_slsqp) / max(1.0, abs(merit_slsqp)),
            "feasible": bool(a.violation <= 1e-6 and c.violation <= 1e-6),
            "closed_loop_ms": rec.closed_loop_ms, **kernel_row,
        })
    col = {key: np.array([r[key] for r in rows]) for key in rows[0]}
    out: dict[str, Any] = {name: stats_ms(col[name]) for name in ("sqp_ms", "rti_ms", "slsqp_ms")}
    out["kernel"] = nmpc.kernel
    if reference is not None:
        out["sqp_python_kernel_ms"] = stats_ms(col["sqp_python_kernel_ms"])
        out["kernel_speedup"] = out["sqp_python_kernel_ms"]["median"] / out["sqp_ms"]["median"]
        out["kernel_plan_diff_max"] = float(col["kernel_plan_diff"].max())
    out["speedup_vs_slsqp"] = out["slsqp_ms"]["median"] / out["sqp_ms"]["median"]
    out["rti_speedup_vs_slsqp"] = out["slsqp_ms"]["median"] / out["rti_ms"]["median"]
    # The optima are compared where both solvers meet every constraint: there the SQP's l1
    # and SLSQP's l-infinity exact penalties share their minimiser; where the constraints
    # cannot be met, the two penalties weigh the violations differently.
    compared = col["rel_diff"][col["feasible"]] if col["feasible"].any() else col["rel_diff"]
    out["optimum_rel_diff"] = float(np.median(compared))
    out["optimum_rel_diff_max"] = float(compared.max())
    out["optimum_states_compared"] = int(col["feasible"].sum())
    out["optimum_rel_diff_all_states"] = {"median": float(np.median(col["rel_diff"])), "max": float(col["rel_diff"].max())}
    out["sqp_lower_merit_fraction"] = float(np.mean(col["merit_sqp"] <= col["merit_slsqp"]))
    # RTI's merit loss: how far one QP step stays from the converged SQP optimum.
    rti_gap = (col["merit_rti"] - col["merit_sqp"]) / np.maximum(1.0, np.abs(col["merit_sqp"]))
    out["rti_merit_gap"] = {"median": float(np.median(rti_gap)), "max": float(rti_gap.max())}
    out["sqp_iterations"] = {"median": float(np.median(col["sqp_iterations"])), "max": int(col["sqp_iterations"].max())}
    out["sqp_evaluations"] = {"median": float(np.median(col["sqp_evaluations"])), "max": int(col["sqp_evaluations"].max())}
    out["proxqp_iterations_per_sqp_iteration"] = float(np.median(col["sqp_qp_iterations"] / np.maximum(1, col["sqp_iterations"])))
    out["sqp_status_counts"] = {s.name.lower(): int(np.sum(col["sqp_status"] == s)) for s in SolveStatus}
    out["slsqp_failed"] = int(np.sum(col["slsqp_status"] == SolveStatus.FAILED))
    out["by_phase"] = {}
    for phase in Phase:
        name = phase.name
        mask = col["phase"] == phase
        if mask.any():
            out["by_phase"][name] = {"states": int(mask.sum()),
                                     **{key: float(np.median(col[key][mask])) for key in ("sqp_ms", "rti_ms", "slsqp_ms")},
                                     "sqp_iterations": float(np.median(col["sqp_iterations"][mask]))}
    out["sqp_within_control_period"] = float(np.mean(col["sqp_ms"] <= 1e3 * nmpc.dt))
    out["states_detail"] = rows
    return out


# ------------------------------------------------------------------ 3. scenario
def measure_scenario(duration: float | None = None, progress: bool = False, kernel: str | None = None) -> dict[str, Any]:
    """Wall time of ``run_walk(paper_scenario('adaptive'))`` (duration and the prediction
    kernel overridden if given)."""
    from ..scenario import paper_scenario, run_walk

    config = paper_scenario("adaptive")
    if duration is not None:
        config = dataclasses.replace(config, duration=duration)
    if kernel is not None:
        config = dataclasses.replace(config, nmpc=dataclasses.replace(config.nmpc, kernel=kernel))
    start = time.perf_counter()
    result = run_walk(config, progress=progress)
    wall = time.perf_counter() - start
    log = result.log
    simulated = float(result.summary["fall_time"]) if result.summary["fell"] else config.duration
    return {"wall_s": wall, "simulated_s": simulated, "configured_s": config.duration,
            "realtime_factor": simulated / wall, "fell": bool(result.summary["fell"]),
            "fall_time": result.summary["fall_time"], "push_torque": config.push_torque,
            "nmpc_solves": int(result.summary["nmpc_solves"]),
            "nmpc_ms_total": float(np.sum(log.nmpc_ms)),
            "nmpc_ms_median": float(np.median(log.nmpc_ms)) if log.nmpc_ms.size else None,
            "nmpc_ms": stats_ms(log.nmpc_ms) if log.nmpc_ms.size else None}


# ------------------------------------------------------------------ profile split
PROFILE_GROUPS = ("dynamics", "rollout_and_sensitivities", "outputs_and_constraints", "qp_assembly", "qp_solve",
                  "rest")
#: biped5 module file -> the profile group its code (and what it calls outside biped5)
#: counts in; the other modules' time inside ``HorizonProblem.evaluate``/``set_state``
#: counts as outputs_and_constraints (nmpc.py, chain.py, ...).
PROFILE_MODULES = {"dynamics.py": "dynamics", "model.py": "dynamics", "prediction.py": "rollout_and_sensitivities",
                   "qp.py": "qp_solve", "qp_backends.py": "qp_solve"}
OUTSIDE = "(outside biped5)"


def _module(func) -> str | None:
    """The biped5 module file of a profiled function, or None (library, builtin)."""
    path = func[0].replace("\\", "/").split("/")
    return path[-1] if len(path) >= 2 and path[-2] == "biped5" and path[-1].endswith(".py") else None


def time_by_module(stats: pstats.Stats) -> dict[str, float]:
    """Seconds of self time per biped5 module file, the self time of library and C
    functions (numpy, Pinocchio, ProxSuite) charged to the biped5 modules that called them
    (through any depth of library calls, in proportion to the time per call edge)."""
    raw = stats.stats
    owners: dict[Any, dict[str, float]] = {}

    def owner(func) -> dict[str, float]:
        if func in owners:
            return owners[func]
        module = _module(func)
        if module is not None:
            owners[func] = {module: 1.0}
            return owners[func]
        owners[func] = {OUTSIDE: 1.0}  # cycle guard (and the answer for a root)
        callers = {c: edge for c, edge in raw[func][4].items() if c in raw}
        weights = {c: edge[2] for c, edge in callers.items()}
        total = sum(weights.values())
        if total <= 0:  # no measurable self time on any edge: by call count
            weights = {c: float(edge[1]) for c, edge in callers.items()}
            total = sum(weights.values())
        if total > 0:
            share: dict[str, float] = defaultdict(float)
            for caller, weight in weights.items():
                for name, fraction in owner(caller).items():
                    share[name] += fraction * weight / total
            owners[func] = dict(share)
        return owners[func]

    seconds: dict[str, float] = defaultdict(float)
    for func, (_, _, tottime, _, _) in raw.items():
        for name, fraction in owner(func).items():
            seconds[name] += fraction * tottime
    return dict(seconds)


def _cumulative(stats: pstats.Stats, module: str, name: str) -> float:
    """Cumulative seconds of the functions ``name`` defined in biped5 module ``module``."""
    return sum(v[3] for f, v in stats.stats.items() if f[2] == name and _module(f) == module)


def profile_split(stats: pstats.Stats, total: float | None = None) -> dict[str, float]:
    """Group a cProfile of SQP solves into fractions of ``total`` (default: every profiled second).

    dynamics: dynamics.py and model.py (the Pinocchio calls and their Python wrappers);
    rollout_and_sensitivities: prediction.py (the rollout and its sensitivity chain);
    outputs_and_constraints: the rest of ``HorizonProblem.evaluate`` and ``set_state``
    (outputs, chain kinematics, costs, constraint rows); qp_assembly: ``SqpSolver.qp_step``
    minus the QP solve (``build_qp``, the cost Hessian and gradient, the working set);
    qp_solve: qp.py and qp_backends.py (the backend, ProxQP, its input checks and copies);
    rest: the remainder (SQP loop, merit, line search logic). Library and C time is
    charged to the biped5 module that called it (``time_by_module``). Only public names
    are matched (evaluate, set_state, qp_step); the rest is by module file, so renamed
    internals stay counted.
    """
    by_module = time_by_module(stats)
    total = sum(by_module.values()) if total is None else total
    groups: dict[str, float] = defaultdict(float)
    for module, seconds in by_module.items():
        if module in PROFILE_MODULES:
            groups[PROFILE_MODULES[module]] += seconds
    evaluation = _cumulative(stats, "nmpc.py", "evaluate") + _cumulative(stats, "nmpc.py", "set_state")
    qp_step = _cumulative(stats, "sqp.py", "qp_step")
    split = {"dynamics": groups["dynamics"], "rollout_and_sensitivities": groups["rollout_and_sensitivities"]}
    split["outputs_and_constraints"] = max(0.0, evaluation - split["dynamics"] - split["rollout_and_sensitivities"])
    split["qp_solve"] = groups["qp_solve"]
    split["qp_assembly"] = max(0.0, qp_step - split["qp_solve"])
    split["rest"] = max(0.0, total - sum(split.values()))
    norm = sum(split.values()) or 1.0
    return {key: split[key] / norm for key in PROFILE_GROUPS}


def _profiled(solver: SqpSolver, states, adapt: bool = False, progress: bool = False, desc: str = "profile"):
    """cProfile of set_state + solve on each state (the guess adapted to the solver's
    horizon if ``adapt``); (stats, profiled seconds, wall seconds)."""
    problem = solver.problem
    profiler = cProfile.Profile()
    start = time.perf_counter()
    for rec in _bar(states, progress, desc):
        guess = adapt_guess(rec.guess, problem.config.n_c, problem.n_u) if adapt else rec.guess
        profiler.enable()
        problem.set_state(rec.state)
        solver.solve(guess)
        profiler.disable()
    wall = time.perf_counter() - start
    stats = pstats.Stats(profiler)
    return stats, sum(v[2] for v in stats.stats.values()), wall


def _calls(stats: pstats.Stats, module: str, name: str) -> int:
    """Number of calls of the functions ``name`` defined in biped5 module ``module``."""
    return sum(v[1] for f, v in stats.stats.items() if f[2] == name and _module(f) == module)


def _qp_solve_calls(stats: pstats.Stats) -> int:
    """Number of QP solves (``solve_problem`` of the backend interface, in qp.py)."""
    return sum(v[1] for f, v in stats.stats.items() if f[2] == "solve_problem" and _module(f) == "qp.py")


# ------------------------------------------------------------------ 4. horizon
def horizon_configs(quick: bool) -> list[tuple[int, int]]:
    # n_c = n_p only up to FULL_HORIZON_MAX: at 40 x 40 (5 n_c = 200 torque moves) every QP is
    # elastic with a slack per violated row, and the solves are too slow for the bench to end
    configs = [(n_p, min(3, n_p)) for n_p in HORIZONS]
    configs += [(n_p, n_p) for n_p in HORIZONS if 3 < n_p <= FULL_HORIZON_MAX]
    if quick:  # skip n_p = 40 and n_c = n_p beyond 10
        configs = [(n_p, n_c) for n_p, n_c in configs if n_p < 40 and (n_c == 3 or n_c <= 10)]
    return list(dict.fromkeys(configs))


def measure_horizon(biped, states: list[RecordedState], quick: bool = False, per_config: int = 4,
                    long_horizon_states: int = 2, long_horizon_iterations: int | None = None,
                    progress: bool = False) -> list[dict[str, Any]]:
    """SQP time per solve for each (n_p, n_c) of ``horizon_configs`` on the same states.

    Every configuration solves the same ``per_config`` states (both phases); the long
    horizons (n_p >= 20) only the first ``long_horizon_states`` of them, and with
    ``long_horizon_iterations`` as SQP iteration cap if given: there many predicted
    rows are violated at the warm start, so every QP is elastic with a slack per violated
    row (C34), and an uncapped solve is slow and takes many iterations (the bench reports
    its times and iteration counts).
    The times come from a plain pass; the split (``profile_split`` groups, and its old
    evaluate / qp_assembly / qp_solve / rest view) and the QP counts from a second,
    profiled pass of the same solves.
    """
    base = pick_states(states, per_config)
    rows = []
    configs = horizon_configs(quick)
    for n_p, n_c in _bar(configs, progress, "horizon scaling"):
        config = dataclasses.replace(NmpcConfig(), n_p=n_p, n_c=n_c)
        large = n_p >= 20
        settings = SqpSettings()
        if large and long_horizon_iterations is not None:
            settings = dataclasses.replace(settings, max_iterations=long_horizon_iterations)
        chosen = pick_states(base, long_horizon_states) if large else base
        problem = HorizonProblem(biped, config)
        solver, recorder = recording_solver(problem, settings)
        problem.set_state(chosen[0].state)  # warm-up: ProxQP workspace creation, untimed
        solver.solve(adapt_guess(chosen[0].guess, n_c, problem.n_u))
        recorder.recorded.clear()
        times, iterations, qp_iterations, statuses = [], [], 0, []
        for rec in chosen:
            problem.set_state(rec.state)
            start = time.perf_counter()
            report = solver.solve(adapt_guess(rec.guess, n_c, problem.n_u))
            times.append(1e3 * (time.perf_counter() - start))
            iterations.append(report.iterations)
            qp_iterations += report.qp_iterations
            statuses.append(report.status)
        qp_sizes = sorted({(qp.n, qp.n_in) for qp, _ in recorder.recorded})  # (variables, rows) of the QPs used
        stats, _, _ = _profiled(solver, chosen, adapt=True)
        groups = profile_split(stats)
        qp_solves = max(1, _qp_solve_calls(stats))
        total = 1e-3 * sum(times)
        split = {"evaluate": groups["dynamics"] + groups["rollout_and_sensitivities"] + groups["outputs_and_constraints"],
                 "qp_assembly": groups["qp_assembly"], "qp_solve": groups["qp_solve"], "rest": groups["rest"]}
        rows.append({"n_p": n_p, "n_c": n_c, "median_ms": float(np.median(times)), "max_ms": float(np.max(times)),
                     "states": len(chosen), "iterations_median": float(np.median(iterations)),
                     "ms_per_iteration": 1e3 * total / max(1, sum(iterations)),
                     "max_iterations": settings.max_iterations, "capped": bool(large and long_horizon_iterations),
                     "qp_sizes": [list(size) for size in qp_sizes], "qp_solves": qp_solves,
                     "status_counts": {s.name.lower(): statuses.count(s) for s in SolveStatus},
                     # ProxQP iterations of the QP each SQP iteration's step came from
                     "proxqp_iterations_per_qp": qp_iterations / max(1, sum(iterations)),
                     "ms_per_qp": 1e3 * groups["qp_solve"] * total / qp_solves, "split": split, "groups": groups})
    return rows


# ------------------------------------------------------------------ 5. profile
def measure_profile(biped, states: list[RecordedState], progress: bool = False) -> dict[str, Any]:
    """cProfile over a batch of default-SQP solves (set_state + solve on each state)."""
    problem = HorizonProblem(biped, NmpcConfig())
    solver = SqpSolver(problem)
    problem.set_state(states[0].state)
    solver.solve(states[0].guess)  # workspace creation outside the profile
    stats, total, wall = _profiled(solver, states, progress=progress)
    split = profile_split(stats, total)
    calls = {"evaluate": _calls(stats, "nmpc.py", "evaluate"), "qp_step": _calls(stats, "sqp.py", "qp_step"),
             "qp_solve": _qp_solve_calls(stats)}
    seconds = {"evaluate": _cumulative(stats, "nmpc.py", "evaluate"), "qp_step": _cumulative(stats, "sqp.py", "qp_step"),
               "qp_solve": split["qp_solve"] * total}
    by_module = time_by_module(stats)
    top = sorted(stats.stats.items(), key=lambda item: -item[1][2])[:8]
    return {**split,
            # issue 5's groups, kept for continuity
            "dynamics_and_derivatives": split["dynamics"],
            "sensitivities_and_problem": split["rollout_and_sensitivities"] + split["outputs_and_constraints"],
            "solves": len(states), "profiled_s": total, "wall_s": wall, "qp_solves": calls["qp_solve"],
            # per SQP solve: HorizonProblem.evaluate calls (with and without derivatives),
            # SQP iterations (qp_step) and QP solves; and the profiled ms per call (cProfile
            # adds its overhead, most to the Python-heavy evaluate)
            "calls_per_solve": {key: n / len(states) for key, n in calls.items()},
            "profiled_ms_per_call": {key: 1e3 * seconds[key] / max(1, calls[key]) for key in calls},
            "by_module": {name: seconds / total for name, seconds in sorted(by_module.items(), key=lambda kv: -kv[1])},
            "top_self_time": [{"function": f"{Path(f[0]).name}:{f[1]}:{f[2]}", "fraction": v[2] / total}
                              for f, v in top]}


# ------------------------------------------------------------------ driver
def code_version() -> dict[str, Any]:
    """The git commit of the biped5 checkout and whether it has uncommitted changes
    (None outside a git checkout)."""
    import subprocess

    root = Path(__file__).resolve().parents[2]  # biped5/studies/bench.py -> the checkout

    def git(*args):
        return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, timeout=10,
                              check=True).stdout.strip()

    try:
        return {"commit": git("rev-parse", "HEAD"), "dirty": bool(git("status", "--porcelain", "--", "biped5"))}
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}


#: Issue 10's "done when": (key, JSON path, bound, "<=" or ">=", unit).
GOALS = (
    ("sqp_median", ("sqp_ms", "median"), 1.0, "<=", "ms"),
    ("sqp_p99", ("sqp_ms", "p99"), 5.0, "<=", "ms"),
    ("rti_median", ("rti_ms", "median"), 0.3, "<=", "ms"),
    ("speedup_vs_slsqp", ("speedup_vs_slsqp",), 50.0, ">=", "x"),
    ("optimum_rel_diff_max", ("optimum_rel_diff_max",), 0.01, "<=", ""),
    ("scenario_wall", ("scenario_wall_s",), 1.0, "<=", "s"),
    ("scenario_nmpc_median", ("scenario", "nmpc_ms", "median"), 1.0, "<=", "ms"),
    ("qp_warm_cold", ("qp_warm_cold_max_torque_diff",), 0.01, "<=", "N m"),
    ("qp_warm_cold_in_solver", ("qp_warm_cold_in_solver_max_torque_diff",), 0.01, "<=", "N m"),
)


def goals(result: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Each goal of GOALS with its measured value and whether it is met (a report, not a test)."""
    out = {}
    for key, path, bound, sense, unit in GOALS:
        value = result
        for part in path:
            value = value.get(part) if isinstance(value, dict) else None
        met = None if value is None else bool(value <= bound if sense == "<=" else value >= bound)
        out[key] = {"value": value, "bound": bound, "sense": sense, "unit": unit, "met": met}
    return out


def run_benchmark(states: int = 30, quick: bool = False, progress: bool = False,
                  record_duration: float | None = None, slsqp_tol: float | None = None,
                  qp_backends=()) -> dict[str, Any]:
    """Run the five measurements and return the results (JSON-able; times in ms or s).

    Args:
        states: number of recorded states for the solver comparison (split between phases).
        quick: a small run for tests: 0.5 s recording, at most 4 states, a 0.3 s scenario,
            no n_p = 40 and no n_c = n_p beyond 10.
        progress: tqdm bars on stderr. record_duration: simulated time of the recording walk
            [s] (default 3 s, quick 0.5 s). slsqp_tol: SLSQP ftol (default: the SQP's
            tolerance mapped per state, see ``slsqp_tolerance``). qp_backends: names of
            the QP backends to replay the recorded QPs on besides ProxQP cold and warm
            (``known_qp_backends``; "daqp", "piqp" when installed).
    """
    from ..model import load_model

    if not (isinstance(states, int) and states >= 1):
        raise ValueError(f"states must be an integer >= 1, got {states!r}")
    qp_backends = check_qp_backends(qp_backends)  # fail before minutes of work
    started = time.perf_counter()
    if quick:
        states = min(states, 4)
    record_duration = record_duration or (0.5 if quick else 3.0)
    biped = load_model()
    recording = record_states(record_duration, progress)
    if not recording.states:
        raise ValueError("the recorded walk has no control steps")
    chosen = pick_states(recording.states, states)
    result: dict[str, Any] = {
        "quick": quick,
        "machine": {"python": platform.python_version(), "platform": platform.platform(),
                    "processor": platform.processor() or platform.machine()},
        "code": code_version(),
        "recording": {"duration_s": record_duration, "control_steps": len(recording.states),
                      "wall_s": recording.wall_s, "simulated_s": recording.simulated_s,
                      "realtime_factor": recording.simulated_s / recording.wall_s, "fell": recording.fell,
                      "states": len(chosen),
                      "phases": {p.name: sum(s.state.phase == p for s in chosen) for p in Phase}},
    }
    solvers = measure_solvers(biped, chosen, slsqp_tol=slsqp_tol, progress=progress)
    result.update(solvers)
    result["slsqp_tolerance"] = "SQP tolerance mapped per state" if slsqp_tol is None else slsqp_tol
    replay = replay_qps(record_qps(biped, chosen), qp_backends, progress=progress)
    result["qp_replay"] = replay
    warm = replay["backends"]["proxqp_warm"]["torque_diff"]
    in_solver = replay["in_solver"]["torque_diff"]
    result["qp_warm_cold_max_torque_diff"] = warm["max"] if warm else None
    result["qp_warm_cold_in_solver_max_torque_diff"] = in_solver["max"] if in_solver else None
    scenario = measure_scenario(0.3 if quick else None, progress)
    result["scenario"] = scenario
    if NmpcConfig().kernel != "python":  # the same closed loop on the kernel's Python reference
        result["scenario_python_kernel"] = measure_scenario(0.3 if quick else None, progress, kernel="python")
    result["scenario_wall_s"] = scenario["wall_s"]
    result["realtime_factor"] = scenario["realtime_factor"]
    result["horizon_scaling"] = measure_horizon(
        biped, recording.states, quick, per_config=2 if quick else 4, long_horizon_states=1 if quick else 2,
        long_horizon_iterations=None if quick else LONG_HORIZON_ITERATIONS, progress=progress)
    result["profile"] = measure_profile(biped, chosen[: (2 if quick else 12)], progress)
    result["goals"] = goals(result)
    result["runtime_s"] = time.perf_counter() - started
    return result


def _size_range(values) -> str:
    lo, hi = min(values), max(values)
    return f"{lo}" if lo == hi else f"{lo}-{hi}"


def _fmt(value, spec: str, missing: str = "-") -> str:
    return missing if value is None else format(value, spec)


def format_qp_replay(q: dict[str, Any]) -> list[str]:
    """The QP replay (``replay_qps``) as table lines."""
    lines = [f"the SQP's QPs replayed ({q['qps']} QPs of those solves, one per SQP iteration; "
             f"{_size_range(q['variables'])} variables x {q['rows'][0]}-{q['rows'][1]} rows, {q['elastic']} elastic; "
             f"eps_abs {q['eps_abs']:g}; diff = max |torques - ProxQP cold| [N m], tight = the same against "
             f"ProxQP cold at eps_abs/100)"]
    lines.append(f"{'backend':<14s} {'median':>8s} {'p95':>8s} {'p99':>8s} {'max':>8s} [ms] {'iter':>5s} {'max it':>6s} "
                 f"{'fail':>5s} {'diff max':>9s} {'diff p95':>9s} {'tight max':>9s}")
    for name, b in q["backends"].items():
        t, it, d = b["solve_ms"], b["iterations"], b["torque_diff"]
        lines.append(f"{name:<14s} {t['median']:8.3f} {t['p95']:8.3f} {t['p99']:8.3f} {t['max']:8.3f}      "
                     f"{_fmt(it and it['median'], '5.0f'):>5s} {_fmt(it and it['max'], '6d'):>6s} {b['failures']:5d} "
                     f"{_fmt(d and d['max'], '9.1e'):>9s} {_fmt(d and d['p95'], '9.1e'):>9s} "
                     f"{_fmt(b['torque_diff_tight'] and b['torque_diff_tight']['max'], '9.1e'):>9s}")
    d = q["in_solver"]["torque_diff"]
    lines.append(f"{'in the solve':<14s} (the warm solutions the SQP used, its own ProxQP caps){'':>11s}"
                 f"{q['in_solver']['failures']:5d} {_fmt(d and d['max'], '9.1e'):>9s} {_fmt(d and d['p95'], '9.1e'):>9s}")
    d = q["cold_reference_error"]
    lines.append(f"{'cold, eps/100':<14s} (resolution of the diffs: ProxQP cold at eps_abs vs at eps_abs/100){'':>5s}"
                 f"{_fmt(d and d['max'], '9.1e'):>9s} {_fmt(d and d['p95'], '9.1e'):>9s}")
    return lines


def format_table(r: dict[str, Any]) -> str:
    """The benchmark as plain-text tables."""
    rec = r["recording"]
    phases = ", ".join(f"{n} {name}" for name, n in rec["phases"].items())
    lines = [f"NMPC solve time on {rec['states']} states recorded from a {rec['duration_s']:.1f} s walk "
             f"({phases}; warm start = the controller's shifted previous plan)", ""]
    lines.append(f"{'solver':<22s} {'median':>9s} {'p95':>9s} {'p99':>9s} {'max':>9s}  [ms]  vs SLSQP")
    names = [("sqp_ms", "SQP (ProxQP, full)"), ("rti_ms", "RTI (1 QP)"), ("slsqp_ms", "SciPy SLSQP")]
    if "sqp_python_kernel_ms" in r:  # the compiled kernel's reference, on the same states
        names.insert(1, ("sqp_python_kernel_ms", "SQP, Python kernel"))
    for key, label in names:
        s = r[key]
        ratio = r["slsqp_ms"]["median"] / s["median"]
        lines.append(f"{label:<22s} {s['median']:9.3f} {s['p95']:9.3f} {s['p99']:9.3f} {s['max']:9.3f}  {ratio:11.1f}x")
    if "sqp_python_kernel_ms" in r:
        lines.append(f"  the {r['kernel']} kernel's SQP is {r['kernel_speedup']:.2f}x the Python reference's "
                     f"(median/median); their plans differ by at most {r['kernel_plan_diff_max']:.1e} N m")
    for name, p in r["by_phase"].items():
        lines.append(f"  {name} ({p['states']} states): SQP {p['sqp_ms']:.3f} ms ({p['sqp_iterations']:.0f} it), "
                     f"RTI {p['rti_ms']:.3f} ms, SLSQP {p['slsqp_ms']:.2f} ms")
    lines.append(f"speedup SQP vs SLSQP (median/median): {r['speedup_vs_slsqp']:.1f}x; "
                 f"optimum relative merit difference: median {r['optimum_rel_diff']:.1e}, "
                 f"max {r['optimum_rel_diff_max']:.1e} (SQP lower or equal on {100 * r['sqp_lower_merit_fraction']:.0f}%)")
    lines.append(f"SQP: median {r['sqp_iterations']['median']:.0f} iterations (max {r['sqp_iterations']['max']}), "
                 f"{r['sqp_evaluations']['median']:.0f} evaluations (max {r['sqp_evaluations']['max']}), "
                 f"{r['proxqp_iterations_per_sqp_iteration']:.0f} ProxQP iterations per SQP iteration (median); "
                 f"status converged/cap/failed {'/'.join(str(v) for v in r['sqp_status_counts'].values())}; "
                 f"SLSQP failed on {r['slsqp_failed']}")
    lines.append(f"RTI merit above the SQP optimum: median {r['rti_merit_gap']['median']:.1e}, "
                 f"max {r['rti_merit_gap']['max']:.1e} (relative); SQP within the "
                 f"20 ms control period on {100 * r['sqp_within_control_period']:.0f}% of states")
    lines += ["", *format_qp_replay(r["qp_replay"])]
    s = r["scenario"]
    fell = f", fell at {s['fall_time']:.3f} s" if s["fell"] else ""
    nmpc = s.get("nmpc_ms")
    nmpc_text = (f"; NMPC per step median {nmpc['median']:.3f} ms, p99 {nmpc['p99']:.3f} ms, max {nmpc['max']:.2f} ms"
                 if nmpc else "")
    lines += ["", f"closed loop, paper_scenario('adaptive') (push {s['push_torque']:.0f} N m{fell}): "
              f"{s['simulated_s']:.3f} s simulated in {s['wall_s']:.2f} s wall, real-time factor "
              f"{s['realtime_factor']:.2f} ({s['nmpc_solves']} solves, {s['nmpc_ms_total'] / 1e3:.2f} s in the NMPC"
              f"{nmpc_text})",
              *([f"  the same on the Python kernel: {r['scenario_python_kernel']['wall_s']:.2f} s wall, NMPC per step "
                 f"median {r['scenario_python_kernel']['nmpc_ms']['median']:.3f} ms"] if "scenario_python_kernel" in r else []),
              f"recording walk (no push): {rec['simulated_s']:.3f} s simulated in {rec['wall_s']:.2f} s wall, "
              f"real-time factor {rec['realtime_factor']:.2f}", ""]
    lines.append("horizon scaling (SQP, same states; fractions of solve time from a profiled pass: dyn = dynamics, "
                 "roll = rollout + sensitivities, out = outputs + constraints, asm = QP assembly, qp = QP solve; "
                 "PQP it = ProxQP iterations per SQP iteration; c/cap/f = solves converged / at the SQP iteration "
                 "cap / failed)")
    lines.append(f"{'n_p':>4s} {'n_c':>4s} {'states':>6s} {'median ms':>10s} {'iter':>5s} {'ms/iter':>8s} "
                 f"{'dyn':>5s} {'roll':>5s} {'out':>5s} {'asm':>5s} {'qp':>5s} {'ms/QP':>7s} {'PQP it':>7s} "
                 f"{'c/cap/f':>7s}  QP (vars x rows)")
    for h in r["horizon_scaling"]:
        g = h["groups"]
        sizes = h["qp_sizes"] or [[0, 0]]
        shape = f"{_size_range([n for n, _ in sizes])} x {_size_range([m for _, m in sizes])}"
        cap = f"  (cap {h['max_iterations']} it)" if h["capped"] else ""
        lines.append(f"{h['n_p']:4d} {h['n_c']:4d} {h['states']:6d} {h['median_ms']:10.3f} {h['iterations_median']:5.0f} "
                     f"{h['ms_per_iteration']:8.3f} {g['dynamics']:5.2f} {g['rollout_and_sensitivities']:5.2f} "
                     f"{g['outputs_and_constraints']:5.2f} {g['qp_assembly']:5.2f} {g['qp_solve']:5.2f} "
                     f"{h['ms_per_qp']:7.3f} {h['proxqp_iterations_per_qp']:7.0f} "
                     f"{'/'.join(str(v) for v in h['status_counts'].values()):>7s}  {shape}{cap}")
    p = r["profile"]
    lines += ["", f"where the time goes (cProfile, {p['solves']} SQP solves, {p['qp_solves']} QP solves, "
              f"{p['profiled_s']:.2f} s profiled; fractions; library and C time counted to the biped5 module "
              "that called it):"]
    labels = {"dynamics": "dynamics (dynamics.py, model.py: Pinocchio calls and their wrappers)",
              "rollout_and_sensitivities": "rollout and sensitivity chain (prediction.py)",
              "outputs_and_constraints": "outputs, costs, constraint rows (rest of evaluate/set_state: nmpc.py, chain.py)",
              "qp_assembly": "QP assembly (qp_step minus the QP solve: build_qp, Hessian, working set)",
              "qp_solve": "QP solve (qp.py: ProxQP and its input checks)",
              "rest": "rest (SQP loop, merit, line search, Python)"}
    for key in PROFILE_GROUPS:
        lines.append(f"  {p[key]:5.2f}  {labels[key]}")
    lines.append("  by module: " + ", ".join(f"{name} {fraction:.2f}" for name, fraction in p["by_module"].items()
                                             if fraction >= 0.005))
    c, m = p["calls_per_solve"], p["profiled_ms_per_call"]
    lines.append(f"  per SQP solve: {c['evaluate']:.1f} evaluations ({m['evaluate']:.2f} ms each, profiled), "
                 f"{c['qp_step']:.1f} SQP iterations, {c['qp_solve']:.1f} QP solves ({m['qp_solve']:.2f} ms each)")
    lines.append("  top self time: " + ", ".join(f"{t['function']} {t['fraction']:.2f}" for t in p["top_self_time"][:5]))
    if "goals" in r:
        lines += ["", "issue 10 goals" + (" (quick run: not comparable)" if r.get("quick") else "") + ":"]
        for key, goal in r["goals"].items():
            mark = {True: "met", False: "MISSED", None: "n/a"}[goal["met"]]
            lines.append(f"  {key:<22s} {_fmt(goal['value'], '.4g'):>10s} {goal['sense']} {goal['bound']:g} "
                         f"{goal['unit']:<4s} {mark}")
    code = r.get("code") or {}
    commit = (code.get("commit") or "unknown")[:10] + (" + uncommitted changes" if code.get("dirty") else "")
    lines.append(f"\nbenchmark runtime {r['runtime_s']:.1f} s (code {commit})")
    return "\n".join(lines)


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-able: {type(value).__name__}")


def write_result(result: dict[str, Any], path: str | Path) -> Path:
    """Write a benchmark result (``run_benchmark``, ``replay_qps``) as JSON: numpy values
    as plain numbers and lists, no NaN."""
    return write_json(path, result, indent=2, default=_json_default, allow_nan=False)
