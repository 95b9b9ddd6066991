"""A walk's figures and their SPEC verdict: what a run's log says, and whether it kept
every bound of SPEC section 3 (``biped5 walk --summary-json``, the CLI's verdict line, the
docs' tables).

``summarize`` reads a ``WalkLog`` only: its samples and the settings it records (the
defaults where an older log records none); ``spec_verdict`` reads a summary only, so a
summary saved as JSON is judged the same way as a fresh one.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .log import WalkLog
from .model import FOOT_LENGTH, GRAVITY, THETA_FROM_Q, load_model
from .nmpc import NmpcConfig
from .sqp import SolveStatus
from .state import Phase


#: A solve whose applied plan has a constraint row above this, in the row's own unit (m, rad,
#: m/s, N m; contact rows in 1 % of the weight), is counted in ``violated_solves``.
VIOLATION_TOLERANCE = 1e-6


def _percentiles(values: np.ndarray) -> dict:
    if values.size == 0:
        return {"median": None, "p95": None, "p99": None, "max": None}
    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95)),
            "p99": float(np.percentile(values, 99)), "max": float(values.max())}


def _push_impulse(log: WalkLog) -> float | None:
    """The body push's impulse F D [N s] (0 without one; None: a log that records no config)."""
    config = log.meta.get("config")
    if not isinstance(config, dict):
        return None
    return float(config.get("push_force", 0.0)) * float(config.get("push_duration", 0.0))


def _qp_solves_per_iteration(arrays) -> float | None:
    """QPs solved per SQP iteration over the run (None: a log without the count, or no iteration)."""
    if "nmpc_qp_solves" not in arrays or arrays["nmpc_iterations"].sum() == 0:
        return None
    return float(arrays["nmpc_qp_solves"].sum() / arrays["nmpc_iterations"].sum())


def _violated_rows(arrays, soft: bool = False) -> dict[str, int] | None:
    """The violated solves by the constraint block of their largest hard (``soft``: soft)
    row, most frequent first (None: a log without the names)."""
    name, violation = ("nmpc_soft_row", "nmpc_soft_violation") if soft else ("nmpc_violated_row", "nmpc_violation")
    if name not in arrays:
        return None
    names = arrays[name][arrays[violation] > VIOLATION_TOLERANCE]
    found, counts = np.unique(names, return_counts=True)
    order = np.lexsort((found, -counts))
    return {str(found[k]): int(counts[k]) for k in order}


def summarize(log: WalkLog, qp_failures: int | None = None) -> dict[str, Any]:
    """The figures of a run (issue #3's summary keys); units in docs/usage.md (Outputs)."""
    a = log.arrays
    run = {"fell": bool(log.meta.get("fell", False)), "fall_time": log.meta.get("fall_time"),
           "fall_reason": log.meta.get("fall_reason"),
           "interrupted": log.meta.get("interrupted") is not None,  # Ctrl-C or an error mid-run
           "stop_time": float(a["t"][-1]) if log.n_samples else None,  # last sample [s]
           "versions": log.meta.get("versions"), "platform": log.meta.get("platform")}
    if log.n_samples == 0:  # stopped before the first sample
        return {**run, "duration": 0.0, "step_lengths": [], "step_times": [], "nmpc_solves": 0,
                "qp_failures": int(qp_failures or 0)}
    t, phase = a["t"], a["phase"]
    theta = a["q"] @ THETA_FROM_Q.T
    ssp = phase == Phase.SSP
    contact_figures = _contact_summary(log)
    duration = t[-1] - t[0] if t.size > 1 else 0.0

    def extreme(fn, values):
        return float(fn(values)) if values.size else None

    return {
        **run,
        "duration": float(duration),
        "step_lengths": [float(x) for x in log.step_lengths()],
        "step_times": [float(x) for x in log.step_times()],
        "single_supports": log.single_supports(),
        "mean_speed": float((a["com"][-1, 0] - a["com"][0, 0]) / duration) if duration > 0 else 0.0,
        "max_abs_torque": float(np.abs(a["torque"]).max()),
        "torque_at_limit": _torque_at_limit(log),
        "spec_limits": (limits := _spec_limits(log, theta)),
        "spec_limits_held": spec_limits_held(limits),
        "hip_height_min": (limits["hip_height"]["range"] or [None, None])[0],
        "hip_height_max": (limits["hip_height"]["range"] or [None, None])[1],
        "torso_angle_min": float(theta[:, 2].min()),
        "torso_angle_max": float(theta[:, 2].max()),
        "swing_height_max": (limits["swing_height"]["range"] or [None, None])[1],
        "swing_height_min": (limits["swing_height"]["range"] or [None, None])[0],
        "terrain": log.terrain.spec if not log.terrain.points else "points",
        "edge_landings": _edge_landings(log),
        "com_support_margin_min": float(a["support_margin"].min()),
        "push_impulse": _push_impulse(log),
        # constraint 4 (the static walk) left: for how long the CoM projection was outside [s]
        "com_outside_support_time": float(np.sum(np.diff(t)[a["support_margin"][:-1] < 0])),
        "dsp_constraint_error_max": float(a["constraint_error"].max()),
        "nmpc_ms": _percentiles(a["nmpc_ms"]),
        "nmpc_solves": int(a["nmpc_ms"].size),
        "nmpc_status_counts": {s.name.lower(): int(np.sum(a["nmpc_status"] == s)) for s in SolveStatus},
        "qp_failures": int(qp_failures if qp_failures is not None else np.sum(a["nmpc_status"] == SolveStatus.FAILED)),
        "max_constraint_violation": extreme(np.max, a["nmpc_violation"]),
        "violated_solves": int(np.sum(a["nmpc_violation"] > VIOLATION_TOLERANCE)),
        "violated_rows": _violated_rows(a),
        # C53: solves whose applied plan breaks a soft row (priced, not held) by more than
        # VIOLATION_TOLERANCE [m/s], by block (None: a log from before C53)
        "soft_violated_solves": (int(np.sum(a["nmpc_soft_violation"] > VIOLATION_TOLERANCE))
                                 if "nmpc_soft_violation" in a else None),
        "soft_violated_rows": _violated_rows(a, soft=True),
        "qp_solves_per_iteration": _qp_solves_per_iteration(a),
        # C39: control steps whose applied plan held the relaxed push margin (None: a log
        # from before C39)
        "relaxed_push_margin_steps": (int(np.sum(a["nmpc_push_margin"] < _push_margin(log)))
                                       if "nmpc_push_margin" in a else None),
        **contact_figures,
    }


#: A torque counts as at its limit within this much of it [N m] (the QP's tolerance is far below).
AT_LIMIT_TOLERANCE = 0.01


def _nmpc_setting(log: WalkLog, name: str) -> float:
    """The run's ``[nmpc] name`` (the NmpcConfig default where the log does not record it)."""
    return float(log.setting("nmpc", name, getattr(NmpcConfig(), name)))


def _torque_at_limit(log: WalkLog) -> dict[str, list[float] | None]:
    """Per phase ("ssp", "dsp"), the share of its samples [-] in which each joint's torque
    (stance ankle, stance knee, stance hip, swing hip, swing knee) is at the run's torque
    limit (within AT_LIMIT_TOLERANCE); None for a phase with no sample."""
    a = log.arrays
    limit = _nmpc_setting(log, "torque_limit")
    at_limit = np.abs(a["torque"]) >= limit - AT_LIMIT_TOLERANCE
    shares = {}
    for name, phase in (("ssp", Phase.SSP), ("dsp", Phase.DSP)):
        rows = at_limit[a["phase"] == phase]
        shares[name] = [float(x) for x in rows.mean(axis=0)] if rows.size else None
    return shares


#: A SPEC bound counts as held within this much of it, in the bound's SI unit (m, rad, m/s,
#: N m): the NMPC holds the bounds at its 20 ms samples, and the plant's 1 ms samples see
#: small excursions between them (choice C40).
SPEC_LIMIT_TOLERANCE = 1e-4


def _spec_limits(log: WalkLog, theta: np.ndarray) -> dict[str, dict[str, Any]]:
    """SPEC section 3's bounds, as the run's own settings set them, against what the plant
    measured at every sample: per bound, "bound" [lower, upper] (None: unbounded that side),
    "range" [min, max] reached over the finite samples (None: none), "excess" beyond the bound
    (>= 0), each in the bound's SI unit, and "non_finite", the samples that are not finite
    (a run that ended on a non-finite state logs one; it counts as not held). The torso angle
    [rad] and the knee flexions [rad] (constraint 1), the CoM's forward speed [m/s] (2), the
    hip's height above the stance ankle, which is on the ground [m] (3), the CoM's margin inside
    the support area [m] (4; in dynamic balance no bound, its range reported), the swing ankle's clearance above the ground under it in SSP [m]
    (5), the joint torques [N m] (8). On terrain the hip's height is measured from the ground's
    mean under it (``[nmpc] hip_ground_window``) and the swing ankle's from the highest ground
    under its sole (the ground under the ankle, the tops of the edges under the sole) for the
    lower bound, for the cap from the ground with each edge's top over its landing zone
    (``Terrain.cap_ground``), as the NMPC's cap row reads it. Constraints 6 and 7 shape the swing and are not bounds;
    they are not checked here."""
    a = log.arrays
    torso, torque = _nmpc_setting(log, "torso_limit"), _nmpc_setting(log, "torque_limit")
    ssp = a["phase"] == Phase.SSP
    terrain, swing, hip = log.terrain, a["points"][ssp, 5], a["points"][:, 2]  # world (x, height)
    foot_length = log.setting("plant", "foot_length", FOOT_LENGTH)
    # the swing ankle above the ground under its sole (>= 0: nothing touches) and, for the
    # cap h_m, above the ground as the NMPC's cap reads it (an edge's top over its landing zone)
    clear = np.minimum(swing[:, 1] - terrain.height(swing[:, 0]),
                       terrain.toe_clearance(swing[:, 0], swing[:, 1], foot_length))
    zones = [_nmpc_setting(log, name) for name in ("edge_margin", "edge_ramp")]
    capped = swing[:, 1] - terrain.cap_ground(swing[:, 0], foot_length, *zones)[0]
    hip_height = hip[:, 1] - terrain.mean_height(hip[:, 0], _nmpc_setting(log, "hip_ground_window"))[0]
    measured = {
        "torso": (theta[:, 2], (-torso, torso)),
        "knee": (np.concatenate((theta[:, 0] - theta[:, 1], theta[:, 4] - theta[:, 3])),
                 (_nmpc_setting(log, "knee_min"), _nmpc_setting(log, "knee_max"))),
        "com_speed": (a["com_velocity"][:, 0], (0.0, None)),
        "hip_height": (hip_height, (_nmpc_setting(log, "hip_min"), _nmpc_setting(log, "hip_max"))),
        # constraint 4, which dynamic balance replaces (D8): there the margin is reported, unbounded
        "com_support_margin": (a["support_margin"], (0.0 if log.setting("nmpc", "balance", "static") == "static"
                                                      else None, None)),
        "swing_height": ((clear, capped), (0.0, _nmpc_setting(log, "swing_height_max"))),
        "torque": (a["torque"].ravel(), (-torque, torque)),
    }
    limits = {}
    for name, (values, (low, high)) in measured.items():
        lower_values, upper_values = values if isinstance(values, tuple) else (values, values)
        finite, finite_upper = lower_values[np.isfinite(lower_values)], upper_values[np.isfinite(upper_values)]
        reached = [float(finite.min()), float(finite_upper.max())] if finite.size and finite_upper.size else None
        below = low - reached[0] if reached and low is not None else 0.0
        above = reached[1] - high if reached and high is not None else 0.0
        limits[name] = {"bound": [low, high], "range": reached, "excess": max(0.0, below, above),
                        "non_finite": int(lower_values.size - finite.size)}
    return limits


def _edge_landings(log: WalkLog) -> int:
    """Landings whose sole lies across an edge of the terrain (a fall in the physical mode)."""
    foot_length = log.setting("plant", "foot_length", FOOT_LENGTH)
    terrain, landings = log.terrain, log.arrays.get("impact_landing_x", np.array([]))
    return sum(terrain.edge_under_sole(float(x), foot_length) is not None for x in landings)


def spec_limits_held(limits: dict[str, dict[str, Any]]) -> bool:
    """Every bound of ``_spec_limits`` within SPEC_LIMIT_TOLERANCE, at finite samples only."""
    return all(limit["excess"] <= SPEC_LIMIT_TOLERANCE and not limit["non_finite"] for limit in limits.values())


def _push_margin(log: WalkLog) -> float:
    """The run's configured push margin [N m] (the NmpcConfig default if the log has none)."""
    return _nmpc_setting(log, "push_margin")


#: Ratios and margins of a foot are taken only where its normal force exceeds this
#: fraction of the robot's weight (an unloaded foot has no meaningful CoP).
LOADED_FRACTION = 0.01


def _contact_summary(log: WalkLog) -> dict[str, Any]:
    """Contact figures of a run (docs/contact.md): per foot ("stance" is the stance foot
    in SSP and the front foot in DSP; "rear" the rear foot in DSP) the least normal force
    [N] over every sample, and, over the samples where that foot carries more than
    LOADED_FRACTION of the weight, the largest friction ratio |Ft|/Fn [-] and the least
    CoP margin [m] (distance of -T1/Fn inside [0, F_L]; the rear foot is a point
    contact at its ankle, so it has none); per impact, the landing speed [m/s], the
    landing impulse's friction ratio [-] and the rule applied."""
    a, meta = log.arrays, log.meta
    foot_length = log.setting("plant", "foot_length", FOOT_LENGTH)
    mass = meta.get("plant_total_mass") or load_model().total_mass
    threshold = LOADED_FRACTION * mass * GRAVITY
    dsp = a["phase"] == Phase.DSP
    stance, rear = a["stance_force"], a["rear_force"][dsp]
    stance_loaded, rear_loaded = stance[:, 1] > threshold, rear[:, 1] > threshold

    def ratio(forces):
        return np.abs(forces[:, 0]) / forces[:, 1]

    def extreme(fn, values):
        return float(fn(values)) if values.size else None

    cop = (a["stance_cop_x"] - a["stance_ankle_x"])[stance_loaded]
    cop_margin = np.minimum(cop, foot_length - cop)
    friction = {"stance": extreme(np.max, ratio(stance[stance_loaded])),
                "rear": extreme(np.max, ratio(rear[rear_loaded]))}
    by_foot = [value for value in friction.values() if value is not None]
    rules = a.get("impact_rule", np.array([], dtype="<U3"))
    impact_ratio = a.get("impact_friction_ratio", np.array([]))
    return {
        "contact": meta.get("contact", log.setting("plant", "contact")),
        "normal_force_min": {"stance": extreme(np.min, stance[:, 1]), "rear": extreme(np.min, rear[:, 1])},
        "friction_ratio_max": max(by_foot) if by_foot else None,
        "friction_ratio_max_by_foot": friction,
        "cop_margin_min": extreme(np.min, cop_margin),
        "cop_margin_min_by_foot": {"stance": extreme(np.min, cop_margin)},
        "landing_speed_max": extreme(np.max, a.get("impact_landing_speed", np.array([]))),
        # |P_x| / P_z of the landing impulses; one whose P_z <= 0 (the foot pulls: a fall) has no
        # ratio and is counted instead, so the summary stays finite (strict JSON)
        "impact_friction_ratio_max": extreme(np.max, impact_ratio[np.isfinite(impact_ratio)]),
        "impacts_pulling": int(np.sum(~np.isfinite(impact_ratio))),
        "impacts_to_ssp": int(np.sum(rules == "ssp")),
    }


#: How the summary's "spec_limits" are shown: angles [rad] in degrees, lengths [m] in mm.
SPEC_LIMIT_DISPLAY = {"torso": (math.degrees(1.0), "deg"), "knee": (math.degrees(1.0), "deg"),
                      "com_speed": (1.0, "m/s"), "torque": (1.0, "N m")}
LENGTH_DISPLAY = (1e3, "mm")


def exceeded_spec_limits(summary: dict) -> list[str]:
    """'name by excess unit' (or 'name at n non-finite samples') for each SPEC bound of a
    walk's summary not held (SPEC_LIMIT_TOLERANCE); none for a summary without them."""
    shown = []
    for name, limit in (summary.get("spec_limits") or {}).items():
        if limit["excess"] > SPEC_LIMIT_TOLERANCE:
            scale, unit = SPEC_LIMIT_DISPLAY.get(name, LENGTH_DISPLAY)
            excess = limit["excess"] * scale
            shown.append(f"{name} by {excess:.2g} {unit}" if excess < 100 else f"{name} by {excess:.0f} {unit}")
        if limit.get("non_finite"):
            shown.append(f"{name} at {limit['non_finite']} non-finite samples")
    return shown


def spec_verdict(summary: dict) -> str:
    """'every SPEC bound held' or 'SPEC bounds exceeded: ...' ('' for a summary without them)."""
    if "spec_limits" not in summary:
        return ""
    exceeded = exceeded_spec_limits(summary)
    return "SPEC bounds exceeded: " + ", ".join(exceeded) if exceeded else "every SPEC bound held"
