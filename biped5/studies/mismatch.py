"""Model mismatch (issue 6): ``biped5 mismatch``.

The controller keeps the nominal model while the plant uses a modified one (torso mass
+-10 %, link rotational inertias +-20 %): does each mode still walk?
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError
from .writers import mode_rank

if TYPE_CHECKING:
    from ..scenario import WalkConfig


def perturbed_biped(torso_mass_scale: float = 1.0, inertia_scale: float = 1.0, urdf: str | None = None):
    """The URDF model with the torso's mass and every link's rotational inertia scaled.

    The torso (joint 3, link 'torso') keeps its CoM lever and its inertia about its CoM
    (a mass change only); ``inertia_scale`` multiplies the inertia tensor about each link's
    CoM, masses and levers unchanged. Both changes are leg-symmetric, so they survive the
    relabelling at impact.
    """
    import pinocchio as pin

    from ..model import Biped, load_model

    for name, value in (("torso_mass_scale", torso_mass_scale), ("inertia_scale", inertia_scale)):
        if not (math.isfinite(value) and 0.1 <= value <= 10):
            raise ConfigError(f"{name} must be in [0.1, 10], got {value}")
    nominal = load_model(urdf)
    model = nominal.model.copy()
    torso = model.getJointId("stance_hip")  # the torso link hangs on joint 3
    for j in range(1, model.njoints):
        inertia = model.inertias[j]
        mass = inertia.mass * (torso_mass_scale if j == torso else 1.0)
        model.inertias[j] = pin.Inertia(mass, inertia.lever.copy(), inertia.inertia * inertia_scale)
    return Biped(model, nominal.urdf_path)


def run_with_models(config, plant_biped=None, progress: bool = False):
    """``scenario.run_walk`` with the plant on ``plant_biped`` (the "real robot") and the
    controller on the nominal URDF model; ``plant_biped=None`` is the nominal run."""
    from ..scenario import run_walk

    return run_walk(config, progress=progress, plant_biped=plant_biped)


MISMATCH_CASES = (  # name, torso mass scale, rotational inertia scale
    ("nominal", 1.0, 1.0),
    ("torso mass +10 %", 1.1, 1.0),
    ("torso mass -10 %", 0.9, 1.0),
    ("inertias +20 %", 1.0, 1.2),
    ("inertias -20 %", 1.0, 0.8),
)


@dataclasses.dataclass(frozen=True)
class MismatchCase:
    name: str
    mode: str
    torso_mass_scale: float
    inertia_scale: float
    duration: float
    contact: str = "physical"
    base: WalkConfig | None = None  # every other setting (``--config``; None: the defaults)


def mismatch_record(case: MismatchCase) -> dict:
    return {"name": case.name, "mode": case.mode, "torso_mass_scale": case.torso_mass_scale,
            "inertia_scale": case.inertia_scale, "duration": case.duration, "contact": case.contact,
            "fell": None, "walks": None, "error": None}


def run_mismatch_case(case: MismatchCase) -> dict:
    """One mismatch run (plant perturbed, controller nominal); never raises."""
    from ..scenario import study_config

    record = mismatch_record(case)
    start = time.perf_counter()
    try:
        config = study_config(case.base, case.mode, case.contact, duration=case.duration)
        plant = perturbed_biped(case.torso_mass_scale, case.inertia_scale, config.urdf)
        s = run_with_models(config, plant_biped=plant).summary
    except Exception as error:
        record.update(error=f"{type(error).__name__}: {error}", wall_s=time.perf_counter() - start)
        return record
    lengths = s["step_lengths"]
    record.update(fell=bool(s["fell"]), fall_time=s["fall_time"], fall_reason=s["fall_reason"],
                  n_steps=len(lengths), step_lengths=lengths,
                  step_length_mean=float(np.mean(lengths)) if lengths else None,
                  step_period_mean=float(np.mean(np.diff(s["step_times"]))) if len(lengths) > 1 else None,
                  mean_speed=s["mean_speed"], qp_failures=s["qp_failures"], max_abs_torque=s["max_abs_torque"],
                  wall_s=time.perf_counter() - start)
    # "still walks": no fall and at least one step per 1.5 s after the first
    record["walks"] = (not record["fell"]) and record["n_steps"] >= max(1, int(case.duration / 1.5))
    return record


def mismatch_markdown(records: list[dict]) -> str:
    lines = ["| plant model (controller: nominal) | mode | walks? | steps | mean step [m] | step range [m] | mean period [s] | mean speed [m/s] | fell at [s] (reason) |",
             "|---|---|---|---|---|---|---|---|---|"]
    order = [name for name, *_ in MISMATCH_CASES]
    for r in sorted(records, key=lambda r: (order.index(r["name"]) if r["name"] in order else 99,
                                            mode_rank(r["mode"]))):
        if r.get("error"):
            lines.append(f"| {r['name']} | {r['mode']} | error: {r['error']} | | | | | | |")
            continue

        def fmt(value, spec):
            return "-" if value is None else format(value, spec)

        lengths = r.get("step_lengths") or []
        spread = f"{min(lengths):.3f} - {max(lengths):.3f}" if lengths else "-"
        lines.append(f"| {r['name']} | {r['mode']} | {'yes' if r['walks'] else 'no'} | {r['n_steps']} | "
                     f"{fmt(r['step_length_mean'], '.3f')} | {spread} | {fmt(r['step_period_mean'], '.3f')} | "
                     f"{fmt(r['mean_speed'], '.3f')} | {fmt(r['fall_time'], '.3f')}"
                     + (f" ({r['fall_reason']})" if r.get("fall_reason") else "") + " |")
    return "\n".join(lines) + "\n"
