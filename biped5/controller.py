"""The NMPC as a plant controller: warm start, fallback, statistics."""

from __future__ import annotations

import numpy as np

from .log import LogRecorder
from .model import Biped
from .nmpc import HorizonProblem, NmpcConfig
from .plant import PlantState
from .sqp import SolveReport, SolveStatus, SqpSettings, SqpSolver


def shift_plan(U: np.ndarray, n_c: int) -> np.ndarray:
    """The warm start from a plan U (5 n_c moves + the after-impact ankle torque) [N m]:
    the moves shifted by one (the last repeated), the after-impact torque kept."""
    moves = np.asarray(U, float)[:5 * n_c].reshape(n_c, 5)
    return np.concatenate((moves[1:].ravel(), moves[-1], np.asarray(U, float)[5 * n_c:]))


class NmpcController:
    """Callable ``(t, state) -> T`` that solves the horizon problem every call.

    ``plan`` is the latest solution U (5 n_c moves, then the after-impact ankle torque); the
    torque applied is its first move. Warm start: ``shift_plan`` of the previous plan. A
    failed solve never stops the loop: the shifted previous plan is applied and counted in
    ``failures``.
    """

    def __init__(self, biped: Biped, config: NmpcConfig = NmpcConfig(),
                 settings: SqpSettings = SqpSettings(), recorder: LogRecorder | None = None) -> None:
        self.config, self.settings = config, settings
        self.problem = HorizonProblem(biped, config)
        self.solver = SqpSolver(self.problem, settings)
        self.recorder = recorder
        self.plan = np.zeros(self.problem.n_u)
        self.failures = 0
        self.reports: list[SolveReport] = []
        self._last_phase: int | None = None

    def warm_start(self) -> np.ndarray:
        return shift_plan(self.plan, self.config.n_c)

    def __call__(self, t: float, state: PlantState) -> np.ndarray:
        self.problem.set_state(state)
        guess = self.warm_start()
        report = self.solver.solve(guess)
        if report.status == SolveStatus.FAILED or not np.all(np.isfinite(report.U)):
            self.failures += 1
            self.plan = guess
        else:
            self.plan = report.U.copy()
        self.reports.append(report)
        if self.recorder is not None:
            self.recorder.nmpc(nmpc_time=t, nmpc_phase=state.phase, nmpc_status=report.status,
                               nmpc_iterations=report.iterations, nmpc_cost=report.cost,
                               nmpc_violation=report.violation, nmpc_ms=report.wall_ms)
        return self.plan[:5].copy()
