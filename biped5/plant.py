"""Hybrid plant: the "real robot" of the simulation (SPEC section 2).

Single support (SSP) and double support (DSP) are integrated with classical RK4 at a fixed
step (default 1 ms) under zero-order-hold controller torques plus a disturbance schedule.
Impact (SSP -> DSP) and lift-off (DSP -> SSP) are located by bisection on the length of
the RK4 step that crosses them (to ``event_tolerance``). In DSP the rear-foot constraint
is held by Baumgarte stabilisation and, after every step, a projection of (q, v) back onto
the constraint manifold, so |Phi| stays at round-off level.

Contact validity (``biped5.contact``, docs/contact.md): in the "physical" mode a ground
reaction outside a foot's contact wrench cone at a sample, or an impact impulse outside
the friction cone, ends the run as a fall; an impact whose old stance foot would pull goes
straight to single support. On terrain (``PlantConfig.terrain``) each cone is written across
the ground under its foot; a landing whose sole lies across an edge, and a swing toe below
an edge's top, are falls too. The "ideal" mode (the paper's pinned ankles) only reports.
A swing foot or a double support that makes no forward progress for ``stall_time`` is a
fall too ("stalled").
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable, Sequence

import numpy as np

from . import contact, dynamics
from .errors import StateError, is_finite_number, require
from .log import POINT_NAMES, LogRecorder
from .model import BODY_PUSH_POINTS, FOOT_LENGTH, Biped, relabel
from .state import Phase, PlantState
from .terrain import Terrain

#: A swing ankle (SSP) or CoM (DSP) that gains less than this in world x over
#: ``PlantConfig.stall_time`` has stalled [m] (issue 11).
STALL_PROGRESS = 0.005
STALLED = "stalled"
STALLED_IN_DSP = "stalled in double support"
#: Physical mode: a swing ankle deeper than this below the ground at a sample (away from
#: a located impact) has gone through the floor [m]; a fall, never silent.
GROUND_PENETRATION = 1e-3
BELOW_GROUND = "swing foot below the ground"
TOE_STUBS = "swing toe stubs an edge"
SOLE_ACROSS_EDGE = "sole across an edge"
#: Chain points that are not a sole (``log.POINT_NAMES``): one at or below the ground is a
#: fall in the physical mode.
BODY_POINTS = ("stance_knee", "hip", "torso_top", "swing_knee")
_BODY_POINT_ROWS = [POINT_NAMES.index(name) for name in BODY_POINTS]


def require_finite_positive(name: str, value: float, upper: float = math.inf) -> None:
    """Raise ConfigError unless 0 < value <= upper and finite."""
    require(is_finite_number(value) and 0 < value <= upper,
             f"{name} must be a finite number in (0, {upper}], got {value!r}")


@dataclasses.dataclass(frozen=True)
class Push:
    """An external push over a time window, in the plant only (SPEC sections 4 and 5): a
    generalized torque on the joints (the paper's push) and/or a horizontal body push, a force
    at a point of the torso entering the dynamics through that point's Jacobian (J^T F).

    Attributes:
        start: onset [s]. duration: length [s] (> 0).
        torque: generalized torque on q1..q5 while it acts [N m] (SPEC: 400 on joint 1).
        force: horizontal force [N] (+ forward) at ``point`` while it acts (0: none).
        point: where the force acts, one of ``model.BODY_PUSH_POINTS`` ("torso": the torso's
            centre of mass, "hip": the hip joint).
    """

    start: float
    duration: float
    torque: tuple[float, ...] = (400.0, 0.0, 0.0, 0.0, 0.0)
    force: float = 0.0
    point: str = "torso"

    def __post_init__(self) -> None:
        require(math.isfinite(self.start) and self.start >= 0, f"push start must be finite and >= 0 s, got {self.start}")
        require_finite_positive("push duration [s]", self.duration)
        torque = np.asarray(self.torque, dtype=float)
        require(torque.shape == (5,) and np.all(np.isfinite(torque)),
                 f"push torque must be 5 finite values [N m], got {self.torque}")
        require(is_finite_number(self.force), f"push force must be a finite number [N], got {self.force!r}")
        require(self.point in BODY_PUSH_POINTS,
                f"push point must be one of {', '.join(BODY_PUSH_POINTS)}, got {self.point!r}")

    @property
    def end(self) -> float:
        return self.start + self.duration

    @property
    def impulse(self) -> float:
        """The body push's impulse F D [N s]."""
        return self.force * self.duration

    def torque_at(self, t: float) -> np.ndarray:
        """The joint-torque part at time t [N m]."""
        return np.asarray(self.torque, float) if self.start <= t < self.end else np.zeros(5)

    def force_at(self, t: float) -> np.ndarray:
        """The body push's force (x, vertical) at time t [N]."""
        return np.array([self.force, 0.0]) if self.start <= t < self.end else np.zeros(2)

    def generalized_force(self, t: float, biped: Biped, q: np.ndarray) -> np.ndarray:
        """Everything the push puts on q at time t and configuration q [N m]: the torque and
        J(q)^T F of the body push (held over a plant step, like the controller's torque)."""
        tau, force = self.torque_at(t), self.force_at(t)
        if force.any():
            _, jacobian = biped.body_point(q, self.point)
            tau = tau + jacobian.T @ force
        return tau


@dataclasses.dataclass(frozen=True)
class PlantConfig:
    """Integration and event settings of the plant.

    Attributes:
        step: RK4 step [s] (the plant samples at 1/step).
        liftoff_offset: dx, lift-off when x_CoM >= x_b + dx [m] (SPEC section 2).
        event_tolerance: bisection tolerance on event times [s].
        fall_margin: ideal contact only (the paper's rule): a fall when the CoM projection is
            this far outside support [m].
        fall_hip_height: a fall when the hip drops below this [m].
        end_dsp_on_pull: lift the rear foot off early if it would pull (lambda_z < 0);
            always so in the physical contact mode.
        baumgarte: drift-control gains of the DSP constraint.
        contact: "physical" (a reaction outside the contact wrench cone is a fall, impact
            rules of ``biped5.contact``) or "ideal" (pinned ankles, the paper's; only
            reported).
        friction_coefficient: mu of the ground [-], |Ft| <= mu Fn.
        foot_length: F_L, heel (at the ankle) to toe [m]; the support area and the CoP
            range [0, F_L].
        impact_duration: tau, how long an impact lasts [s]: over it the old stance foot
            keeps its pre-impact ground reaction F_pre, so it stays down while
            P_rear + F_pre tau pushes (0: the rigid 5-link rule, docs/contact.md).
        stall_time: no touchdown and less than STALL_PROGRESS of forward progress (swing
            ankle in SSP, CoM in DSP) for this long is a fall [s] (inf: never).
        terrain: the ground (``biped5.terrain``; TOML ``[terrain]``): the plant's contacts
            and the NMPC's rows read it.
    """

    step: float = 1e-3
    liftoff_offset: float = 0.02
    event_tolerance: float = 1e-7
    fall_margin: float = 0.01
    fall_hip_height: float = 0.5
    end_dsp_on_pull: bool = True
    baumgarte: dynamics.Baumgarte = dynamics.Baumgarte()
    contact: str = "physical"
    friction_coefficient: float = 0.7
    foot_length: float = FOOT_LENGTH
    stall_time: float = 0.5
    impact_duration: float = 0.01
    terrain: Terrain = Terrain()

    def __post_init__(self) -> None:
        require_finite_positive("plant step [s]", self.step, 0.01)
        require_finite_positive("event_tolerance [s]", self.event_tolerance, 1e-3)
        require(self.contact in contact.CONTACT_MODES,
                f"contact must be one of {contact.CONTACT_MODES}, got {self.contact!r}")
        require_finite_positive("friction_coefficient [-]", self.friction_coefficient, 2.0)
        require_finite_positive("foot_length [m]", self.foot_length, 0.5)
        require(is_finite_number(self.liftoff_offset) and 0 <= self.liftoff_offset < self.foot_length,
                 f"liftoff_offset must be in [0, {self.foot_length}) m (foot_length), got {self.liftoff_offset}")
        require(is_finite_number(self.impact_duration) and 0 <= self.impact_duration <= 0.05,
                f"impact_duration must be in [0, 0.05] s, got {self.impact_duration!r}")
        require(isinstance(self.stall_time, (int, float)) and not isinstance(self.stall_time, bool)
                and self.stall_time > 0, f"stall_time must be a number in (0, inf] s, got {self.stall_time!r}")
        require_finite_positive("fall_margin [m]", self.fall_margin)
        require_finite_positive("fall_hip_height [m]", self.fall_hip_height)
        require(isinstance(self.end_dsp_on_pull, bool), f"end_dsp_on_pull must be true or false, got {self.end_dsp_on_pull!r}")
        require(isinstance(self.terrain, Terrain), f"terrain must be a Terrain, got {self.terrain!r}")
        require(isinstance(self.baumgarte, dynamics.Baumgarte),
                 f"baumgarte must be a Baumgarte(alpha, beta), got {self.baumgarte!r}")
        for name in ("alpha", "beta"):
            value = getattr(self.baumgarte, name)
            require(is_finite_number(value) and value >= 0, f"baumgarte.{name} must be a finite number >= 0 [1/s], got {value!r}")


#: ``(t, state) -> torques`` [N m]. A controller with ``decides_liftoff`` true also decides
#: the lift-off: the plant asks its ``lifts_off(state) -> bool`` in double support at each
#: control instant, in place of SPEC's rule x_CoM >= x_b + dx (a rear foot that would pull
#: lifts off in either case). A controller with a ``replans(state) -> bool`` method is asked
#: again at the first plant step where it returns true (its plan is void there: e.g. the
#: NMPC's V switched, ``solve_at_pass``), as after a phase event.
Controller = Callable[[float, PlantState], np.ndarray]


def _ask(controller: Controller, state: PlantState) -> np.ndarray:
    """The controller's torque at state [N m], checked (5 finite values)."""
    tau = np.asarray(controller(state.t, state), dtype=float)
    if tau.shape != (5,) or not np.all(np.isfinite(tau)):
        raise StateError(f"controller returned {tau!r} at t = {state.t:.3f} s; expected 5 finite torques")
    return tau


@dataclasses.dataclass
class SimulationResult:
    """Outcome of ``Plant.simulate``: the final state and why it stopped."""

    final_state: PlantState
    fell: bool
    fall_time: float | None
    fall_reason: str | None


class StallWatch:
    """Forward progress of one point per contact phase (issue 11).

    The point (the swing ankle in SSP, the CoM in DSP, world x [m]) makes progress when it
    passes the farthest x seen in the current phase by more than ``progress``; a phase
    (a new phase or a new stance leg restarts the watch) that makes none for
    ``stall_time`` [s] has stalled.
    """

    def __init__(self, stall_time: float, progress: float = STALL_PROGRESS) -> None:
        self.stall_time, self.progress = stall_time, progress
        self.key = None
        self.farthest = self.since = 0.0

    def stalled(self, t: float, key, x: float) -> bool:
        """Feed the point's world x [m] at time t [s] in phase ``key``; True once stalled."""
        if key != self.key or x > self.farthest + self.progress:
            self.key, self.farthest, self.since = key, x, t
            return False
        return t - self.since >= self.stall_time - 1e-12


class Plant:
    """Hybrid SSP/DSP/impact simulator of a Biped (SPEC section 2)."""

    def __init__(self, biped: Biped, config: PlantConfig = PlantConfig()) -> None:
        self.biped = biped
        self.config = config
        self.terrain = config.terrain
        self._floating: contact.FloatingBiped | None = None
        self._controller_lifts_off = False  # set by ``simulate`` from its controller

    @property
    def physical(self) -> bool:
        """True in the "physical" contact mode."""
        return self.config.contact == "physical"

    @property
    def floating(self) -> contact.FloatingBiped:
        """The floating-base twin of the model (built on first use, for impacts)."""
        if self._floating is None:
            self._floating = contact.FloatingBiped(self.biped)
        return self._floating

    # ------------------------------------------------------------ continuous phases
    def acceleration(self, state: PlantState, q, v, tau) -> tuple[np.ndarray, np.ndarray]:
        """(qdd [rad/s^2], rear-foot reaction [N]) of the state's phase at (q, v, tau)."""
        if state.phase == Phase.SSP:
            return dynamics.free_acceleration(self.biped.model, self.biped.data, q, v, tau), np.zeros(2)
        solution = dynamics.constrained_acceleration(self.biped, q, v, tau, state.rear_anchor,
                                                     self.config.baumgarte)
        return solution.qdd, solution.rear_force

    def rk4(self, state: PlantState, tau: np.ndarray, h: float, qdd: np.ndarray | None = None,
            ) -> tuple[np.ndarray, np.ndarray]:
        """One classical RK4 step of length h [s] from state, torques held; returns (q, v).

        ``qdd``: the acceleration at the state itself (the first stage), when known.
        """
        q, v = state.q, state.v
        k1q, k1v = v, qdd if qdd is not None else self.acceleration(state, q, v, tau)[0]
        k2q = v + 0.5 * h * k1v
        k2v = self.acceleration(state, q + 0.5 * h * k1q, k2q, tau)[0]
        k3q = v + 0.5 * h * k2v
        k3v = self.acceleration(state, q + 0.5 * h * k2q, k3q, tau)[0]
        k4q = v + h * k3v
        k4v = self.acceleration(state, q + h * k3q, k4q, tau)[0]
        q_next = q + h / 6 * (k1q + 2 * k2q + 2 * k3q + k4q)
        v_next = v + h / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
        if state.phase == Phase.DSP:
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
        """Sign change marks the phase's event: SSP impact (-tip height above the ground
        while the tip is ahead and descending), DSP lift-off (x_CoM - x_b - dx; -1 when the
        controller decides the lift-off)."""
        if state.phase == Phase.DSP and self._controller_lifts_off:
            return -1.0
        kin = self.biped.kinematics(q, v)
        if state.phase == Phase.SSP:
            clearance = self.terrain.clearance(state.stance_ankle_x, *kin.swing_ankle)[0]
            ahead_and_down = kin.swing_ankle[0] > 0 and kin.swing_ankle_velocity[1] < 0
            return -clearance if ahead_and_down else -abs(clearance) - 1.0
        return kin.com[0] - self.config.liftoff_offset

    def locate_event(self, state: PlantState, tau, h, qdd=None) -> float:
        """Time into the step [s] at which event_value crosses zero (bisection on RK4)."""
        low, high = 0.0, h
        while high - low > self.config.event_tolerance:
            middle = 0.5 * (low + high)
            if self.event_value(state, *self.rk4(state, tau, middle, qdd)) >= 0:
                high = middle
            else:
                low = middle
        return high

    def impact(self, state: PlantState, q, v, t, tau=np.zeros(5), external_force=np.zeros(2),
               ) -> tuple[PlantState, contact.ImpactOutcome]:
        """The impact rules of ``biped5.contact`` then relabelling (new stance = old swing).

        Rule (a) (always in the ideal mode) leads to DSP with the old stance ankle as the
        rear anchor; rule (b) straight to SSP on the new foot. Returns the post-impact
        state and the outcome (check ``outcome.violation`` in the physical mode).
        """
        # the stance foot's finite reaction just before the impact acts over impact_duration
        preload = self.config.impact_duration * self.measure(dataclasses.replace(state, q=q, v=v), tau,
                                                             np.zeros(5), external_force)["stance_force"]
        landing = self.biped.kinematics(q, v).swing_ankle
        x_b = state.stance_ankle_x + landing[0]
        outcome = contact.resolve_impact(self.biped, self.floating if self.physical else None, q, v,
                                         self.config.friction_coefficient, self.physical, preload,
                                         self.terrain.slope(x_b), self.terrain.slope(state.stance_ankle_x))
        q_new, v_new = relabel(q, outcome.joint_velocity)
        if outcome.rule == contact.IMPACT_TO_SSP:
            return PlantState(t, Phase.SSP, q_new, v_new, x_b, None, 1 - state.stance_leg), outcome
        anchor = self.biped.kinematics(q_new, v_new).swing_ankle
        return PlantState(t, Phase.DSP, q_new, v_new, x_b, anchor, 1 - state.stance_leg), outcome

    # ---------------------------------------------------------------- recording
    def support_area(self, state: PlantState) -> tuple[float, float]:
        """World x interval of the support area [m] (SPEC section 3, constraint 4)."""
        x_b = state.stance_ankle_x
        rear = x_b + state.rear_anchor[0] if state.phase == Phase.DSP else x_b
        return rear, x_b + self.config.foot_length

    def measure(self, state: PlantState, tau, disturbance, external_force=np.zeros(2)) -> dict:
        """Acceleration, ground reactions and the fall measurements at a state.

        Returns a dict: qdd [rad/s^2], stance_force and rear_force (x, vertical) [N] (their
        sum is m (a_CoM + g) minus the body pushes' force), cop (from the stance ankle) [m],
        ankle_torque T1 [N m], kinematics, margin [m], hip_height [m], progress_x (world x of
        the swing ankle in SSP, of the CoM in DSP) [m], points (log.POINT_NAMES, (6, 2),
        relative to the stance ankle) [m].
        """
        qdd, rear_force = self.acceleration(state, state.q, state.v, tau + disturbance)
        kin = self.biped.kinematics(state.q, state.v)
        force, cop = dynamics.stance_foot_reaction(self.biped, state.q, state.v, qdd, tau[0], rear_force,
                                                   external_force)
        low, high = self.support_area(state)
        com_x = kin.com[0] + state.stance_ankle_x
        progress_x = com_x if state.phase == Phase.DSP else kin.swing_ankle[0] + state.stance_ankle_x
        return {"qdd": qdd, "stance_force": force, "rear_force": rear_force, "cop": cop,
                "ankle_torque": float(tau[0]), "kinematics": kin, "margin": min(com_x - low, high - com_x),
                "hip_height": kin.hip[1], "progress_x": progress_x, "points": self.biped.points(state.q)}

    def record(self, recorder: LogRecorder, state: PlantState, tau, disturbance,
               measured: dict | None = None, external_force=np.zeros(2)) -> dict:
        """Append one sample (``measured``: from ``measure`` at this state, if at hand);
        returns the measurements."""
        biped = self.biped
        measured = measured if measured is not None else self.measure(state, tau, disturbance, external_force)
        kin = measured["kinematics"]
        x_b = state.stance_ankle_x
        offset = np.array([x_b, self.terrain.height(x_b)])  # the stance ankle rests on the ground
        low, high = self.support_area(state)
        error = np.linalg.norm(kin.swing_ankle - state.rear_anchor) if state.phase == Phase.DSP else 0.0
        recorder.sample(
            t=state.t, phase=state.phase, stance_leg=state.stance_leg, q=state.q, v=state.v,
            torque=tau, disturbance=disturbance, stance_ankle_x=x_b,
            points=measured["points"] + offset, com=kin.com + offset,
            com_velocity=kin.com_velocity, stance_force=measured["stance_force"],
            stance_cop_x=measured["cop"] + x_b, rear_force=measured["rear_force"], support_min=low,
            support_max=high, support_margin=measured["margin"], constraint_error=error)
        return measured

    def fall_reason(self, state: PlantState, measured: dict) -> str | None:
        """Why the state is a fall (SPEC section 5), or None: a non-finite state, the hip
        below ``fall_hip_height``, and in the physical mode a physical event (a reaction
        outside its contact cone: lift, tip, slip; the swing foot through the ground; a knee,
        the hip or the torso top on the ground); in the ideal mode (pinned ankles, which carry
        any reaction) the paper's rule instead, the CoM projection ``fall_margin`` outside
        the support area. In the physical mode a CoM outside the support area is the static
        walk's constraint 4 left, the controller's business: the log records the margin."""
        if not (np.all(np.isfinite(state.q)) and np.all(np.isfinite(state.v))):
            return "non-finite state"
        if self.physical:
            terrain, x_b = self.terrain, state.stance_ankle_x
            rear = None
            if state.phase == Phase.DSP:
                rear = contact.in_ground_frame(measured["rear_force"], terrain.slope(x_b + state.rear_anchor[0]))
            reason = contact.cone_violation(contact.in_ground_frame(measured["stance_force"], terrain.slope(x_b)),
                                            measured["ankle_torque"], self.config.friction_coefficient,
                                            self.config.foot_length, rear)
            if reason is not None:
                return reason
            kin = measured["kinematics"]
            if state.phase == Phase.SSP:
                if terrain.clearance(x_b, *kin.swing_ankle)[0] < -GROUND_PENETRATION:
                    return BELOW_GROUND
                world = kin.swing_ankle + np.array([x_b, terrain.height(x_b)])
                if terrain.toe_clearance(world[0], world[1], self.config.foot_length) < -GROUND_PENETRATION:
                    return TOE_STUBS
            body = measured["points"][_BODY_POINT_ROWS]
            heights, _ = terrain.clearance(x_b, body[:, 0], body[:, 1])
            for name, height in zip(BODY_POINTS, heights):
                if height <= 0:
                    return f"{name.replace('_', ' ')} on the ground"
        elif measured["margin"] < -self.config.fall_margin:  # the paper's rule, for pinned ankles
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
        (owned by the caller, so a run that raises still leaves its partial log there), one
        row per impact to its ``impact_*`` arrays. A fall (including a contact-cone
        violation in the physical mode, and a stall) ends the run as a result.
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
        self._controller_lifts_off = bool(getattr(controller, "decides_liftoff", False))
        replans = getattr(controller, "replans", None)
        for p in pushes:
            if p.start >= state.t:
                recorder.event(p.start, "push_start")
            recorder.event(p.end, "push_end")
        watch = StallWatch(self.config.stall_time)
        tau = np.zeros(5)
        step_index = 0
        event_happened = False
        while state.t < t_end - 1e-12:
            # Zero-order hold on the control grid; after a phase event the held torque
            # belongs to the old phase (and, after an impact, to the old leg labels), so
            # the controller is asked again at once.
            if step_index % steps_per_control == 0 or event_happened:
                if state.phase == Phase.DSP and self._controller_lifts_off and controller.lifts_off(state):
                    recorder.event(state.t, "liftoff")
                    state = dataclasses.replace(state, phase=Phase.SSP, rear_anchor=None)
                tau = _ask(controller, state)
            disturbance = sum((p.generalized_force(state.t, self.biped, state.q) for p in pushes), np.zeros(5))
            external = sum((p.force_at(state.t) for p in pushes), np.zeros(2))  # the body pushes' net force
            measured = self.measure(state, tau, disturbance, external)
            if (state.phase == Phase.DSP and measured["rear_force"][1] < 0
                    and (self.physical or self.config.end_dsp_on_pull)):
                # the rear foot would pull: it lifts off now (the sample shows the SSP), and,
                # as after any phase event, the controller is asked again at once
                recorder.event(state.t, "liftoff")
                state = dataclasses.replace(state, phase=Phase.SSP, rear_anchor=None)
                tau = _ask(controller, state)
                measured = self.measure(state, tau, disturbance, external)
            self.record(recorder, state, tau, disturbance, measured)
            reason = self.fall_reason(state, measured)
            if reason is None and watch.stalled(state.t, (state.phase, state.stance_leg), measured["progress_x"]):
                reason = STALLED_IN_DSP if state.phase == Phase.DSP else STALLED
            if reason is not None:
                recorder.event(state.t, "fall")
                return SimulationResult(state, True, state.t, reason)
            phase_before = (state.phase, state.stance_leg)
            next_grid = t0 + (step_index + 1) * h
            state, reason = self.advance(state, tau + disturbance, next_grid - state.t, push_edges, recorder,
                                         measured["qdd"], external)
            if reason is not None:  # an impact outside the cone: the state is the pre-impact one
                self.record(recorder, state, tau, disturbance, external_force=external)
                recorder.event(state.t, "fall")
                return SimulationResult(state, True, state.t, reason)
            event_happened = (state.phase, state.stance_leg) != phase_before
            if not event_happened and replans is not None:
                event_happened = bool(replans(state))
            if state.t >= next_grid - 1e-12:
                state = dataclasses.replace(state, t=next_grid)  # no round-off drift of the grid
                step_index += 1
            if progress is not None:
                progress(state.t)
        return SimulationResult(state, False, None, None)

    def advance(self, state: PlantState, tau, h, push_edges, recorder, qdd=None, external_force=np.zeros(2),
                ) -> tuple[PlantState, str | None]:
        """One plant step of length h, split at a push edge or a phase event.

        ``qdd`` is the acceleration at ``state`` (RK4's first stage), if known; tau includes
        every push's generalized force, ``external_force`` is the body pushes' net force
        (x, vertical) [N] (the ground reactions exclude it). Returns the
        new state and None, or, when an impact leaves the cone in the physical mode, the
        pre-impact state at the impact time and the fall reason.
        """
        edge = next((e for e in push_edges if state.t + 1e-12 < e < state.t + h - 1e-12), None)
        if edge is not None:  # the disturbance changes inside the step: stop there
            h = edge - state.t
        q, v = self.rk4(state, tau, h, qdd)
        if self.event_value(state, q, v) < 0:
            return dataclasses.replace(state, t=state.t + h, q=q, v=v), None
        dt = self.locate_event(state, tau, h, qdd)
        q, v = self.rk4(state, tau, dt, qdd)
        t = state.t + dt
        if state.phase == Phase.DSP:
            recorder.event(t, "liftoff")
            return PlantState(t, Phase.SSP, q, v, state.stance_ankle_x, None, state.stance_leg), None
        recorder.event(t, "impact")
        new_state, outcome = self.impact(state, q, v, t, tau, external_force)
        landing_x = new_state.stance_ankle_x  # the landing ankle's world x
        recorder.impact(impact_time=t, impact_landing_x=landing_x, impact_rule=outcome.rule,
                        impact_landing_speed=outcome.landing_speed,
                        impact_landing_velocity=outcome.landing_velocity, impact_landing_impulse=outcome.landing_impulse,
                        impact_friction_ratio=outcome.friction_ratio, impact_rear_impulse=outcome.rear_impulse,
                        impact_rear_velocity=outcome.rear_velocity)
        violation = outcome.violation
        if violation is None and self.terrain.edge_under_sole(landing_x, self.config.foot_length) is not None:
            violation = SOLE_ACROSS_EDGE  # the sole cannot lie on one level
        if self.physical and violation is not None:
            return dataclasses.replace(state, t=t, q=q, v=v), violation
        return new_state, None
