"""Draws of one walk (``biped5 draws``): is a result the formulation's, or one draw?

The closed loop is chaotic: a difference in a last bit becomes another gait within seconds
(docs/notes/nmpc_well_posedness.md), so one run of a walk is one draw of it, and two
settings compared on one run each are two draws. ``run_draws`` runs the same walk from
starting postures ``spacing`` apart in the hip's x (0.1 mm by default: nothing a robot
could tell apart, another draw of the gait), draw 0 being the walk itself, and tallies what
they share: how many walk, how many hold every SPEC bound, their steps, violated solves and
NMPC times.
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError

if TYPE_CHECKING:
    from ..scenario import WalkConfig

#: draws of a walk by default, and their spacing in the initial hip x [m]
DEFAULT_DRAWS, DEFAULT_SPACING = 8, 1e-4
#: most draws one study runs, and the largest spacing [m] (a posture change, not a draw, beyond)
MAX_DRAWS, MAX_SPACING = 200, 0.01


def draw_offsets(n: int, spacing: float) -> list[float]:
    """The initial hip-x offsets [m] of n draws: 0, +s, -s, +2s, -2s, ..."""
    if not (isinstance(n, int) and 1 <= n <= MAX_DRAWS):
        raise ConfigError(f"draws must be an integer in [1, {MAX_DRAWS}], got {n!r}")
    if not (isinstance(spacing, (int, float)) and 0 < spacing <= MAX_SPACING):
        raise ConfigError(f"spacing must be in (0, {MAX_SPACING:g}] m, got {spacing!r}")
    return [0.0] + [spacing * ((k + 1) // 2) * (1 if k % 2 else -1) for k in range(1, n)]


@dataclasses.dataclass(frozen=True)
class Draw:
    """One draw: the walk ``config`` started with its hip ``offset`` [m] further forward."""

    index: int
    offset: float
    config: WalkConfig


def draw_configs(config: WalkConfig, n: int = DEFAULT_DRAWS, spacing: float = DEFAULT_SPACING) -> list[Draw]:
    """The n draws of ``config`` (draw 0 is ``config`` itself)."""
    return [Draw(k, offset, dataclasses.replace(config, hip_x=config.hip_x + offset) if offset else config)
            for k, offset in enumerate(draw_offsets(n, spacing))]


def run_draw(draw: Draw) -> dict:
    """One draw's record (its summary's figures); never raises."""
    from ..scenario import run_walk
    from ..summary import exceeded_spec_limits

    record = {"index": draw.index, "hip_x_offset": draw.offset, "error": None}
    start = time.perf_counter()
    try:
        s = run_walk(draw.config).summary
    except Exception as error:
        record.update(error=f"{type(error).__name__}: {error}", wall_s=time.perf_counter() - start)
        return record
    record.update(fell=bool(s["fell"]), fall_time=s["fall_time"], fall_reason=s["fall_reason"],
                  step_lengths=s["step_lengths"], mean_speed=s["mean_speed"],
                  spec_limits_held=bool(s["spec_limits_held"]), exceeded=exceeded_spec_limits(s),
                  violated_solves=s["violated_solves"], nmpc_ms=s["nmpc_ms"],
                  wall_s=time.perf_counter() - start)
    return record


def tally(records: list[dict]) -> dict:
    """What the draws share: counts of those that walked (no fall) and that held every SPEC
    bound, the range of their steps after the first [m], and the median over the draws of
    their violated solves and NMPC median / p99 [ms]."""
    done = [r for r in records if not r.get("error")]
    walked = [r for r in done if not r["fell"]]
    steps = [x for r in done for x in r["step_lengths"][1:]]

    def median(values):
        return float(np.median(values)) if values else None

    return {"draws": len(records), "errors": len(records) - len(done), "walked": len(walked),
            "held": sum(1 for r in walked if r["spec_limits_held"]),
            "steps_after_first": [min(steps), max(steps)] if steps else None,
            "violated_solves_median": median([r["violated_solves"] for r in done]),
            "nmpc_median_ms_median": median([r["nmpc_ms"]["median"] for r in done]),
            "nmpc_p99_ms_median": median([r["nmpc_ms"]["p99"] for r in done]),
            "falls": sorted(f"{r['fall_reason']}" for r in done if r["fell"])}


def draws_markdown(records: list[dict], summary: dict) -> str:
    """One row per draw, then the tally."""
    lines = ["| draw | hip x offset [mm] | outcome | steps [m] | SPEC bounds exceeded | violated solves | "
             "NMPC median / p99 [ms] |", "|---|---|---|---|---|---|---|"]
    for r in sorted(records, key=lambda r: r["index"]):
        if r.get("error"):
            lines.append(f"| {r['index']} | {1e3 * r['hip_x_offset']:+.1f} | error: {r['error']} | | | | |")
            continue
        steps = r["step_lengths"]
        shown = f"{len(steps)} of {min(steps):.3f}-{max(steps):.3f}" if steps else "none"
        outcome = f"falls at {r['fall_time']:.2f} s: {r['fall_reason']}" if r["fell"] else "walks"
        lines.append(f"| {r['index']} | {1e3 * r['hip_x_offset']:+.1f} | {outcome} | {shown} | "
                     f"{', '.join(r['exceeded']) or 'held'} | {r['violated_solves']} | "
                     f"{r['nmpc_ms']['median']:.1f} / {r['nmpc_ms']['p99']:.0f} |")
    span = summary["steps_after_first"]
    lines += ["", f"{summary['walked']} of {summary['draws']} walked, {summary['held']} with every SPEC bound held; "
              f"steps after the first {'-' if span is None else f'{span[0]:.3f}-{span[1]:.3f} m'}; medians over "
              f"the draws: {summary['violated_solves_median']} violated solves, NMPC median "
              f"{summary['nmpc_median_ms_median']:.1f} ms, p99 {summary['nmpc_p99_ms_median']:.0f} ms."
              if summary["draws"] > summary["errors"] else
              f"{summary['errors']} of {summary['draws']} draws failed with an error."]
    return "\n".join(lines) + "\n"
