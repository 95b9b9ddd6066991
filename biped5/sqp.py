"""Sequential quadratic programming on ProxSuite for ``HorizonProblem``.

The NLP is the exact-penalty (l1) form of the horizon problem

    min_U  f(U) + mu sum_i max(0, c_i(U)),   |U| <= torque limit,

with f the smooth cost (eqs. 6-8 with smoothed |.|, ``Evaluation.cost``) and c the state
and contact constraints (contact rows in units of 1 % of the weight, so they weigh 100
times more); the soft rows (C53: constraint 7 and the landing rows, ``Evaluation.soft``)
are priced at p = ``soft_price`` instead of mu. Without soft rows in the QP's working set,
each iteration first solves the hard-constrained QP in the decision vector alone (choice C21):

    min 1/2 dU' H dU + grad f' dU   s.t.  c + A dU <= 0,  box on U + dU and dU,

H the Gauss-Newton Hessian of f plus a proximal term rho I. Only when the linearised
constraints cannot be met does it switch to the elastic QP, one slack s_i >= 0 per row of
the working set, c + A dU <= s, price mu each (p on a soft row): the violation goes where it is cheapest
(one slack for all rows, tried first, let every row be violated as much as the worst
one: the hip row's violation freed the contact rows too). That QP is solved on fewer
variables with the same optimum (choice C34): slacks first only on the rows violated at
the current iterate, the others hard (dU = 0 stays feasible); a hard row whose multiplier
exceeds a slack's price would be violated in the full elastic QP, so it gets its slack
and the QP is solved again. With soft rows in the working set, every QP is that elastic
QP with slacks on the soft rows first (the hard rows hard, grown as above), so no state
makes the QP infeasible through a soft row: only conflicting hard rows send the solve to
the elastic QP with slacks on every violated row. The step is globalised by a
backtracking (Armijo) line search on the merit. The full step is evaluated with
derivatives while full steps are being accepted (then they are not computed again: most
iterations take the full step), the shorter trials without; after a rejected full step
the next one is tried without, and derivatives are computed at the accepted point.
"""

from __future__ import annotations

import dataclasses
import enum
import time
from typing import Callable

import numpy as np

from .errors import ConfigError, SolverError, is_finite_number, is_integer
from .nmpc import Evaluation, HorizonProblem
from .qp import QpProblem, QpSolution, QpWorkspace


class SolveStatus(enum.IntEnum):
    """How one solve ended (``SolveReport.status``). The int is what a log stores
    (``nmpc_status``); ``name.lower()`` is the key of the summaries' status counts."""

    CONVERGED = 0  # a stopping test met
    ITERATION_CAP = 1  # max_iterations reached; the last iterate is used
    FAILED = 2  # no usable plan: the controller applies its shifted previous plan
    STOPPED = 3  # a QP failed after an accepted step: the last accepted iterate is used


TORQUE_SCALE = 100.0  # [N m]: QP torque unit
INF = 1e20
#: Price of one unit of constraint violation (a slack) in the scaled QP [-]: the
#: objective is divided by mu / SLACK_PRICE (``objective_scale``), mu the penalty.
SLACK_PRICE = 100.0
#: The hard QP's objective factor [-]: the torque term's curvature 2 w1 HARD_COST_SCALE
#: TORQUE_SCALE^2 is then 2 per unit of x at the default w1 (``build_qp``).
HARD_COST_SCALE = 0.1
#: Curvature of the elastic slacks in the scaled QP (their price there is 100 per unit):
#: near 0 (nearly an LP) ProxQP can run out of iterations; 1 adds 0.5 s^2 to 100 s,
#: immaterial for the small violations it prices.
ELASTIC_CURVATURE = 1.0
#: Elastic-QP workspaces an SqpSolver keeps (the newest; each holds a dense KKT factor).
ELASTIC_WORKSPACES = 16


def qp_backend(name: str) -> type | None:
    """The QP backend class named ``name`` (``qp.BACKENDS``), or None where there is none.
    An optional one (``qp_backends.OPTIONAL``) registers when ``biped5.qp_backends`` is
    imported, which this does on first use, in whichever process asks: a study's worker
    unpickles its SqpSettings, whose check (the other caller) then never ran there."""
    from .qp import BACKENDS

    if name not in BACKENDS:
        from . import qp_backends  # noqa: F401  (its import registers the backends that import)
    return BACKENDS.get(name)


@dataclasses.dataclass(frozen=True)
class SqpSettings:
    """Termination and globalisation of the SQP.

    Attributes:
        max_iterations: cap on SQP iterations (1 with ``rti`` for real-time iteration).
        rti: real-time iteration: one QP, full step, no line search.
        tolerance: stop when the QP-predicted merit decrease is below
            tolerance * (1 + |phi|) [-] (a first-order KKT measure of the penalty problem),
            the merit's penalty counting only violations beyond ``feasibility_tolerance``.
        feasibility_tolerance: a row violated by at most this, in its own unit, holds for the
            stopping test (the summary's ``violated_solves`` counts rows above 1e-6).
        step_tolerance: or when the accepted step is below this [N m].
        proximal: rho, the proximal weight on dU [1/(N m)^2].
        trust_radius: bound on each torque change per iteration [N m].
        qp_eps_abs: ProxQP absolute tolerance, in the QP's scaled units (torques in
            100 N m): 1e-8 keeps warm and cold solves close (``biped5 bench`` reports
            their torque difference).
        armijo: sufficient-decrease fraction of the line search [-].
        qp_backend: name of the QP backend: "proxqp" (the default, always installed), or
            an optional one of ``qp_backends.OPTIONAL`` ("daqp", "piqp") where its package
            is installed (the ``bench`` extra); every QP of the SQP is then solved by it.
        working_rows: size of the QP's working set of constraint rows (None: all). ProxQP's
            time per iteration grows with the rows (``biped5 bench`` times the QPs);
            the rows left out are checked after the solve and the set is enlarged if the
            step would violate one (choice C18).
        full_step_derivatives: evaluate the full step with derivatives unless the last
            full step was rejected (an accepted one needs no second evaluation, and most
            iterations take the full step); false
            evaluates every trial without and the accepted point again (logs recorded
            before the key existed rerun so).
    """

    max_iterations: int = 20
    rti: bool = False
    tolerance: float = 1e-6
    feasibility_tolerance: float = 1e-7
    step_tolerance: float = 1e-3
    proximal: float = 1e-4
    trust_radius: float = 100.0
    qp_eps_abs: float = 1e-8
    armijo: float = 1e-4
    qp_backend: str = "proxqp"
    working_rows: int | None = 30
    full_step_derivatives: bool = True

    def __post_init__(self) -> None:
        if not (is_integer(self.max_iterations) and 1 <= self.max_iterations <= 1000):
            raise ConfigError(f"max_iterations must be an integer in [1, 1000], got {self.max_iterations!r}")
        for name in ("rti", "full_step_derivatives"):
            if not isinstance(getattr(self, name), (bool, np.bool_)):
                raise ConfigError(f"{name} must be true or false, got {getattr(self, name)!r}")
        for name in ("tolerance", "feasibility_tolerance", "step_tolerance", "proximal", "trust_radius", "qp_eps_abs"):
            value = getattr(self, name)
            if not (is_finite_number(value) and value > 0):
                raise ConfigError(f"{name} must be a finite number > 0, got {value!r}")
        if not (is_finite_number(self.armijo) and 0 < self.armijo < 1):
            raise ConfigError(f"armijo must be a number in (0, 1), got {self.armijo!r}")
        from .qp import BACKENDS

        if self.working_rows is not None and not (is_integer(self.working_rows) and self.working_rows >= 1):
            raise ConfigError(f"working_rows must be None (all rows) or an integer >= 1, got {self.working_rows!r}")
        if qp_backend(self.qp_backend) is None:
            from .qp_backends import OPTIONAL

            if self.qp_backend in OPTIONAL:
                raise ConfigError(f"qp_backend {self.qp_backend!r} needs the {OPTIONAL[self.qp_backend]!r} package, "
                                  f"which does not import here (pip install 'biped5[bench]')")
            raise ConfigError(f"qp_backend must be one of {sorted({*BACKENDS, *OPTIONAL})}, got {self.qp_backend!r}")


@dataclasses.dataclass(frozen=True)
class SolveReport:
    """What one NMPC solve did: status, iterations, cost, violation, wall time."""

    U: np.ndarray
    status: SolveStatus
    iterations: int
    cost: float
    violation: float
    wall_ms: float
    qp_iterations: int
    message: str = ""
    evaluations: int = 0
    qp_solves: int = 0  # QPs solved (several per iteration while the chain of C18/C30/C34 runs)
    soft_violation: float = 0.0  # the largest violation of a soft row (C53) [m/s]


def objective_scale(mu: float) -> float:
    """SLACK_PRICE / mu: the factor on the cost in the scaled QP (``build_qp``) and in
    SLSQP's objective (``slsqp.solve_slsqp``), so that a unit of violation costs
    SLACK_PRICE there whatever the penalty mu [-]."""
    return SLACK_PRICE / mu


def _finite(ev: Evaluation, derivatives: bool = True) -> bool:
    """Every value (and, with ``derivatives``, every derivative) of ev is finite (else neither
    a QP nor the merit is meaningful)."""
    parts = (ev.quad_weight, ev.abs_residual, ev.abs_weight, ev.constraint)
    if derivatives:
        parts += (ev.linear_grad, ev.abs_jac, ev.constraint_jac)
    # finite values sum to a finite number; a sum that overflows is searched element-wise
    with np.errstate(invalid="ignore", over="ignore"):
        return bool(np.isfinite(ev.linear)) and all(
            p is None or np.isfinite(p.sum()) or bool(np.isfinite(p).all()) for p in parts)


def build_qp(ev: Evaluation, settings: SqpSettings, torque_limit: float, mu: float,
             rows: np.ndarray | None = None, soft: np.ndarray | None = None,
             prices: np.ndarray | None = None) -> QpProblem:
    """The QP of one SQP iteration at ev, in scaled units: x = dU / TORQUE_SCALE, and in the
    elastic form (``soft`` given) one slack s_i >= 0 per soft row (price mu each).

    The torques are in units of TORQUE_SCALE: unscaled, ProxQP's tolerances act on very
    different numbers. In the elastic QP the objective is divided by mu / SLACK_PRICE (so a
    slack's price is 100). The hard QP's solution does not depend on the scale of its
    objective or of its rows, so it is posed where ProxQP's tolerance means the same on
    every QP: the objective times HARD_COST_SCALE (the torque term's curvature of order 1 per
    unit of x) and each row divided by its gradient's norm (a row's violation then is a distance
    in x); in the elastic QP's units the hard QP's objective is nearly flat against its rows,
    and its answer moved with ``qp_eps_abs`` (``biped5 bench`` replays the QPs). ``rows``
    selects the constraint rows of the working set (default: all); ``soft`` the positions,
    in ``rows``, of the rows that get a slack (None: the hard QP). The slacks come after the
    torques in x, in the order of ``soft``.
    """
    n_u = ev.U.size
    rows = np.arange(ev.constraint.size) if rows is None else rows
    n_soft = 0 if soft is None else soft.size
    cost_scale = objective_scale(mu) if soft is not None else HARD_COST_SCALE
    n = n_u + n_soft
    H = np.zeros((n, n))
    H[:n_u, :n_u] = cost_scale * TORQUE_SCALE**2 * (ev.cost_hessian() + settings.proximal * np.eye(n_u))
    g = cost_scale * TORQUE_SCALE * ev.cost_gradient()
    C = TORQUE_SCALE * ev.constraint_jac[rows]
    radius = settings.trust_radius
    l_box = np.maximum(-torque_limit - ev.U, -radius) / TORQUE_SCALE
    u_box = np.minimum(torque_limit - ev.U, radius) / TORQUE_SCALE
    if soft is not None:
        H[n_u:, n_u:] = ELASTIC_CURVATURE * np.eye(n_soft)
        g = np.append(g, np.full(n_soft, SLACK_PRICE) if prices is None
                      else slack_prices(prices[rows[soft]], mu))
        slack = np.zeros((rows.size, n_soft))
        slack[soft, np.arange(n_soft)] = -1.0
        C = np.hstack((C, slack))
        l_box, u_box = np.append(l_box, np.zeros(n_soft)), np.append(u_box, np.full(n_soft, INF))
    u = -ev.constraint[rows]
    if soft is None:  # unit rows (a row no step moves keeps its unit: it is met or not)
        norm = np.linalg.norm(C, axis=1)
        norm[norm == 0.0] = 1.0
        C, u = C / norm[:, None], u / norm
    return QpProblem(H, g, C, np.full(u.size, -INF), u, l_box, u_box)


def slack_prices(prices: np.ndarray, mu: float) -> np.ndarray:
    """The rows' merit prices (``SqpSolver.prices``) as slack prices in the elastic QP, whose
    objective is divided by mu / SLACK_PRICE: SLACK_PRICE on a hard row, less on a soft one."""
    return SLACK_PRICE / mu * prices


def over_priced(solution: QpSolution, soft: np.ndarray, n_rows: int, price: np.ndarray) -> np.ndarray:
    """Positions of the hard rows of an elastic QP whose multiplier exceeds its slack's price
    ``price`` (per row of the QP, ``slack_prices``).

    In the elastic QP with a slack on every row, a row's slack is zero exactly when its
    multiplier is at most its price p_i (stationarity in s_i: p_i + s_i - z_i = nu_i >= 0).
    So a solution of the QP with fewer slacks is that QP's solution iff no hard row's
    multiplier exceeds its price (tolerance 1e-6 relative).
    """
    hard = np.ones(n_rows, dtype=bool)
    hard[soft] = False
    return np.flatnonzero(hard & (solution.z[:n_rows] > price * (1 + 1e-6)))


def _violated_outside(ev: Evaluation, dU: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """The rows not in ``rows`` that the linearised step dU would violate (c + A dU > 1e-9)."""
    violated = ev.constraint + ev.constraint_jac @ dU > 1e-9
    violated[rows] = False
    return np.flatnonzero(violated)


class SqpSolver:
    """SQP on one HorizonProblem; one QP workspace per problem size, reused (warm-started
    across SQP iterations and control steps).

    Args:
        problem: the horizon problem (its state set with ``problem.set_state``).
        settings: termination and globalisation.
        on_qp: called as ``on_qp(qp, solution)`` after every SQP iteration's QP step
            with the QP whose solution gave the step (``last_qp``) and that
            ``QpSolution``; a logging hook (the bench records the QPs with it), it must
            not change either.
    """

    def __init__(self, problem: HorizonProblem, settings: SqpSettings = SqpSettings(),
                 on_qp: Callable[[QpProblem, QpSolution], None] | None = None) -> None:
        self.problem, self.settings = problem, settings
        self.on_qp = on_qp
        self._workspaces: dict[tuple[int, int], QpWorkspace] = {}
        self.last_qp: QpProblem | None = None  # the latest QP (benchmarks replay them)
        self.last_evaluation: Evaluation | None = None  # at the latest report's U
        self._elastic = False  # this solve's QPs go straight to the elastic form
        self._qp_solves = 0  # QP solves of this solve (hard, working-set, elastic rounds, cold retries)

    def merit(self, ev: Evaluation) -> float:
        """Exact l1 merit [-]: cost plus each row's price (``prices``) times its violation."""
        return ev.cost() + float(self.prices(ev) @ np.maximum(ev.constraint, 0))

    def prices(self, ev: Evaluation) -> np.ndarray:
        """Each row's price per unit of violation in the merit: mu, soft_price on the soft rows."""
        cfg = self.problem.config
        price = np.full(ev.constraint.size, cfg.constraint_penalty)
        if ev.soft is not None:
            price[ev.soft] = cfg.soft_price
        return price

    def stopping_tolerance(self, phi: float) -> float:
        """The predicted merit decrease [-] below which a step at merit phi is convergence."""
        return self.settings.tolerance * (1 + abs(phi))

    def _workspace(self, n: int, n_in: int, elastic: bool) -> QpWorkspace:
        """One workspace per QP size and kind. The hard QP's iterations are capped low: an
        infeasible linearisation runs ProxQP long before it says so; the
        elastic QP, always feasible, then solves it. Elastic QPs come in many sizes (C34)
        and are solved cold, which gives the same bits in a new workspace as in a used one
        (checked on recorded QPs): only the ``ELASTIC_WORKSPACES`` newest are kept."""
        key = (n, n_in, elastic)
        if elastic and key not in self._workspaces:
            stale = [k for k in self._workspaces if k[2]]
            for k in stale[:max(0, len(stale) - ELASTIC_WORKSPACES + 1)]:
                del self._workspaces[k]  # (dicts keep insertion order: the oldest first)
        if key not in self._workspaces:
            backend = qp_backend(self.settings.qp_backend)  # (registers an optional one in a study's worker)
            if backend is None:
                raise ConfigError(f"qp_backend {self.settings.qp_backend!r} does not import in this process")
            options = {}
            if backend is QpWorkspace:  # ProxQP's own knobs; an optional backend keeps its defaults
                options = {"max_iter": 300, "max_iter_in": 20} if elastic else {"max_iter": 80, "max_iter_in": 80, "eps_primal_inf": 1e-6}
            self._workspaces[key] = backend(n, n_in, eps_abs=self.settings.qp_eps_abs, **options)
        return self._workspaces[key]

    def _solve_hard(self, ev: Evaluation, rows: np.ndarray):
        """The hard-constrained QP on the rows; the rows left out that its step would violate
        join the set and it is solved again (twice at most, then once on every row: a step
        that breaks a row the QP did not see is not the hard QP's answer). Returns (dU, QP
        solution, rows)."""
        cfg = self.problem.config
        for round_ in range(4):
            if round_ == 3:  # the rows left out still break: every row, once
                rows = np.arange(ev.constraint.size)
            qp = build_qp(ev, self.settings, cfg.torque_limit, cfg.constraint_penalty, rows)
            self.last_qp = qp
            solution = self._workspace(qp.n, qp.n_in, False).solve_problem(qp)
            self._qp_solves += solution.solves
            dU = TORQUE_SCALE * solution.x[:ev.U.size]
            if not solution.solved or rows.size == ev.constraint.size:
                break
            outside = _violated_outside(ev, dU, rows)
            if outside.size == 0:
                break
            rows = np.union1d(rows, outside)
        return dU, solution, rows

    def _solve_elastic(self, ev: Evaluation, rows: np.ndarray, rounds: int = 12, soft_rows: np.ndarray | None = None):
        """The elastic QP on the rows plus every row violated at ev (or the ``soft_rows``
        given, constraint indices, which then alone start with slacks), grown round by round
        (C34): the slacks sit on the violated rows, the other rows are hard (dU = 0 stays
        feasible, so every round's QP has a solution). After each solve, a hard row whose
        multiplier exceeds the slack price gets a slack (``over_priced``: without it the
        optimum differs from the elastic QP's with a slack on every row), and the rows left
        out that the step would violate join the set. It stops when neither happens; the
        last round gives every row of the set its slack. Returns (dU, QP solution, rows)."""
        cfg = self.problem.config
        n_u = ev.U.size
        if soft_rows is None:
            soft_rows = np.flatnonzero(ev.constraint > 0)  # constraint indices, as the set grows
        prices = self.prices(ev)
        qp_price = slack_prices(prices, cfg.constraint_penalty)
        rows = np.union1d(rows, soft_rows)
        for round_ in range(rounds):
            soft = np.arange(rows.size) if round_ == rounds - 1 else np.searchsorted(rows, soft_rows)
            qp = build_qp(ev, self.settings, cfg.torque_limit, cfg.constraint_penalty, rows, soft, prices)
            self.last_qp = qp
            solution = self._workspace(qp.n, qp.n_in, True).solve_problem(qp, warm_start=False)
            self._qp_solves += solution.solves
            dU = TORQUE_SCALE * solution.x[:n_u]
            if not solution.solved:
                break
            more = over_priced(solution, soft, rows.size, qp_price[rows])
            outside = _violated_outside(ev, dU, rows)
            if (more.size == 0 and outside.size == 0) or round_ == rounds - 1:
                break  # (at the cap: the rows this solution saw, so the caller's fallback runs)
            # with the over-priced rows, every row near the price: one at a time, they took
            # many rounds
            near = np.flatnonzero(solution.z[:rows.size] > 0.5 * qp_price[rows])
            soft_rows = np.union1d(soft_rows, rows[np.union1d(more, near)])
            rows = np.union1d(rows, outside)
        return dU, solution, rows

    def _predicted_decrease(self, ev: Evaluation, dU: np.ndarray, allowance: float = 0.0) -> float:
        """phi(U) minus the l1 model of the merit after the step dU (-inf for a non-finite
        step: no decrease to take). With ``allowance`` > 0 the merit's penalty counts only
        what each row exceeds it by (the stopping test's merit, ``converged``)."""
        if not np.all(np.isfinite(dU)):
            return -np.inf
        price = self.prices(ev)
        cost_decrease = -(ev.cost_gradient() @ dU + 0.5 * dU @ (ev.cost_hessian() @ dU))
        violation = np.maximum(ev.constraint - allowance, 0)
        model_violation = np.maximum(ev.constraint + ev.constraint_jac @ dU - allowance, 0)
        return float(cost_decrease + price @ (violation - model_violation))

    def converged(self, ev: Evaluation, dU: np.ndarray, phi: float) -> bool:
        """The stopping test at ev for the QP step dU: the predicted decrease of the merit whose
        penalty ignores violations up to ``feasibility_tolerance`` is below the stopping
        tolerance. So a plan that holds every row to that tolerance stops on its cost alone:
        mu times a rounding-level violation does not buy another iteration."""
        return self._predicted_decrease(ev, dU, self.settings.feasibility_tolerance) <= self.stopping_tolerance(phi)

    def qp_step(self, ev: Evaluation):
        """Solve the QP model at ev; returns (dU, predicted merit decrease, QP solution).

        Working set: the ``working_rows`` rows closest to active (largest c) enter the QP.
        If the step would violate a row left out, those rows join the set and the QP is
        solved again (``_solve_hard``). The merit and the line search use every row. If the
        hard QP has no solution, or its step raises the l1 model, violations within
        ``feasibility_tolerance`` free, by more than the stopping tolerance (its trust box
        made it so; less is the QP's accuracy at a converged plan), the elastic QP is solved
        instead (``_solve_elastic``), on every row if its step still raises the model; an
        elastic step that holds every row it would violate can raise it only by its slacks'
        small curvature term (dU = 0 is feasible for it). Only a hard QP without a solution
        (an infeasible linearisation, which tends to stay so) sends the rest of the solve's
        iterations straight to the elastic QP.
        """
        n_rows = ev.constraint.size
        k = min(self.settings.working_rows or n_rows, n_rows)
        rows = np.sort(np.argsort(-ev.constraint, kind="stable")[:k])
        if ev.soft is not None and ev.soft[rows].any() and not self._elastic:
            # C53: the soft rows of the set carry their priced slacks in every QP, the hard
            # rows are hard (dU = 0 need not be feasible: the QP may have no solution)
            dU, solution, rows = self._solve_elastic(ev, rows, soft_rows=rows[ev.soft[rows]])
            if solution.solved:
                return dU, self._predicted_decrease(ev, dU), solution
            self._elastic = True
        elif not self._elastic:
            dU, solution, rows = self._solve_hard(ev, rows)
            if solution.solved:
                # a step that holds every linearised row to the feasibility tolerance is the
                # hard QP's answer, even where the exact l1 model rises by mu x 1e-9 (the
                # QP's own accuracy at a converged plan): not a step the elastic QP must replace
                allowed = self._predicted_decrease(ev, dU, self.settings.feasibility_tolerance)
                if allowed >= -self.stopping_tolerance(self.merit(ev)):
                    return dU, self._predicted_decrease(ev, dU), solution
            else:
                self._elastic = True  # an infeasible linearisation tends to stay so this solve
        dU, solution, rows = self._solve_elastic(ev, rows)
        decrease = self._predicted_decrease(ev, dU)
        if decrease < 0 and rows.size < n_rows:
            # the l1 model still rose through rows outside the set (C30): every row
            dU, solution, _ = self._solve_elastic(ev, np.arange(n_rows))
            decrease = self._predicted_decrease(ev, dU)
        return dU, decrease, solution

    def solve(self, U0: np.ndarray) -> SolveReport:
        """Run SQP from the initial guess U0 (n_u,) [N m] on the problem's current state."""
        start = time.perf_counter()
        s = self.settings
        self._elastic = False
        self._qp_solves = 0
        limit = self.problem.config.torque_limit
        U = np.clip(np.asarray(U0, float), -limit, limit)
        ev = self.problem.evaluate(U)
        evaluations = 1
        if not _finite(ev):
            return self._report(ev, SolveStatus.FAILED, 0, start, 0, "non-finite evaluation at the initial guess", evaluations)
        phi = self.merit(ev)
        status, message, qp_iterations = SolveStatus.ITERATION_CAP, "iteration cap", 0
        iterations = 0
        full_steps_taken = s.full_step_derivatives
        for iterations in range(1, s.max_iterations + 1):
            # a QP that fails ends the solve: with no plan (FAILED) on the first iteration, at
            # the last accepted iterate, which the line search found better than the guess, after
            failed = SolveStatus.FAILED if iterations == 1 else SolveStatus.STOPPED
            try:
                dU, decrease, solution = self.qp_step(ev)
            except SolverError as error:
                return self._report(ev, failed, iterations, start, qp_iterations, str(error), evaluations)
            if self.on_qp is not None:
                self.on_qp(self.last_qp, solution)
            qp_iterations += solution.iterations
            if not solution.solved and not (np.all(np.isfinite(dU)) and decrease > 0):
                return self._report(ev, failed, iterations, start, qp_iterations, f"QP {solution.status}", evaluations)
            # An elastic QP stopped at its iteration cap still gives a finite step that lowers
            # the merit model: take it (the line search checks it) rather than drop the
            # solve; a single dropped solve at a lift-off can let the swing foot sink.
            if s.rti:
                trial = self.problem.evaluate(np.clip(U + dU, -limit, limit), derivatives=False)
                if not _finite(trial):
                    return self._report(ev, SolveStatus.FAILED, 1, start, qp_iterations,
                                        "non-finite evaluation after the step", evaluations + 1)
                return self._report(trial, SolveStatus.CONVERGED, 1, start, qp_iterations, "rti", evaluations + 1)
            if self.converged(ev, dU, phi):
                status, message = SolveStatus.CONVERGED, "merit decrease below tolerance"
                break
            alpha = 1.0
            while True:
                with_derivatives = alpha == 1.0 and full_steps_taken
                trial = self.problem.evaluate(np.clip(U + alpha * dU, -limit, limit), derivatives=with_derivatives)
                evaluations += 1
                trial_phi = self.merit(trial)
                finite = _finite(trial, derivatives=False)  # (the derivatives: once accepted)
                # below alpha = 1e-3 the step is taken even without a decrease: a predicted
                # contact event can make the merit jump along every QP step, and stopping
                # there can leave the iterate far above the merit the SQP reaches by stepping
                # through the jump
                if finite and (trial_phi <= phi - s.armijo * alpha * decrease or alpha < 1e-3):
                    break
                if alpha < 1e-3:  # no finite point along the step: keep the current iterate
                    return self._report(ev, failed, iterations, start, qp_iterations,
                                        "non-finite evaluation in the line search", evaluations)
                alpha *= 0.5
            U, phi = trial.U, trial_phi
            full_steps_taken = s.full_step_derivatives and alpha == 1.0
            if alpha * np.max(np.abs(dU)) < s.step_tolerance:
                ev = trial
                status, message = SolveStatus.CONVERGED, "step below tolerance"
                break
            if with_derivatives:  # the full step, evaluated with them
                ev = trial
            else:
                ev = self.problem.evaluate(U)  # derivatives only at the accepted point
                evaluations += 1
            if not _finite(ev):
                return self._report(trial, SolveStatus.FAILED, iterations, start, qp_iterations,
                                    "non-finite derivatives at the accepted point", evaluations)
        return self._report(ev, status, iterations, start, qp_iterations, message, evaluations)

    def _report(self, ev, status, iterations, start, qp_iterations, message, evaluations) -> SolveReport:
        self.last_evaluation = ev
        return SolveReport(ev.U.copy(), status, iterations, ev.cost(), ev.violation(),
                           1e3 * (time.perf_counter() - start), qp_iterations, message, evaluations,
                           self._qp_solves, ev.soft_violation())
