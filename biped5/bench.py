"""Benchmarks: NMPC speed against SLSQP and against real time (issue 5).

``biped5 bench`` (``run_benchmark``) measures, in one process and one run:

1. the solve time per control step on states recorded from a closed-loop walk (both
   phases), each solver starting from the warm start the controller used there (the
   previous plan shifted by one move): full-convergence SQP on ProxQP, real-time
   iteration (one QP, full step) and SciPy SLSQP on the same NLP with the same analytical
   derivatives and the same termination tolerance (SQP's relative merit tolerance mapped
   into SLSQP's objective units at the warm start); the optima are compared on the exact
   L1 merit;
2. the closed-loop wall time of the paper scenario and its real-time factor;
3. the SQP time per solve against the horizon (n_p in {5, 10, 20, 40}, n_c = 3 and
   n_c = n_p), with the split of each solve into NLP evaluation, QP assembly and QP solve;
4. a cProfile split of a batch of SQP solves into dynamics, sensitivities, QP assembly,
   QP solve and the rest.

Nothing here is asserted against a time: speed is measured, not tested.
"""

from __future__ import annotations

import contextlib
import cProfile
import dataclasses
import json
import math
import platform
import pstats
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from .log import PHASE_DSP, PHASE_SSP
from .nmpc import HorizonProblem, NmpcConfig
from .plant import PlantState
from .sqp import STATUS_FAILED, SqpSettings, SqpSolver

PHASE_NAMES = {PHASE_DSP: "DSP", PHASE_SSP: "SSP"}
HORIZONS = (5, 10, 20, 40)
STATUS_NAMES = ("converged", "iteration_cap", "failed")  # SolveReport.status 0, 1, 2
#: SQP iteration cap for n_c = n_p >= 20 in the full run (a 40 x 40 QP can take seconds).
LONG_HORIZON_ITERATIONS = 5


@dataclasses.dataclass(frozen=True)
class RecordedState:
    """One control step of a recorded walk: the measured state and the controller's warm
    start there (flattened, 5 n_c of the recording's n_c)."""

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


def record_states(duration: float, progress: bool = False) -> Recording:
    """Run the undisturbed walk ``run_walk(WalkConfig(duration=duration))`` and return the
    controller's problem state and warm start at every control step."""
    from .scenario import WalkConfig, run_walk

    config = WalkConfig(duration=duration)
    start = time.perf_counter()
    result = run_walk(config, progress=progress)
    wall = time.perf_counter() - start
    log, reports = result.log, result.controller.reports
    n_c = config.nmpc.n_c
    plan = np.zeros((n_c, 5))  # replays NmpcController's warm start exactly
    states = []
    for k, t in enumerate(log.nmpc_time):
        guess = np.vstack((plan[1:], plan[-1:])).ravel()
        report = reports[k]
        failed = report.status == STATUS_FAILED or not np.all(np.isfinite(report.U))
        plan = guess.reshape(n_c, 5) if failed else report.U.reshape(n_c, 5)
        i = int(np.searchsorted(log.t, t))  # the sample recorded right after the solve
        if i >= log.n_samples or log.t[i] != t or log.phase[i] != log.nmpc_phase[k]:
            continue  # no sample of that exact state (cannot happen with Plant.simulate)
        phase = int(log.phase[i])
        anchor = log.points[i, 5] - log.points[i, 0] if phase == PHASE_DSP else None
        state = PlantState(float(log.t[i]), phase, log.q[i].copy(), log.v[i].copy(),
                           float(log.stance_ankle_x[i]), anchor, int(log.stance_leg[i]))
        states.append(RecordedState(k, state, guess, float(report.wall_ms)))
    fell = bool(result.summary["fell"])
    simulated = float(result.summary["fall_time"]) if fell else duration
    return Recording(states, n_c, simulated, wall, fell)


def pick_states(states: list[RecordedState], n: int) -> list[RecordedState]:
    """n states, as evenly split between the phases as the recording allows, each phase's
    share spread evenly over its control steps (in time order)."""
    by_phase = {p: [s for s in states if s.state.phase == p] for p in (PHASE_DSP, PHASE_SSP)}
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


def adapt_guess(guess: np.ndarray, n_c: int) -> np.ndarray:
    """A warm start of n_c moves from one of another length (truncate, or hold the last)."""
    moves = np.asarray(guess, float).reshape(-1, 5)
    if n_c <= len(moves):
        return moves[:n_c].ravel().copy()
    return np.vstack((moves, np.repeat(moves[-1:], n_c - len(moves), axis=0))).ravel()


def stats_ms(values) -> dict[str, float]:
    """median, p95, p99, max, mean (and count) of a list of times [ms]."""
    a = np.asarray(values, float)
    return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)),
            "p99": float(np.percentile(a, 99)), "max": float(a.max()), "mean": float(a.mean()), "n": int(a.size)}


def slsqp_tolerance(solver: SqpSolver, phi: float) -> float:
    """SQP's stopping tolerance (predicted merit decrease <= tol (1 + |phi|)) expressed in
    the units of SLSQP's ftol (its objective is the merit divided by mu / 100)."""
    mu = solver.problem.config.constraint_penalty
    return solver.settings.tolerance * (1.0 + abs(phi)) * 100.0 / mu


# ------------------------------------------------------------------ 1. solvers
def measure_solvers(biped, states: list[RecordedState], nmpc: NmpcConfig = NmpcConfig(),
                    slsqp_tol: float | None = None, progress: bool = False) -> dict[str, Any]:
    """SQP, RTI and SLSQP on each state from the same warm start; times [ms] and optima."""
    from .slsqp import solve_slsqp

    problem = HorizonProblem(biped, nmpc)
    sqp = SqpSolver(problem, SqpSettings())
    rti = SqpSolver(problem, SqpSettings(max_iterations=1, rti=True))
    limit = nmpc.torque_limit
    # Warm-up (not timed): creates the ProxQP workspaces and touches every code path once.
    warm = states[0]
    problem.set_state(warm.state)
    sqp.solve(warm.guess)
    rti.solve(warm.guess)
    rows = []
    for rec in _bar(states, progress, "solvers (SQP, RTI, SLSQP)"):
        problem.set_state(rec.state)
        phi0 = sqp.merit(problem.evaluate(np.clip(rec.guess, -limit, limit)))
        tol = slsqp_tol if slsqp_tol is not None else slsqp_tolerance(sqp, phi0)
        t0 = time.perf_counter()
        a = sqp.solve(rec.guess)
        t1 = time.perf_counter()
        b = rti.solve(rec.guess)
        t2 = time.perf_counter()
        c = solve_slsqp(problem, rec.guess, tolerance=tol)
        t3 = time.perf_counter()
        merit_sqp = sqp.merit(problem.evaluate(a.U, derivatives=False))
        merit_slsqp = sqp.merit(problem.evaluate(c.U, derivatives=False))
        merit_rti = sqp.merit(problem.evaluate(b.U, derivatives=False))
        rows.append({
            "phase": rec.state.phase, "t": rec.state.t,
            "sqp_ms": 1e3 * (t1 - t0), "rti_ms": 1e3 * (t2 - t1), "slsqp_ms": 1e3 * (t3 - t2),
            "sqp_iterations": a.iterations, "sqp_qp_iterations": a.qp_iterations, "sqp_status": a.status, "slsqp_status": c.status,
            "slsqp_iterations": c.iterations, "merit_sqp": merit_sqp, "merit_slsqp": merit_slsqp,
            "merit_rti": merit_rti, "merit_start": phi0,
            "rel_diff": abs(merit_sqp - merit_slsqp) / max(1.0, abs(merit_slsqp)),
            "closed_loop_ms": rec.closed_loop_ms,
        })
    col = {key: np.array([r[key] for r in rows]) for key in rows[0]}
    out: dict[str, Any] = {name: stats_ms(col[name]) for name in ("sqp_ms", "rti_ms", "slsqp_ms")}
    out["speedup_vs_slsqp"] = out["slsqp_ms"]["median"] / out["sqp_ms"]["median"]
    out["rti_speedup_vs_slsqp"] = out["slsqp_ms"]["median"] / out["rti_ms"]["median"]
    out["optimum_rel_diff"] = float(np.median(col["rel_diff"]))
    out["optimum_rel_diff_max"] = float(col["rel_diff"].max())
    out["sqp_lower_merit_fraction"] = float(np.mean(col["merit_sqp"] <= col["merit_slsqp"]))
    # RTI's merit loss: how far one QP step stays from the converged SQP optimum.
    rti_gap = (col["merit_rti"] - col["merit_sqp"]) / np.maximum(1.0, np.abs(col["merit_sqp"]))
    out["rti_merit_gap"] = {"median": float(np.median(rti_gap)), "max": float(rti_gap.max())}
    out["sqp_iterations"] = {"median": float(np.median(col["sqp_iterations"])), "max": int(col["sqp_iterations"].max())}
    out["proxqp_iterations_per_sqp_iteration"] = float(np.median(col["sqp_qp_iterations"] / col["sqp_iterations"]))
    out["sqp_status_counts"] = {name: int(np.sum(col["sqp_status"] == k)) for k, name in enumerate(STATUS_NAMES)}
    out["slsqp_failed"] = int(np.sum(col["slsqp_status"] == STATUS_FAILED))
    out["by_phase"] = {}
    for phase, name in PHASE_NAMES.items():
        mask = col["phase"] == phase
        if mask.any():
            out["by_phase"][name] = {"states": int(mask.sum()),
                                     **{key: float(np.median(col[key][mask])) for key in ("sqp_ms", "rti_ms", "slsqp_ms")},
                                     "sqp_iterations": float(np.median(col["sqp_iterations"][mask]))}
    out["sqp_within_control_period"] = float(np.mean(col["sqp_ms"] <= 1e3 * nmpc.dt))
    out["states_detail"] = rows
    return out


# ------------------------------------------------------------------ 2. scenario
def measure_scenario(duration: float | None = None, progress: bool = False) -> dict[str, Any]:
    """Wall time of ``run_walk(paper_scenario('adaptive'))`` (duration overridden if given)."""
    from .scenario import paper_scenario, run_walk

    config = paper_scenario("adaptive")
    if duration is not None:
        config = dataclasses.replace(config, duration=duration)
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
            "nmpc_ms_median": float(np.median(log.nmpc_ms)) if log.nmpc_ms.size else None}


# ------------------------------------------------------------------ timers
class _Timers:
    """Wall time accumulated in HorizonProblem.evaluate, SqpSolver.qp_step and
    QpWorkspace.solve while active (class methods wrapped, restored on exit)."""

    def __init__(self) -> None:
        self.total = {"evaluate": 0.0, "qp_step": 0.0, "qp_solve": 0.0}
        self.calls = {"evaluate": 0, "qp_step": 0, "qp_solve": 0}

    @contextlib.contextmanager
    def active(self):
        from . import nmpc, qp, sqp

        targets = {"evaluate": (nmpc.HorizonProblem, "evaluate"), "qp_step": (sqp.SqpSolver, "qp_step"),
                   "qp_solve": (qp.QpWorkspace, "solve")}
        originals = {}
        for key, (cls, name) in targets.items():
            original = cls.__dict__[name]
            originals[key] = original

            def wrapped(*args, _original=original, _key=key, **kwargs):
                start = time.perf_counter()
                try:
                    return _original(*args, **kwargs)
                finally:
                    self.total[_key] += time.perf_counter() - start
                    self.calls[_key] += 1

            setattr(cls, name, wrapped)
        try:
            yield self
        finally:
            for key, (cls, name) in targets.items():
                setattr(cls, name, originals[key])


# ------------------------------------------------------------------ 3. horizon
def horizon_configs(quick: bool) -> list[tuple[int, int]]:
    configs = [(n_p, min(3, n_p)) for n_p in HORIZONS] + [(n_p, n_p) for n_p in HORIZONS if n_p != 3]
    if quick:  # skip n_p = 40 and n_c = n_p beyond 10
        configs = [(n_p, n_c) for n_p, n_c in configs if n_p < 40 and (n_c == 3 or n_c <= 10)]
    return list(dict.fromkeys(configs))


def measure_horizon(biped, states: list[RecordedState], quick: bool = False, per_config: int = 4,
                    long_horizon_states: int = 2, long_horizon_iterations: int | None = None,
                    progress: bool = False) -> list[dict[str, Any]]:
    """SQP time per solve for each (n_p, n_c) of ``horizon_configs`` on the same states.

    Every configuration solves the same ``per_config`` states (both phases); the largest
    problems (n_c = n_p >= 20) only the first ``long_horizon_states`` of them, and with
    ``long_horizon_iterations`` as SQP iteration cap if given. Each row has the time
    split (NLP evaluation with derivatives, QP assembly, QP solve, rest) and QP sizes.
    """
    base = pick_states(states, per_config)
    rows = []
    configs = horizon_configs(quick)
    for n_p, n_c in _bar(configs, progress, "horizon scaling"):
        config = dataclasses.replace(NmpcConfig(), n_p=n_p, n_c=n_c)
        large = n_c == n_p and n_p >= 20
        settings = SqpSettings()
        if large and long_horizon_iterations is not None:
            settings = dataclasses.replace(settings, max_iterations=long_horizon_iterations)
        chosen = pick_states(base, long_horizon_states) if large else base
        problem = HorizonProblem(biped, config)
        solver = SqpSolver(problem, settings)
        problem.set_state(chosen[0].state)  # warm-up: ProxQP workspace creation, untimed
        solver.solve(adapt_guess(chosen[0].guess, n_c))
        timers = _Timers()
        times, iterations, qp_iterations, statuses = [], [], 0, []
        with timers.active():
            for rec in chosen:
                problem.set_state(rec.state)
                start = time.perf_counter()
                report = solver.solve(adapt_guess(rec.guess, n_c))
                times.append(1e3 * (time.perf_counter() - start))
                iterations.append(report.iterations)
                qp_iterations += report.qp_iterations
                statuses.append(report.status)
        qp_sizes = sorted(solver._workspaces)  # (variables, inequality rows) of the QPs used
        total = 1e-3 * sum(times)
        t = timers.total
        split = {"evaluate": t["evaluate"] / total, "qp_assembly": (t["qp_step"] - t["qp_solve"]) / total,
                 "qp_solve": t["qp_solve"] / total}
        split["rest"] = max(0.0, 1.0 - sum(split.values()))
        rows.append({"n_p": n_p, "n_c": n_c, "median_ms": float(np.median(times)), "max_ms": float(np.max(times)),
                     "states": len(chosen), "iterations_median": float(np.median(iterations)),
                     "ms_per_iteration": 1e3 * total / max(1, sum(iterations)),
                     "max_iterations": settings.max_iterations, "capped": bool(large and long_horizon_iterations),
                     "qp_sizes": [list(s) for s in qp_sizes], "qp_solves": timers.calls["qp_solve"],
                     "status_counts": {name: statuses.count(k) for k, name in enumerate(STATUS_NAMES)},
                     "proxqp_iterations_per_qp": qp_iterations / max(1, timers.calls["qp_solve"]),
                     "ms_per_qp": 1e3 * t["qp_solve"] / max(1, timers.calls["qp_solve"]), "split": split})
    return rows


# ------------------------------------------------------------------ 4. profile
PROFILE_GROUPS = ("dynamics_and_derivatives", "sensitivities_and_problem", "qp_assembly", "qp_solve", "rest")


def _is_model_code(func) -> bool:
    path = func[0].replace("\\", "/")
    return path.endswith("biped5/dynamics.py") or path.endswith("biped5/model.py")


def _function(stats, path_end: str, name: str):
    for func in stats:
        if func[0].replace("\\", "/").endswith(path_end) and func[2] == name:
            return func
    return None


def profile_split(stats: pstats.Stats, total: float) -> dict[str, float]:
    """Group a cProfile of SQP solves (``total`` seconds inside them) into fractions.

    dynamics_and_derivatives: time inside biped5.dynamics and biped5.model (Pinocchio
    calls, KKT assembly, kinematics and their derivatives) entered from elsewhere;
    sensitivities_and_problem: the rest of HorizonProblem.evaluate/set_state (the rollout's
    chain rule, outputs, costs, constraints); qp_assembly: SqpSolver.qp_step minus
    QpWorkspace.solve; qp_solve: QpWorkspace.solve (ProxQP and its input copies); rest:
    the remainder (SQP loop, merit, line search logic, Python overhead).
    """
    raw = stats.stats
    dynamics = 0.0
    for func, (_, _, _, _, callers) in raw.items():
        if _is_model_code(func):
            dynamics += sum(edge[3] for caller, edge in callers.items() if not _is_model_code(caller))

    def cumulative(path_end, name):
        func = _function(raw, path_end, name)
        return raw[func][3] if func is not None else 0.0

    evaluate = cumulative("biped5/nmpc.py", "evaluate") + cumulative("biped5/nmpc.py", "set_state")
    qp_step = cumulative("biped5/sqp.py", "qp_step")
    qp_solve = cumulative("biped5/qp.py", "solve")
    split = {"dynamics_and_derivatives": dynamics, "sensitivities_and_problem": max(0.0, evaluate - dynamics),
             "qp_assembly": max(0.0, qp_step - qp_solve), "qp_solve": qp_solve}
    split["rest"] = max(0.0, total - sum(split.values()))
    norm = sum(split.values())
    return {key: value / norm for key, value in split.items()}


def measure_profile(biped, states: list[RecordedState], progress: bool = False) -> dict[str, Any]:
    """cProfile over a batch of default-SQP solves (set_state + solve on each state)."""
    problem = HorizonProblem(biped, NmpcConfig())
    solver = SqpSolver(problem)
    problem.set_state(states[0].state)
    solver.solve(states[0].guess)  # workspace creation outside the profile
    profiler = cProfile.Profile()
    start = time.perf_counter()
    for rec in _bar(states, progress, "profile"):
        profiler.enable()
        problem.set_state(rec.state)
        solver.solve(rec.guess)
        profiler.disable()
    wall = time.perf_counter() - start
    stats = pstats.Stats(profiler)
    total = sum(v[2] for v in stats.stats.values())  # every profiled second, once
    split = profile_split(stats, total)
    top = sorted(stats.stats.items(), key=lambda item: -item[1][2])[:8]
    return {**split, "solves": len(states), "profiled_s": total, "wall_s": wall,
            "top_self_time": [{"function": f"{Path(f[0]).name}:{f[1]}:{f[2]}", "fraction": v[2] / total}
                              for f, v in top]}


# ------------------------------------------------------------------ driver
def run_benchmark(states: int = 30, quick: bool = False, progress: bool = False,
                  record_duration: float | None = None, slsqp_tol: float | None = None) -> dict[str, Any]:
    """Run the four measurements and return the results (JSON-able; times in ms or s).

    Args:
        states: number of recorded states for the solver comparison (split between phases).
        quick: a small run for tests: 0.5 s recording, at most 4 states, a 0.3 s scenario,
            no n_p = 40 and no n_c = n_p beyond 10.
        progress: tqdm bars on stderr. record_duration: simulated time of the recording walk
            [s] (default 3 s, quick 0.5 s). slsqp_tol: SLSQP ftol (default: the SQP's
            tolerance mapped per state, see ``slsqp_tolerance``).
    """
    from .model import load_model

    if not (isinstance(states, int) and states >= 1):
        raise ValueError(f"states must be an integer >= 1, got {states!r}")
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
        "recording": {"duration_s": record_duration, "control_steps": len(recording.states),
                      "wall_s": recording.wall_s, "simulated_s": recording.simulated_s,
                      "realtime_factor": recording.simulated_s / recording.wall_s, "fell": recording.fell,
                      "states": len(chosen),
                      "phases": {name: sum(s.state.phase == p for s in chosen) for p, name in PHASE_NAMES.items()}},
    }
    solvers = measure_solvers(biped, chosen, slsqp_tol=slsqp_tol, progress=progress)
    result.update(solvers)
    result["slsqp_tolerance"] = "SQP tolerance mapped per state" if slsqp_tol is None else slsqp_tol
    scenario = measure_scenario(0.3 if quick else None, progress)
    result["scenario"] = scenario
    result["scenario_wall_s"] = scenario["wall_s"]
    result["realtime_factor"] = scenario["realtime_factor"]
    result["horizon_scaling"] = measure_horizon(
        biped, recording.states, quick, per_config=2 if quick else 4, long_horizon_states=1 if quick else 2,
        long_horizon_iterations=None if quick else LONG_HORIZON_ITERATIONS, progress=progress)
    result["profile"] = measure_profile(biped, chosen[: (2 if quick else 12)], progress)
    result["runtime_s"] = time.perf_counter() - started
    return result


def format_table(r: dict[str, Any]) -> str:
    """The benchmark as plain-text tables."""
    rec = r["recording"]
    phases = ", ".join(f"{n} {name}" for name, n in rec["phases"].items())
    lines = [f"NMPC solve time on {rec['states']} states recorded from a {rec['duration_s']:.1f} s walk "
             f"({phases}; warm start = the controller's shifted previous plan)", ""]
    lines.append(f"{'solver':<22s} {'median':>9s} {'p95':>9s} {'p99':>9s} {'max':>9s}  [ms]  vs SLSQP")
    names = (("sqp_ms", "SQP (ProxQP, full)"), ("rti_ms", "RTI (1 QP)"), ("slsqp_ms", "SciPy SLSQP"))
    for key, label in names:
        s = r[key]
        ratio = r["slsqp_ms"]["median"] / s["median"]
        lines.append(f"{label:<22s} {s['median']:9.2f} {s['p95']:9.2f} {s['p99']:9.2f} {s['max']:9.2f}  {ratio:11.1f}x")
    for name, p in r["by_phase"].items():
        lines.append(f"  {name} ({p['states']} states): SQP {p['sqp_ms']:.2f} ms ({p['sqp_iterations']:.0f} it), "
                     f"RTI {p['rti_ms']:.2f} ms, SLSQP {p['slsqp_ms']:.2f} ms")
    lines.append(f"speedup SQP vs SLSQP (median/median): {r['speedup_vs_slsqp']:.1f}x; "
                 f"optimum relative merit difference: median {r['optimum_rel_diff']:.1e}, "
                 f"max {r['optimum_rel_diff_max']:.1e} (SQP lower or equal on {100 * r['sqp_lower_merit_fraction']:.0f}%)")
    lines.append(f"SQP: median {r['sqp_iterations']['median']:.0f} iterations (max {r['sqp_iterations']['max']}), "
                 f"{r['proxqp_iterations_per_sqp_iteration']:.0f} ProxQP iterations per SQP iteration (median); "
                 f"status converged/cap/failed {'/'.join(str(v) for v in r['sqp_status_counts'].values())}; SLSQP failed on {r['slsqp_failed']}")
    lines.append(f"RTI merit above the SQP optimum: median {r['rti_merit_gap']['median']:.1e}, "
                 f"max {r['rti_merit_gap']['max']:.1e} (relative); SQP within the "
                 f"20 ms control period on {100 * r['sqp_within_control_period']:.0f}% of states")
    s = r["scenario"]
    fell = f", fell at {s['fall_time']:.3f} s" if s["fell"] else ""
    lines += ["", f"closed loop, paper_scenario('adaptive') (push {s['push_torque']:.0f} N m{fell}): "
              f"{s['simulated_s']:.3f} s simulated in {s['wall_s']:.2f} s wall, real-time factor "
              f"{s['realtime_factor']:.2f} ({s['nmpc_solves']} solves, {s['nmpc_ms_total'] / 1e3:.2f} s in the NMPC)",
              f"recording walk (no push): {rec['simulated_s']:.3f} s simulated in {rec['wall_s']:.2f} s wall, "
              f"real-time factor {rec['realtime_factor']:.2f}", ""]
    lines.append("horizon scaling (SQP, same states; fractions of solve time: eval = NLP evaluation with derivatives, "
                 "asm = QP assembly, qp = QpWorkspace.solve; PQP it = ProxQP iterations per QP; "
                 "c/cap/f = solves converged / at the SQP iteration cap / failed)")
    lines.append(f"{'n_p':>4s} {'n_c':>4s} {'states':>6s} {'median ms':>10s} {'iter':>5s} {'ms/iter':>8s} "
                 f"{'eval':>5s} {'asm':>5s} {'qp':>5s} {'ms/QP':>7s} {'PQP it':>7s} {'c/cap/f':>7s}  QP (vars x rows)")
    for h in r["horizon_scaling"]:
        sp = h["split"]
        sizes = ", ".join(f"{n}x{m}" for n, m in h["qp_sizes"])
        cap = f"  (cap {h['max_iterations']} it)" if h["capped"] else ""
        lines.append(f"{h['n_p']:4d} {h['n_c']:4d} {h['states']:6d} {h['median_ms']:10.2f} {h['iterations_median']:5.0f} "
                     f"{h['ms_per_iteration']:8.2f} {sp['evaluate']:5.2f} {sp['qp_assembly']:5.2f} {sp['qp_solve']:5.2f} "
                     f"{h['ms_per_qp']:7.2f} {h['proxqp_iterations_per_qp']:7.0f} "
                     f"{'/'.join(str(v) for v in h['status_counts'].values()):>7s}  "
                     f"{sizes}{cap}")
    p = r["profile"]
    lines += ["", f"where the time goes (cProfile, {p['solves']} SQP solves, {p['profiled_s']:.2f} s profiled; "
              "fractions):"]
    labels = {"dynamics_and_derivatives": "dynamics + derivatives (dynamics.py, model.py, Pinocchio)",
              "sensitivities_and_problem": "sensitivities, outputs, costs, constraints (prediction, nmpc)",
              "qp_assembly": "QP assembly (qp_step/_solve_qp minus QP solve)",
              "qp_solve": "QP solve (QpWorkspace.solve, ProxQP)",
              "rest": "rest (SQP loop, merit, line search, Python)"}
    for key in PROFILE_GROUPS:
        lines.append(f"  {p[key]:5.2f}  {labels[key]}")
    lines.append("  top self time: " + ", ".join(f"{t['function']} {t['fraction']:.2f}" for t in p["top_self_time"][:5]))
    lines.append(f"\nbenchmark runtime {r['runtime_s']:.1f} s")
    return "\n".join(lines)


def _json_default(value):
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"not JSON-able: {type(value).__name__}")


def write_json(result: dict[str, Any], path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=2, default=_json_default, allow_nan=False))
    return path


def cmd_bench(args) -> int:
    result = run_benchmark(states=args.states, quick=args.quick, progress=not args.quiet,
                           record_duration=args.record_duration, slsqp_tol=args.slsqp_tol)
    print(format_table(result))
    if args.json is not None:
        print(f"wrote {write_json(result, args.json)}")
    return 0


def _positive_int(text: str) -> int:
    import argparse

    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {value}")
    return value


def _positive_float(text: str) -> float:
    import argparse

    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a finite number > 0, got {value}")
    return value


def add_subcommand(sub) -> None:
    """Register ``biped5 bench`` on the CLI's subparsers."""
    bench = sub.add_parser("bench", help="NMPC speed: SQP, RTI vs SLSQP, real time, horizon scaling, profile",
                           description=__doc__.split("\n\n")[0])
    bench.add_argument("--states", type=_positive_int, default=30, metavar="N",
                       help="number of recorded states for the solver comparison (default 30)")
    bench.add_argument("--quick", action="store_true",
                       help="small run (few states, short walks, no n_p = 40, n_c = n_p only up to 10)")
    bench.add_argument("--json", type=Path, metavar="PATH", help="write every figure as JSON here")
    bench.add_argument("--record-duration", type=_positive_float, metavar="S",
                       help="simulated time of the walk the states are recorded from (default 3 s, quick 0.5 s)")
    bench.add_argument("--slsqp-tol", type=_positive_float, metavar="FTOL",
                       help="SLSQP ftol (default: the SQP's tolerance mapped into SLSQP's units per state)")
    bench.add_argument("--quiet", action="store_true", help="no progress bars")
    bench.set_defaults(func=cmd_bench)
