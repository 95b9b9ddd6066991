"""The NMPC as a plant controller: warm start, fallback, statistics."""

from __future__ import annotations

import numpy as np

from . import dynamics
from .log import LogRecorder, Phase
from .model import Biped
from .nmpc import HorizonProblem, NmpcConfig
from .observer import PushObserver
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
        self.observer = PushObserver(self.problem.predictor, config.dt)  # logged; used if estimate_push

    def warm_start(self) -> np.ndarray:
        return shift_plan(self.plan, self.config.n_c)

    def liftoff_guess(self, state: PlantState) -> np.ndarray:
        """Warm start at a lift-off (DSP -> SSP): each move of the DSP plan plus J^T lambda,
        the rear foot's reaction at this state as joint torques (rear ankle held where it is,
        lambda under the first move), clipped to the torque limit. Under the first move the
        SSP acceleration then equals the DSP one: the released foot does not drop at once."""
        biped, n_c = self.problem.biped, self.config.n_c
        kin = biped.kinematics(state.q, state.v)
        moves = self.plan[:5 * n_c].reshape(n_c, 5)
        rear = dynamics.constrained_acceleration(biped, state.q, state.v, moves[0], kin.swing_ankle).rear_force
        moves = np.clip(moves + kin.swing_ankle_jacobian.T @ rear, -self.config.torque_limit, self.config.torque_limit)
        return np.concatenate((moves.ravel(), self.plan[5 * n_c:]))

    def __call__(self, t: float, state: PlantState) -> np.ndarray:
        estimate = self.observer.estimate(state)
        self.problem.set_state(state, estimate if self.config.estimate_push else None)
        liftoff = self._last_phase == Phase.DSP and state.phase == Phase.SSP and self.config.liftoff_warm_start
        self._last_phase = state.phase
        guess = self.liftoff_guess(state) if liftoff else self.warm_start()
        report = self.solver.solve(guess)
        if report.status == SolveStatus.FAILED or not np.all(np.isfinite(report.U)):
            self.failures += 1
            self.plan = guess
        else:
            self.plan = report.U.copy()
        self.reports.append(report)
        self.observer.expect(state, self.plan, self.problem.push_response[0])
        if self.recorder is not None:
            self.recorder.nmpc(nmpc_time=t, nmpc_phase=state.phase, nmpc_status=report.status,
                               nmpc_iterations=report.iterations, nmpc_cost=report.cost,
                               nmpc_violation=report.violation, nmpc_ms=report.wall_ms,
                               nmpc_push_estimate=self.observer.value)
        return self.plan[:5].copy()
