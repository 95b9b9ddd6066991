"""Reference solver: the SqpSolver's NLP handed to SciPy's SLSQP (for cross-checks only).

The same constrained problem as ``biped5.sqp.SqpSolver`` (min f(U) s.t. c(U) <= 0,
|U| <= torque limit), in the exact-penalty form with one elastic slack t >= 0 for all
hard rows and one, t_s, for all soft rows (C53; the l-infinity penalty):

    min_{U, t, t_s}  f(U) + mu t + p t_s   s.t.  c_hard(U) <= t,  c_soft(U) <= t_s,  t, t_s >= 0,
                     |U| <= torque_limit,

p the soft rows' price (``soft_price``).

Where the constraints can be met, the l1 penalty of the SQP and this one share their
minimiser (both are exact); SLSQP is given this form because with one slack per row (a
variable per constraint row) its line search fails ("Positive directional derivative for
linesearch").

with the analytical derivatives of ``HorizonProblem.evaluate``. The number of rows depends
on U (a predicted touchdown changes which phase each sample is in), so the rows are padded
with inactive ones (c = -1, zero gradient) to a fixed bound for SciPy. Internally torques are in
units of TORQUE_SCALE and the objective is multiplied by ``sqp.objective_scale(mu)``, as the
SQP scales its QPs. The reported cost is unscaled.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import Bounds, minimize

from .errors import SolverError
from .nmpc import STATE_ROWS_MAX, Evaluation, HorizonProblem
from .sqp import TORQUE_SCALE, SolveReport, SolveStatus, objective_scale


def max_rows(problem: HorizonProblem) -> int:
    """An upper bound on the constraint rows of the problem at any U: per output sample
    (state rows, ``nmpc.STATE_ROWS_MAX``), per force sample (contact rows: 5 on the
    stance/front foot and 3 on the rear foot in DSP, or 1 swing-ankle row in SSP), the impact
    rows, the push-robust rows of the held moves' intervals (2 signs x 7 rows per force
    sample), and the torque rows after a touchdown (2 signs x 4 torques per move)."""
    cfg = problem.config
    return (cfg.n_p * STATE_ROWS_MAX + (cfg.n_p * cfg.prediction_substeps + 1) * 8 + 8
            + 2 * 7 * cfg.prediction_substeps * cfg.push_robust_moves + 2 * 4 * cfg.n_c)


def solve_slsqp(problem: HorizonProblem, U0, tolerance: float = 1e-9, max_iter: int = 500) -> SolveReport:
    """Solve the horizon problem at its current state with SLSQP from U0 (n_u,) [N m].

    Returns a SolveReport (status SolveStatus.CONVERGED if SLSQP reports success, else
    SolveStatus.FAILED; iterations = SLSQP's nit; qp_iterations = objective evaluations).
    """
    start = time.perf_counter()
    cfg = problem.config
    mu, limit = cfg.constraint_penalty, cfg.torque_limit
    n_u = problem.n_u
    U0 = np.clip(np.asarray(U0, float).ravel(), -limit, limit)
    ev0 = problem.evaluate(U0, derivatives=True)
    cost_scale = objective_scale(mu)
    cache: dict[bytes, Evaluation] = {U0.tobytes(): ev0}

    def evaluation(y: np.ndarray) -> Evaluation:
        U = np.ascontiguousarray(y[:n_u] * TORQUE_SCALE)
        key = U.tobytes()
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            cache[key] = problem.evaluate(U, derivatives=True)
        return cache[key]

    prices = np.array([mu, cfg.soft_price])

    def objective(y):
        return cost_scale * (evaluation(y).cost() + prices @ y[n_u:])

    def objective_grad(y):
        return cost_scale * np.concatenate((TORQUE_SCALE * evaluation(y).cost_gradient(), prices))

    n_rows = max_rows(problem)

    def slack_of_row(ev: Evaluation) -> np.ndarray:  # 0: t (hard rows), 1: t_s (soft rows)
        return np.zeros(ev.constraint.size, dtype=int) if ev.soft is None else ev.soft.astype(int)

    def constraints(y):  # t - c(U) >= 0 (t_s on the soft rows)
        c = np.full(n_rows, -1.0)
        ev = evaluation(y)
        if ev.constraint.size > n_rows:  # (a row kind added without counting it in max_rows)
            raise SolverError(f"the horizon problem has {ev.constraint.size} rows, more than max_rows' {n_rows}")
        c[:ev.constraint.size] = ev.constraint - y[n_u + slack_of_row(ev)]
        c[ev.constraint.size:] -= y[n_u]
        return -c

    def constraints_jac(y):
        jac = np.zeros((n_rows, n_u + 2))
        ev = evaluation(y)
        m = ev.constraint.size
        jac[:m, :n_u] = -TORQUE_SCALE * ev.constraint_jac
        jac[np.arange(m), n_u + slack_of_row(ev)] = 1.0
        jac[m:, n_u] = 1.0
        return jac

    y0 = np.concatenate((U0 / TORQUE_SCALE, [ev0.violation(), ev0.soft_violation()]))
    lower = np.append(np.full(n_u, -limit / TORQUE_SCALE), [0.0, 0.0])
    upper = np.append(np.full(n_u, limit / TORQUE_SCALE), [np.inf, np.inf])
    result = minimize(objective, y0, jac=objective_grad, method="SLSQP", bounds=Bounds(lower, upper),
                      constraints=[{"type": "ineq", "fun": constraints, "jac": constraints_jac}],
                      options={"ftol": tolerance, "maxiter": max_iter})
    U = np.clip(result.x[:n_u] * TORQUE_SCALE, -limit, limit)
    ev = problem.evaluate(U, derivatives=False)
    finite = bool(np.all(np.isfinite(U)) and np.isfinite(ev.cost()))
    status = SolveStatus.CONVERGED if (result.success and finite) else SolveStatus.FAILED
    return SolveReport(U.copy(), status, int(result.nit), ev.cost(), ev.violation(),
                       1e3 * (time.perf_counter() - start), int(result.nfev), str(result.message),
                       soft_violation=ev.soft_violation())
