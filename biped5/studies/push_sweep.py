"""Push-recovery envelope (issue 6): ``biped5 sweep``.

A grid of pushes, magnitude x onset phase x mode, each a full closed-loop run: the paper's
torque on joint 1 (the stance ankle, ``--push torque``, magnitudes in N m) or a body push,
a horizontal force at the torso's centre of mass (``--push force``, magnitudes in N; its
impulse, force x duration in N s, is what the tables show). The onsets are placed over one gait cycle of each mode's undisturbed walk
(from its 1st to its 2nd impact, measured from the run's events), spread evenly inside the
double support (DSP, impact -> lift-off) and the single support (SSP, lift-off -> impact).
Writes a table (JSON, CSV), a heat map (PNG) and the largest survivable push per phase.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import itertools
import time
from pathlib import Path
from typing import TYPE_CHECKING, Iterable, Sequence

import numpy as np

from ..errors import ConfigError
from ..nmpc import MODES
from .executor import run_parallel
from .writers import mode_rank, write_csv, write_json

if TYPE_CHECKING:
    from ..scenario import WalkConfig

PUSH_DURATION = 0.2  # [s], the paper's push length
AFTER_PUSH = 1.5  # [s] simulated after the push ends
REFERENCE_DURATION = 2.4  # [s] undisturbed run that measures the gait cycle

#: name -> (magnitudes [N m] for a torque push, [N] for a force push, onsets in DSP, onsets in SSP)
GRIDS = {
    "small": ((-400.0, 200.0, 400.0), 1, 1),
    "paper": (tuple(float(t) for t in range(-600, 700, 100) if t != 0), 5, 3),
}
#: Kinds of push a sweep applies: "torque" on joint 1 [N m], "force" at the torso's CoM [N].
PUSH_KINDS = ("torque", "force")
#: Unit of a magnitude of each kind.
MAGNITUDE_UNITS = {"torque": "N m", "force": "N"}


# ----------------------------------------------------------------------------- gait
@dataclasses.dataclass(frozen=True)
class GaitCycle:
    """One gait cycle of an undisturbed walk, from an impact to the next one [s]."""

    mode: str
    impact: float  # start of the cycle (DSP begins)
    liftoff: float  # DSP -> SSP
    next_impact: float  # end of the cycle
    step_length: float | None = None  # of the step that ends the cycle [m]

    @property
    def period(self) -> float:
        return self.next_impact - self.impact

    @property
    def dsp_fraction(self) -> float:
        return (self.liftoff - self.impact) / self.period

    def phase(self, t: float) -> tuple[float, str]:
        """(fraction of the cycle in [0, 1), "DSP" or "SSP") of time t."""
        fraction = (t - self.impact) / self.period
        return fraction, ("DSP" if t < self.liftoff else "SSP")

    def onsets(self, n_dsp: int, n_ssp: int) -> list[float]:
        """n_dsp onsets evenly inside the DSP, n_ssp inside the SSP (cell midpoints), 1 ms grid."""
        dsp = [self.impact + (k + 0.5) / n_dsp * (self.liftoff - self.impact) for k in range(n_dsp)]
        ssp = [self.liftoff + (k + 0.5) / n_ssp * (self.next_impact - self.liftoff) for k in range(n_ssp)]
        return [round(t, 3) for t in dsp + ssp]


def gait_cycle(log, mode: str, first: int = 0) -> GaitCycle:
    """The cycle from impact ``first`` to impact ``first + 1`` of a log's events.

    Raises:
        ConfigError: the run did not make the two impacts with a lift-off between them.
    """
    times = np.asarray(log.arrays["event_time"], float)
    kinds = np.asarray(log.arrays["event_kind"]).astype(str)
    impacts = np.sort(times[kinds == "impact"])
    liftoffs = np.sort(times[kinds == "liftoff"])
    if impacts.size < first + 2:
        raise ConfigError(f"the undisturbed {mode} run made {impacts.size} impacts; a gait cycle needs {first + 2}")
    start, end = impacts[first], impacts[first + 1]
    between = liftoffs[(liftoffs > start) & (liftoffs < end)]
    if between.size != 1:
        raise ConfigError(f"the undisturbed {mode} run has {between.size} lift-offs between its impacts at "
                          f"{start:.3f} s and {end:.3f} s; expected one")
    lengths = log.step_lengths()
    length = float(lengths[first + 1]) if lengths.size > first + 1 else None
    return GaitCycle(mode, float(start), float(between[0]), float(end), length)


def measure_gait(mode: str, duration: float = REFERENCE_DURATION, contact: str | None = "physical",
                 base: WalkConfig | None = None) -> dict:
    """Run the undisturbed walk (``base``, a WalkConfig or None, with ``mode`` and
    ``contact``; ``scenario.study_config``) and return its 1st-to-2nd-impact cycle (JSON-able)."""
    from ..scenario import run_walk, study_config

    result = run_walk(study_config(base, mode, contact, duration=duration, push_torque=0.0, push_force=0.0))
    if result.summary["fell"]:
        raise ConfigError(f"the undisturbed {mode} walk fell at {result.summary['fall_time']:.3f} s")
    return dataclasses.asdict(gait_cycle(result.log, mode))


# ---------------------------------------------------------------------------- cases
@dataclasses.dataclass(frozen=True)
class PushCase:
    """One closed-loop run of the sweep: a push of ``magnitude`` at ``onset``, a torque on
    joint 1 [N m] or a force at the torso's CoM [N] (``kind``)."""

    mode: str
    magnitude: float  # [N m] or [N]
    onset: float  # [s]
    duration: float  # simulated [s]
    push_duration: float = PUSH_DURATION  # [s]
    phase: float | None = None  # fraction of the reference cycle
    support: str | None = None  # "DSP" or "SSP" in the reference cycle
    slot: str | None = None  # "DSP 2/5": the onset's place in its support phase (compares modes)
    contact: str = "physical"  # the plant's contact mode (PlantConfig.contact)
    base: WalkConfig | None = None  # every setting not above (``--config``; None: the defaults)
    kind: str = "torque"  # PUSH_KINDS

    @property
    def impulse(self) -> float | None:
        """A force push's impulse [N s] (None for a torque push)."""
        return self.magnitude * self.push_duration if self.kind == "force" else None

    @property
    def phase_label(self) -> str:
        if self.phase is None:
            return f"t={self.onset:.3f}s"
        return f"{self.phase:.2f} {self.support}"

    @property
    def key(self) -> tuple:
        return (self.mode, float(self.magnitude), round(float(self.onset), 6))

    def walk_config(self):
        from ..scenario import study_config

        push = {"push_torque": float(self.magnitude)} if self.kind == "torque" else {"push_force": float(self.magnitude)}
        return study_config(self.base, self.mode, self.contact, duration=self.duration, push_start=float(self.onset),
                            push_duration=self.push_duration, **push)


def build_cases(gaits: dict[str, dict], magnitudes: Sequence[float], n_dsp: int, n_ssp: int,
                after: float = AFTER_PUSH, push_duration: float = PUSH_DURATION,
                contact: str = "physical", base: WalkConfig | None = None, kind: str = "torque") -> list[PushCase]:
    """The grid: for each mode's cycle, n_dsp + n_ssp onsets x magnitudes of the ``kind`` of
    push; run to push end + after."""
    per_mode = []
    for mode, gait in gaits.items():
        cases = []
        per_mode.append(cases)
        cycle = GaitCycle(**gait)
        slots = [f"DSP {k + 1}/{n_dsp}" for k in range(n_dsp)] + [f"SSP {k + 1}/{n_ssp}" for k in range(n_ssp)]
        for onset, slot in zip(cycle.onsets(n_dsp, n_ssp), slots):
            fraction, support = cycle.phase(onset)
            for magnitude in magnitudes:
                cases.append(PushCase(mode, float(magnitude), onset, round(onset + push_duration + after, 3),
                                      push_duration, round(fraction, 3), support, slot, contact, base, kind))
    # modes interleaved (same slot and torque side by side): a partial sweep still compares them
    return [case for group in itertools.zip_longest(*per_mode) for case in group if case is not None]


def run_case(case: PushCase) -> dict:
    """Run one case; never raises (an exception becomes the record's ``error``)."""
    from ..scenario import run_walk

    record = case_record(case)
    start = time.perf_counter()
    try:
        summary = run_walk(case.walk_config()).summary
    except Exception as error:  # recorded, not raised: one bad case must not end a sweep
        record.update(error=f"{type(error).__name__}: {error}", wall_s=time.perf_counter() - start)
        return record
    record.update(
        fell=bool(summary["fell"]), fall_time=summary["fall_time"], fall_reason=summary["fall_reason"],
        n_steps=len(summary["step_lengths"]), step_lengths=summary["step_lengths"],
        mean_speed=summary.get("mean_speed"), qp_failures=summary.get("qp_failures"),
        wall_s=time.perf_counter() - start, error=None)
    return record


def case_record(case: PushCase) -> dict:
    return {"mode": case.mode, "kind": case.kind, "magnitude": float(case.magnitude), "impulse": case.impulse,
            "onset": float(case.onset), "phase": case.phase,
            "support": case.support, "slot": case.slot, "phase_label": case.phase_label, "duration": case.duration,
            "contact": case.contact,
            "push_duration": case.push_duration, "fell": None, "fall_time": None, "fall_reason": None,
            "n_steps": None, "mean_speed": None, "error": None}


# --------------------------------------------------------------------------- tables
CSV_COLUMNS = ("mode", "kind", "magnitude", "impulse", "onset", "phase", "support", "slot", "phase_label", "duration", "fell", "fall_time",
               "n_steps", "mean_speed", "error", "fall_reason", "wall_s")


def _sort_key(record: dict) -> tuple:
    return (mode_rank(record["mode"]), record["onset"], record["magnitude"])


def survived(record: dict) -> bool:
    """A case ran to its end without a fall (an error or a missing result is not survived)."""
    return record.get("fell") is False and not record.get("error")


def max_survivable(records: Iterable[dict]) -> dict:
    """{mode: {phase_label: {"positive": M+, "negative": M-}}}: per sign, the largest
    |magnitude| such that it and every smaller tested push of that sign (same mode and onset)
    survived; 0.0 when the smallest one fell or failed (0 is the undisturbed walk); None
    when no push of that sign was run. Errors and missing cases end the run of survivors."""
    groups: dict[tuple, list[dict]] = {}
    for record in records:
        groups.setdefault((record["mode"], record["onset"]), []).append(record)
    table: dict[str, dict] = {}
    for (mode, onset), group in sorted(groups.items(), key=lambda item: _sort_key(item[1][0])):
        entry = {}
        for sign, name in ((1, "positive"), (-1, "negative")):
            same = sorted((r for r in group if r["magnitude"] * sign > 0), key=lambda r: abs(r["magnitude"]))
            if not same:
                entry[name] = None
                continue
            best = 0.0
            for record in same:
                if not survived(record):
                    break
                best = record["magnitude"]
            entry[name] = best
        table.setdefault(mode, {})[group[0]["phase_label"]] = entry
    return table


def sweep_report(records: list[dict], meta: dict, n_cases: int) -> dict:
    records = sorted(records, key=_sort_key)
    cases = [{k: v for k, v in r.items()} for r in records]
    counts = {mode: {"survived": sum(1 for r in records if r["mode"] == mode and survived(r)),
                     "fell": sum(1 for r in records if r["mode"] == mode and r.get("fell") is True),
                     "error": sum(1 for r in records if r["mode"] == mode and r.get("error"))}
              for mode in sorted({r["mode"] for r in records}, key=mode_rank)}
    table = max_survivable(records)
    report = {**meta, "n_cases": n_cases, "n_done": len(records), "complete": len(records) == n_cases,
              "counts": counts, "max_survivable": table, "cases": cases}
    if meta.get("kind") == "force":  # the same table in impulse, force x duration [N s]
        duration = meta["push_duration"]
        report["max_survivable_impulse"] = {
            mode: {label: {sign: None if value is None else value * duration for sign, value in entry.items()}
                   for label, entry in phases.items()} for mode, phases in table.items()}
    return report


def format_signed(value) -> str:
    """A magnitude with its sign ("+400"), "n/a" for None (no push of that sign run)."""
    return "n/a" if value is None else f"{value:+.0f}"


def magnitude_label(kind: str, push_duration: float) -> str:
    """What a magnitude of the kind is, with its unit (a force's impulse too)."""
    if kind == "force":
        return f"force at the torso's CoM [N] (impulse: x {push_duration:g} s)"
    return "torque on joint 1 [N m]"


def sweep_markdown(report: dict) -> str:
    """Two markdown tables: the largest survivable push per onset slot and mode, and the
    survived / fell counts per mode."""
    cases = report["cases"]
    modes = [m for m in MODES if any(c["mode"] == m for c in cases)]
    slots = []
    for c in sorted(cases, key=lambda c: (c["support"] != "DSP", c["onset"])):
        if c.get("slot") not in slots:
            slots.append(c.get("slot"))
    table = report["max_survivable"]
    unit = MAGNITUDE_UNITS[report.get("kind", "torque")]
    head = "| onset slot | " + " | ".join(f"{m}: phase, onset [s] | {m}: max push - / + [{unit}]" for m in modes) + " |"
    lines = [head, "|---|" + "---|---|" * len(modes)]

    for slot in slots:
        cells = []
        for mode in modes:
            mine = [c for c in cases if c["mode"] == mode and c.get("slot") == slot]
            if not mine:
                cells += ["", ""]
                continue
            entry = table[mode][mine[0]["phase_label"]]
            cells += [f"{mine[0]['phase']:.2f} ({mine[0]['support']}), {mine[0]['onset']:.3f}",
                      f"{format_signed(entry['negative'])} / {format_signed(entry['positive'])}"]
        lines.append(f"| {slot} | " + " | ".join(cells) + " |")
    lines += ["", "| mode | survived | fell | error |", "|---|---|---|---|"]
    lines += [f"| {m} | {n['survived']} | {n['fell']} | {n['error']} |" for m, n in report["counts"].items()]
    return "\n".join(lines) + "\n"


def plot_envelope(records: list[dict], path: Path, title: str | None = None) -> Path:
    """Heat map: survived / fell / error per magnitude x onset phase, one panel per mode."""
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    modes = sorted({r["mode"] for r in records}, key=mode_rank) or list(MODES)
    magnitudes = sorted({r["magnitude"] for r in records})
    kind = records[0].get("kind", "torque") if records else "torque"
    push_duration = records[0]["push_duration"] if records else PUSH_DURATION
    label = magnitude_label(kind, push_duration)
    title = title or f"Push envelope ({label.split(' [')[0]}, {push_duration:g} s)"
    fig = Figure(figsize=(4.2 * len(modes) + 2.2, 0.42 * max(len(magnitudes), 3) + 2.2), layout="constrained")
    axes = fig.subplots(1, len(modes), squeeze=False)[0]
    colours = ListedColormap(["#f2f2f2", "#4daf4a", "#e41a1c", "#999999"])  # not run, survived, fell, error
    for ax, mode in zip(axes, modes):
        mine = [r for r in records if r["mode"] == mode]
        onsets = sorted({r["onset"] for r in mine})
        labels = {r["onset"]: r["phase_label"] for r in mine}
        grid = np.zeros((len(magnitudes), len(onsets)))
        for r in mine:
            i, j = magnitudes.index(r["magnitude"]), onsets.index(r["onset"])
            grid[i, j] = 3 if r.get("error") else (2 if r.get("fell") else 1)
            if r.get("fell") and not r.get("error") and r.get("fall_time") is not None:
                ax.text(j, i, f"{r['fall_time'] - r['onset']:.2f}", ha="center", va="center", fontsize=6, color="white")
        ax.imshow(grid, cmap=colours, vmin=-0.5, vmax=3.5, origin="lower", aspect="auto", interpolation="nearest")
        ax.set_xticks(range(len(onsets)), [f"{labels[o]}\n{o:.2f} s" for o in onsets], fontsize=7)
        ticks = [f"{m:+.0f}" + (f" ({m * push_duration:+.0f} N s)" if kind == "force" else "") for m in magnitudes]
        ax.set_yticks(range(len(magnitudes)), ticks, fontsize=7)
        ax.set_xticks(np.arange(len(onsets) + 1) - 0.5, minor=True)
        ax.set_yticks(np.arange(len(magnitudes) + 1) - 0.5, minor=True)
        ax.grid(which="minor", color="white", linewidth=1.5)
        ax.tick_params(which="minor", length=0)
        ax.set_title(f"{mode} mode")
    axes[0].set_ylabel("push " + label)
    fig.supxlabel("push onset: fraction of the gait cycle from impact, support phase, time [s]", fontsize=9)
    fig.legend(handles=[Patch(color=colours(1), label="survived"), Patch(color=colours(2), label="fell (s after onset)"),
                        Patch(color=colours(3), label="error"), Patch(color=colours(0), label="not run")],
               loc="outside right center", ncols=1, fontsize=8)
    fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    return path


def run_sweep(cases: Sequence[PushCase], executor: cf.Executor | None = None, json_path: Path | None = None,
              csv_path: Path | None = None, png_path: Path | None = None, meta: dict | None = None,
              progress: bool = True, done: Sequence[dict] = ()) -> dict:
    """Run the cases (skipping those in ``done``, earlier records), writing the JSON and CSV
    after every finished case and the PNG at the end (or on interrupt). Returns the report."""
    meta = dict(meta or {})
    done_keys = {(r["mode"], float(r["magnitude"]), round(float(r["onset"]), 6)) for r in done}
    todo = [c for c in cases if c.key not in done_keys]
    by_key = {c.key: c for c in cases}
    records = []  # earlier records of this grid's cases, their labels refreshed from the grid
    for r in done:
        case = by_key.get((r["mode"], float(r["magnitude"]), round(float(r["onset"]), 6)))
        if case is not None:
            fresh = case_record(case)
            records.append({**r, **{k: fresh[k] for k in ("phase", "support", "slot", "phase_label", "duration")}})
    n_cases = len(cases)

    def save(final: bool = False) -> dict:
        report = sweep_report(records, meta, n_cases)
        if json_path is not None:
            write_json(json_path, report)
        if csv_path is not None:
            write_csv(csv_path, sorted(records, key=_sort_key), CSV_COLUMNS)
        if final and png_path is not None and records:
            plot_envelope(records, png_path)
        return report

    def error_record(case: PushCase, message: str) -> dict:
        return {**case_record(case), "error": message}

    save()
    try:
        run_parallel(run_case, todo, executor, on_result=lambda r: (records.append(r), save()), progress=progress,
                     error_record=error_record, desc="sweep")
    except BaseException:
        save(final=True)
        raise
    return save(final=True)
