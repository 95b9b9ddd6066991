"""Sequential quadratic programming on ProxSuite for ``HorizonProblem``.

Each iteration linearises the rollout (Gauss-Newton: the only curvature kept is the exact
torque term plus a proximal term rho |dU|^2), turns the absolute values into epigraph
slacks and softens every state constraint with an L1-penalised slack, so each QP is
feasible. The step is globalised by a backtracking (Armijo) line search on the exact L1
merit phi(U) = cost(U) + mu * sum max(0, c(U)), and limited to a trust box.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from .errors import ConfigError, SolverError, is_finite_number, is_integer
from .nmpc import Evaluation, HorizonProblem
from .qp import QpWorkspace

STATUS_CONVERGED, STATUS_MAX_ITER, STATUS_FAILED = 0, 1, 2
TORQUE_SCALE = 100.0  # [N m]: QP torque unit


@dataclasses.dataclass(frozen=True)
class SqpSettings:
    """Termination and globalisation of the SQP.

    Attributes:
        max_iterations: cap on SQP iterations (1 with ``rti`` for real-time iteration).
        rti: real-time iteration: one QP, full step, no line search.
        tolerance: stop when the QP-predicted merit decrease is below
            tolerance * (1 + |phi|) [-] (a first-order KKT measure of the L1 problem).
        step_tolerance: or when the accepted step is below this [N m].
        proximal: rho, the proximal weight on dU [1/(N m)^2].
        trust_radius: bound on each torque change per iteration [N m].
        qp_eps_abs: ProxQP absolute tolerance (1e-9 stalled at the iteration cap on 34 of
            35 failing closed-loop QPs; 1e-7 solved all, torques within 0.01 N m).
        max_soft_rows: size of the QP's working set of state-constraint rows (None: all).
    """

    max_iterations: int = 20
    rti: bool = False
    tolerance: float = 1e-6
    step_tolerance: float = 1e-4
    proximal: float = 1e-4
    trust_radius: float = 100.0
    qp_eps_abs: float = 1e-7
    armijo: float = 1e-4
    max_soft_rows: int | None = 70

    def __post_init__(self) -> None:
        if not (is_integer(self.max_iterations) and 1 <= self.max_iterations <= 1000):
            raise ConfigError(f"max_iterations must be an integer in [1, 1000], got {self.max_iterations!r}")
        if not isinstance(self.rti, (bool, np.bool_)):
            raise ConfigError(f"rti must be true or false, got {self.rti!r}")
        for name in ("tolerance", "step_tolerance", "proximal", "trust_radius", "qp_eps_abs"):
            value = getattr(self, name)
            if not (is_finite_number(value) and value > 0):
                raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
        if not (is_finite_number(self.armijo) and 0 < self.armijo < 1):
            raise ConfigError(f"armijo must be a number in (0, 1), got {self.armijo!r}")
        if self.max_soft_rows is not None and not (is_integer(self.max_soft_rows) and self.max_soft_rows >= 1):
            raise ConfigError(f"max_soft_rows must be None (all rows) or an integer >= 1, got {self.max_soft_rows!r}")


@dataclasses.dataclass(frozen=True)
class SolveReport:
    """What one NMPC solve did: status, iterations, cost, violation, wall time."""

    U: np.ndarray
    status: int
    iterations: int
    cost: float
    violation: float
    wall_ms: float
    qp_iterations: int
    message: str = ""


def _finite(ev: Evaluation) -> bool:
    """Every value and derivative of ev is finite (else neither a QP nor the merit is meaningful)."""
    parts = (ev.quad_weight, ev.linear_grad, ev.abs_residual, ev.abs_jac, ev.abs_weight, ev.constraint,
             ev.constraint_jac)
    return bool(np.isfinite(ev.linear)) and all(p is None or np.all(np.isfinite(p)) for p in parts)


class SqpSolver:
    """SQP on one HorizonProblem; one QP workspace per problem size, reused."""

    def __init__(self, problem: HorizonProblem, settings: SqpSettings = SqpSettings()) -> None:
        self.problem, self.settings = problem, settings
        self._workspaces: dict[tuple[int, int], QpWorkspace] = {}

    def merit(self, ev: Evaluation) -> float:
        """Exact L1 merit [-]: cost plus penalised constraint violation."""
        return ev.cost() + self.problem.config.constraint_penalty * float(np.maximum(ev.constraint, 0).sum())

    def _workspace(self, n: int, n_in: int) -> QpWorkspace:
        key = (n, n_in)
        if key not in self._workspaces:
            self._workspaces[key] = QpWorkspace(n, n_in, eps_abs=self.settings.qp_eps_abs, diagonal_hessian=True)
        return self._workspaces[key]

    def qp_step(self, ev: Evaluation):
        """Solve the QP model at ev; returns (dU, predicted merit decrease, QP solution).

        Working set: only the ``max_soft_rows`` constraint rows closest to active enter the
        QP (a fixed size, so one ProxQP workspace serves every solve). If the step is
        predicted to violate a row left out, the set is rebuilt from the predicted values
        and the QP solved once more. The merit and the line search always use every row.
        """
        n_rows = ev.constraint.size
        k = min(self.settings.max_soft_rows or n_rows, n_rows)
        rows = np.argsort(-ev.constraint, kind="stable")[:k]
        dU, solution = self._solve_qp(ev, rows)
        predicted = ev.constraint + ev.constraint_jac @ dU
        left_out = np.ones(n_rows, bool)
        left_out[rows] = False
        if np.any(predicted[left_out] > 0):
            rows = np.argsort(-np.maximum(ev.constraint, predicted), kind="stable")[:k]
            dU, solution = self._solve_qp(ev, rows)
        mu = self.problem.config.constraint_penalty
        model_merit = (ev.quad_weight @ (ev.U + dU) ** 2 + ev.linear + ev.linear_grad @ dU
                       + ev.abs_weight @ np.abs(ev.abs_residual + ev.abs_jac @ dU)
                       + mu * np.maximum(ev.constraint + ev.constraint_jac @ dU, 0).sum())
        return dU, self.merit(ev) - model_merit, solution

    def _solve_qp(self, ev: Evaluation, rows: np.ndarray):
        """The QP in (dU, epigraph slacks, slacks of the given constraint rows)."""
        n_u, n_a, n_g = ev.U.size, ev.abs_residual.size, rows.size
        n = n_u + n_a + n_g
        mu = self.problem.config.constraint_penalty
        # Scaling for ProxQP: torques in units of TORQUE_SCALE, cost divided by mu / 100
        # (unscaled, its infeasibility detection misfires on these ill-scaled QPs).
        scale = np.ones(n)
        scale[:n_u] = TORQUE_SCALE
        cost_scale = 100.0 / mu
        H_diagonal = np.full(n, 1e-9)
        H_diagonal[:n_u] = 2 * ev.quad_weight + self.settings.proximal
        H = np.diag(cost_scale * H_diagonal * scale**2)
        g = cost_scale * scale * np.concatenate(
            (2 * ev.quad_weight * ev.U + ev.linear_grad, ev.abs_weight, np.full(n_g, mu)))
        C = np.zeros((2 * n_a + n_g, n))
        J = TORQUE_SCALE * ev.abs_jac
        C[:n_a, :n_u], C[:n_a, n_u:n_u + n_a] = J, -np.eye(n_a)
        C[n_a:2 * n_a, :n_u], C[n_a:2 * n_a, n_u:n_u + n_a] = -J, -np.eye(n_a)
        C[2 * n_a:, :n_u], C[2 * n_a:, n_u + n_a:] = TORQUE_SCALE * ev.constraint_jac[rows], -np.eye(n_g)
        u = np.concatenate((-ev.abs_residual, ev.abs_residual, -ev.constraint[rows]))
        l = np.full(u.size, -1e20)
        limit, radius = self.problem.config.torque_limit, self.settings.trust_radius
        l_box = np.concatenate((np.maximum(-limit - ev.U, -radius) / TORQUE_SCALE, np.zeros(n_a + n_g)))
        u_box = np.concatenate((np.minimum(limit - ev.U, radius) / TORQUE_SCALE, np.full(n_a + n_g, 1e20)))
        solution = self._workspace(n, u.size).solve(H, g, C, l, u, l_box, u_box)
        return TORQUE_SCALE * solution.x[:n_u], solution

    def solve(self, U0: np.ndarray) -> SolveReport:
        """Run SQP from the initial guess U0 (n_u,) [N m] on the problem's current state."""
        start = time.perf_counter()
        s = self.settings
        limit = self.problem.config.torque_limit
        U = np.clip(np.asarray(U0, float), -limit, limit)
        ev = self.problem.evaluate(U)
        if not _finite(ev):
            return self._report(ev, STATUS_FAILED, 0, start, 0, "non-finite evaluation at the initial guess")
        phi = self.merit(ev)
        status, message, qp_iterations = STATUS_MAX_ITER, "iteration cap", 0
        iterations = 0
        for iterations in range(1, s.max_iterations + 1):
            try:
                dU, decrease, solution = self.qp_step(ev)
            except SolverError as error:
                return self._report(ev, STATUS_FAILED, iterations, start, qp_iterations, str(error))
            qp_iterations += solution.iterations
            if not solution.solved:
                return self._report(ev, STATUS_FAILED, iterations, start, qp_iterations, f"QP {solution.status}")
            if s.rti:
                trial = self.problem.evaluate(np.clip(U + dU, -limit, limit))
                if not _finite(trial):
                    return self._report(ev, STATUS_FAILED, 1, start, qp_iterations, "non-finite evaluation after the step")
                return self._report(trial, STATUS_CONVERGED, 1, start, qp_iterations, "rti")
            if decrease <= s.tolerance * (1 + abs(phi)):
                status, message = STATUS_CONVERGED, "merit decrease below tolerance"
                break
            alpha = 1.0
            while True:
                trial = self.problem.evaluate(np.clip(U + alpha * dU, -limit, limit))  # QP tolerance
                trial_phi = self.merit(trial)
                finite = _finite(trial)
                if finite and (trial_phi <= phi - s.armijo * alpha * decrease or alpha < 1e-3):
                    break
                if alpha < 1e-3:  # no finite point along the step: keep the current iterate
                    return self._report(ev, STATUS_FAILED, iterations, start, qp_iterations,
                                        "non-finite evaluation in the line search")
                alpha *= 0.5
            U, ev, phi = trial.U, trial, trial_phi
            if alpha * np.max(np.abs(dU)) < s.step_tolerance:
                status, message = STATUS_CONVERGED, "step below tolerance"
                break
        return self._report(ev, status, iterations, start, qp_iterations, message)

    def _report(self, ev, status, iterations, start, qp_iterations, message) -> SolveReport:
        return SolveReport(ev.U.copy(), status, iterations, ev.cost(), ev.violation(),
                           1e3 * (time.perf_counter() - start), qp_iterations, message)
