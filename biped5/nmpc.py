"""The NMPC problem of SPEC section 3: costs (eqs. 6-8) and constraints over the horizon.

``HorizonProblem`` evaluates, for a torque sequence U (n_c, 5), the cost and the
constraints ``c(U) <= 0`` of the current phase from a rollout of the prediction model,
with their derivatives w.r.t. U. The cost is returned in the pieces an SQP treats
exactly: a quadratic torque term, a linear term and weighted absolute values |r(U)|.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import dynamics
from .contact import in_ground_frame
from .errors import is_finite_number, is_integer, require
from .kernel import resolve as resolve_kernel
from .model import FOOT_LENGTH, GRAVITY, THETA_FROM_Q, Biped
from .plant import GROUND_PENETRATION as GROUND_TOLERANCE
from .plant import PlantConfig
from .prediction import INTEGRATORS, Predictor, decision_size
from .state import Phase, PlantState

#: Foot-placement modes of the controller (``NmpcConfig.mode``): "adaptive", eq. 8's
#: weight on the step; "fixed", a prescribed step length.
MODES = ("adaptive", "fixed")

#: Balance modes (``NmpcConfig.balance``): "static", the paper's constraint 4 (the CoM over
#: the support area); "dynamic", the capture point within reach of the next step instead
#: (``HorizonProblem._balance_rows``), eq. 8 on the capture point, lift-off by the controller.
BALANCE_MODES = ("static", "dynamic")
#: Eq. 8's h by balance mode (``NmpcConfig.weight_h``'s default): the paper's 500 on the CoM;
#: 50 on the capture point, which runs xd / omega (~9 cm at 0.3 m/s) ahead of the CoM, so
#: that the step is the paper's (h = 500 there gives shorter, slower steps: docs/results.md, D8).
WEIGHT_H = {"static": 500.0, "dynamic": 50.0}
#: The prediction's substeps per control period by balance mode (``NmpcConfig.substeps``'s
#: default; choice C8): dynamic balance lands with the foot moving back at a shallow angle,
#: where the landing impulse's friction ratio turns with the approach direction, so its
#: prediction takes 5 ms steps (docs/notes/nmpc_well_posedness.md, "The prediction's integrator").
SUBSTEPS = {"static": 2, "dynamic": 4}

#: Fixed mode's step L_fix by balance mode (``NmpcConfig.fixed_step_length``'s default): the
#: undisturbed adaptive walk's step in that mode, as SPEC asks of the baseline (static
#: 0.21-0.28 m, the paper's 0.24; dynamic 0.39-0.41 m: docs/results.md).
FIXED_STEP_LENGTH = {"static": 0.24, "dynamic": 0.40}
#: D7's k by (mode, balance) (``NmpcConfig.reach_weight``'s default): on in adaptive mode; in
#: fixed mode, whose w22 is constant, on only in dynamic balance, where without it the CoM
#: stops in the first single support (the swing then has no forward reason: docs/notes/
#: dynamic_balance.md), and off in static balance, the paper's fixed baseline (with D7 it
#: let the swing foot meet the ground: the same note).
REACH_WEIGHT = {("adaptive", "static"): 1.0, ("adaptive", "dynamic"): 1.0,
                ("fixed", "static"): 0.0, ("fixed", "dynamic"): 1.0}

#: The most state rows one predicted sample carries (``HorizonProblem._constraint_rows``): a
#: single-support sample once the swing ankle has passed the stance ankle, in fixed mode with
#: C52 on: torso 2, knees 4, CoM speed 1, hip band 2, balance 2, swing height 2, reach 1,
#: pace 1, C52 1, constraint 7 1, C16's corridor 1, C23's landing rows 3 + no hover 1 +
#: approach faces 2. (A double-support sample carries 11.) ``slsqp.max_rows`` bounds with it.
STATE_ROWS_MAX = 24


#: Fastest speed command accepted [m/s]: well past the speeds this controller walks (the
#: speed rows of docs/results.md); a faster command is a typo, not a gait it has.
MAX_DESIRED_SPEED = 1.0


#: The constraints ``NmpcConfig.soft_constraints`` may make soft (C53), each -> the names its
#: blocks start with after the phase (``HorizonProblem._constraint_rows``): the swing's shape
#: and landing rows, which no torque meets at the first samples from some reached states (at
#: the pass the swing still rises on its arc and arrives faster than C23's funnel allows).
SOFT_CONSTRAINTS = {
    "constraint 7": ("tip_rise min", "tip_rise max"),
    "landing speed": ("landing tip_vx max", "landing tip_vx min", "landing tip_vz min"),
    "landing approach": ("landing approach",),
    "no hover": ("no hover",),
}


@dataclasses.dataclass(frozen=True)
class NmpcConfig:
    """NMPC parameters (paper section IV defaults; deviations flagged).

    Attributes:
        dt: control period Delta t [s]. n_p, n_c: prediction / control horizons [steps]
            (n_p = 10 is deviation D4: the paper's 5 gives alternating long/short steps).
        substeps: integrator steps per dt in the prediction model; unset (None) is the
            balance mode's, ``SUBSTEPS[balance]`` (``prediction_substeps``): 2 in static
            balance, 4 in dynamic.
        integrator: the prediction's integrator, "euler" (semi-implicit, first order) or
            "midpoint" (explicit midpoint, second order, two dynamics calls per substep;
            choice C8).
        desired_speed: xd_CoM^d [m/s], in (0, ``MAX_DESIRED_SPEED``] (the speeds walked:
            docs/results.md).
        mode: "adaptive" (eq. 8) or "fixed" (constant w22, prescribed step length).
        balance: "static" (the paper's constraint 4: the CoM over the support area; eq. 8
            and the DSP's eq. 6 on the CoM) or "dynamic" (deviation D8: the capture point
            xi = x_CoM + xd_CoM / omega, omega = sqrt(g / z_CoM), stays between the rear
            ankle (the stance heel in SSP) and the reach of the next step, max_step_length +
            F_L ahead of the stance ankle; eq. 8 and eq. 6 act on xi, and the controller lifts
            the rear foot off once xi is liftoff_offset past the front ankle,
            ``NmpcController.lifts_off``). Dynamic needs the physical contact model: the
            feet's cones are what keeps the robot up there.
        fixed_w22_com_x: fixed mode's constant w22 is eq. 8's value at this CoM position
            ahead of the stance ankle [m] (choice C16; default the toe, F_L: as urgent
            throughout V = 2 as adaptive mode is at the edge of the support; 0 gives h e,
            with which the undisturbed fixed walk let the CoM run past the toe and fell).
        fixed_step_length: L_fix of fixed mode [m]; unset (None) is the balance mode's,
            ``FIXED_STEP_LENGTH[balance]`` (``fixed_step``): the undisturbed adaptive walk's
            step in that mode, as SPEC asks. In fixed mode the swing ankle may not pass
            L_fix, and once past the stance ankle it keeps above the corridor
            y_e >= h_m (1 - x_e / L_fix), so it lands at L_fix.
        max_step_length: SSP, the swing ankle stays within this distance ahead of the
            stance ankle [m] (deviation D3: after a longer step the next DSP cannot bring
            the CoM over the front foot within the hip-height band; docs/model_choices.md).
        w1_dsp, w2_dsp, w3_dsp: DSP weights (eq. 6).
        w11, w21, w31: SSP weights while the swing ankle is behind the stance ankle (V=1).
            w21 < 0 rewards swing height (deviation D1, paper: 0).
        w12, w32: SSP weights once it has passed it (V=2); w22 from eq. 8 with h, s.
        reach_weight: [-] V = 1: the solve's w22 (eq. 8 at the measured CoM; fixed mode's
            constant) times this on the swing ankle's signed distance behind the stance
            ankle, sum_i (x_b - x_e,i) [m] over the single-support samples (negative at
            samples predicted past it: the term rewards forward progress over the whole
            V = 1 horizon), so that eq. 8's urgency to provide a new support acts before the
            pass too (deviation D7; the paper's 0: V = 1 has no term for it). Unset (None)
            is ``REACH_WEIGHT[mode, balance]`` (``reach``): 1, but 0 in static fixed mode,
            the paper's baseline.
        weight_h [-], weight_s [m]: eq. 8's h and s; h unset (None) is the balance mode's,
            ``WEIGHT_H[balance]`` (``eq8_h``): the paper's 500 in static balance, 50 in dynamic (D8).
        torso_limit [rad], knee_min/knee_max [rad], hip_min/hip_max [m],
        swing_height_max h_m [m], torque_limit [N m]: constraint bounds (SPEC section 3).
        constraint_penalty: mu, the price of a unit of violation of a constraint row in the
            SQP's exact-penalty merit [per row unit] (the hard rows: held wherever they can be).
        soft_constraints: the families of ``SOFT_CONSTRAINTS`` that are soft (choice C53):
            each of their rows carries a slack in every QP, priced ``soft_price`` per unit
            (m/s) and sample, so a plan may break them where holding them costs more, and no
            state makes the QP infeasible through them; their violation is reported
            apart (``soft_violated_solves``). Empty: every row is hard.
        soft_price: that price [per m/s, per sample], at most ``constraint_penalty``.
        swing_height_backoff: the predicted swing height is held this far below h_m [m]
            (choice C17: between the 20 ms prediction samples and through prediction error
            the plant's foot rises above the predicted bound).
        torso_backoff: likewise for the torso angle [rad].
        hip_backoff: likewise, the predicted hip height is held this far inside
            [hip_min, hip_max] at both ends [m] (choice C17).
        swing_clearance [m], swing_clearance_width [m]: in SSP the swing ankle passes the
            stance ankle at least ``swing_clearance`` up: y_e >= c (1 - (x_e / w)^2)^2 while
            |x_e| < w, x_e from the stance ankle (choice C52; 0 turns the row off). Without
            it the plans pass the stance ankle millimetres up, the swing foot at 4 m/s, and
            with an accurate prediction the foot meets the ground mid-swing.
        rear_force_min: least normal force on every foot in contact [N] (deviation D2:
            the paper has no such constraint; without it the feet pull on the ground).
        stance_force_min: least normal force on the stance foot (SSP) / front foot (DSP)
            [N]: the CoP -T1 / F_n of a lightly loaded foot moves by x_cop dF_n / F_n under a
            prediction error dF_n, so the CoP rows need load to be robust over the hold.
        friction_margin: the predicted friction ratio is held below mu - this [-].
        cop_margin: the predicted CoP stays this far inside [heel, toe] [m].
        push_margin: D [N m]; over the intervals of the n_c moves (the first, the torque
            about to be held, which no later solve can correct, and the later ones) the
            stance/front foot's cone, with the floor rear_force_min (in DSP also the rear
            foot's friction faces), also holds under an unforeseen extra torque +-D on
            joint 1 (the push's input): the reactions F +- D dF/dtau_1, dF/dtau_1 at the
            measured state (``Predictor.push_response``). 0: off (choice C32).
        push_margin_every_move: the push-robust rows hold under every move, so the plan
            never counts on a later move it could not hold when its turn comes; false:
            under the first move only (the plan then can put off the acceleration to its
            later moves, solve after solve: the C32 ablation of docs/model_choices.md).
        push_margin_price: [cost units per N m] in DSP, when a push-robust row binds at the
            full-margin plan and that plan slows a CoM that is below the command, the
            controller also solves with the margin relaxed to ``push_margin_relaxed`` x
            push_margin (warm-started from the full-margin plan) and applies that plan when
            its cost plus this price times the margin given up is lower (choice C39: with
            the full margin under every move a slow CoM far behind the front ankle could
            not be accelerated, and low speed commands stalled in double support). 0: off,
            the full margin always.
        push_margin_relaxed: the relaxed margin's fraction of push_margin, in [0, 1) [-].
        estimate_push: the prediction holds the external torque on joint 1 estimated from
            the last control period's prediction error (``observer.PushObserver``; the
            estimate is logged either way), to the horizon's end or a predicted impact.
            Off by default (choice C33).
        landing_speed_max: predicted swing-ankle speed (each component) allowed at the
            ground [m/s]; the bound grows with height by ``landing_speed_slope``.
        landing_speed_slope: [1/s], so at height y_e the bound is max + slope y_e.
        approach_slope: [1/s]; SSP, V = 2: the impulse the landing foot would get if it
            struck now, P = L v_e (``dynamics.impact_impulse_maps``, L from the measured
            posture), lies in the friction cone: each face a . v_e <= slope y_e with a a
            unit row, so the foot approaches the ground in a direction it can land in
            (exact at the ground; a foot skimming the ground flat would slip when it lands).
        touchdown_speed_min [m/s], touchdown_height [m]: SSP, V = 2: below
            touchdown_height the swing ankle descends, yd_e <= -v_min (1 - y_e / height), so
            it touches down instead of hovering just above the ground while the CoM runs off
            the toe. Plans can park the foot at exactly this height, where the row allows
            yd_e = 0; a band up to h_m closes that (``docs/variants/no_hover_band_hm.toml``).
        predict_touchdown: from SSP the horizon crosses a predicted impact (issue 11):
            the landing is then constrained exactly where it happens (speed, impulse in the
            friction cone, the rear foot keeping contact) and the next DSP is predicted.
        liftoff_warm_start: at a lift-off the first solve starts from the DSP plan plus the
            rear foot's reaction as joint torques (J^T lambda), not the plain shifted plan
            (``NmpcController.liftoff_guess``): the released foot's load is carried on.
        solve_at_pass: the plant asks the controller again at the first plant step where
            the swing ankle has passed the stance ankle (V switches from 1 to 2; C6), not
            at the next control instant only, up to dt later (``NmpcController.replans``).
        pass_grace: [s] constraint 7 after the pass (V = 2: yd_e <= 0) holds at the samples
            at least this long after the swing ankle passed the stance ankle, the time since
            the pass read from the measured swing ankle as x_e / xd_e: at the pass the foot
            still rises on its arc for a few tens of ms whatever the torques (0: at every sample).
        position_smoothing [m], speed_smoothing [m/s]: eps of the smoothed |r| of the cost
            (choice C20).
        kernel: "compiled" (the prediction's substep loop in C++, ``biped5.kernel``,
            choice C36) or "python" (its reference: the same predictions to rounding, not
            bit for bit, and slower solves); "auto" (the default) becomes
            "compiled" where the install built it, else "python" with a warning.
        post_touchdown_move: after a predicted touchdown the torques get a move of their
            own, five more decision variables (choice C37, ``Predictor``); false: only the
            new stance ankle's torque (the model of logs made before C37).
        post_touchdown_torque_limit: with the post-touchdown move, rows hold the knee and hip
            torques it sums (a relabelled move plus its entries, which U's box does not bound)
            within ``torque_limit`` (C37); false: unbounded (logs made before the key).
        hip_ground_window: on terrain the hip band is measured from the ground's mean height
            over this window [m] centred under the hip (``Terrain.mean_height``): the ground
            under it, varying smoothly where a step's edge passes under the hip.
        edge_margin [m], edge_ramp [m], edge_lift [m]: on terrain with edges the swing rows
            read ``Terrain.swing_ground``: where a sole would cross an edge (widened by the
            margin) the ground is the edge's top plus the lift, joined by ramps, so the swing
            foot clears each edge and lands with its whole sole on one level; over a zone the
            lifted ground falls forward by ``edge_tilt`` [-], so that coming down there means
            moving on, out of the zone, where eq. 7 (V = 2, measured from the ground itself)
            draws the foot to.
    """

    dt: float = 0.02
    n_p: int = 10
    n_c: int = 3
    substeps: int | None = None
    integrator: str = "euler"
    desired_speed: float = 0.3
    mode: str = "adaptive"
    balance: str = "static"
    fixed_step_length: float | None = None
    fixed_w22_com_x: float = FOOT_LENGTH
    max_step_length: float = 0.42
    w1_dsp: float = 0.001
    w2_dsp: float = 1000.0
    w3_dsp: float = 300.0
    w11: float = 0.001
    w21: float = -1000.0
    w31: float = 100.0
    w12: float = 0.001
    w32: float = 100.0
    reach_weight: float | None = None
    weight_h: float | None = None
    weight_s: float = 0.05
    torso_limit: float = math.radians(3.0)
    knee_min: float = 0.1
    knee_max: float = 2.0
    hip_min: float = 0.68
    hip_max: float = 0.72
    swing_height_max: float = 0.1
    torque_limit: float = 270.0
    constraint_penalty: float = 1e5
    rear_force_min: float = 20.0
    stance_force_min: float = 120.0
    friction_margin: float = 0.1
    cop_margin: float = 0.01
    push_margin: float = 100.0
    push_margin_every_move: bool = True
    push_margin_price: float = 2.0
    push_margin_relaxed: float = 0.5
    estimate_push: bool = False
    landing_speed_max: float = 0.4
    landing_speed_slope: float = 30.0
    approach_slope: float = 30.0
    touchdown_speed_min: float = 0.1
    touchdown_height: float = 0.01
    predict_touchdown: bool = True
    liftoff_warm_start: bool = True
    solve_at_pass: bool = False
    pass_grace: float = 0.0
    position_smoothing: float = 0.005
    speed_smoothing: float = 0.01
    swing_height_backoff: float = 0.012
    torso_backoff: float = math.radians(0.3)
    swing_clearance: float = 0.0
    swing_clearance_width: float = 0.1
    hip_backoff: float = 0.001
    kernel: str = "auto"
    post_touchdown_move: bool = True
    post_touchdown_torque_limit: bool = True
    hip_ground_window: float = 0.3
    edge_margin: float = 0.0
    edge_ramp: float = 0.04
    edge_lift: float = 0.02
    edge_tilt: float = 0.15
    soft_constraints: tuple[str, ...] = ("constraint 7", "landing speed", "landing approach", "no hover")
    soft_price: float = 1e4

    def __post_init__(self) -> None:
        require(self.balance in BALANCE_MODES, f"balance must be 'static' or 'dynamic', got {self.balance!r}")
        require(self.weight_h is None or (is_finite_number(self.weight_h) and self.weight_h > 0),
                f"weight_h must be a finite number > 0 (or unset: the balance mode's), got {self.weight_h!r}")
        for name in ("dt", "weight_s", "swing_height_max",
                     "torque_limit", "constraint_penalty", "torso_limit",
                     "max_step_length"):
            value = getattr(self, name)
            require(is_finite_number(value) and value > 0,
                 f"{name} must be a finite number > 0, got {value!r}")
        require(self.dt <= 0.1, f"dt must be in (0, 0.1] s, got {self.dt}")
        require(is_finite_number(self.soft_price) and 0 < self.soft_price <= self.constraint_penalty,
                f"soft_price must be in (0, constraint_penalty = {self.constraint_penalty:g}], got {self.soft_price!r}")
        if isinstance(self.soft_constraints, list):
            object.__setattr__(self, "soft_constraints", tuple(self.soft_constraints))
        require(isinstance(self.soft_constraints, tuple) and all(
                    isinstance(name, str) and name in SOFT_CONSTRAINTS for name in self.soft_constraints),
                f"soft_constraints must be a list of {', '.join(map(repr, SOFT_CONSTRAINTS))}, "
                f"got {self.soft_constraints!r}")
        require(is_finite_number(self.desired_speed) and 0 < self.desired_speed <= MAX_DESIRED_SPEED,
                f"desired_speed must be in (0, {MAX_DESIRED_SPEED:g}] m/s, got {self.desired_speed!r}")
        for name in ("n_p", "n_c"):
            value = getattr(self, name)
            require(is_integer(value) and 1 <= value <= 200, f"{name} must be an integer in [1, 200], got {value!r}")
        require(self.substeps is None or (is_integer(self.substeps) and 1 <= self.substeps <= 200),
                f"substeps must be an integer in [1, 200] (or unset: the balance mode's), got {self.substeps!r}")
        require(self.n_c <= self.n_p, f"n_c ({self.n_c}) must be <= n_p ({self.n_p})")
        require(self.integrator in INTEGRATORS, f"integrator must be one of {', '.join(INTEGRATORS)}, "
                f"got {self.integrator!r}")
        require(self.mode in MODES, f"mode must be 'adaptive' or 'fixed', got {self.mode!r}")
        object.__setattr__(self, "kernel", resolve_kernel(self.kernel))  # what the run uses, and its log records
        for name in ("w1_dsp", "w2_dsp", "w3_dsp", "w11", "w21", "w31", "w12", "w32"):
            value = getattr(self, name)
            require(is_finite_number(value), f"{name} must be finite, got {value!r}")
        require(0 < self.knee_min < self.knee_max, f"need 0 < knee_min < knee_max, got {self.knee_min}, {self.knee_max}")
        require(math.isfinite(self.swing_height_backoff) and 0 <= self.swing_height_backoff < self.swing_height_max,
             f"swing_height_backoff must be in [0, swing_height_max) m, got {self.swing_height_backoff}")
        require(math.isfinite(self.torso_backoff) and 0 <= self.torso_backoff < self.torso_limit,
             f"torso_backoff must be in [0, torso_limit) rad, got {self.torso_backoff}")
        limit = self.swing_height_max - self.swing_height_backoff
        require(is_finite_number(self.swing_clearance) and 0 <= self.swing_clearance < limit,
                f"swing_clearance must be in [0, {limit:g}) m (below the backed-off swing cap), "
                f"got {self.swing_clearance!r}")
        require(is_finite_number(self.swing_clearance_width) and 0 < self.swing_clearance_width <= 1,
                f"swing_clearance_width must be in (0, 1] m, got {self.swing_clearance_width!r}")
        require(0 < self.hip_min < self.hip_max, f"need 0 < hip_min < hip_max, got {self.hip_min}, {self.hip_max}")
        require(is_finite_number(self.hip_backoff) and 0 <= 2 * self.hip_backoff < self.hip_max - self.hip_min,
                f"hip_backoff must be in [0, (hip_max - hip_min) / 2) m, got {self.hip_backoff!r}")
        require(is_finite_number(self.fixed_w22_com_x) and self.fixed_w22_com_x >= 0,
                f"fixed_w22_com_x must be a finite number >= 0 m, got {self.fixed_w22_com_x!r}")
        require(is_finite_number(self.rear_force_min) and self.rear_force_min >= 0,
             f"rear_force_min must be a finite number >= 0 N, got {self.rear_force_min!r}")
        require(is_finite_number(self.stance_force_min) and self.stance_force_min >= 0,
             f"stance_force_min must be a finite number >= 0 N, got {self.stance_force_min!r}")
        require(is_finite_number(self.friction_margin) and self.friction_margin >= 0,
                f"friction_margin must be a finite number >= 0, got {self.friction_margin!r}")
        require(is_finite_number(self.push_margin) and 0 <= self.push_margin <= 1000,
                f"push_margin must be in [0, 1000] N m, got {self.push_margin!r}")
        require(self.reach_weight is None or (is_finite_number(self.reach_weight) and self.reach_weight >= 0),
                f"reach_weight must be a finite number >= 0 (or unset: the mode's), got {self.reach_weight!r}")
        require(self.fixed_step_length is None
                or (is_finite_number(self.fixed_step_length) and self.fixed_step_length > 0),
                f"fixed_step_length must be a finite number > 0 m (or unset: the balance mode's), "
                f"got {self.fixed_step_length!r}")
        require(is_finite_number(self.push_margin_price) and self.push_margin_price >= 0,
                f"push_margin_price must be a finite number >= 0 per N m, got {self.push_margin_price!r}")
        require(is_finite_number(self.push_margin_relaxed) and 0 <= self.push_margin_relaxed < 1,
                f"push_margin_relaxed must be in [0, 1), got {self.push_margin_relaxed!r}")
        require(is_finite_number(self.pass_grace) and 0 <= self.pass_grace <= 0.5,
                f"pass_grace must be in [0, 0.5] s, got {self.pass_grace!r}")
        require(is_finite_number(self.cop_margin) and self.cop_margin >= 0,
                f"cop_margin must be a finite number >= 0 m, got {self.cop_margin!r}")
        for name in ("predict_touchdown", "estimate_push", "push_margin_every_move", "liftoff_warm_start",
                     "solve_at_pass", "post_touchdown_move", "post_touchdown_torque_limit"):
            require(isinstance(getattr(self, name), bool), f"{name} must be true or false, got {getattr(self, name)!r}")
        for name in ("landing_speed_max", "landing_speed_slope", "position_smoothing", "speed_smoothing",
                     "approach_slope", "touchdown_speed_min", "touchdown_height"):
            value = getattr(self, name)
            require(is_finite_number(value) and value > 0, f"{name} must be a finite number > 0, got {value!r}")
        for name in ("hip_ground_window", "edge_ramp"):
            require(is_finite_number(getattr(self, name)) and 0 < getattr(self, name) <= 2,
                    f"{name} must be in (0, 2] m, got {getattr(self, name)!r}")
        for name in ("edge_margin", "edge_lift", "edge_tilt"):
            require(is_finite_number(getattr(self, name)) and 0 <= getattr(self, name) <= 0.5,
                    f"{name} must be in [0, 0.5] m, got {getattr(self, name)!r}")
        for name in ("knee_min", "knee_max", "hip_min", "hip_max"):
            value = getattr(self, name)
            require(is_finite_number(value), f"{name} must be a finite number, got {value!r}")

    def check_against(self, plant: PlantConfig) -> None:
        """Raise a ConfigError if a margin does not fit the plant's foot or ground: the
        friction margin below its mu, the CoP margin below half its sole, fixed mode's CoM
        position on its sole, dynamic balance on pinned ankles (the ideal contact model ends a
        run whose CoM leaves the support area: the paper's rule, which dynamic balance drops)."""
        require(self.friction_margin < plant.friction_coefficient,
                f"friction_margin must be in [0, {plant.friction_coefficient}) (the plant's friction_coefficient), "
                f"got {self.friction_margin!r}")
        require(self.cop_margin < plant.foot_length / 2,
                f"cop_margin must be in [0, {plant.foot_length / 2}) m (half the plant's foot_length), "
                f"got {self.cop_margin!r}")
        require(self.fixed_w22_com_x <= plant.foot_length,
                f"fixed_w22_com_x must be in [0, {plant.foot_length}] m (the plant's foot_length), "
                f"got {self.fixed_w22_com_x!r}")
        require(self.balance == "static" or plant.contact == "physical",
                f"balance 'dynamic' needs contact 'physical' (the plant's), got contact {plant.contact!r}")

    @property
    def n_u(self) -> int:
        """Decision variables (``prediction.decision_size``)."""
        return decision_size(self.n_c, self.post_touchdown_move)

    @property
    def grades_push_margin(self) -> bool:
        """Whether DSP solves also try the relaxed push margin (C39)."""
        return self.push_margin > 0 and self.push_margin_price > 0

    @property
    def push_robust_moves(self) -> int:
        """How many moves, from the first, the push-robust rows hold under (C32)."""
        return self.n_c if self.push_margin_every_move else 1

    def w22(self, com_x: float, foot_length: float = FOOT_LENGTH) -> float:
        """Eq. (8) as printed, h exp((F_L + s) / (F_L + s - x_CoM)) [1/m], at most the
        constraint penalty mu (D9); x_CoM from the stance ankle [m] (h e at x_CoM = 0; dynamic
        balance passes the capture point), F_L = foot_length [m] (the plant's,
        ``PlantConfig.foot_length``). Fixed mode: the constant eq. (8) at fixed_w22_com_x.

        Eq. 8 has a pole at x_CoM = F_L + s. A metre of swing height (or reach, D7) at one
        sample weighs w22 in the merit, a unit of constraint violation mu: above mu the
        urgency would buy its landing with violated rows, and the QP, whose objective is
        scaled by SLACK_PRICE / mu, would carry weights up to 1e20 (the capture point passes
        the pole after a push)."""
        if self.mode == "fixed":
            com_x = self.fixed_w22_com_x
        cap = self.constraint_penalty
        denominator = foot_length + self.weight_s - com_x
        if denominator <= 0 or (foot_length + self.weight_s) / denominator >= math.log(cap / self.eq8_h):
            return cap
        return self.eq8_h * math.exp((foot_length + self.weight_s) / denominator)

    @property
    def balance_output(self) -> str:
        """The output the balance rows and the DSP's eq. 6 hold: the CoM's x (static) or the
        capture point's (dynamic)."""
        return "capture_x" if self.balance == "dynamic" else "com_x"

    @property
    def prediction_substeps(self) -> int:
        """The prediction's substeps per dt: ``substeps``, or the balance mode's if unset."""
        return SUBSTEPS[self.balance] if self.substeps is None else self.substeps

    @property
    def fixed_step(self) -> float:
        """Fixed mode's L_fix [m]: ``fixed_step_length``, or the balance mode's if unset."""
        return FIXED_STEP_LENGTH[self.balance] if self.fixed_step_length is None else self.fixed_step_length

    @property
    def reach(self) -> float:
        """D7's k [-]: ``reach_weight``, or the mode's and balance mode's if unset."""
        return REACH_WEIGHT[self.mode, self.balance] if self.reach_weight is None else self.reach_weight

    @property
    def eq8_h(self) -> float:
        """Eq. 8's h [-] the controller uses: ``weight_h``, or the balance mode's if unset."""
        return WEIGHT_H[self.balance] if self.weight_h is None else self.weight_h


#: Rows of the output vector evaluated at every predicted state.
OUTPUTS = ("com_x", "com_vx", "hip_z", "tip_x", "tip_z", "tip_vx", "tip_vz", "torso", "knee1", "knee2", "hip_x",
           "tip_ground_z", "tip_rise", "tip_cap_z", "capture_x")
O = {name: k for k, name in enumerate(OUTPUTS)}


def capture_point(com, com_velocity):
    """The capture point xi = x + xd / omega [m], omega = sqrt(g / z) [1/s] (the linear
    inverted pendulum's), of the CoM at ``com`` (..., 2) = (x, z) [m] from the stance ankle,
    moving at ``com_velocity`` (..., 2) [m/s]: where the CoP must be for the CoM to come to
    rest over it; NaN for a CoM at or below the ankle's height, which only a diverged trial plan
    predicts (its evaluation is then not finite, and the SQP rejects it)."""
    com, com_velocity = np.asarray(com), np.asarray(com_velocity)
    with np.errstate(invalid="ignore"):
        return com[..., 0] + com_velocity[..., 0] * np.sqrt(com[..., 1] / GRAVITY)


@dataclasses.dataclass(frozen=True)
class Evaluation:
    """Cost pieces and constraints at U (flattened, n_u entries), with derivatives.

    cost(U) = sum(quad_weight * U^2) + linear + sum(abs_weight * huber(abs_residual)), where
    huber(r) = sqrt(r^2 + eps^2) - eps (eps = ``abs_smoothing`` per row) is the smoothed
    |r| of eqs. 6-7 (choice C20: a smooth cost needs no epigraph slacks in the QP).
    Constraints: constraint <= 0 (rows, each in its own unit; contact rows are forces
    divided by the robot's weight).
    """

    U: np.ndarray
    quad_weight: np.ndarray
    linear: float
    linear_grad: np.ndarray | None
    abs_residual: np.ndarray
    abs_jac: np.ndarray | None
    abs_weight: np.ndarray
    abs_smoothing: np.ndarray
    constraint: np.ndarray
    constraint_jac: np.ndarray | None
    outputs: np.ndarray  # (n_p, len(OUTPUTS)) predicted outputs
    push_rows: slice  # the push-robust rows (C32) in ``constraint``
    blocks: tuple = ()  # (name, start, stop) of each constraint block in ``constraint``
    soft: np.ndarray | None = None  # rows priced at soft_price instead of mu (None: none)

    def push_margin_binds(self, tolerance: float = 1e-4) -> bool:
        """Whether a push-robust row is active (within ``tolerance`` of its bound, in its
        unit) or violated here: if none is, a smaller margin leaves this point's active set,
        hence its optimality, unchanged (C39)."""
        rows = self.constraint[self.push_rows]
        return bool(rows.size and rows.max() > -tolerance)

    def _huber(self):
        root = np.sqrt(self.abs_residual**2 + self.abs_smoothing**2)
        return root - self.abs_smoothing, self.abs_residual / root, self.abs_smoothing**2 / root**3

    def cost(self) -> float:
        return float(self.quad_weight @ self.U**2 + self.linear + self.abs_weight @ self._huber()[0])

    def cost_gradient(self) -> np.ndarray:
        """d cost / dU (n_u,)."""
        slope = self._huber()[1]
        return 2 * self.quad_weight * self.U + self.linear_grad + self.abs_jac.T @ (self.abs_weight * slope)

    def cost_hessian(self) -> np.ndarray:
        """Gauss-Newton Hessian of the cost (n_u, n_u): the exact torque term plus
        J^T diag(w huber'') J (the residuals' own curvature is dropped): positive semidefinite."""
        curvature = self.abs_weight * self._huber()[2]
        return np.diag(2 * self.quad_weight) + (self.abs_jac.T * curvature) @ self.abs_jac

    @property
    def hard_constraint(self) -> np.ndarray:
        """The rows that are constraints (the soft rows, priced, left out)."""
        return self.constraint if self.soft is None else self.constraint[~self.soft]

    def violation(self) -> float:
        """The largest violation of a hard row (0 if none) [its unit: m, rad, m/s, N m;
        contact rows in 1 % of the weight]."""
        return float(max(0.0, self.hard_constraint.max(initial=0.0)))

    def soft_violation(self) -> float:
        """The largest violation of a soft row (0 if none) [m/s]."""
        if self.soft is None:
            return 0.0
        return float(max(0.0, self.constraint[self.soft].max(initial=0.0)))

    def _largest(self, soft: bool) -> str:
        """The block of the largest hard (soft) row if it is violated, else ""."""
        if (self.soft_violation() if soft else self.violation()) == 0.0:
            return ""
        mask = np.zeros(self.constraint.size, dtype=bool) if self.soft is None else self.soft
        row = int(np.argmax(np.where(mask == soft, self.constraint, -np.inf)))
        return next(name for name, start, stop in self.blocks if start <= row < stop)

    def most_violated(self) -> str:
        """The name of the constraint block that holds the largest hard row, if that row is
        violated (> 0; e.g. "DSP hip_z min", the hip band after a predicted touchdown), else ""."""
        return self._largest(soft=False)

    def most_violated_soft(self) -> str:
        """The same over the soft rows (e.g. "SSP tip_rise max", constraint 7 after the pass)."""
        return self._largest(soft=True)


class HorizonProblem:
    """One NMPC problem: the measured state fixes phase, V, w22 and the prediction start.

    Args:
        biped: the controller's model.
        config: the NMPC's settings.
        plant: the feet and the ground as the plant has them (``PlantConfig``): the foot
            length F_L, the friction coefficient mu, the lift-off offset dx and the impact
            duration are read from it, so the controller plans with the plant's own.
        predictor: the prediction model (default: one made from ``config``).
    """

    def __init__(self, biped: Biped, config: NmpcConfig, plant: PlantConfig = PlantConfig(),
                 predictor: Predictor | None = None) -> None:
        config.check_against(plant)
        self.biped, self.config, self.plant = biped, config, plant
        self.predictor = predictor or Predictor(biped, config.dt, config.n_p, config.n_c, config.prediction_substeps,
                                                kernel=config.kernel, post_touchdown_move=config.post_touchdown_move,
                                                integrator=config.integrator)
        self.state: PlantState | None = None
        self.n_u = self.predictor.n_u  # 5 n_c moves + the post-touchdown move (C37)
        # [N], the unit of the contact rows: 1 % of the weight, so that in the elastic QP a
        # violation of the contact cone (a fall in the plant) costs 100 times one of a state row
        self.weight = 0.01 * biped.total_mass * GRAVITY

    def set_state(self, state: PlantState, disturbance: np.ndarray | None = None) -> None:
        """Measure: phase, V (swing ankle behind or past the stance ankle), w22 (eq. 8);
        ``disturbance``: the estimated external generalized torque (5,) [N m] the
        prediction holds (``observer``), or None."""
        self.state = state
        kin = self.biped.kinematics(state.q, state.v)
        self.swing_passed = bool(kin.swing_ankle[0] >= 0)  # V = 2
        # [s] since the swing ankle passed the stance ankle, to first order (inf: not moving forward)
        self.since_pass = (float(kin.swing_ankle[0] / kin.swing_ankle_velocity[0])
                           if self.swing_passed and kin.swing_ankle_velocity[0] > 0 else math.inf)
        balance_x = float(capture_point(kin.com, kin.com_velocity)) if self.config.balance == "dynamic" else kin.com[0]
        self.w22 = self.config.w22(balance_x, self.plant.foot_length)
        # the swing ankle's reach: the step limit, ending before an edge's landing zone it
        # could not get past (``Terrain.reachable_step``), and never behind the swing ankle
        # (C51: a foot past it would be pulled back as it lands, and slip)
        cfg = self.config
        limit = cfg.fixed_step if cfg.mode == "fixed" else cfg.max_step_length
        self.step_limit = self.plant.terrain.reachable_step(state.stance_ankle_x, limit, self.plant.foot_length,
                                                            cfg.edge_margin, cfg.edge_ramp)
        if state.phase == Phase.SSP:
            self.step_limit = max(self.step_limit, float(kin.swing_ankle[0]))
        self.approach_rows = None
        self.disturbance = disturbance
        # (d qdd, d reactions) / d tau_1 here: the push-robust rows' and the observer's
        self.push_response = self.predictor.push_response(state.phase, state.q, state.v, state.rear_anchor)
        if self.lands:  # faces of the landing impulse's friction cone, P = L v_e, as rows on v_e
            landing, _ = dynamics.impact_impulse_maps(self.biped, state.q)
            # across the ground under the swing ankle now (where it will land, to first order)
            swing_x = state.stance_ankle_x + kin.swing_ankle[0]
            landing = in_ground_frame(landing, self.plant.terrain.slope(swing_x))
            mu = self.plant.friction_coefficient - self.config.friction_margin
            faces = np.array([landing[0] - mu * landing[1], -landing[0] - mu * landing[1]])
            self.approach_rows = faces / np.linalg.norm(faces, axis=1, keepdims=True)

    @property
    def places_foot(self) -> bool:
        """Fixed mode, V = 2: a landing corridor puts the swing ankle down at L_fix."""
        return self.config.mode == "fixed" and self.state.phase == Phase.SSP and self.swing_passed

    @property
    def lands(self) -> bool:
        """SSP, V = 2: the gentle-touchdown rows apply."""
        return self.state.phase == Phase.SSP and self.swing_passed

    def outputs(self, q: np.ndarray, v: np.ndarray, derivatives: bool):
        """Output vectors (OUTPUTS) at N states q, v (N, 5), and their Jacobians w.r.t. q and
        v (N, 14, 5) each (closed-form chain kinematics, vectorised over the states), tip_z,
        tip_ground_z, tip_cap_z and hip_z from the stance ankle, tip_rise the world vertical speed
        (``evaluate`` makes them heights above the ground and the rate of the swing ankle's),
        capture_x the capture point (``capture_point``) from the stance ankle."""
        chain = self.predictor.chain
        points = chain.evaluate(q, v, None, derivatives)
        com, hip, tip = chain.index("com"), chain.index("hip"), chain.index("swing_ankle")
        theta = q @ THETA_FROM_Q.T
        Y = np.column_stack((points.position[:, com, 0], points.velocity[:, com, 0], points.position[:, hip, 1],
                             points.position[:, tip, 0], points.position[:, tip, 1],
                             points.velocity[:, tip, 0], points.velocity[:, tip, 1],
                             theta[:, 2], theta[:, 0] - theta[:, 1], theta[:, 4] - theta[:, 3],
                             points.position[:, hip, 0], points.position[:, tip, 1], points.velocity[:, tip, 1],
                             points.position[:, tip, 1],
                             capture_point(points.position[:, com], points.velocity[:, com])))
        if not derivatives:
            return Y, None, None
        n = q.shape[0]
        dq, dv = np.zeros((n, len(OUTPUTS), 5)), np.zeros((n, len(OUTPUTS), 5))
        dq[:, 0] = points.position_dq[:, com, 0]
        dq[:, 1], dv[:, 1] = points.velocity_dq[:, com, 0], points.velocity_dv[:, com, 0]
        dq[:, 2] = points.position_dq[:, hip, 1]
        dq[:, 3:5] = points.position_dq[:, tip]
        dq[:, 5:7], dv[:, 5:7] = points.velocity_dq[:, tip], points.velocity_dv[:, tip]
        dq[:, 7] = THETA_FROM_Q[2]
        dq[:, 8] = THETA_FROM_Q[0] - THETA_FROM_Q[1]
        dq[:, 9] = THETA_FROM_Q[4] - THETA_FROM_Q[3]
        dq[:, 10] = points.position_dq[:, hip, 0]
        dq[:, 11] = points.position_dq[:, tip, 1]
        dq[:, 12], dv[:, 12] = points.velocity_dq[:, tip, 1], points.velocity_dv[:, tip, 1]
        dq[:, 13] = points.position_dq[:, tip, 1]
        # xi = x + xd sqrt(z / g): d xi = dx + sqrt(z / g) d xd + xd / (2 sqrt(z g)) dz
        z, speed = points.position[:, com, 1], points.velocity[:, com, 0]
        with np.errstate(invalid="ignore", divide="ignore"):  # z <= 0: NaN, as capture_point
            root = np.sqrt(z / GRAVITY)[:, None]
            dq[:, 14] = (dq[:, 0] + root * dq[:, 1]
                         + (speed / (2 * np.sqrt(z * GRAVITY)))[:, None] * points.position_dq[:, com, 1])
        dv[:, 14] = root * dv[:, 1]
        return Y, dq, dv

    def evaluate(self, U: np.ndarray, derivatives: bool = True) -> Evaluation:
        """Cost pieces and constraints at U (n_u,) [N m].

        Each predicted sample is costed and constrained by the phase it is predicted in:
        from SSP, the samples after a predicted touchdown are the next DSP (issue 11).
        """
        cfg, state = self.config, self.state
        U = np.asarray(U, float)
        terrain = self.plant.terrain
        rollout = self.predictor.rollout(state.phase, state.q, state.v, U, state.rear_anchor, derivatives,
                                         cfg.predict_touchdown, self.disturbance, stance_ankle_x=state.stance_ankle_x,
                                         terrain=terrain)
        Y, dq, dv = self.outputs(rollout.q, rollout.v, derivatives)
        ssp = rollout.phase == Phase.SSP
        # the swing ankle's heights (the SSP samples are all before a predicted touchdown, on
        # the measured stance ankle), each above its ground: tip_z (y_e) above the swing rows'
        # ground (lifted over the edges' landing zones, ``Terrain.swing_ground``), tip_cap_z
        # above the cap's (the edges' tops over their zones), tip_ground_z above the ground itself
        x_b, base = state.stance_ankle_x, terrain.height(state.stance_ankle_x)
        x_w = x_b + Y[ssp, O["tip_x"]]
        cap, cap_slope, cap_curvature = terrain.cap_ground(x_w, self.plant.foot_length, cfg.edge_margin,
                                                           cfg.edge_ramp)
        grounds = {"tip_z": terrain.swing_ground(x_w, self.plant.foot_length, cfg.edge_margin, cfg.edge_ramp,
                                                 cfg.edge_lift, cfg.edge_tilt)[:2],
                   "tip_cap_z": (cap, cap_slope), "tip_ground_z": (terrain.height(x_w), terrain.slope(x_w))}
        for name, (ground, slope) in grounds.items():
            Y[ssp, O[name]] += base - ground
            if derivatives:
                dq[ssp, O[name]] -= slope[:, None] * dq[ssp, O["tip_x"]]
        dY = (np.einsum("nyj,nju->nyu", dq, rollout.dq_dU) + np.einsum("nyj,nju->nyu", dv, rollout.dv_dU)
              if derivatives else None)
        if np.any(cap_slope):  # tip_rise, constraint 7's rate of tip_cap_z: yd_e - G'(x_e) xd_e
            vx = Y[ssp, O["tip_vx"]]
            Y[ssp, O["tip_rise"]] -= cap_slope * vx
            if derivatives:
                dY[ssp, O["tip_rise"]] -= (cap_slope[:, None] * dY[ssp, O["tip_vx"]]
                                           + (cap_curvature * vx)[:, None] * dY[ssp, O["tip_x"]])
        if not terrain.is_flat:
            self._hip_above_ground(Y, dY, rollout, ssp)
        rows = []
        for phase, mask in ((Phase.SSP, ssp), (Phase.DSP, ~ssp)):
            if mask.any():
                rows += [(f"{phase.name} {name}", value, jac) for name, value, jac
                         in self._constraint_rows(Y[mask], dY[mask] if derivatives else None, phase)]
        first_contact = len(rows)
        contact, robust = self._contact_rows(U, rollout)
        rows += contact
        if rollout.impact is not None:
            rows += self._impact_rows(rollout)
            if cfg.post_touchdown_move and cfg.post_touchdown_torque_limit:
                rows += self._torque_rows_after_impact(U, rollout.impact, derivatives)
        constraint = np.concatenate([r[1] for r in rows])
        constraint_jac = np.vstack([r[2] for r in rows]) if derivatives else None
        offsets = np.cumsum([0] + [r[1].size for r in rows])  # of each block in ``constraint``
        push_rows = slice(int(offsets[first_contact + robust.start]), int(offsets[first_contact + robust.stop]))
        blocks = tuple((r[0], int(offsets[k]), int(offsets[k + 1])) for k, r in enumerate(rows))
        soft = None
        if cfg.soft_constraints:
            soft = np.zeros(constraint.size, dtype=bool)
            kinds = tuple(kind for family in cfg.soft_constraints for kind in SOFT_CONSTRAINTS[family])
            for name, start, stop in blocks:
                soft[start:stop] = name.startswith(("SSP ", "DSP ")) and name[4:].startswith(kinds)
        return self._cost(U, Y, dY, ssp, constraint, constraint_jac, push_rows, blocks, soft)

    def _hip_above_ground(self, Y, dY, rollout, ssp) -> None:
        """Make hip_z (from the stance ankle) the hip's height above the ground's mean under
        it (``hip_ground_window``), in place. After a predicted touchdown the samples stand
        on the landing foot, whose world x moves with U."""
        terrain, x_b = self.plant.terrain, self.state.stance_ankle_x
        n = Y.shape[0]
        x_s, x_s_dU = np.full(n, x_b), np.zeros((n, self.n_u))
        if rollout.impact is not None:
            x_s[~ssp] += rollout.impact.landing[0]
            if dY is not None:
                x_s_dU[~ssp] = rollout.impact.landing_dU[0]
        mean, mean_dx = terrain.mean_height(x_s + Y[:, O["hip_x"]], self.config.hip_ground_window)
        Y[:, O["hip_z"]] += terrain.height(x_s) - mean
        if dY is not None:
            dY[:, O["hip_z"]] += (terrain.slope(x_s)[:, None] * x_s_dU
                                  - mean_dx[:, None] * (x_s_dU + dY[:, O["hip_x"]]))

    def _impact_rows(self, rollout):
        """At a predicted touchdown (issue 9's gentle landing, exact where it happens):
        landing speed components <= landing_speed_max; the landing impulse inside the
        friction cone (with the margin); the old stance foot's impulse over the impact,
        P_rear + F_pre tau, pushing and inside the cone (it stays down: the DSP follows);
        the step no longer than the step limit. Impulses in units of m x 1 cm/s."""
        cfg, impact = self.config, rollout.impact
        d = impact.landing_dU is not None
        unit = 0.01 * self.biped.total_mass  # [kg] x 1 cm/s: contact rows weigh 100 times more (see weight)
        mu = self.plant.friction_coefficient - cfg.friction_margin
        pre = self.plant.impact_duration * rollout.contact_force[impact.substep, :2]
        rear = impact.rear_impulse + pre
        rear_dU = (impact.rear_impulse_dU + self.plant.impact_duration * rollout.contact_force_dU[impact.substep, :2]
                   if d else None)
        v, v_dU = impact.landing_velocity, impact.landing_velocity_dU
        # the impulses across the ground under each foot (the landing foot's, the old stance foot's)
        terrain, x_b = self.plant.terrain, self.state.stance_ankle_x
        landing_slope, stance_slope = terrain.slope(x_b + impact.landing[0]), terrain.slope(x_b)
        P, P_dU = in_ground_frame(impact.landing_impulse, landing_slope), impact.landing_impulse_dU
        rear = in_ground_frame(rear, stance_slope)
        if d:
            P_dU, rear_dU = in_ground_frame(P_dU, landing_slope), in_ground_frame(rear_dU, stance_slope)

        def row(name, value, jac):
            return f"touchdown {name}", np.atleast_1d(value), (np.atleast_2d(jac) if d else None)

        rows = [row("landing vx max", v[0] - cfg.landing_speed_max, v_dU[0] if d else None),
                row("landing vx min", -v[0] - cfg.landing_speed_max, -v_dU[0] if d else None),
                row("landing vz min", -v[1] - cfg.landing_speed_max, -v_dU[1] if d else None),
                row("step limit", impact.landing[0] - self.step_limit, impact.landing_dU[0] if d else None)]
        for foot, impulse, jac in (("landing", P, P_dU), ("rear", rear, rear_dU)):
            for sign, way in ((1.0, "forward"), (-1.0, "backward")):
                rows.append(row(f"{foot} impulse friction {way}", (sign * impulse[0] - mu * impulse[1]) / unit,
                                (sign * jac[0] - mu * jac[1]) / unit if d else None))
        return rows

    def _torque_rows_after_impact(self, U, impact, derivatives: bool):
        """|tau_j| <= torque_limit for the knee and hip torques (j = 1..4; tau_0 is an entry of
        U, in its box) of every move acting after a predicted touchdown: each sums a
        relabelled move and the post-touchdown move's entry (C37), which U's box does not
        bound. In N m: a violation of 1 N m costs as much as 1 m of a state row."""
        maps = self.predictor.torque_maps_after(impact)[:, 1:].reshape(-1, self.n_u)
        tau, limit = maps @ U, self.config.torque_limit
        return [("torque after touchdown max", tau - limit, maps if derivatives else None),
                ("torque after touchdown min", -tau - limit, -maps if derivatives else None)]

    def _contact_rows(self, U, rollout):
        """The contact wrench cone at every substep (issue 9), in units of 1 % of the weight:
        normal force >= rear_force_min on each foot in contact (stance_force_min on the
        stance/front foot), |F_t| <= (mu - margin) F_n, and the stance foot's CoP -T1 / F_n
        within [cop_margin, F_L - cop_margin]; and the push-robust rows (``push_margin``).
        Returns the list of (name, values, jacobian) row blocks and the slice of it that
        holds the push-robust ones."""
        cfg = self.config
        d = rollout.contact_force_dU is not None
        F, W = rollout.contact_force, self.weight
        dF = rollout.contact_force_dU if d else None
        mu = self.plant.friction_coefficient - cfg.friction_margin
        T1, dT1 = rollout.ankle_torque, rollout.ankle_torque_dU
        dsp = rollout.force_phase == Phase.DSP
        low, high = cfg.cop_margin, self.plant.foot_length - cfg.cop_margin

        def foot(name, F, dF, floor, T1=None, dT1=None):
            """Rows of one foot (``name`` in the rows' names) from its reactions F (n, 2)
            (x, normal), dF (n, 2, n_u): the normal force floor (none if ``floor`` is None),
            the two friction faces and, with T1, the CoP."""
            rows = [] if floor is None else [(f"{name} normal force min", (floor - F[:, 1]) / W,
                                              -dF[:, 1] / W if d else None)]
            rows += [(f"{name} friction forward", (F[:, 0] - mu * F[:, 1]) / W,
                      (dF[:, 0] - mu * dF[:, 1]) / W if d else None),
                     (f"{name} friction backward", (-F[:, 0] - mu * F[:, 1]) / W,
                      (-dF[:, 0] - mu * dF[:, 1]) / W if d else None)]
            if T1 is not None:
                rows += [(f"{name} CoP heel", (T1 + low * F[:, 1]) / W, (dT1 + low * dF[:, 1]) / W if d else None),
                         (f"{name} CoP toe", (-T1 - high * F[:, 1]) / W, (-dT1 - high * dF[:, 1]) / W if d else None)]
            return rows

        # each foot's reactions across the ground under it (on flat ground, and on steps, as they are)
        front_slope, rear_slope = self._ground_slopes(rollout)
        F = np.concatenate((in_ground_frame(F[:, :2], front_slope), in_ground_frame(F[:, 2:], rear_slope)), axis=1)
        if d:
            dF = np.concatenate((in_ground_frame(dF[:, :2], front_slope), in_ground_frame(dF[:, 2:], rear_slope)),
                                axis=1)
        rows = foot("stance", F[:, :2], dF[:, :2] if d else None, cfg.stance_force_min, T1, dT1)
        first_robust = len(rows)
        if cfg.push_margin > 0:  # the held moves' samples, in the measured phase
            held = np.flatnonzero(rollout.force_phase[:cfg.push_robust_moves * self.predictor.substeps]
                                  == self.state.phase)
            response = self.push_response[1]
            response = np.concatenate((in_ground_frame(response[:2], front_slope[0]),
                                       in_ground_frame(response[2:], rear_slope[0])))
            for sign in (1.0, -1.0):
                pushed = F[held] + sign * cfg.push_margin * response
                rows += foot(f"pushed {'+' if sign > 0 else '-'} stance", pushed[:, :2], dF[held, :2] if d else None,
                             cfg.rear_force_min, T1[held], dT1[held] if d else None)
                if self.state.phase == Phase.DSP:  # the rear foot must not slip (its friction
                    # faces; they keep it loaded too, a conservative side of "lifts or holds")
                    rows += foot(f"pushed {'+' if sign > 0 else '-'} rear", pushed[:, 2:],
                                 dF[held, 2:] if d else None, None)
        robust = slice(first_robust, len(rows))
        if dsp.any():  # the rear foot, at the DSP samples only
            rows += foot("rear", F[dsp, 2:], dF[dsp, 2:] if d else None, cfg.rear_force_min)
        ssp = ~dsp
        if ssp.any():  # the swing foot stays above the ground at every substep (the plant
            # allows 1 mm: a foot released at ground level sits slightly below it)
            rows.append(("swing above ground", -rollout.swing_height[ssp] - 0.5 * GROUND_TOLERANCE,
                         -rollout.swing_height_dU[ssp] if d else None))
        return rows, robust

    def _clearance_row(self, Y, dY):
        """C52's row at the SSP samples: c (1 - (x_e / w)^2)^2 - y_e <= 0 while |x_e| < w (a
        floor with zero slope at its ends, so the row is C1 in U), x_e, y_e the swing ankle
        from the stance ankle and above the swing rows' ground [m]."""
        c, w = self.config.swing_clearance, self.config.swing_clearance_width
        x = Y[:, O["tip_x"]]
        inside = np.abs(x) < w
        bump = np.where(inside, 1 - (x / w) ** 2, 0.0)
        value = c * bump**2 - Y[:, O["tip_z"]]
        jac = None
        if dY is not None:
            jac = (-4 * c / w**2 * bump * x)[:, None] * dY[:, O["tip_x"]] - dY[:, O["tip_z"]]
        return "swing clearance", value, jac

    def _ground_slopes(self, rollout) -> tuple[np.ndarray, np.ndarray]:
        """Per force sample, the ground's slope [-] under the stance (DSP: front) foot and
        under the rear foot: after a predicted touchdown the landing foot is the front one
        and the old stance foot the rear one."""
        terrain, state = self.plant.terrain, self.state
        n = rollout.contact_force.shape[0]
        front, rear = np.full(n, terrain.slope(state.stance_ankle_x)), np.zeros(n)
        if state.phase == Phase.DSP:
            rear[:] = terrain.slope(state.stance_ankle_x + state.rear_anchor[0])
        elif rollout.impact is not None:
            after = rollout.force_phase == Phase.DSP
            front[after] = terrain.slope(state.stance_ankle_x + rollout.impact.landing[0])
            rear[after] = terrain.slope(state.stance_ankle_x)
        return front, rear

    def _cost(self, U, Y, dY, ssp, constraint, constraint_jac, push_rows: slice, blocks: tuple,
              soft=None) -> Evaluation:
        """Eq. 6 on the samples predicted in DSP, eq. 7 on those in SSP; w1 of the measured
        phase on the torques."""
        cfg = self.config
        d = dY is not None
        dsp = ~ssp
        speed_error = Y[:, O["com_vx"]] - cfg.desired_speed
        speed_jac = dY[:, O["com_vx"]] if d else None
        w1_ssp, w2, w3 = (cfg.w12, self.w22, cfg.w32) if self.swing_passed else (cfg.w11, cfg.w21, cfg.w31)
        w1 = cfg.w1_dsp if self.state.phase == Phase.DSP else w1_ssp
        balance = O[cfg.balance_output]  # (dynamic: the capture point) where lift-off comes
        position_error = Y[dsp, balance] - self.plant.liftoff_offset
        abs_residual = np.concatenate((position_error, speed_error))
        abs_jac = np.vstack((dY[dsp, balance], speed_jac)) if d else None
        abs_weight = np.concatenate((np.full(dsp.sum(), cfg.w2_dsp), np.where(dsp, cfg.w3_dsp, w3)))
        abs_smoothing = np.concatenate((np.full(dsp.sum(), cfg.position_smoothing),
                                        np.full(Y.shape[0], cfg.speed_smoothing)))
        # eq. 7's y_e: V = 2 (come down) the height above the ground itself, so that over an
        # edge's lifted zone the foot is drawn on to where it can land; V = 1 above the swing rows' ground
        height = O["tip_ground_z"] if self.swing_passed else O["tip_z"]
        linear = w2 * Y[ssp, height].sum()
        linear_grad = (w2 * dY[ssp, height].sum(axis=0)) if d else None
        if self.state.phase == Phase.SSP and not self.swing_passed and cfg.reach > 0:  # D7: eq. 8's urgency
            reach = cfg.reach * self.w22
            linear -= reach * Y[ssp, O["tip_x"]].sum()  # + reach sum (x_b - x_e), x_b = 0 here
            if d:
                linear_grad = linear_grad - reach * dY[ssp, O["tip_x"]].sum(axis=0)
        quad_weight = np.full(self.n_u, w1)
        return Evaluation(U, quad_weight, linear, linear_grad, abs_residual, abs_jac, abs_weight, abs_smoothing,
                          constraint, constraint_jac, Y, push_rows, blocks, soft)

    def _balance_rows(self, Y, dY, phase, lower, upper):
        """Static balance (constraint 4): the CoM over the support area, x_CoM <= F_L and, in
        DSP, x_CoM >= the rear ankle, in SSP x_CoM >= 0 (the stance ankle). Dynamic (D8): the
        capture point between the same back end and the reach of the next step,
        max_step_length + F_L ahead of the stance (front) ankle: a CoP in the soles that
        keeps the robot up exists (the contact rows hold it there) and a step can catch it."""
        name = self.config.balance_output
        front = self.plant.foot_length + (self.config.max_step_length if name == "capture_x" else 0.0)
        rows = [upper(name, front)]
        if phase == Phase.DSP:  # ahead of the rear ankle
            rows.append((f"{name} min (rear ankle)", Y[:, O["tip_x"]] - Y[:, O[name]],
                         (dY[:, O["tip_x"]] - dY[:, O[name]]) if dY is not None else None))
        else:
            rows.append(lower(name, 0.0))
        return rows

    def _constraint_rows(self, Y, dY, phase):
        """List of (name, values, jacobian) blocks, each block one constraint over the samples
        Y (outputs) predicted in ``phase``."""
        cfg = self.config
        d = dY is not None

        def upper(name, bound):  # y <= bound
            return f"{name} max", Y[:, O[name]] - bound, (dY[:, O[name]] if d else None)

        def lower(name, bound):  # y >= bound
            return f"{name} min", bound - Y[:, O[name]], (-dY[:, O[name]] if d else None)

        torso = cfg.torso_limit - cfg.torso_backoff
        rows = [upper("torso", torso), lower("torso", -torso),
                lower("knee1", cfg.knee_min), upper("knee1", cfg.knee_max),
                lower("knee2", cfg.knee_min), upper("knee2", cfg.knee_max),
                lower("com_vx", 0.0),
                lower("hip_z", cfg.hip_min + cfg.hip_backoff), upper("hip_z", cfg.hip_max - cfg.hip_backoff)]
        rows += self._balance_rows(Y, dY, phase, lower, upper)
        if phase == Phase.DSP:
            return rows
        rows += [lower("tip_z", 0.0),
                 upper("tip_cap_z", cfg.swing_height_max - cfg.swing_height_backoff),
                 upper("tip_x", self.step_limit)]
        # Constraint 6: 2 xd_CoM sin(pi/2 y_e / h_m) <= xd_e.
        angle = 0.5 * math.pi * Y[:, O["tip_z"]] / cfg.swing_height_max
        pace = 2 * Y[:, O["com_vx"]] * np.sin(angle) - Y[:, O["tip_vx"]]
        pace_jac = None
        if d:
            pace_jac = (2 * np.sin(angle)[:, None] * dY[:, O["com_vx"]]
                        + (2 * Y[:, O["com_vx"]] * np.cos(angle) * 0.5 * math.pi / cfg.swing_height_max)[:, None]
                        * dY[:, O["tip_z"]] - dY[:, O["tip_vx"]])
        rows.append(("swing pace (constraint 6)", pace, pace_jac))
        if cfg.swing_clearance > 0:  # C52: past the stance ankle at least swing_clearance up
            rows.append(self._clearance_row(Y, dY))
        # Constraint 7: the swing ankle rises while behind the stance ankle, then descends.
        if not self.swing_passed:
            rows.append(lower("tip_rise", 0.0))
        else:  # at the samples pass_grace or more after the pass (the SSP samples come first)
            held = self.since_pass + cfg.dt * np.arange(1, Y.shape[0] + 1) >= cfg.pass_grace - 1e-12
            rows.append(("tip_rise max", Y[held, O["tip_rise"]], dY[held, O["tip_rise"]] if d else None))
        if self.places_foot:  # y_e >= h_m (1 - x_e / L_fix): no touch-down before L_fix
            slope = cfg.swing_height_max / cfg.fixed_step
            rows.append(("fixed-step corridor", cfg.swing_height_max - slope * Y[:, O["tip_x"]] - Y[:, O["tip_z"]],
                         (-slope * dY[:, O["tip_x"]] - dY[:, O["tip_z"]]) if d else None))
        if self.lands:  # gentle touchdown: |xd_e|, -yd_e <= v_max + k y_e, y_e above the ground
            # itself (where it lands: over an edge's lifted zone the foot is not landing)
            bound = cfg.landing_speed_max + cfg.landing_speed_slope * Y[:, O["tip_ground_z"]]
            bound_jac = cfg.landing_speed_slope * dY[:, O["tip_ground_z"]] if d else None
            for name, sign in (("tip_vx", 1.0), ("tip_vx", -1.0), ("tip_vz", -1.0)):
                rows.append((f"landing {name} {'max' if sign > 0 else 'min'}", sign * Y[:, O[name]] - bound,
                             (sign * dY[:, O[name]] - bound_jac) if d else None))
            # it comes down: yd_e + v_min - v_min y_e / height <= 0 (no hovering)
            v_min, height = cfg.touchdown_speed_min, cfg.touchdown_height
            rows.append(("no hover", Y[:, O["tip_rise"]] + v_min - v_min / height * Y[:, O["tip_ground_z"]],
                         (dY[:, O["tip_rise"]] - v_min / height * dY[:, O["tip_ground_z"]]) if d else None))
            # the approach direction keeps the landing impulse in the friction cone
            tip_v = Y[:, [O["tip_vx"], O["tip_vz"]]]
            for k, a in enumerate(self.approach_rows):
                rows.append((f"landing approach {k}", tip_v @ a - cfg.approach_slope * Y[:, O["tip_ground_z"]],
                             (np.tensordot(a, dY[:, [O["tip_vx"], O["tip_vz"]]], axes=(0, 1))
                              - cfg.approach_slope * dY[:, O["tip_ground_z"]]) if d else None))
        return rows
