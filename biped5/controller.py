"""The NMPC as a plant controller: warm start, fallback, statistics."""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from . import dynamics
from .log import LogRecorder
from .model import Biped
from .nmpc import O, HorizonProblem, NmpcConfig, capture_point
from .observer import PushObserver
from .plant import PlantConfig
from .sqp import SolveReport, SolveStatus, SqpSettings, SqpSolver
from .state import Phase, PlantState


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
    ``failures``. In DSP, with ``NmpcConfig.grades_push_margin``, a second problem holds the
    relaxed push margin (``_relaxed_plan``, choice C39); ``push_margin`` is the margin the
    applied plan holds [N m].
    """

    def __init__(self, biped: Biped, config: NmpcConfig = NmpcConfig(),
                 settings: SqpSettings = SqpSettings(), recorder: LogRecorder | None = None,
                 plant: PlantConfig = PlantConfig()) -> None:
        self.config, self.settings = config, settings
        self.problem = HorizonProblem(biped, config, plant)
        self.solver = SqpSolver(self.problem, settings)
        self.recorder = recorder
        self.plan = np.zeros(self.problem.n_u)
        self.failures = 0
        self.reports: list[SolveReport] = []
        self._last_phase: int | None = None
        self.observer = PushObserver(self.problem.predictor, config.dt)  # logged; used if estimate_push
        self.push_margin = config.push_margin
        self.relaxed = None
        if config.grades_push_margin:
            relaxed = HorizonProblem(biped, dataclasses.replace(config, push_margin=config.push_margin
                                                                * config.push_margin_relaxed), plant)
            self.relaxed = SqpSolver(relaxed, settings)

    @property
    def applied_problem(self) -> HorizonProblem:
        """The problem the applied plan solves (the relaxed one when C39 took it): the
        latest report's cost and violation are that problem's."""
        return self._applied_solver.problem

    @property
    def _applied_solver(self) -> SqpSolver:
        relaxed = self.relaxed is not None and self.push_margin < self.config.push_margin
        return self.relaxed if relaxed else self.solver

    @property
    def decides_liftoff(self) -> bool:
        """Dynamic balance (D8): the controller, not SPEC's CoM rule, lifts the rear foot off."""
        return self.config.balance == "dynamic"

    def lifts_off(self, state: PlantState) -> bool:
        """Lift the rear foot off now (double support, dynamic balance): the capture point
        is ``liftoff_offset`` past the front ankle, so the front foot's sole can carry the
        robot (the DSP's eq. 6 drives it there)."""
        kin = self.problem.biped.kinematics(state.q, state.v)
        return bool(capture_point(kin.com, kin.com_velocity) >= self.problem.plant.liftoff_offset)

    def replans(self, state: PlantState) -> bool:
        """With ``solve_at_pass``: whether the plan's V is void at ``state``, the last solve
        having been in single support with the swing ankle behind the stance ankle (V = 1)
        and the swing ankle now past it (the plant then asks again at once)."""
        solved = self.problem.state
        if not self.config.solve_at_pass or solved is None or state.phase != Phase.SSP or solved.phase != Phase.SSP:
            return False
        if self.problem.swing_passed or state.stance_leg != solved.stance_leg:
            return False
        return bool(self.problem.biped.kinematics(state.q, state.v).swing_ankle[0] >= 0)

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
            self.plan = guess  # (with the margin of the plan it shifts: push_margin unchanged)
        else:
            self.plan, self.push_margin = report.U.copy(), self.config.push_margin
            if self.relaxed is not None and state.phase == Phase.DSP:
                report = self._relaxed_plan(state, report)
        self.reports.append(report)
        self.observer.expect(state, self.plan, self.problem.push_response[0])
        if self.recorder is not None:
            self.recorder.nmpc(nmpc_time=t, nmpc_phase=state.phase, nmpc_status=report.status,
                               nmpc_iterations=report.iterations, nmpc_cost=report.cost,
                               nmpc_violation=report.violation, nmpc_ms=report.wall_ms,
                               nmpc_qp_solves=report.qp_solves,
                               nmpc_violated_row=self._applied_solver.last_evaluation.most_violated(),
                               nmpc_soft_violation=report.soft_violation,
                               nmpc_soft_row=self._applied_solver.last_evaluation.most_violated_soft(),
                               nmpc_push_estimate=self.observer.value, nmpc_push_margin=self.push_margin)
        return self.plan[:5].copy()

    def _relaxed_plan(self, state: PlantState, full: SolveReport) -> SolveReport:
        """C39: if a push-robust row binds at the full-margin plan and that plan slows the CoM
        while it is below the command (its predicted speed ends below both its first sample's
        and the command: the margin holds the walk back), solve with the relaxed push margin
        from that plan. With rear_force_min <= stance_force_min the full margin's rows imply
        the relaxed ones (the pushed reactions at D/2 are the mean of those at D and the
        unpushed ones), so the plan is feasible there, and where no row binds a converged plan
        is already the relaxed optimum. The relaxed plan is applied when its cost plus
        push_margin_price per N m of margin given up is below the full plan's, with no larger
        violation. Returns the report of the plan applied; its wall time includes this check,
        its iterations and evaluations are those of both solves."""
        cfg, start = self.config, time.perf_counter()
        ev = self.solver.last_evaluation  # at full.U
        speed = ev.outputs[:, O["com_vx"]]
        relaxed = None
        if ev.push_margin_binds() and speed[-1] < min(speed[0], cfg.desired_speed):
            problem = self.relaxed.problem
            problem.set_state(state, self.problem.disturbance)
            relaxed = self.relaxed.solve(full.U)
        wall_ms = full.wall_ms + 1e3 * (time.perf_counter() - start)
        if relaxed is None:
            return dataclasses.replace(full, wall_ms=wall_ms)
        given_up = cfg.push_margin - self.relaxed.problem.config.push_margin  # [N m]
        better = (relaxed.status != SolveStatus.FAILED and np.all(np.isfinite(relaxed.U))
                  and relaxed.violation <= max(full.violation, 1e-6)
                  and relaxed.cost + cfg.push_margin_price * given_up < full.cost)
        if better:
            self.plan, self.push_margin = relaxed.U.copy(), self.relaxed.problem.config.push_margin
        return dataclasses.replace(relaxed if better else full, wall_ms=wall_ms,
                                   iterations=full.iterations + relaxed.iterations,
                                   qp_iterations=full.qp_iterations + relaxed.qp_iterations,
                                   qp_solves=full.qp_solves + relaxed.qp_solves,
                                   evaluations=full.evaluations + relaxed.evaluations)
