"""Optional QP backends: DAQP and PIQP, dense, registered in ``qp.BACKENDS``.

Importing this module registers each backend whose package imports ("daqp", "piqp"); a
missing package is skipped without error. The core imports this module only when a
setting names a backend other than ProxQP (``SqpSettings.qp_backend``): ProxQP
(``qp.QpWorkspace``) stays the default and the only required QP engine. These adapters let
a walk solve its QPs on another engine (``[sqp] qp_backend = "daqp"``) and
``biped5 bench --qp NAME`` replay the SQP's recorded QPs on other solvers. Install them with
the ``bench`` extra (``pip install biped5[bench]``).

Each adapter has the backend interface of ``biped5.qp``: ``__init__(n, n_in, eps_abs=...)``
and ``solve_problem(problem, warm_start=True) -> QpSolution``, with the problem

    min 1/2 x'Hx + g'x  s.t.  l <= C x <= u,  l_box <= x <= u_box,

bounds of magnitude >= 1e20 read as infinite, and multipliers in ProxQP's sign convention
(H x + g + C'z + z_box = 0; positive on an active upper bound, negative on a lower one).
"""

from __future__ import annotations

import numpy as np

from .errors import SolverError
from .qp import BACKENDS, QpProblem, QpSolution

#: |bound| >= this is no bound (the SQP writes 1e20).
INFINITE_BOUND = 1e20

#: Optional backends this module knows, by name, with the package each needs.
OPTIONAL = {"daqp": "daqp", "piqp": "piqp"}


def _check(problem: QpProblem, n: int, n_in: int, name: str) -> None:
    if problem.H.shape != (n, n) or problem.C.shape != (n_in, n):
        raise SolverError(f"{name}: QP of size ({n}, {n_in}) given H {problem.H.shape}, C {problem.C.shape}")
    for label, value in zip(("H", "g", "C"), (problem.H, problem.g, problem.C)):
        if not np.all(np.isfinite(value)):
            raise SolverError(f"{name}: non-finite QP data in {label}")


def _infinite(bound: np.ndarray) -> np.ndarray:
    """The bound with +-1e20 (and beyond) as +-inf."""
    bound = np.asarray(bound, dtype=float)
    return np.where(bound >= INFINITE_BOUND, np.inf, np.where(bound <= -INFINITE_BOUND, -np.inf, bound))


class DaqpBackend:
    """DAQP (dual active set), one ``daqp.Model`` per QP size, reused.

    DAQP wants a well-conditioned positive definite H. The SQP's elastic QPs have one
    eigenvalue of 1e-6 (the slack's weight), on which plain DAQP can cycle (exit -2);
    with ``eps_prox`` > 0 it solves a short sequence of proximal problems instead, which
    avoids that but leaves a stationarity residual of ~eps_prox (``biped5 bench --qp daqp``
    counts the failures). So a solve runs plain DAQP (``eps_prox``, default 0) and, if that fails,
    once more on a second Model with ``fallback_eps_prox``.

    Args:
        n, n_in: variables, inequality rows. eps_abs: primal feasibility tolerance
            (DAQP's ``primal_tol``). eps_prox: DAQP's proximal weight of the first try
            (0: off, > 0: forced, < 0: automatic). fallback_eps_prox: that of the retry
            (None: no retry). iter_limit: DAQP's iteration cap.
    """

    def __init__(self, n: int, n_in: int, eps_abs: float = 1e-8, eps_prox: float = 0.0,
                 fallback_eps_prox: float | None = 1e-6, iter_limit: int = 2000) -> None:
        import daqp

        self.n, self.n_in = n, n_in
        self._daqp = daqp
        self._settings = [{"primal_tol": eps_abs, "eps_prox": eps_prox, "iter_limit": iter_limit}]
        if fallback_eps_prox is not None:
            self._settings.append({**self._settings[0], "eps_prox": fallback_eps_prox})
        self._models: list = [None] * len(self._settings)

    def solve_problem(self, problem: QpProblem, warm_start: bool = True) -> QpSolution:
        """Solve; with ``warm_start`` each Model starts from its last working set."""
        _check(problem, self.n, self.n_in, "DAQP")
        H = np.ascontiguousarray(problem.H, dtype=float)
        g = np.ascontiguousarray(problem.g, dtype=float)
        C = np.ascontiguousarray(problem.C, dtype=float)
        # DAQP reads the first n of the bounds as simple bounds on x, the rest as rows of C
        upper = np.concatenate((_infinite(problem.u_box), _infinite(problem.u)))
        lower = np.concatenate((_infinite(problem.l_box), _infinite(problem.l)))
        iterations = 0
        for k, settings in enumerate(self._settings):
            x, exitflag, info = self._solve_with(k, settings, H, g, C, upper, lower, warm_start)
            iterations += int(info["iterations"])
            solved = bool(exitflag > 0 and np.all(np.isfinite(x)))
            if solved:
                break
        lam = np.array(info["lam"], dtype=float)
        status = f"DAQP_EXIT_{int(exitflag)}" + (" (proximal retry)" if k else "")
        return QpSolution(x, lam[self.n:].copy(), lam[: self.n].copy(), solved, status, iterations)

    def _solve_with(self, k, settings, H, g, C, upper, lower, warm_start):
        sense = np.zeros(upper.size, dtype=np.intc)
        try:
            model = self._models[k]
            if model is None:
                model = self._models[k] = self._daqp.Model()
                model.settings = settings
                model.setup(H, g, C, upper, lower, sense)
            elif warm_start:  # sense left out: the Model keeps its last working set
                model.update(H=H, f=g, A=C, bupper=upper, blower=lower)
            else:
                model.update(H=H, f=g, A=C, bupper=upper, blower=lower, sense=sense)
            x, _, exitflag, info = model.solve()
        except Exception as error:  # never leak the engine's exception types
            raise SolverError(f"DAQP raised: {error}") from None
        return np.array(x, dtype=float), int(exitflag), info


class PiqpBackend:
    """PIQP (proximal interior point), dense, one solver per QP size: set up once, then
    updated (an interior-point method does not warm-start; ``warm_start`` is ignored).

    PIQP also stops on the duality gap, by default at 1e-8: on the SQP's QPs, whose cost
    is flat in some torque directions, a small gap in the objective can still leave the
    torques visibly off ProxQP's answer, so the gap here defaults to eps_abs / 100
    (``biped5 bench --qp piqp`` reports the torque difference).

    Args:
        n, n_in: variables, inequality rows. eps_abs: PIQP's absolute tolerance on the
            primal and dual residuals. eps_duality_gap: its absolute duality-gap tolerance
            (None: eps_abs / 100). max_iter: PIQP's iteration cap.
    """

    def __init__(self, n: int, n_in: int, eps_abs: float = 1e-8, eps_duality_gap: float | None = None,
                 max_iter: int = 250) -> None:
        import piqp

        self.n, self.n_in = n, n_in
        self._piqp = piqp
        self._eps_abs, self._max_iter = eps_abs, max_iter
        self._eps_gap = 1e-2 * eps_abs if eps_duality_gap is None else eps_duality_gap
        self._solver = None

    def solve_problem(self, problem: QpProblem, warm_start: bool = True) -> QpSolution:
        """Solve (first call: setup; later: update of every matrix and bound)."""
        _check(problem, self.n, self.n_in, "PIQP")
        P = np.asfortranarray(problem.H, dtype=float)
        G = np.asfortranarray(problem.C, dtype=float)
        c = np.asarray(problem.g, dtype=float)
        bounds = [_infinite(b) for b in (problem.l, problem.u, problem.l_box, problem.u_box)]
        try:
            if self._solver is None:
                self._solver = self._piqp.DenseSolver()
                self._solver.settings.eps_abs = self._eps_abs
                self._solver.settings.eps_duality_gap_abs = self._eps_gap
                self._solver.settings.eps_duality_gap_rel = 0.0
                self._solver.settings.max_iter = self._max_iter
                self._solver.settings.verbose = False
                self._solver.setup(P, c, None, None, G, *bounds)
            else:
                self._solver.update(P=P, c=c, G=G, h_l=bounds[0], h_u=bounds[1], x_l=bounds[2], x_u=bounds[3])
            status = self._solver.solve()
        except Exception as error:  # never leak the engine's exception types
            raise SolverError(f"PIQP raised: {error}") from None
        result = self._solver.result
        x = np.array(result.x, dtype=float)
        solved = bool(status == self._piqp.PIQP_SOLVED and np.all(np.isfinite(x)))
        z = np.array(result.z_u, dtype=float) - np.array(result.z_l, dtype=float)
        z_box = np.array(result.z_bu, dtype=float) - np.array(result.z_bl, dtype=float)
        return QpSolution(x, z, z_box, solved, str(status).split(".")[-1], int(result.info.iter))


def _register() -> dict[str, type]:
    """Register every optional backend whose package imports; returns the registered ones."""
    registered = {}
    for name, cls in (("daqp", DaqpBackend), ("piqp", PiqpBackend)):
        try:
            __import__(OPTIONAL[name])
        except (ImportError, OSError):  # not installed, or its compiled library does not load
            continue
        BACKENDS.setdefault(name, cls)
        registered[name] = cls
    return registered


#: The optional backends registered by this import (a subset of OPTIONAL).
AVAILABLE = _register()
