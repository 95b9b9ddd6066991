"""Hybrid plant: the "real robot" of the simulation (SPEC section 2).

Single support (SSP) and double support (DSP) are integrated with classical RK4 at a fixed
step (default 1 ms) under zero-order-hold controller torques plus a disturbance schedule.
Impact (SSP -> DSP) and lift-off (DSP -> SSP) are located by bisection on the length of
the RK4 step that crosses them (to ``event_tolerance``). In DSP the rear-foot constraint
is held by Baumgarte stabilisation and, after every step, a projection of (q, v) back onto
the constraint manifold, so |Phi| stays at round-off level.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Sequence

import numpy as np

from . import dynamics
from .errors import StateError, is_finite_number, require
from .log import PHASE_DSP, PHASE_SSP, LogRecorder
from .model import FOOT_LENGTH, Biped, check_state, relabel


def require_finite_positive(name: str, value: float, upper: float = math.inf) -> None:
    """Raise ConfigError unless 0 < value <= upper and finite."""
    require(is_finite_number(value) and 0 < value <= upper,
             f"{name} must be a finite number in (0, {upper}], got {value!r}")


@dataclasses.dataclass(frozen=True)
class Push:
    """A generalized torque on the joints over a time window (the paper's push).

    Attributes:
        start: onset [s]. duration: length [s] (> 0).
        torque: generalized torque on q1..q5 while it acts [N m] (SPEC: 400 on joint 1).
    """

    start: float
    duration: float
    torque: tuple[float, ...] = (400.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        require(math.isfinite(self.start) and self.start >= 0, f"push start must be finite and >= 0 s, got {self.start}")
        require_finite_positive("push duration [s]", self.duration)
        torque = np.asarray(self.torque, dtype=float)
        require(torque.shape == (5,) and np.all(np.isfinite(torque)),
                 f"push torque must be 5 finite values [N m], got {self.torque}")

    @property
    def end(self) -> float:
        return self.start + self.duration

    def torque_at(self, t: float) -> np.ndarray:
        return np.asarray(self.torque, float) if self.start <= t < self.end else np.zeros(5)


@dataclasses.dataclass(frozen=True)
class PlantConfig:
    """Integration and event settings of the plant.

    Attributes:
        step: RK4 step [s] (the plant samples at 1/step).
        liftoff_offset: dx, lift-off when x_CoM >= x_b + dx [m] (SPEC section 2).
        event_tolerance: bisection tolerance on event times [s].
        fall_margin: a fall when the CoM projection is this far outside support [m].
        fall_hip_height: a fall when the hip drops below this [m].
        end_dsp_on_pull: lift the rear foot off early if it would pull (lambda_z < 0).
        baumgarte: drift-control gains of the DSP constraint.
    """

    step: float = 1e-3
    liftoff_offset: float = 0.02
    event_tolerance: float = 1e-7
    fall_margin: float = 0.01
    fall_hip_height: float = 0.5
    end_dsp_on_pull: bool = True
    baumgarte: dynamics.Baumgarte = dynamics.Baumgarte()

    def __post_init__(self) -> None:
        require_finite_positive("plant step [s]", self.step, 0.01)
        require_finite_positive("event_tolerance [s]", self.event_tolerance, 1e-3)
        require(math.isfinite(self.liftoff_offset) and 0 <= self.liftoff_offset < FOOT_LENGTH,
                 f"liftoff_offset must be in [0, {FOOT_LENGTH}) m, got {self.liftoff_offset}")
        require_finite_positive("fall_margin [m]", self.fall_margin)
        require_finite_positive("fall_hip_height [m]", self.fall_hip_height)
        require(isinstance(self.end_dsp_on_pull, bool), f"end_dsp_on_pull must be true or false, got {self.end_dsp_on_pull!r}")
        require(isinstance(self.baumgarte, dynamics.Baumgarte),
                 f"baumgarte must be a Baumgarte(alpha, beta), got {self.baumgarte!r}")
        for name in ("alpha", "beta"):
            value = getattr(self.baumgarte, name)
            require(is_finite_number(value) and value >= 0, f"baumgarte.{name} must be a finite number >= 0 [1/s], got {value!r}")


@dataclasses.dataclass(frozen=True)
class PlantState:
    """What the controller measures at time t.

    Attributes:
        t: time [s]. phase: PHASE_DSP or PHASE_SSP. q [rad], v [rad/s]: joint state.
        stance_ankle_x: x_b, world x of the stance ankle [m].
        rear_anchor: DSP only, the rear ankle relative to the stance ankle (x, z) [m].
        stance_leg: physical leg (0 = A, 1 = B) that is the model's stance leg.
    """

    t: float
    phase: int
    q: np.ndarray
    v: np.ndarray
    stance_ankle_x: float = 0.0
    rear_anchor: np.ndarray | None = None
    stance_leg: int = 0

    def __post_init__(self) -> None:
        check_state(self.q, self.v)
        if self.phase not in (PHASE_DSP, PHASE_SSP):
            raise StateError(f"phase must be {PHASE_DSP} (DSP) or {PHASE_SSP} (SSP), got {self.phase}")
        if self.phase == PHASE_DSP and self.rear_anchor is None:
            raise StateError("a DSP state needs rear_anchor (the rear ankle position)")


Controller = Callable[[float, PlantState], np.ndarray]


@dataclasses.dataclass
class SimulationResult:
    """Outcome of ``Plant.simulate``: the final state and why it stopped."""

    final_state: PlantState
    fell: bool
    fall_time: float | None
    fall_reason: str | None


class Plant:
    """Hybrid SSP/DSP/impact simulator of a Biped (SPEC section 2)."""

    def __init__(self, biped: Biped, config: PlantConfig = PlantConfig()) -> None:
        self.biped = biped
        self.config = config

    # ------------------------------------------------------------ continuous phases
    def acceleration(self, state: PlantState, q, v, tau) -> tuple[np.ndarray, np.ndarray]:
        """(qdd [rad/s^2], rear-foot reaction [N]) of the state's phase at (q, v, tau)."""
        if state.phase == PHASE_SSP:
            return dynamics.free_acceleration(self.biped.model, self.biped.data, q, v, tau), np.zeros(2)
        solution = dynamics.constrained_acceleration(self.biped, q, v, tau, state.rear_anchor,
                                                     self.config.baumgarte)
        return solution.qdd, solution.rear_force

    def rk4(self, state: PlantState, tau: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
        """One classical RK4 step of length h [s] from state, torques held; returns (q, v)."""
        q, v = state.q, state.v
        k1q, k1v = v, self.acceleration(state, q, v, tau)[0]
        k2q = v + 0.5 * h * k1v
        k2v = self.acceleration(state, q + 0.5 * h * k1q, k2q, tau)[0]
        k3q = v + 0.5 * h * k2v
        k3v = self.acceleration(state, q + 0.5 * h * k2q, k3q, tau)[0]
        k4q = v + h * k3v
        k4v = self.acceleration(state, q + h * k3q, k4q, tau)[0]
        q_next = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v_next = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if state.phase == PHASE_DSP:
            q_next, v_next = self.project(q_next, v_next, state.rear_anchor)
        return q_next, v_next

    def project(self, q, v, anchor, iterations: int = 3):
        """Put (q, v) back on the DSP constraint: tip(q) = anchor, J v = 0 (min-norm steps)."""
        for _ in range(iterations):
            kin = self.biped.kinematics(q, v)
            error = kin.swing_ankle - anchor
            if np.max(np.abs(error)) < 1e-13:
                break
            q = q - np.linalg.pinv(kin.swing_ankle_jacobian) @ error
        J = self.biped.kinematics(q, v).swing_ankle_jacobian
        v = v - np.linalg.pinv(J) @ (J @ v)
        return q, v

    # ------------------------------------------------------------------- events
    def event_value(self, state: PlantState, q, v) -> float:
        """Sign change marks the phase's event: SSP impact (-tip height while the tip is
        ahead and descending), DSP lift-off (x_CoM - x_b - dx)."""
        kin = self.biped.kinematics(q, v)
        if state.phase == PHASE_SSP:
            ahead_and_down = kin.swing_ankle[0] > 0 and kin.swing_ankle_velocity[1] < 0
            return -kin.swing_ankle[1] if ahead_and_down else -abs(kin.swing_ankle[1]) - 1.0
        return kin.com[0] - self.config.liftoff_offset

    def locate_event(self, state: PlantState, tau, h) -> float:
        """Time into the step [s] at which event_value crosses zero (bisection on RK4)."""
        low, high = 0.0, h
        while high - low > self.config.event_tolerance:
            middle = 0.5 * (low + high)
            if self.event_value(state, *self.rk4(state, tau, middle)) >= 0:
                high = middle
            else:
                low = middle
        return high

    def impact(self, state: PlantState, q, v, t) -> PlantState:
        """Eq. (5) then relabelling: the old swing foot becomes the stance foot (DSP)."""
        v_plus, _ = dynamics.impact_velocity(self.biped, q, v)
        landing = self.biped.kinematics(q, v).swing_ankle
        q_new, v_new = relabel(q, v_plus)
        anchor = self.biped.kinematics(q_new, v_new).swing_ankle
        return PlantState(t, PHASE_DSP, q_new, v_new, state.stance_ankle_x + landing[0], anchor,
                          1 - state.stance_leg)

    # ---------------------------------------------------------------- recording
    def support_area(self, state: PlantState) -> tuple[float, float]:
        """World x interval of the support area [m] (SPEC section 3, constraint 4)."""
        x_b = state.stance_ankle_x
        rear = x_b + state.rear_anchor[0] if state.phase == PHASE_DSP else x_b
        return rear, x_b + FOOT_LENGTH

    def record(self, recorder: LogRecorder, state: PlantState, tau, disturbance) -> dict:
        """Append one sample; returns the measurements a fall check needs."""
        biped = self.biped
        qdd, rear_force = self.acceleration(state, state.q, state.v, tau + disturbance)
        kin = biped.kinematics(state.q, state.v)
        force, cop = dynamics.stance_foot_reaction(biped, state.q, state.v, qdd, tau[0], rear_force)
        x_b = state.stance_ankle_x
        offset = np.array([x_b, 0.0])
        low, high = self.support_area(state)
        com_x = kin.com[0] + x_b
        margin = min(com_x - low, high - com_x)
        error = np.linalg.norm(kin.swing_ankle - state.rear_anchor) if state.phase == PHASE_DSP else 0.0
        recorder.sample(
            t=state.t, phase=state.phase, stance_leg=state.stance_leg, q=state.q, v=state.v,
            torque=tau, disturbance=disturbance, stance_ankle_x=x_b,
            points=biped.points(state.q) + offset, com=kin.com + offset,
            com_velocity=kin.com_velocity, stance_force=force, stance_cop_x=cop + x_b,
            rear_force=rear_force, support_min=low, support_max=high, support_margin=margin,
            constraint_error=error)
        return {"margin": margin, "hip_height": kin.hip[1], "rear_force_z": rear_force[1]}

    def fall_reason(self, state: PlantState, measured: dict) -> str | None:
        if not (np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.v))):
            return "non-finite state"
        if measured["margin"] < -self.config.fall_margin:
            return f"CoM projection {-measured['margin']:.3f} m outside the support area"
        if measured["hip_height"] < self.config.fall_hip_height:
            return f"hip height {measured['hip_height']:.3f} m below {self.config.fall_hip_height} m"
        return None

    # --------------------------------------------------------------- main loop
    def simulate(self, controller: Controller, state: PlantState, duration: float,
                 control_period: float = 0.02, pushes: Sequence[Push] = (),
                 recorder: LogRecorder | None = None, progress: Callable[[float], None] | None = None,
                 ) -> SimulationResult:
        """Run the closed loop for ``duration`` [s] from ``state``.

        The controller is called every ``control_period`` [s] (zero-order hold); its torque
        plus the active pushes drive the plant. Samples go to ``recorder`` at every plant step
        (owned by the caller, so a run that raises still leaves its partial log there).
        A fall ends the run as a result.
        """
        require_finite_positive("duration [s]", duration)
        require_finite_positive("control_period [s]", control_period)
        steps_per_control = round(control_period / self.config.step)
        require(steps_per_control >= 1 and abs(steps_per_control * self.config.step - control_period) < 1e-12,
                 f"control_period ({control_period} s) must be a whole multiple of the plant step ({self.config.step} s)")
        recorder = recorder if recorder is not None else LogRecorder()
        h = self.config.step
        n_steps = round(duration / h)
        t0 = state.t
        t_end = t0 + n_steps * h
        push_edges = sorted({p.start for p in pushes} | {p.end for p in pushes})
        for p in pushes:
            if p.start >= state.t:
                recorder.event(p.start, "push_start")
            recorder.event(p.end, "push_end")
        tau = np.zeros(5)
        step_index = 0
        event_happened = False
        while state.t < t_end - 1e-12:
            # Zero-order hold on the control grid; after a phase event the held torque
            # belongs to the old phase (and, after an impact, to the old leg labels), so
            # the controller is asked again at once.
            if step_index % steps_per_control == 0 or event_happened:
                tau = np.asarray(controller(state.t, state), dtype=float)
                if tau.shape != (5,) or not np.all(np.isfinite(tau)):
                    raise StateError(f"controller returned {tau!r} at t = {state.t:.3f} s; expected 5 finite torques")
            disturbance = sum((p.torque_at(state.t) for p in pushes), np.zeros(5))
            measured = self.record(recorder, state, tau, disturbance)
            reason = self.fall_reason(state, measured)
            if reason is not None:
                recorder.event(state.t, "fall")
                return SimulationResult(state, True, state.t, reason)
            if state.phase == PHASE_DSP and self.config.end_dsp_on_pull and measured["rear_force_z"] < 0:
                recorder.event(state.t, "liftoff")
                state = dataclasses.replace(state, phase=PHASE_SSP, rear_anchor=None)
            phase_before = (state.phase, state.stance_leg)
            next_grid = t0 + (step_index + 1) * h
            state = self.advance(state, tau + disturbance, next_grid - state.t, push_edges, recorder)
            event_happened = (state.phase, state.stance_leg) != phase_before
            if state.t >= next_grid - 1e-12:
                state = dataclasses.replace(state, t=next_grid)  # no round-off drift of the grid
                step_index += 1
            if progress is not None:
                progress(state.t)
        return SimulationResult(state, False, None, None)

    def advance(self, state: PlantState, tau, h, push_edges, recorder) -> PlantState:
        """One plant step of length h, split at a push edge or a phase event."""
        edge = next((e for e in push_edges if state.t + 1e-12 < e < state.t + h - 1e-12), None)
        if edge is not None:  # the disturbance changes inside the step: stop there
            h = edge - state.t
        q, v = self.rk4(state, tau, h)
        if self.event_value(state, q, v) < 0:
            return dataclasses.replace(state, t=state.t + h, q=q, v=v)
        dt = self.locate_event(state, tau, h)
        q, v = self.rk4(state, tau, dt)
        t = state.t + dt
        if state.phase == PHASE_SSP:
            recorder.event(t, "impact")
            return self.impact(state, q, v, t)
        recorder.event(t, "liftoff")
        return PlantState(t, PHASE_SSP, q, v, state.stance_ankle_x, None, state.stance_leg)
