"""Long undisturbed walk (issue 6): ``biped5 long-walk``, the spread of step length and
period over many steps."""

from __future__ import annotations

import numpy as np


def _stats(values) -> dict:
    values = np.asarray(values, float)
    if values.size == 0:
        return {"n": 0, "mean": None, "std": None, "min": None, "max": None}
    return {"n": int(values.size), "mean": float(values.mean()), "std": float(values.std()),
            "min": float(values.min()), "max": float(values.max())}


def long_walk_report(summary: dict, log, skip_steps: int = 2) -> dict:
    """Spread of step length and period (all steps, and without the first ``skip_steps``)."""
    lengths = np.asarray(summary["step_lengths"], float)
    times = np.asarray(summary["step_times"], float)
    periods = np.diff(times)
    kinds = np.asarray(log.arrays["event_kind"]).astype(str)
    event_t = np.asarray(log.arrays["event_time"], float)
    transitions = sorted((t, k) for t, k in zip(event_t, kinds) if k in ("impact", "liftoff"))
    dsp = [b[0] - a[0] for a, b in zip(transitions, transitions[1:]) if a[1] == "impact" and b[1] == "liftoff"]
    ssp = [b[0] - a[0] for a, b in zip(transitions, transitions[1:]) if a[1] == "liftoff" and b[1] == "impact"]
    keep = {k: v for k, v in summary.items() if k in ("fell", "fall_time", "fall_reason", "duration", "mean_speed",
                                                       "max_abs_torque", "nmpc_ms", "nmpc_solves", "qp_failures",
                                                       "hip_height_min", "hip_height_max", "com_support_margin_min")}
    return {**keep, "n_steps": int(lengths.size),
            "step_length": _stats(lengths), "step_period": _stats(periods),
            "steady": {"skipped_steps": skip_steps, "step_length": _stats(lengths[skip_steps:]),
                       "step_period": _stats(periods[skip_steps:])},
            "dsp_duration": _stats(dsp), "ssp_duration": _stats(ssp),
            "step_lengths": lengths.tolist(), "step_times": times.tolist()}
