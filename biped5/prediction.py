"""The controller's prediction model: the hybrid dynamics, discretised, with sensitivities.

Each control interval dt is split into ``substeps`` semi-implicit Euler steps of
h = dt / substeps: v+ = v + h a(q, v, T), q+ = q + h v+ (or, with ``integrator =
"midpoint"``, explicit midpoint steps: a second call of a at q + h/2 v, v + h/2 a gives
v+ = v + h a_m, q+ = q + h v_m; second order). The state sensitivities to the
torque sequence are propagated forward by the chain rule through Pinocchio's analytical
derivatives of a (ABA derivatives in SSP, constraintDynamics derivatives in DSP).

At every substep (the measured state first) the rollout also returns the ground
reactions on both feet, which the contact-cone constraints need: the
total reaction is the whole-body momentum balance F = m (a_CoM - g) (closed form,
``chain``; ``dynamics.ground_reaction`` is its Pinocchio reference); in DSP the rear
foot carries lambda and the front (stance) foot the rest.

Prediction through touchdown (issue 11): from single support the horizon may cross the
impact. The horizon is integrated in SSP first; then the swing ankle's height g = y_e at
every substep's end is read at once (``chain.point`` on the stack of states), and in the
first substep where it turns negative with the ankle ahead and descending (the substeps
after it are dropped), the impact is placed where the linear
interpolation of g over the substep crosses zero (fraction sigma = g_a / (g_a - g_b)),
the state is interpolated there, eq. (5) is applied (Pinocchio's impulse dynamics) with
the relabelling, and the rest (1 - sigma) h of the substep and the remaining horizon are
integrated in double support on the new foot (no Baumgarte: the predicted DSP starts on
its constraint). Every piece is differentiable, including sigma (the event-time
sensitivity), so the sensitivities carry the saltation through the impact; the moves of
U act in the labels current at each instant (after the impact, the new stance leg's).
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np

from . import dynamics
from .chain import PlanarChain
from .kernel import compiled_kernel, require_known
from .model import Q_FROM_THETA, THETA_FROM_Q, Biped
from .state import Phase
from .terrain import FLAT, Terrain

#: The prediction's integrators (``Predictor``'s ``integrator``; choice C8).
INTEGRATORS = ("euler", "midpoint")

#: The rear-foot reaction in SSP [N] (read-only: every SSP sample shares it).
_NO_REAR_FORCE = np.zeros(2)
_NO_REAR_FORCE.flags.writeable = False

#: Placeholders of the compiled kernel's arguments (no derivatives, no disturbance, SSP).
_EMPTY = np.zeros((0, 0))
_NO_EXTERNAL = np.zeros(5)
_NO_ANCHOR = np.zeros(2)

#: Columns of ``Rollout.contact_force``: stance (front) foot (x, normal), rear foot (x, normal).
CONTACT_COLUMNS = ("stance_fx", "stance_fn", "rear_fx", "rear_fn")


@dataclasses.dataclass(frozen=True)
class PredictedImpact:
    """The touchdown inside the horizon (pre-impact labels), each value with its dU.

    Attributes:
        substep: global index of the substep it falls in; fraction: sigma in [0, 1].
        landing: swing ankle at the impact, from the stance ankle (x, height) [m].
        landing_velocity: its velocity just before [m/s].
        landing_impulse: eq. (5) impulse on the landing foot (x, vertical) [N s].
        rear_impulse: on the old stance foot, from the momentum balance [N s].
        *_dU: (2, n_u) derivatives, or None.
    """

    substep: int
    fraction: float
    landing: np.ndarray
    landing_velocity: np.ndarray
    landing_impulse: np.ndarray
    rear_impulse: np.ndarray
    landing_dU: np.ndarray | None = None
    landing_velocity_dU: np.ndarray | None = None
    landing_impulse_dU: np.ndarray | None = None
    rear_impulse_dU: np.ndarray | None = None


@dataclasses.dataclass(frozen=True)
class Rollout:
    """Predicted states x_i = (q_i, v_i), i = 1..n_p, and dx_i/dU (when asked for).

    Attributes:
        q, v: (n_p, 5) [rad], [rad/s], in the labels of ``phase`` (after a predicted
            impact: the new stance leg's).
        dq_dU, dv_dU: (n_p, 5, n_u) sensitivities, or None.
        phase: (n_p,) Phase.SSP / Phase.DSP of each predicted state.
        contact_force: (n_f, 4) ground reactions [N] at the start of every substep (the
            first at the measured state; one more right after a predicted impact), columns
            CONTACT_COLUMNS (rear columns zero in SSP); contact_force_dU: (n_f, 4, n_u).
        force_phase: (n_f,) phase of each force sample; ankle_torque: (n_f,) the stance
            ankle's torque T1 acting there [N m]; ankle_torque_dU: (n_f, n_u).
        impact: the predicted touchdown, or None.
        swing_height: (n_f,) the swing ankle's height at each force sample [m] (in DSP the
            rear ankle's); swing_height_dU: (n_f, n_u).
    """

    q: np.ndarray
    v: np.ndarray
    dq_dU: np.ndarray | None
    dv_dU: np.ndarray | None
    contact_force: np.ndarray
    contact_force_dU: np.ndarray | None
    phase: np.ndarray | None = None
    force_phase: np.ndarray | None = None
    ankle_torque: np.ndarray | None = None
    ankle_torque_dU: np.ndarray | None = None
    impact: PredictedImpact | None = None
    swing_height: np.ndarray | None = None
    swing_height_dU: np.ndarray | None = None

    @property
    def rear_normal_force(self) -> np.ndarray:
        """DSP rear-foot normal force lambda_z [N] at each force sample."""
        return self.contact_force[:, 3]


#: q' = RELABEL q (and v' = RELABEL v): the leg relabelling of SPEC section 1 as a matrix.
RELABEL = Q_FROM_THETA @ np.eye(5)[::-1] @ THETA_FROM_Q

#: tau' = MOTORS_AFTER_IMPACT tau: the knee and hip motors keep their torques through an
#: impact, seen in the new labels (generalized forces map by RELABEL^-T; the old stance
#: ankle's torque vanishes, its foot becoming the rear point contact). Row 0, the new
#: stance ankle, was the unactuated swing ankle: its torque is a decision variable of its own.
MOTORS_AFTER_IMPACT = np.linalg.inv(RELABEL).T @ np.diag([0.0, 1, 1, 1, 1])
MOTORS_AFTER_IMPACT[0] = 0.0


def decision_size(n_c: int, post_touchdown_move: bool = True) -> int:
    """n_u: the 5 n_c moves, then the post-touchdown move's 5 entries (C37; without it 1,
    the new stance ankle's torque)."""
    return 5 * n_c + (5 if post_touchdown_move else 1)


def torque_index(i: int, n_c: int) -> int:
    """Which control move acts on prediction interval i (the last one is held)."""
    return min(i, n_c - 1)


class Predictor:
    """Rolls the hybrid model forward over the horizon.

    The decision vector U has n_u = 5 n_c + 5 entries [N m]: the moves T(t), ...,
    T(t + (n_c - 1) dt), each held over its interval (the last to the horizon's end), then
    the post-touchdown move (choice C37; no effect without a predicted impact): from a
    predicted touchdown on, the torque is the held move seen in the new labels
    (``MOTORS_AFTER_IMPACT``: the knee and hip motors keep theirs) plus these five entries,
    the first being the new stance ankle's torque. The plant asks the controller again
    at once after an impact, so the torques of the DSP that follows are a DSP solve's,
    not the SSP moves': a prediction that held those made landing look infeasible at long
    horizons (docs/model_choices.md, C37).

    Args:
        biped: the controller's model. dt: control period [s]. n_p, n_c: horizons.
        substeps: integrator steps per control period.
        baumgarte: DSP drift control used in prediction.
        integrator: "euler" (semi-implicit Euler, first order) or "midpoint" (explicit
            midpoint, second order: twice the dynamics calls per substep; choice C8).
        kernel: "python" (``_integrate``, the reference) or "compiled" (``biped5.kernel``).
        post_touchdown_move: False: only the new stance ankle's torque is free after a
            predicted touchdown (n_u = 5 n_c + 1, the model before C37).
    """

    def __init__(self, biped: Biped, dt: float, n_p: int, n_c: int, substeps: int,
                 baumgarte: dynamics.Baumgarte = dynamics.Baumgarte(), kernel: str = "python",
                 post_touchdown_move: bool = True, integrator: str = "euler") -> None:
        if integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got {integrator!r}")
        self.biped, self.dt, self.n_p, self.n_c = biped, dt, n_p, n_c
        self.substeps, self.baumgarte, self.integrator = substeps, baumgarte, integrator
        require_known(kernel)
        self._compiled = compiled_kernel(biped.model) if kernel == "compiled" else None
        self.chain = PlanarChain(biped.model, ("hip", "swing_ankle"))
        self._tip = self.chain.index("swing_ankle")
        self.n_u = decision_size(n_c, post_touchdown_move)
        n_after = self.n_u - 5 * n_c
        # d tau / dU of move j before and after an impact
        self._selection, self._selection_after = [], []
        for j in range(n_c):
            before = np.zeros((5, self.n_u))
            before[:, 5 * j:5 * j + 5] = np.eye(5)
            after = MOTORS_AFTER_IMPACT @ before
            after[:n_after, 5 * n_c:] += np.eye(n_after)
            self._selection.append(before)
            self._selection_after.append(after)
        self._gravity = np.array([0.0, -biped.model.gravity.linear[2]])  # m (a - g) = m a + (0, m g)

    def _dynamics(self, phase, anchor, baumgarte=None):
        """The accelerations of ``phase`` (at the rear-foot ``anchor`` in DSP) as a function
        (q, v, tau, derivatives) -> (qdd, its partials (dq, dv, dtau), rear force (x, z),
        its partials), partials None unless derivatives; the rear force is zero in SSP."""
        if phase != Phase.SSP:
            return dynamics.rear_foot_dynamics(self.biped, anchor, baumgarte or self.baumgarte)
        model, data = self.biped.model, self.biped.data

        def free(q, v, tau, derivatives):
            if not derivatives:
                return dynamics.free_acceleration(model, data, q, v, tau), None, _NO_REAR_FORCE, None
            a, da_dq, da_dv, da_dtau = dynamics.free_acceleration_derivatives(model, data, q, v, tau)
            return a, (da_dq, da_dv, da_dtau), _NO_REAR_FORCE, None

        return free

    def push_response(self, phase: int, q, v, anchor=None) -> tuple[np.ndarray, np.ndarray]:
        """How the state's accelerations and ground reactions move under an extra
        generalized torque on joint 1 (the push's input, SPEC section 4) at (q, v):
        (d qdd / d tau_1 (5,) [rad/s^2 per N m], d contact_force / d tau_1 (4,) [N per N m],
        columns CONTACT_COLUMNS). Both are affine in tau, so this holds whatever torque acts.
        """
        _, partials, _, rear_partials = self._dynamics(phase, anchor)(q, v, np.zeros(5), True)
        da = partials[2][:, 0]
        d_rear = np.zeros(2) if rear_partials is None else rear_partials[2][:, 0]
        points = self.chain.evaluate(np.asarray(q, float)[None], np.asarray(v, float)[None], np.zeros((1, 5)), True)
        total = self.chain.total_mass * points.acceleration_da[0, self.chain.index("com")] @ da
        return da, np.concatenate((total - d_rear, d_rear))

    def torque_maps_after(self, impact: PredictedImpact) -> np.ndarray:
        """(k, 5, n_u) d tau / dU of the k moves that act after a predicted impact (the move
        of its substep and the later ones; tau = map @ U, linear in U), new labels."""
        return np.array(self._selection_after[torque_index(impact.substep // self.substeps, self.n_c):])

    def rollout(self, phase: int, q0, v0, U: np.ndarray, anchor=None, derivatives: bool = True,
                through_impact: bool = True, disturbance=None, *, stance_ankle_x: float,
                terrain: Terrain = FLAT) -> Rollout:
        """Predict from (q0, v0) under U (n_u,) [N m] (see the class).

        The loop over substeps holds only what must be sequential (the Pinocchio calls, one
        per substep or two with the midpoint rule, and the sensitivity recursion); the
        ground reactions of every force sample are then computed at once from the
        closed-form CoM acceleration (``chain``): F = m (a_CoM + g), minus the rear-foot
        lambda in DSP. From SSP, the horizon crosses
        a predicted touchdown unless ``through_impact`` is False. ``disturbance`` (5,) [N m]:
        an external generalized torque acting in the measured phase (held to a predicted
        impact, none after it); it moves the accelerations and reactions, not the ankle
        torque T1 of the CoP. ``stance_ankle_x``: the stance ankle's world x [m], on the
        ``terrain``, where the swing ankle's heights above the ground are read
        (``Terrain.clearance``; the touchdown is where that height crosses zero); required,
        since a default would be right on flat ground only.
        """
        U = np.asarray(U, float)
        if U.shape != (self.n_u,):
            raise ValueError(f"U must have shape ({self.n_u},) (5 n_c moves, then the post-touchdown "
                             f"entries), got {U.shape}")
        n_u, n_p = self.n_u, self.n_p
        q, v = np.array(q0, float), np.array(v0, float)
        dq, dv = (np.zeros((5, n_u)), np.zeros((5, n_u))) if derivatives else (None, None)
        out = _Intervals(n_p, n_u, derivatives)
        samples = _ForceSamples(n_p * self.substeps + 1, n_u, derivatives)  # + 1 right after an impact
        external = None if disturbance is None else np.asarray(disturbance, float)
        ground = functools.partial(terrain.clearance, stance_ankle_x)  # (x, height) from the stance ankle
        # (d tau / dU, tau) of each move before and after an impact, once per rollout; before
        # it, the disturbance acts with the moves' torques
        moves = [[(selection, selection @ U) for selection in selections]
                 for selections in (self._selection, self._selection_after)]
        end = self._integrate(phase, 0, (q, v, dq, dv), moves[False], samples, out, anchor, None, external)
        impact = None
        if through_impact and phase == Phase.SSP:
            # the horizon ran on in SSP; the first substep whose end crosses the ground (from
            # on or above it to below it, ahead of the stance ankle, descending) holds the
            # touchdown: the samples after it are dropped, and the impact and the next DSP
            # replace them
            s = self._touchdown(samples, end[:2], ground)
            if s is not None:
                j = torque_index(s // self.substeps, self.n_c)
                after, tau_after = moves[True][j]
                q_a, v_a, dq_a, dv_a = samples.state(s)  # the substep's start and end (copies:
                q_b, v_b, dq_b, dv_b = end if s + 1 == samples.count else samples.state(s + 1)  # the
                samples.count = s + 1  # impact's sample takes the place of the next substep's)
                impact, anchor, state = self._impact(s, q_a, v_a, q_b, v_b, dq_a, dv_a, dq_b, dv_b,
                                                     self.dt / self.substeps, samples, tau_after, after,
                                                     ground)
                if (s + 1) % self.substeps == 0:
                    out.record(s // self.substeps, state, Phase.DSP)
                self._integrate(Phase.DSP, s + 1, state, moves[True], samples, out, anchor,
                                dynamics.Baumgarte(0.0, 0.0), None)
        forces, forces_dU, height, height_dU = samples.forces(self.chain, self._gravity, ground)
        ankle, ankle_dU = samples.ankle_torque()
        return Rollout(out.q, out.v, out.dq, out.dv, forces, forces_dU, out.phase, samples.phase[:samples.count],
                       ankle, ankle_dU, impact, height, height_dU)

    def _integrate(self, phase, first, state, moves, samples, out, anchor, baumgarte, external):
        """Substeps ``first``.. (semi-implicit Euler or the midpoint rule, ``integrator``) to
        the horizon's end in one phase from state = (q, v, dq, dv) (dq, dv None without
        derivatives), each move held over its intervals; records every substep's start in ``samples`` and every interval's end
        in ``out``. Returns the final state. This loop is the reference of the compiled
        kernel (``kernel = "compiled"``: ``_integrate_compiled``)."""
        if self._compiled is not None:
            return self._integrate_compiled(phase, first, state, moves, samples, out, anchor, baumgarte, external)
        q, v, dq, dv = state
        n_sub, h = self.substeps, self.dt / self.substeps
        accelerate = self._dynamics(phase, anchor, baumgarte)
        for s in range(first, self.n_p * n_sub):
            i = s // n_sub
            selection, tau = moves[torque_index(i, self.n_c)]
            a, da_dU = self._sample(samples, phase, accelerate, q, v, dq, dv, tau, selection, external)
            if self.integrator == "midpoint":
                # q_m = q + h/2 v, v_m = v + h/2 a; v+ = v + h a(q_m, v_m), q+ = q + h v_m
                q_m, v_m = q + 0.5 * h * v, v + 0.5 * h * a
                dq_m = dv_m = None
                if dq is not None:
                    dq_m, dv_m = dq + 0.5 * h * dv, dv + 0.5 * h * da_dU
                a, da_dU, _, _ = self._acceleration(accelerate, q_m, v_m, dq_m, dv_m, tau, selection, external)
                q, v = q + h * v_m, v + h * a
                if dq is not None:
                    dq, dv = dq + h * dv_m, dv + h * da_dU
            else:
                v = v + h * a
                q = q + h * v
                if dq is not None:
                    dv = dv + h * da_dU
                    dq = dq + h * dv
            if (s + 1) % n_sub == 0:
                out.record(i, (q, v, dq, dv), phase)
        return q, v, dq, dv

    def _integrate_compiled(self, phase, first, state, moves, samples, out, anchor, baumgarte, external):
        """``_integrate`` by the compiled kernel (``biped5.kernel``), in the same arrays."""
        derivatives = state[2] is not None
        q, v, dq, dv = (np.array(x, float) if x is not None else _EMPTY for x in state)
        n_sub, n_total, n_u = self.substeps, self.n_p * self.substeps, self.n_u
        gains = baumgarte or self.baumgarte

        def flat(x):  # (n, k, n_u) -> (n k, n_u) rows, as the kernel takes them
            return _EMPTY if x is None else x.reshape(-1, n_u)

        offset = samples.count - first
        self._compiled.integrate(
            phase != Phase.SSP, first, offset, n_total, n_sub, self.n_c, self.dt / n_sub, self.integrator == "midpoint",
            derivatives, q, v, dq, dv,
            np.array([tau for _, tau in moves]), np.vstack([selection for selection, _ in moves]),
            _NO_EXTERNAL if external is None else external, _NO_ANCHOR if anchor is None else np.asarray(anchor, float),
            gains.beta**2, 2.0 * gains.alpha, samples.q, samples.v, samples.a, samples.rear, flat(samples.dq),
            flat(samples.dv), flat(samples.da), flat(samples.d_rear), samples.ankle, samples.ankle_dU, out.q, out.v,
            flat(out.dq), flat(out.dv))
        samples.phase[samples.count:n_total + offset] = phase
        samples.count = n_total + offset
        out.phase[first // n_sub:] = phase
        return q, v, (dq if derivatives else None), (dv if derivatives else None)

    def _touchdown(self, samples, end, ground) -> int | None:
        """The first SSP substep whose end is a touchdown (g >= 0 at its start, g < 0 at its
        end, with the swing ankle ahead of the stance ankle and descending), or None; the
        samples hold every substep's start, ``end`` = (q, v) after the last."""
        n = samples.count
        q = np.vstack((samples.q[:n], end[0][None]))
        v = np.vstack((samples.v[:n], end[1][None]))
        position, velocity = self.chain.point(self._tip, q, v)
        height = ground(position[:, 0], position[:, 1])[0]
        crossing = (height[:-1] >= 0) & (height[1:] < 0) & (position[1:, 0] > 0) & (velocity[1:, 1] < 0)
        hits = np.flatnonzero(crossing)
        return int(hits[0]) if hits.size else None

    @staticmethod
    def _acceleration(accelerate, q, v, dq, dv, tau, tau_dU, external=None, rear_force=False):
        """Acceleration at (q, v) under tau (tau_dU: its (5, n_u) derivative) and the external
        generalized torque, by ``accelerate`` (``_dynamics``), with its dU (None without dq),
        then the rear force and, with ``rear_force`` and dq, its dU (else None)."""
        derivatives = dq is not None
        acting = tau if external is None else tau + external
        a, partials, rear, rear_partials = accelerate(q, v, acting, derivatives)
        da_dU = d_rear = None
        if derivatives:
            da_dq, da_dv, da_dtau = partials
            da_dU = da_dq @ dq + da_dv @ dv + da_dtau @ tau_dU
            if rear_partials is not None and rear_force:
                l_dq, l_dv, l_dtau = rear_partials
                d_rear = l_dq @ dq + l_dv @ dv + l_dtau @ tau_dU
        return a, da_dU, rear, d_rear

    def _sample(self, samples, phase, accelerate, q, v, dq, dv, tau, tau_dU, external=None):
        """``_acceleration`` at (q, v), recorded as a force sample."""
        a, da_dU, rear, d_rear = self._acceleration(accelerate, q, v, dq, dv, tau, tau_dU, external, True)
        samples.add(phase, tau[0], tau_dU[0], q, v, a, rear, dq, dv, da_dU, d_rear)
        return a, da_dU

    def _impact(self, substep, q_a, v_a, q_b, v_b, dq_a, dv_a, dq_b, dv_b, h, samples, tau, tau_dU, ground):
        """Touchdown inside the substep from (q_a, v_a) to (q_b, v_b): interpolate to the
        crossing (linear in q and v, with either integrator), apply eq. (5) and the relabelling,
        integrate the rest of the substep (one semi-implicit Euler step, with either integrator) in
        DSP. Returns (PredictedImpact, the new rear-foot anchor (x, z) [m], post-substep
        (q, v, dq, dv) in the new labels)."""
        derivatives = dq_a is not None
        tip = self.chain.index("swing_ankle")
        ends = self.chain.evaluate(np.array([q_a, q_b]), np.array([v_a, v_b]), derivatives=derivatives)
        (g_a, g_b), slope = ground(ends.position[:, tip, 0], ends.position[:, tip, 1])
        sigma = g_a / (g_a - g_b)  # g_a >= 0 > g_b, the heights above the ground
        q_e, v_e = q_a + sigma * (q_b - q_a), v_a + sigma * (v_b - v_a)
        crossing = self.chain.evaluate(q_e[None], v_e[None], derivatives=derivatives)
        landing, landing_velocity = crossing.position[0, tip], crossing.velocity[0, tip]
        jump = dynamics.impact_map(self.biped, q_e, v_e, derivatives)
        com = self.chain.index("com")
        after = self.chain.evaluate(q_e[None], jump.v_plus[None], derivatives=derivatives)
        mass = self.chain.total_mass
        rear_impulse = mass * (after.velocity[0, com] - crossing.velocity[0, com]) - jump.impulse
        q_n, v_n = RELABEL @ q_e, RELABEL @ jump.v_plus
        rest = (1.0 - sigma) * h
        d = {}
        if derivatives:
            dg_a = (ends.position_dq[0, tip, 1] + slope[0] * ends.position_dq[0, tip, 0]) @ dq_a
            dg_b = (ends.position_dq[1, tip, 1] + slope[1] * ends.position_dq[1, tip, 0]) @ dq_b
            d_sigma = (g_a * dg_b - g_b * dg_a) / (g_a - g_b) ** 2
            dq_e = dq_a + sigma * (dq_b - dq_a) + np.outer(q_b - q_a, d_sigma)
            dv_e = dv_a + sigma * (dv_b - dv_a) + np.outer(v_b - v_a, d_sigma)
            dv_plus = jump.v_plus_dq @ dq_e + jump.v_plus_dv @ dv_e
            d["landing_dU"] = crossing.position_dq[0, tip] @ dq_e
            d["landing_velocity_dU"] = crossing.velocity_dq[0, tip] @ dq_e + crossing.velocity_dv[0, tip] @ dv_e
            d["landing_impulse_dU"] = jump.impulse_dq @ dq_e + jump.impulse_dv @ dv_e
            com_jump_dU = (after.velocity_dq[0, com] - crossing.velocity_dq[0, com]) @ dq_e + \
                after.velocity_dv[0, com] @ dv_plus - crossing.velocity_dv[0, com] @ dv_e
            d["rear_impulse_dU"] = mass * com_jump_dU - d["landing_impulse_dU"]
            dq_n, dv_n = RELABEL @ dq_e, RELABEL @ dv_plus
        else:
            dq_n = dv_n = None
        anchor = self.chain.evaluate(q_n[None], v_n[None]).position[0, tip]
        a, da_dU = self._sample(samples, Phase.DSP, self._dynamics(Phase.DSP, anchor, dynamics.Baumgarte(0.0, 0.0)),
                                q_n, v_n, dq_n, dv_n, tau, tau_dU)
        v_c = v_n + rest * a
        q_c = q_n + rest * v_c
        dq_c = dv_c = None
        if derivatives:
            dv_c = dv_n + rest * da_dU - h * np.outer(a, d_sigma)
            dq_c = dq_n + rest * dv_c - h * np.outer(v_c, d_sigma)
        impact = PredictedImpact(substep, float(sigma), landing.copy(), landing_velocity.copy(), jump.impulse,
                                 rear_impulse, **d)
        return impact, anchor, (q_c, v_c, dq_c, dv_c)


class _Intervals:
    """The predicted states at the ends of the n_p intervals, filled by ``record``."""

    def __init__(self, n_p: int, n_u: int, derivatives: bool) -> None:
        self.q, self.v, self.phase = np.zeros((n_p, 5)), np.zeros((n_p, 5)), np.zeros(n_p, dtype=int)
        self.dq, self.dv = (np.zeros((n_p, 5, n_u)), np.zeros((n_p, 5, n_u))) if derivatives else (None, None)

    def record(self, i: int, state, phase) -> None:
        q, v, dq, dv = state
        self.q[i], self.v[i], self.phase[i] = q, v, phase
        if dq is not None:
            self.dq[i], self.dv[i] = dq, dv


class _ForceSamples:
    """States, accelerations and rear reactions at the force samples of one rollout, in
    arrays preallocated for up to ``n`` samples (filled in order by ``add``)."""

    def __init__(self, n: int, n_u: int, derivatives: bool) -> None:
        self.count, self.derivatives = 0, derivatives
        self.phase = np.zeros(n, dtype=int)
        self.ankle, self.ankle_dU = np.zeros(n), np.zeros((n, n_u))
        self.q, self.v, self.a, self.rear = (np.zeros((n, k)) for k in (5, 5, 5, 2))
        self.dq = self.dv = self.da = self.d_rear = None
        if derivatives:
            self.dq, self.dv, self.da, self.d_rear = (np.zeros((n, k, n_u)) for k in (5, 5, 5, 2))

    def add(self, phase, ankle, ankle_dU, q, v, a, rear, dq, dv, da, d_rear) -> None:
        n = self.count
        self.phase[n], self.ankle[n], self.ankle_dU[n] = phase, ankle, ankle_dU
        self.q[n], self.v[n], self.a[n], self.rear[n] = q, v, a, rear
        if self.derivatives:
            self.dq[n], self.dv[n], self.da[n] = dq, dv, da
            if d_rear is not None:  # else zero (SSP)
                self.d_rear[n] = d_rear
        self.count = n + 1

    def state(self, n: int):
        """Copies of sample n's (q, v, dq, dv) (dq, dv None without derivatives)."""
        if not self.derivatives:
            return self.q[n].copy(), self.v[n].copy(), None, None
        return self.q[n].copy(), self.v[n].copy(), self.dq[n].copy(), self.dv[n].copy()

    def ankle_torque(self):
        """(n_f,) stance-ankle torque T1 [N m] at each sample and its (n_f, n_u) derivative."""
        return self.ankle[:self.count], self.ankle_dU[:self.count]

    def forces(self, chain: PlanarChain, gravity: np.ndarray, ground):
        """(n_f, 4) reactions [N] (CONTACT_COLUMNS), the swing ankle's height (n_f,) [m] (in
        SSP above the ground, ``ground(x, height)`` -> (clearance, d/dx) of points relative to
        the stance ankle; in DSP the rear ankle's, from the stance ankle), and their
        derivatives (n_f, 4, n_u), (n_f, n_u) (None without derivatives)."""
        n = self.count
        points = chain.evaluate(self.q[:n], self.v[:n], self.a[:n], self.derivatives)
        com, tip, mass = chain.index("com"), chain.index("swing_ankle"), chain.total_mass
        rear = self.rear[:n]
        forces = np.hstack((mass * (points.acceleration[:, com] + gravity) - rear, rear))
        ssp = self.phase[:n] == Phase.SSP
        height = points.position[:, tip, 1].copy()
        height[ssp], slope = ground(points.position[ssp, tip, 0], height[ssp])
        if not self.derivatives:
            return forces, None, height, None
        dQ, dV, dA, d_rear = self.dq[:n], self.dv[:n], self.da[:n], self.d_rear[:n]
        total_dU = mass * (np.einsum("ncj,nju->ncu", points.acceleration_dq[:, com], dQ)
                           + np.einsum("ncj,nju->ncu", points.acceleration_dv[:, com], dV)
                           + np.einsum("ncj,nju->ncu", points.acceleration_da[:, com], dA))
        height_dU = np.einsum("nj,nju->nu", points.position_dq[:, tip, 1], dQ)
        height_dU[ssp] += slope[:, None] * np.einsum("nj,nju->nu", points.position_dq[ssp, tip, 0], dQ[ssp])
        return forces, np.concatenate((total_dU - d_rear, d_rear), axis=1), height, height_dU
