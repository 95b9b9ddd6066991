"""Reference solver: the SqpSolver's NLP handed to SciPy's SLSQP (for cross-checks only).

The same problem as ``biped5.sqp.SqpSolver`` (exact L1 penalty form), smooth through
epigraph slacks e for the absolute values and penalised slacks sigma >= 0 for the
softened constraints c(U) <= sigma:

    min_z  sum(quad_weight U^2) + linear(U) + abs_weight . e + mu sum(sigma)
    s.t.   e >= r(U),  e >= -r(U),  sigma >= c(U),  |U| <= torque_limit,  sigma >= 0,

z = [U, e, sigma], with the analytical derivatives of ``HorizonProblem.evaluate``.
Internally torques are in units of TORQUE_SCALE, sigma in units of SIGMA_SCALE and the
objective is divided by mu / 100 (as the SQP scales its QPs): unscaled, SLSQP often stops
on "Positive directional derivative for linesearch" short of the optimum. The reported
cost is unscaled.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import Bounds, minimize

from .nmpc import Evaluation, HorizonProblem
from .sqp import STATUS_CONVERGED, STATUS_FAILED, TORQUE_SCALE, SolveReport

SIGMA_SCALE = 0.01  # unit of the constraint slacks inside SLSQP (1/100 of each row's unit)


def solve_slsqp(problem: HorizonProblem, U0, tolerance: float = 1e-9, max_iter: int = 500) -> SolveReport:
    """Solve the horizon problem at its current state with SLSQP from U0 (n_u,) [N m].

    Returns a SolveReport (status STATUS_CONVERGED if SLSQP reports success, else
    STATUS_FAILED; iterations = SLSQP's nit; qp_iterations = objective evaluations).
    """
    start = time.perf_counter()
    cfg = problem.config
    mu, limit = cfg.constraint_penalty, cfg.torque_limit
    n_u = problem.n_u
    U0 = np.clip(np.asarray(U0, float).ravel(), -limit, limit)
    ev0 = problem.evaluate(U0, derivatives=True)
    n_a, n_g = ev0.abs_residual.size, ev0.constraint.size
    n = n_u + n_a + n_g
    scale = np.ones(n)
    scale[:n_u] = TORQUE_SCALE  # the SLSQP variable is y = z / scale
    scale[n_u + n_a:] = SIGMA_SCALE
    cost_scale = 100.0 / mu
    cache: dict[bytes, Evaluation] = {U0.tobytes(): ev0}

    def evaluation(y: np.ndarray) -> Evaluation:
        U = np.ascontiguousarray(y[:n_u] * TORQUE_SCALE)
        key = U.tobytes()
        if key not in cache:
            if len(cache) > 64:
                cache.clear()
            cache[key] = problem.evaluate(U, derivatives=True)
        return cache[key]

    def objective(y):
        ev = evaluation(y)
        z = y * scale
        e, sigma = z[n_u:n_u + n_a], z[n_u + n_a:]
        value = ev.quad_weight @ ev.U**2 + ev.linear + ev.abs_weight @ e + mu * sigma.sum()
        return cost_scale * float(value)

    def objective_grad(y):
        ev = evaluation(y)
        grad = np.concatenate((2 * ev.quad_weight * ev.U + ev.linear_grad, ev.abs_weight, np.full(n_g, mu)))
        return cost_scale * grad * scale

    def constraints(y):
        ev = evaluation(y)
        z = y * scale
        e, sigma = z[n_u:n_u + n_a], z[n_u + n_a:]
        return np.concatenate((e - ev.abs_residual, e + ev.abs_residual, sigma - ev.constraint))

    def constraints_jac(y):
        ev = evaluation(y)
        J = np.zeros((2 * n_a + n_g, n))
        J[:n_a, :n_u], J[:n_a, n_u:n_u + n_a] = -ev.abs_jac, np.eye(n_a)
        J[n_a:2 * n_a, :n_u], J[n_a:2 * n_a, n_u:n_u + n_a] = ev.abs_jac, np.eye(n_a)
        J[2 * n_a:, :n_u], J[2 * n_a:, n_u + n_a:] = -ev.constraint_jac, np.eye(n_g)
        return J * scale

    z0 = np.concatenate((U0, np.abs(ev0.abs_residual), np.maximum(ev0.constraint, 0.0)))
    lower = np.concatenate((np.full(n_u, -limit), np.full(n_a, -np.inf), np.zeros(n_g)))
    upper = np.concatenate((np.full(n_u, limit), np.full(n_a + n_g, np.inf)))
    result = minimize(objective, z0 / scale, jac=objective_grad, method="SLSQP",
                      bounds=Bounds(lower / scale, upper / scale),
                      constraints=[{"type": "ineq", "fun": constraints, "jac": constraints_jac}],
                      options={"ftol": tolerance, "maxiter": max_iter})
    U = np.clip(result.x[:n_u] * TORQUE_SCALE, -limit, limit)
    ev = problem.evaluate(U, derivatives=False)
    finite = bool(np.all(np.isfinite(U)) and np.isfinite(ev.cost()))
    status = STATUS_CONVERGED if (result.success and finite) else STATUS_FAILED
    return SolveReport(U.copy(), status, int(result.nit), ev.cost(), ev.violation(),
                       1e3 * (time.perf_counter() - start), int(result.nfev), str(result.message))
