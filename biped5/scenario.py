"""The paper's scenario (SPEC section 4) as one call: config in, log and summary out."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Any

import numpy as np

from .controller import NmpcController
from .errors import ConfigError, is_finite_number
from .interrupt import interrupt_between_steps
from .log import LogRecorder, WalkLog
from .model import BODY_PUSH_POINTS, Biped, double_support_posture, load_model
from .nmpc import NmpcConfig
from .plant import Plant, PlantConfig, Push, require_finite_positive
from .outputs import write_text
from .sqp import SqpSettings
from .state import Phase, PlantState
from .summary import summarize
from .numerics import numeric_platform
from .versions import file_sha256, software_versions


#: Largest body-push force accepted [N]: 25 times the robot's weight.
MAX_PUSH_FORCE = 20000.0


@dataclasses.dataclass(frozen=True)
class WalkConfig:
    """One closed-loop run.

    Attributes:
        duration: simulated time [s].
        push_torque: push on joint 1 (stance ankle) [N m]; 0 for none (SPEC section 4: 400).
        push_start [s], push_duration [s]: the push window (paper: 1.46 s, 0.2 s).
        push_force: body push, a horizontal force at ``push_point`` [N] (+ forward; 0 for none):
            its impulse is push_force x push_duration [N s] (SPEC section 5).
        push_point: where the body push acts: "torso" (the torso's centre of mass) or "hip".
        hip_x [m], hip_height [m], feet_apart [m]: the initial DSP posture at rest, relative
            to the front (stance) ankle; torso upright.
        nmpc, sqp, plant: the controller, solver and plant settings.
        urdf: robot description; None for the packaged one.
    """

    duration: float = 3.0
    push_torque: float = 0.0
    push_start: float = 1.46
    push_duration: float = 0.2
    push_force: float = 0.0
    push_point: str = "torso"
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
        if not (is_finite_number(self.push_force) and abs(self.push_force) <= MAX_PUSH_FORCE):
            raise ConfigError(f"push_force must be finite in [-{MAX_PUSH_FORCE:g}, {MAX_PUSH_FORCE:g}] N, "
                              f"got {self.push_force!r}")
        if self.push_point not in BODY_PUSH_POINTS:
            raise ConfigError(f"push_point must be one of {', '.join(BODY_PUSH_POINTS)}, got {self.push_point!r}")
        for name, low, high in (("hip_height", 0.3, 0.82), ("feet_apart", 0.0, 0.8), ("hip_x", -0.8, 0.4)):
            value = getattr(self, name)
            if not (is_finite_number(value) and low <= value <= high):
                raise ConfigError(f"{name} must be in [{low}, {high}] m, got {value!r}")
        for name, cls in (("nmpc", NmpcConfig), ("sqp", SqpSettings), ("plant", PlantConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"{name} must be a {cls.__name__}, got {getattr(self, name)!r}")
        self.nmpc.check_against(self.plant)
        terrain = self.plant.terrain  # the initial double support stands on level ground
        under_feet = np.linspace(-self.feet_apart, self.plant.foot_length, 64)
        if np.ptp(terrain.height(under_feet)) > 0 or np.any(terrain.slope(under_feet)):  # (an edge
            # between the feet splits the samples, both ends included, into two heights)
            raise ConfigError(f"terrain must be level under the initial feet, x in [-{self.feet_apart:g}, "
                              f"{self.plant.foot_length:g}] m (feet_apart, foot_length); "
                              f"{terrain.spec if not terrain.points else 'the points profile'!r} is not: start it further ahead")
        if self.urdf is not None and (not isinstance(self.urdf, (str, os.PathLike)) or str(self.urdf) == ""):
            raise ConfigError(f"urdf must be None (the packaged model) or a non-empty path, got {self.urdf!r}")

    @property
    def pushes(self) -> tuple[Push, ...]:
        if self.push_torque == 0 and self.push_force == 0:
            return ()
        return (Push(self.push_start, self.push_duration, (self.push_torque, 0, 0, 0, 0), self.push_force,
                     self.push_point),)


def paper_scenario(mode: str = "adaptive", push: bool = True, **overrides) -> WalkConfig:
    """SPEC section 4: two steps from DSP at rest, 400 N m push at 1.46 s for 0.2 s."""
    nmpc = dataclasses.replace(NmpcConfig(), mode=mode)
    return WalkConfig(duration=3.0, push_torque=400.0 if push else 0.0, nmpc=nmpc, **overrides)


def study_config(base: WalkConfig | None, mode: str, contact: str | None = None, **fields) -> WalkConfig:
    """A study's run (sweep, push limit, long walk, mismatch): ``base`` (its ``--config``;
    None: ``WalkConfig()``) with the foot-placement ``mode``, the plant's ``contact`` model
    (None: the base's) and WalkConfig ``fields`` (duration [s], push_torque [N m],
    push_force [N], push_start [s], push_duration [s]) put over it; validated as built."""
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

    Ctrl-C (SIGINT, a notebook's interrupt) stops the run after the plant step under way
    (``biped5.interrupt``); that KeyboardInterrupt, like any error the run raises, carries
    the run so far as ``partial_result`` (a WalkResult).
        plant_biped: the "real robot" when it differs from the controller's model
            (model-mismatch studies); default: the same model as the controller.
    """
    biped = load_model(config.urdf)
    plant_biped = plant_biped if plant_biped is not None else biped
    recorder = recorder if recorder is not None else LogRecorder()
    controller = NmpcController(biped, config.nmpc, config.sqp, recorder=recorder, plant=config.plant)
    plant = Plant(plant_biped, config.plant)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=round(config.duration, 3), unit="sim s", bar_format="{l_bar}{bar}| {n:.2f}/{total:.2f} s [{elapsed}<{remaining}]")
    meta = {"mode": config.nmpc.mode, "contact": config.plant.contact, "config": config_dict(config),
            "plant_total_mass": plant_biped.total_mass, "controller_total_mass": biped.total_mass,
            "versions": software_versions(), "platform": numeric_platform(),
            "urdf_sha256": file_sha256(biped.urdf_path) if biped.urdf_path is not None else None}
    try:
        with interrupt_between_steps() as interrupt:

            def callback(t: float) -> None:  # after every plant step
                interrupt.check()
                if bar is not None and (done := min(round(t, 2), bar.total)) > bar.n:
                    bar.update(done - bar.n)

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
