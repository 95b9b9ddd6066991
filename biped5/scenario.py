"""The paper's scenario (SPEC section 4) as one call: config in, log and summary out."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from .contact import clearance
from .controller import NmpcController
from .errors import ConfigError, is_finite_number
from .log import LogRecorder, Phase, WalkLog
from .model import FOOT_LENGTH, GRAVITY, THETA_FROM_Q, Biped, double_support_posture, load_model
from .nmpc import NmpcConfig
from .plant import Plant, PlantConfig, PlantState, Push, require_finite_positive
from .outputs import write_text
from .sqp import SolveStatus, SqpSettings
from .numerics import numeric_platform
from .versions import file_sha256, software_versions


@dataclasses.dataclass(frozen=True)
class WalkConfig:
    """One closed-loop run.

    Attributes:
        duration: simulated time [s].
        push_torque: push on joint 1 (stance ankle) [N m]; 0 for none (SPEC section 4: 400).
        push_start [s], push_duration [s]: the push window (paper: 1.46 s, 0.2 s).
        hip_x [m], hip_height [m], feet_apart [m]: the initial DSP posture at rest, relative
            to the front (stance) ankle; torso upright.
        nmpc, sqp, plant: the controller, solver and plant settings.
        urdf: robot description; None for the packaged one.
    """

    duration: float = 3.0
    push_torque: float = 0.0
    push_start: float = 1.46
    push_duration: float = 0.2
    hip_x: float = -0.10
    hip_height: float = 0.70
    feet_apart: float = 0.30
    nmpc: NmpcConfig = NmpcConfig()
    sqp: SqpSettings = SqpSettings()
    plant: PlantConfig = PlantConfig()
    urdf: str | None = None

    def __post_init__(self) -> None:
        require_finite_positive("duration [s]", self.duration, 3600.0)
        if not (is_finite_number(self.push_torque) and abs(self.push_torque) <= 5000):
            raise ConfigError(f"push_torque must be finite in [-5000, 5000] N m, got {self.push_torque!r}")
        for name in ("push_start", "push_duration"):
            if not is_finite_number(getattr(self, name)):
                raise ConfigError(f"{name} must be a finite number [s], got {getattr(self, name)!r}")
        if not self.push_start >= 0:
            raise ConfigError(f"push_start must be >= 0 s, got {self.push_start!r}")
        require_finite_positive("push_duration [s]", self.push_duration)
        for name, low, high in (("hip_height", 0.3, 0.82), ("feet_apart", 0.0, 0.8), ("hip_x", -0.8, 0.4)):
            value = getattr(self, name)
            if not (is_finite_number(value) and low <= value <= high):
                raise ConfigError(f"{name} must be in [{low}, {high}] m, got {value!r}")
        for name, cls in (("nmpc", NmpcConfig), ("sqp", SqpSettings), ("plant", PlantConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"{name} must be a {cls.__name__}, got {getattr(self, name)!r}")
        self.nmpc.check_against(self.plant)
        if self.urdf is not None and (not isinstance(self.urdf, (str, os.PathLike)) or str(self.urdf) == ""):
            raise ConfigError(f"urdf must be None (the packaged model) or a non-empty path, got {self.urdf!r}")

    @property
    def pushes(self) -> tuple[Push, ...]:
        if self.push_torque == 0:
            return ()
        return (Push(self.push_start, self.push_duration, (self.push_torque, 0, 0, 0, 0)),)


def paper_scenario(mode: str = "adaptive", push: bool = True, **overrides) -> WalkConfig:
    """SPEC section 4: two steps from DSP at rest, 400 N m push at 1.46 s for 0.2 s."""
    nmpc = dataclasses.replace(NmpcConfig(), mode=mode)
    return WalkConfig(duration=3.0, push_torque=400.0 if push else 0.0, nmpc=nmpc, **overrides)


def study_config(base: WalkConfig | None, mode: str, contact: str | None = None, **fields) -> WalkConfig:
    """A study's run (sweep, push limit, long walk, mismatch): ``base`` (its ``--config``;
    None: ``WalkConfig()``) with the foot-placement ``mode``, the plant's ``contact`` model
    (None: the base's) and WalkConfig ``fields`` (duration [s], push_torque [N m],
    push_start [s], push_duration [s]) put over it; validated as built."""
    base = base if base is not None else WalkConfig()
    plant = base.plant if contact is None else dataclasses.replace(base.plant, contact=contact)
    return dataclasses.replace(base, nmpc=dataclasses.replace(base.nmpc, mode=mode), plant=plant, **fields)


def initial_state(biped: Biped, config: WalkConfig) -> PlantState:
    """DSP at rest in the configured posture, front ankle at x = 0."""
    q = double_support_posture(config.hip_x, config.hip_height, config.feet_apart)
    anchor = biped.kinematics(q, np.zeros(5)).swing_ankle
    return PlantState(0.0, Phase.DSP, q, np.zeros(5), 0.0, anchor, 0)


@dataclasses.dataclass
class WalkResult:
    """A run's log, its summary (JSON-able) and the controller (for its reports)."""

    log: WalkLog
    summary: dict[str, Any]
    controller: NmpcController


def run_walk(config: WalkConfig, progress: bool = False, recorder: LogRecorder | None = None,
             plant_biped: Biped | None = None) -> WalkResult:
    """Simulate the closed loop; a fall is a result (``summary['fell']``), not an error.

    Args:
        config: the run. progress: show a tqdm bar on stderr.
        recorder: pass one in to keep the partial log if the run is interrupted.
        plant_biped: the "real robot" when it differs from the controller's model
            (model-mismatch studies); default: the same model as the controller.
    """
    biped = load_model(config.urdf)
    plant_biped = plant_biped if plant_biped is not None else biped
    recorder = recorder if recorder is not None else LogRecorder()
    controller = NmpcController(biped, config.nmpc, config.sqp, recorder=recorder, plant=config.plant)
    plant = Plant(plant_biped, config.plant)
    bar = None
    callback = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(config.duration, 3), unit="sim s", bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")

        def callback(t: float) -> None:
            done = min(round(t, 2), bar.total)
            if done > bar.n:
                bar.update(done - bar.n)
    meta = {"mode": config.nmpc.mode, "contact": config.plant.contact, "config": config_dict(config),
            "plant_total_mass": plant_biped.total_mass, "controller_total_mass": biped.total_mass,
            "versions": software_versions(), "platform": numeric_platform(),
            "urdf_sha256": file_sha256(biped.urdf_path) if biped.urdf_path is not None else None}
    try:
        result = plant.simulate(controller, initial_state(plant_biped, config), config.duration,
                                config.nmpc.dt, config.pushes, recorder, callback)
    except BaseException as error:  # Ctrl-C or a failing callback: keep what was recorded
        meta.update(fell=False, fall_time=None, fall_reason=None, interrupted=repr(error))
        log = recorder.finish(meta)
        error.partial_result = WalkResult(log, summarize(log, controller.failures), controller)
        raise
    finally:
        if bar is not None:
            bar.close()
    meta.update(fell=result.fell, fall_time=result.fall_time, fall_reason=result.fall_reason)
    log = recorder.finish(meta)
    return WalkResult(log, summarize(log, controller.failures), controller)


def config_dict(config: WalkConfig) -> dict:
    """The config as plain JSON-able nested dicts."""
    return dataclasses.asdict(config)


def _percentiles(values: np.ndarray) -> dict:
    if values.size == 0:
        return {"median": None, "p95": None, "max": None}
    return {"median": float(np.median(values)), "p95": float(np.percentile(values, 95)), "max": float(values.max())}


def summarize(log: WalkLog, qp_failures: int | None = None) -> dict[str, Any]:
    """The figures of a run (issue #3's summary keys); units in the key docs of the README."""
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
        "hip_height_min": float(a["points"][:, 2, 1].min()),
        "hip_height_max": float(a["points"][:, 2, 1].max()),
        "torso_angle_min": float(theta[:, 2].min()),
        "torso_angle_max": float(theta[:, 2].max()),
        "swing_height_max": extreme(np.max, a["points"][ssp, 5, 1]),
        "swing_height_min": extreme(np.min, a["points"][ssp, 5, 1]),
        "com_support_margin_min": float(a["support_margin"].min()),
        "dsp_constraint_error_max": float(a["constraint_error"].max()),
        "nmpc_ms": _percentiles(a["nmpc_ms"]),
        "nmpc_solves": int(a["nmpc_ms"].size),
        "nmpc_status_counts": {s.name.lower(): int(np.sum(a["nmpc_status"] == s)) for s in SolveStatus},
        "qp_failures": int(qp_failures if qp_failures is not None else np.sum(a["nmpc_status"] == SolveStatus.FAILED)),
        "max_constraint_violation": extreme(np.max, a["nmpc_violation"]),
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
#: N m): the plant's 1 ms samples see excursions of ~1e-5 between the NMPC's 20 ms samples.
SPEC_LIMIT_TOLERANCE = 1e-4


def _spec_limits(log: WalkLog, theta: np.ndarray) -> dict[str, dict[str, Any]]:
    """SPEC section 3's bounds, as the run's own settings set them, against what the plant
    measured at every sample: per bound, "bound" [lower, upper] (None: unbounded that side),
    "range" [min, max] reached over the finite samples (None: none), "excess" beyond the bound
    (>= 0), each in the bound's SI unit, and "non_finite", the samples that are not finite
    (a run that ended on a non-finite state logs one; it counts as not held). The torso angle
    [rad] and the knee flexions [rad] (constraint 1), the CoM's forward speed [m/s] (2), the
    hip's height above the stance ankle, which is on the ground [m] (3), the CoM's margin inside
    the support area [m] (4), the swing ankle's clearance above the ground under it in SSP [m]
    (5), the joint torques [N m] (8). Constraints 6 and 7 shape the swing and are not bounds;
    they are not checked here."""
    a = log.arrays
    torso, torque = _nmpc_setting(log, "torso_limit"), _nmpc_setting(log, "torque_limit")
    ssp = a["phase"] == Phase.SSP
    x_b, swing = a["stance_ankle_x"][ssp], a["points"][ssp, 5]  # points: world x, height from the stance ankle
    measured = {
        "torso": (theta[:, 2], (-torso, torso)),
        "knee": (np.concatenate((theta[:, 0] - theta[:, 1], theta[:, 4] - theta[:, 3])),
                 (_nmpc_setting(log, "knee_min"), _nmpc_setting(log, "knee_max"))),
        "com_speed": (a["com_velocity"][:, 0], (0.0, None)),
        "hip_height": (a["points"][:, 2, 1], (_nmpc_setting(log, "hip_min"), _nmpc_setting(log, "hip_max"))),
        "com_support_margin": (a["support_margin"], (0.0, None)),
        "swing_height": (clearance(x_b, swing[:, 0] - x_b, swing[:, 1])[0], (0.0, _nmpc_setting(log, "swing_height_max"))),
        "torque": (a["torque"].ravel(), (-torque, torque)),
    }
    limits = {}
    for name, (values, (low, high)) in measured.items():
        finite = values[np.isfinite(values)]
        reached = [float(finite.min()), float(finite.max())] if finite.size else None
        below = low - reached[0] if reached and low is not None else 0.0
        above = reached[1] - high if reached and high is not None else 0.0
        limits[name] = {"bound": [low, high], "range": reached, "excess": max(0.0, below, above),
                        "non_finite": int(values.size - finite.size)}
    return limits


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
    return {
        "contact": meta.get("contact", log.setting("plant", "contact")),
        "normal_force_min": {"stance": extreme(np.min, stance[:, 1]), "rear": extreme(np.min, rear[:, 1])},
        "friction_ratio_max": max(by_foot) if by_foot else None,
        "friction_ratio_max_by_foot": friction,
        "cop_margin_min": extreme(np.min, cop_margin),
        "cop_margin_min_by_foot": {"stance": extreme(np.min, cop_margin)},
        "landing_speed_max": extreme(np.max, a.get("impact_landing_speed", np.array([]))),
        "impact_friction_ratio_max": extreme(np.max, a.get("impact_friction_ratio", np.array([]))),
        "impacts_to_ssp": int(np.sum(rules == "ssp")),
    }


def write_outputs(result: WalkResult, log_path: Path | None = None, summary_path: Path | None = None) -> None:
    """Save the log (NPZ) and the summary (JSON, written atomically)."""
    import json

    if log_path is not None:
        result.log.save(log_path)
    if summary_path is not None:
        write_text(summary_path, json.dumps(result.summary, indent=2))


def largest_survivable_push(config: WalkConfig, high: float = 1000.0, tolerance: float = 10.0,
                            ) -> tuple[float, list[tuple[float, bool]]]:
    """Bisection on the push magnitude [N m] (sign of ``config.push_torque``, default +)
    at the config's push window: the largest one the walk survives, within ``tolerance``.

    Returns:
        (largest survived magnitude [N m], [(magnitude, fell), ...] of every run made).
    """
    sign = -1.0 if config.push_torque < 0 else 1.0
    runs = []

    def fell(magnitude: float) -> bool:
        result = run_walk(dataclasses.replace(config, push_torque=sign * magnitude))
        runs.append((magnitude, result.summary["fell"]))
        return result.summary["fell"]

    low = 0.0
    if not fell(high):
        return high, runs
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        if fell(middle):
            high = middle
        else:
            low = middle
    return low, runs
