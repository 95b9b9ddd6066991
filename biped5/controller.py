"""The NMPC as a plant controller: warm start, fallback, statistics."""

from __future__ import annotations

import numpy as np

from .log import LogRecorder
from .model import Biped
from .nmpc import HorizonProblem, NmpcConfig
from .plant import PlantState
from .sqp import STATUS_FAILED, SolveReport, SqpSettings, SqpSolver


class NmpcController:
    """Callable ``(t, state) -> T`` that solves the horizon problem every call.

    Warm start: the previous plan shifted by one move (last move repeated). A failed solve
    never stops the loop: the shifted previous plan is applied and counted in ``failures``.
    """

    def __init__(self, biped: Biped, config: NmpcConfig = NmpcConfig(),
                 settings: SqpSettings = SqpSettings(), recorder: LogRecorder | None = None) -> None:
        self.config, self.settings = config, settings
        self.problem = HorizonProblem(biped, config)
        self.solver = SqpSolver(self.problem, settings)
        self.recorder = recorder
        self.plan = np.zeros((config.n_c, 5))
        self.failures = 0
        self.reports: list[SolveReport] = []
        self._last_phase: int | None = None

    def warm_start(self) -> np.ndarray:
        shifted = np.vstack((self.plan[1:], self.plan[-1:]))
        return shifted.ravel()

    def __call__(self, t: float, state: PlantState) -> np.ndarray:
        self.problem.set_state(state)
        guess = self.warm_start()
        report = self.solver.solve(guess)
        if report.status == STATUS_FAILED or not np.all(np.isfinite(report.U)):
            self.failures += 1
            self.plan = guess.reshape(self.plan.shape)
        else:
            self.plan = report.U.reshape(self.plan.shape)
        self.reports.append(report)
        if self.recorder is not None:
            self.recorder.nmpc(nmpc_time=t, nmpc_phase=state.phase, nmpc_status=report.status,
                               nmpc_iterations=report.iterations, nmpc_cost=report.cost,
                               nmpc_violation=report.violation, nmpc_ms=report.wall_ms)
        return self.plan[0].copy()
