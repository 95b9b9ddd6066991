"""Push-recovery envelope and robustness studies (issue 6).

Three studies, each a set of full closed-loop runs:

* ``biped5 sweep``: a grid of pushes on joint 1 (stance ankle), magnitude x onset phase x
  mode. The onsets are placed over one gait cycle of each mode's undisturbed walk (from its
  1st to its 2nd impact, measured from the run's events), spread evenly inside the double
  support (DSP, impact -> lift-off) and the single support (SSP, lift-off -> impact). Writes
  a table (JSON, CSV), a heat map (PNG) and the largest survivable push per phase.
* ``biped5 long-walk``: one long undisturbed walk; spread of step length and period.
* ``biped5 mismatch``: the controller keeps the nominal model while the plant uses a
  modified one (torso mass +-10 %, link rotational inertias +-20 %).

Runs go through a ``concurrent.futures``-style executor: local processes by default, or
a Dask distributed client (``--dask ADDRESS`` or ``--dask local``). A case that raises is
recorded as an error and never stops the study; results are written as cases finish.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import contextlib
import csv
import dataclasses
import functools
import itertools
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterable, Iterator, Sequence

import numpy as np

from .errors import ConfigError

MODES = ("adaptive", "fixed")
PUSH_DURATION = 0.2  # [s], the paper's push length
AFTER_PUSH = 1.5  # [s] simulated after the push ends
REFERENCE_DURATION = 2.4  # [s] undisturbed run that measures the gait cycle

#: name -> (torques [N m], onsets in DSP, onsets in SSP)
GRIDS = {
    "small": ((-400.0, 200.0, 400.0), 1, 1),
    "paper": (tuple(float(t) for t in range(-600, 700, 100) if t != 0), 5, 3),
}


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


def measure_gait(mode: str, duration: float = REFERENCE_DURATION, contact: str = "physical") -> dict:
    """Run the undisturbed walk and return its 1st-to-2nd-impact cycle (JSON-able)."""
    from .nmpc import NmpcConfig
    from .plant import PlantConfig
    from .scenario import WalkConfig, run_walk

    result = run_walk(WalkConfig(duration=duration, nmpc=NmpcConfig(mode=mode), plant=PlantConfig(contact=contact)))
    if result.summary["fell"]:
        raise ConfigError(f"the undisturbed {mode} walk fell at {result.summary['fall_time']:.3f} s")
    return dataclasses.asdict(gait_cycle(result.log, mode))


# ---------------------------------------------------------------------------- cases
@dataclasses.dataclass(frozen=True)
class PushCase:
    """One closed-loop run of the sweep: a push of ``torque`` on joint 1 at ``onset``."""

    mode: str
    torque: float  # [N m]
    onset: float  # [s]
    duration: float  # simulated [s]
    push_duration: float = PUSH_DURATION  # [s]
    phase: float | None = None  # fraction of the reference cycle
    support: str | None = None  # "DSP" or "SSP" in the reference cycle
    slot: str | None = None  # "DSP 2/5": the onset's place in its support phase (compares modes)
    contact: str = "physical"  # the plant's contact mode (PlantConfig.contact)

    @property
    def phase_label(self) -> str:
        if self.phase is None:
            return f"t={self.onset:.3f}s"
        return f"{self.phase:.2f} {self.support}"

    @property
    def key(self) -> tuple:
        return (self.mode, float(self.torque), round(float(self.onset), 6))

    def walk_config(self):
        from .nmpc import NmpcConfig
        from .plant import PlantConfig
        from .scenario import WalkConfig

        return WalkConfig(duration=self.duration, push_torque=float(self.torque), push_start=float(self.onset),
                          push_duration=self.push_duration, nmpc=NmpcConfig(mode=self.mode),
                          plant=PlantConfig(contact=self.contact))


def build_cases(gaits: dict[str, dict], torques: Sequence[float], n_dsp: int, n_ssp: int,
                after: float = AFTER_PUSH, push_duration: float = PUSH_DURATION,
                contact: str = "physical") -> list[PushCase]:
    """The grid: for each mode's cycle, n_dsp + n_ssp onsets x torques; run to push end + after."""
    per_mode = []
    for mode, gait in gaits.items():
        cases = []
        per_mode.append(cases)
        cycle = GaitCycle(**gait)
        slots = [f"DSP {k + 1}/{n_dsp}" for k in range(n_dsp)] + [f"SSP {k + 1}/{n_ssp}" for k in range(n_ssp)]
        for onset, slot in zip(cycle.onsets(n_dsp, n_ssp), slots):
            fraction, support = cycle.phase(onset)
            for torque in torques:
                cases.append(PushCase(mode, float(torque), onset, round(onset + push_duration + after, 3),
                                      push_duration, round(fraction, 3), support, slot, contact))
    # modes interleaved (same slot and torque side by side): a partial sweep still compares them
    return [case for group in itertools.zip_longest(*per_mode) for case in group if case is not None]


def run_case(case: PushCase) -> dict:
    """Run one case; never raises (an exception becomes the record's ``error``)."""
    from .scenario import run_walk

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
    return {"mode": case.mode, "torque": float(case.torque), "onset": float(case.onset), "phase": case.phase,
            "support": case.support, "slot": case.slot, "phase_label": case.phase_label, "duration": case.duration,
            "contact": case.contact,
            "push_duration": case.push_duration, "fell": None, "fall_time": None, "fall_reason": None,
            "n_steps": None, "mean_speed": None, "error": None}


# ------------------------------------------------------------------------ executors
@contextlib.contextmanager
def make_executor(dask: str | None = None, max_workers: int = 2) -> Iterator[cf.Executor]:
    """A ``concurrent.futures`` executor: local processes, or a Dask client's executor.

    Args:
        dask: None for a ProcessPoolExecutor; "local" for a Dask LocalCluster of
            ``max_workers`` single-threaded worker processes; else a scheduler address.
        max_workers: local worker processes.
    """
    if dask is None:
        import multiprocessing

        # spawn: workers start clean (no inherited threads or Pinocchio state)
        with cf.ProcessPoolExecutor(max_workers=max_workers, mp_context=multiprocessing.get_context("spawn")) as pool:
            yield pool
        return
    try:
        from distributed import Client, LocalCluster
    except ModuleNotFoundError:
        raise ConfigError("--dask needs the 'distributed' package (pip install 'biped5[dask]')") from None
    if dask == "local":
        cluster = LocalCluster(n_workers=max_workers, threads_per_worker=1, dashboard_address=None)
        client = Client(cluster)
    else:
        cluster, client = None, Client(dask)
    try:
        yield dask_executor(client)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def dask_executor(client) -> cf.Executor:
    """The ``concurrent.futures`` face of a Dask client (calls are not cached: pure=False)."""
    return client.get_executor(pure=False)


def run_parallel(fn: Callable[[Any], dict], items: Sequence, executor: cf.Executor | None,
                 on_result: Callable[[dict], None] | None = None, progress: bool = True,
                 error_record: Callable[[Any, str], dict] | None = None, desc: str = "runs") -> list[dict]:
    """Map ``fn`` over ``items`` on ``executor`` (in this process if None), results in
    completion order; ``on_result`` is called on each as it arrives. A future that raises
    (e.g. a dead worker) becomes ``error_record(item, message)``. On KeyboardInterrupt the
    pending work is cancelled and the interrupt re-raised (results so far already passed
    to ``on_result``)."""
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=len(items), unit="run", desc=desc, file=sys.stderr)
    results = []

    def take(record: dict) -> None:
        results.append(record)
        if on_result is not None:
            on_result(record)
        if bar is not None:
            bar.update(1)

    def failed(item, error: BaseException) -> dict:
        message = f"{type(error).__name__}: {error}"
        return error_record(item, message) if error_record else {"item": repr(item), "error": message}

    try:
        if executor is None:
            for item in items:
                try:
                    take(fn(item))
                except Exception as error:
                    take(failed(item, error))
            return results
        futures = {executor.submit(fn, item): item for item in items}
        try:
            for future in cf.as_completed(futures):
                try:
                    take(future.result())
                except Exception as error:
                    take(failed(futures[future], error))
        except BaseException:
            for future in futures:
                future.cancel()
            raise
        return results
    finally:
        if bar is not None:
            bar.close()


# --------------------------------------------------------------------------- tables
def _write_atomic(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


CSV_COLUMNS = ("mode", "torque", "onset", "phase", "support", "slot", "phase_label", "duration", "fell", "fall_time",
               "n_steps", "mean_speed", "error", "fall_reason", "wall_s")


def _sort_key(record: dict) -> tuple:
    return (MODES.index(record["mode"]) if record["mode"] in MODES else 99, record["onset"], record["torque"])


def max_survivable(records: Iterable[dict]) -> dict:
    """{mode: {phase_label: {"positive": T+, "negative": T-}}}: per sign, the largest
    |torque| such that it and every smaller tested push of that sign (same mode and onset)
    survived; 0.0 when the smallest one fell or failed (0 is the undisturbed walk); None
    when no push of that sign was run. Errors and missing cases end the run of survivors."""
    groups: dict[tuple, list[dict]] = {}
    for record in records:
        groups.setdefault((record["mode"], record["onset"]), []).append(record)
    table: dict[str, dict] = {}
    for (mode, onset), group in sorted(groups.items(), key=lambda item: _sort_key(item[1][0])):
        entry = {}
        for sign, name in ((1, "positive"), (-1, "negative")):
            same = sorted((r for r in group if r["torque"] * sign > 0), key=lambda r: abs(r["torque"]))
            if not same:
                entry[name] = None
                continue
            best = 0.0
            for record in same:
                if record.get("error") or record.get("fell") is not False:
                    break
                best = record["torque"]
            entry[name] = best
        table.setdefault(mode, {})[group[0]["phase_label"]] = entry
    return table


def sweep_report(records: list[dict], meta: dict, n_cases: int) -> dict:
    records = sorted(records, key=_sort_key)
    cases = [{k: v for k, v in r.items()} for r in records]
    counts = {mode: {"survived": sum(1 for r in records if r["mode"] == mode and r.get("fell") is False and not r.get("error")),
                     "fell": sum(1 for r in records if r["mode"] == mode and r.get("fell") is True),
                     "error": sum(1 for r in records if r["mode"] == mode and r.get("error"))}
              for mode in sorted({r["mode"] for r in records}, key=lambda m: MODES.index(m) if m in MODES else 99)}
    return {**meta, "n_cases": n_cases, "n_done": len(records), "complete": len(records) == n_cases,
            "counts": counts, "max_survivable": max_survivable(records), "cases": cases}


def _signed(value) -> str:
    return "n/a" if value is None else f"{value:+.0f}"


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
    head = "| onset slot | " + " | ".join(f"{m}: phase, onset [s] | {m}: max push - / + [N m]" for m in modes) + " |"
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
                      f"{_signed(entry['negative'])} / {_signed(entry['positive'])}"]
        lines.append(f"| {slot} | " + " | ".join(cells) + " |")
    lines += ["", "| mode | survived | fell | error |", "|---|---|---|---|"]
    lines += [f"| {m} | {n['survived']} | {n['fell']} | {n['error']} |" for m, n in report["counts"].items()]
    return "\n".join(lines) + "\n"


def write_json(path: Path, report: dict) -> None:
    _write_atomic(Path(path), json.dumps(report, indent=1, default=float))


def write_csv(path: Path, records: list[dict]) -> None:
    import io

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=CSV_COLUMNS, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    for record in sorted(records, key=_sort_key):
        writer.writerow({k: ("" if record.get(k) is None else record.get(k)) for k in CSV_COLUMNS})
    _write_atomic(Path(path), buffer.getvalue())


def plot_envelope(records: list[dict], path: Path, title: str = "Push envelope (torque on joint 1, 0.2 s)") -> Path:
    """Heat map: survived / fell / error per torque x onset phase, one panel per mode."""
    from matplotlib.colors import ListedColormap
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    modes = sorted({r["mode"] for r in records}, key=lambda m: MODES.index(m) if m in MODES else 99) or list(MODES)
    torques = sorted({r["torque"] for r in records})
    fig = Figure(figsize=(4.2 * len(modes) + 2.2, 0.42 * max(len(torques), 3) + 2.2), layout="constrained")
    axes = fig.subplots(1, len(modes), squeeze=False)[0]
    colours = ListedColormap(["#f2f2f2", "#4daf4a", "#e41a1c", "#999999"])  # not run, survived, fell, error
    for ax, mode in zip(axes, modes):
        mine = [r for r in records if r["mode"] == mode]
        onsets = sorted({r["onset"] for r in mine})
        labels = {r["onset"]: r["phase_label"] for r in mine}
        grid = np.zeros((len(torques), len(onsets)))
        for r in mine:
            i, j = torques.index(r["torque"]), onsets.index(r["onset"])
            grid[i, j] = 3 if r.get("error") else (2 if r.get("fell") else 1)
            if r.get("fell") and not r.get("error") and r.get("fall_time") is not None:
                ax.text(j, i, f"{r['fall_time'] - r['onset']:.2f}", ha="center", va="center", fontsize=6, color="white")
        ax.imshow(grid, cmap=colours, vmin=-0.5, vmax=3.5, origin="lower", aspect="auto", interpolation="nearest")
        ax.set_xticks(range(len(onsets)), [f"{labels[o]}\n{o:.2f} s" for o in onsets], fontsize=7)
        ax.set_yticks(range(len(torques)), [f"{t:+.0f}" for t in torques], fontsize=7)
        ax.set_xticks(np.arange(len(onsets) + 1) - 0.5, minor=True)
        ax.set_yticks(np.arange(len(torques) + 1) - 0.5, minor=True)
        ax.grid(which="minor", color="white", linewidth=1.5)
        ax.tick_params(which="minor", length=0)
        ax.set_title(f"{mode} mode")
    axes[0].set_ylabel("push torque on joint 1 [N m]")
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
    done_keys = {(r["mode"], float(r["torque"]), round(float(r["onset"]), 6)) for r in done}
    todo = [c for c in cases if c.key not in done_keys]
    by_key = {c.key: c for c in cases}
    records = []  # earlier records of this grid's cases, their labels refreshed from the grid
    for r in done:
        case = by_key.get((r["mode"], float(r["torque"]), round(float(r["onset"]), 6)))
        if case is not None:
            fresh = case_record(case)
            records.append({**r, **{k: fresh[k] for k in ("phase", "support", "slot", "phase_label", "duration")}})
    n_cases = len(cases)

    def save(final: bool = False) -> dict:
        report = sweep_report(records, meta, n_cases)
        if json_path is not None:
            write_json(json_path, report)
        if csv_path is not None:
            write_csv(csv_path, records)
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


# -------------------------------------------------------------------- mismatch model
def perturbed_biped(torso_mass_scale: float = 1.0, inertia_scale: float = 1.0, urdf: str | None = None):
    """The URDF model with the torso's mass and every link's rotational inertia scaled.

    The torso (joint 3, link 'torso') keeps its CoM lever and its inertia about its CoM
    (a mass change only); ``inertia_scale`` multiplies the inertia tensor about each link's
    CoM, masses and levers unchanged. Both changes are leg-symmetric, so they survive the
    relabelling at impact.
    """
    import pinocchio as pin

    from .model import Biped, load_model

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
    from .scenario import run_walk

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


def mismatch_record(case: MismatchCase) -> dict:
    return {"name": case.name, "mode": case.mode, "torso_mass_scale": case.torso_mass_scale,
            "inertia_scale": case.inertia_scale, "duration": case.duration, "contact": case.contact,
            "fell": None, "walks": None, "error": None}


def run_mismatch_case(case: MismatchCase) -> dict:
    """One mismatch run (plant perturbed, controller nominal); never raises."""
    from .nmpc import NmpcConfig
    from .plant import PlantConfig
    from .scenario import WalkConfig

    record = mismatch_record(case)
    start = time.perf_counter()
    try:
        plant = perturbed_biped(case.torso_mass_scale, case.inertia_scale)
        config = WalkConfig(duration=case.duration, nmpc=NmpcConfig(mode=case.mode),
                            plant=PlantConfig(contact=case.contact))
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
    lines = ["| plant model (controller: nominal) | mode | walks? | steps | mean step [m] | step range [m] | mean period [s] | mean speed [m/s] | fell at [s] |",
             "|---|---|---|---|---|---|---|---|---|"]
    order = [name for name, *_ in MISMATCH_CASES]
    for r in sorted(records, key=lambda r: (order.index(r["name"]) if r["name"] in order else 99,
                                            MODES.index(r["mode"]) if r["mode"] in MODES else 99)):
        if r.get("error"):
            lines.append(f"| {r['name']} | {r['mode']} | error: {r['error']} | | | | | | |")
            continue

        def fmt(value, spec):
            return "-" if value is None else format(value, spec)

        lengths = r.get("step_lengths") or []
        spread = f"{min(lengths):.3f} - {max(lengths):.3f}" if lengths else "-"
        lines.append(f"| {r['name']} | {r['mode']} | {'yes' if r['walks'] else 'no'} | {r['n_steps']} | "
                     f"{fmt(r['step_length_mean'], '.3f')} | {spread} | {fmt(r['step_period_mean'], '.3f')} | "
                     f"{fmt(r['mean_speed'], '.3f')} | {fmt(r['fall_time'], '.3f')} |")
    return "\n".join(lines) + "\n"


# ------------------------------------------------------------------------ long walk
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


# ------------------------------------------------------------------------------ CLI
def _floats(text: str) -> list[float]:
    try:
        return [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated numbers, got {text!r}") from None


def _modes(text: str) -> list[str]:
    modes = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in modes if m not in MODES]
    if bad or not modes:
        raise argparse.ArgumentTypeError(f"modes must be from {MODES}, got {text!r}")
    return modes


def _add_parallel_options(parser) -> None:
    parser.add_argument("--workers", type=int, default=2, metavar="N", help="local worker processes (default 2)")
    parser.add_argument("--dask", metavar="ADDRESS", help="run on a Dask scheduler at ADDRESS, or 'local' for a LocalCluster")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _add_contact_option(parser) -> None:
    parser.add_argument("--contact", choices=("physical", "ideal"), default="physical",
                        help="plant contact model (docs/contact.md; default physical)")


def _check_workers(args) -> None:
    if args.workers < 1:
        raise ConfigError(f"--workers must be >= 1, got {args.workers}")


def cmd_sweep(args) -> int:
    _check_workers(args)
    torques, n_dsp, n_ssp = GRIDS[args.grid]
    torques = args.torques if args.torques is not None else list(torques)
    n_dsp = args.dsp_onsets if args.dsp_onsets is not None else n_dsp
    n_ssp = args.ssp_onsets if args.ssp_onsets is not None else n_ssp
    if n_dsp < 0 or n_ssp < 0 or n_dsp + n_ssp == 0 or any(t == 0 or not math.isfinite(t) for t in torques):
        raise ConfigError("need at least one onset and non-zero finite torques")
    out = Path(args.out)
    json_path, csv_path, png_path = (args.json or out / "sweep.json", args.csv or out / "sweep.csv",
                                     args.png or out / "sweep.png")
    done: list[dict] = []
    gaits = None
    if args.resume and Path(json_path).is_file():
        previous = json.loads(Path(json_path).read_text())
        earlier = previous.get("meta", {}).get("contact", "ideal")  # sweeps before contact modes: ideal
        if earlier != args.contact:
            raise ConfigError(f"--resume: {json_path} holds a '{earlier}' contact sweep, not '{args.contact}'")
        done = [r for r in previous.get("cases", []) if not r.get("error")]
        gaits = previous.get("gait")
    with make_executor(args.dask, args.workers) as executor:
        if not gaits or any(m not in gaits for m in args.modes):
            print(f"measuring the undisturbed gait cycle ({', '.join(args.modes)}) ...", file=sys.stderr)
            cycles = run_parallel(functools.partial(_gait_or_error, contact=args.contact), list(args.modes),
                                  executor, progress=False)
            errors = [c["error"] for c in cycles if c.get("error")]
            if errors:
                raise ConfigError("; ".join(errors))
            gaits = {c["mode"]: {k: c[k] for k in ("mode", "impact", "liftoff", "next_impact", "step_length")} for c in cycles}
        gaits = {m: gaits[m] for m in args.modes}
        for mode, g in gaits.items():
            cycle = GaitCycle(**g)
            print(f"{mode}: cycle {cycle.impact:.3f} -> {cycle.next_impact:.3f} s (period {cycle.period:.3f} s, "
                  f"DSP {cycle.dsp_fraction:.0%}), onsets {cycle.onsets(n_dsp, n_ssp)}", file=sys.stderr)
        cases = build_cases(gaits, torques, n_dsp, n_ssp, args.after, args.push_duration, args.contact)
        meta = {"kind": "biped5 push sweep", "contact": args.contact, "grid": args.grid, "torques": torques, "dsp_onsets": n_dsp,
                "ssp_onsets": n_ssp, "push_duration": args.push_duration, "after_push": args.after,
                "gait": gaits, "executor": "dask " + args.dask if args.dask else f"processes x{args.workers}"}
        start = time.perf_counter()
        try:
            report = run_sweep(cases, executor, json_path, csv_path, png_path, meta, not args.quiet, done)
        except KeyboardInterrupt:
            print(f"interrupted; partial results in {json_path}, {csv_path}", file=sys.stderr)
            return 130
    print(f"{report['n_done']}/{report['n_cases']} cases in {time.perf_counter() - start:.0f} s wall: "
          f"{json.dumps(report['counts'])}")
    for mode, phases in report["max_survivable"].items():
        cells = ", ".join(f"{label}: {_signed(v['negative'])}/{_signed(v['positive'])}" for label, v in phases.items())
        print(f"largest survivable push (negative/positive) [N m], {mode}: {cells}")
    if args.markdown:
        _write_atomic(Path(args.markdown), sweep_markdown(report))
    print(f"wrote {json_path}, {csv_path}, {png_path}" + (f", {args.markdown}" if args.markdown else ""))
    return 0


def _gait_or_error(mode: str, contact: str = "physical") -> dict:
    try:
        return measure_gait(mode, contact=contact)
    except Exception as error:
        return {"mode": mode, "error": f"{mode}: {type(error).__name__}: {error}"}


def cmd_long_walk(args) -> int:
    from .nmpc import NmpcConfig
    from .scenario import WalkConfig, run_walk

    from .plant import PlantConfig

    config = WalkConfig(duration=args.duration, nmpc=NmpcConfig(mode=args.mode), plant=PlantConfig(contact=args.contact))
    start = time.perf_counter()
    result = run_walk(config, progress=not args.quiet)
    report = {"kind": "biped5 long walk", "mode": args.mode, "contact": args.contact, **long_walk_report(result.summary, result.log, args.skip_steps),
              "wall_s": time.perf_counter() - start}
    if args.json:
        write_json(Path(args.json), report)
    if args.log:
        result.log.save(args.log)
    status = f"fell at {report['fall_time']:.3f} s ({report['fall_reason']})" if report["fell"] else "did not fall"
    L, T = report["step_length"], report["step_period"]
    print(f"{args.mode}, {args.duration:g} s: {status}; {report['n_steps']} steps")
    if L["n"]:
        print(f"step length [m]: mean {L['mean']:.4f} std {L['std']:.4f} min {L['min']:.4f} max {L['max']:.4f}")
    if T["n"]:
        print(f"step period [s]: mean {T['mean']:.4f} std {T['std']:.4f} min {T['min']:.4f} max {T['max']:.4f}")
    print(f"mean speed {report['mean_speed']:.3f} m/s; wall {report['wall_s']:.0f} s")
    return 0


def cmd_mismatch(args) -> int:
    _check_workers(args)
    cases = [MismatchCase(name, mode, mass, inertia, args.duration, args.contact)
             for name, mass, inertia in MISMATCH_CASES for mode in args.modes]
    records: list[dict] = []

    def save() -> None:
        report = {"kind": "biped5 model mismatch", "duration": args.duration,
                  "note": "plant: modified model; controller: nominal model", "n_cases": len(cases),
                  "n_done": len(records), "cases": sorted(records, key=lambda r: (r["name"], r["mode"]))}
        if args.json:
            write_json(Path(args.json), report)
        if args.markdown:
            _write_atomic(Path(args.markdown), mismatch_markdown(records))

    with make_executor(args.dask, args.workers) as executor:
        try:
            run_parallel(run_mismatch_case, cases, executor, on_result=lambda r: (records.append(r), save()),
                         progress=not args.quiet, desc="mismatch",
                         error_record=lambda case, message: {**mismatch_record(case), "error": message})
        except KeyboardInterrupt:
            save()
            print("interrupted; partial results written", file=sys.stderr)
            return 130
    save()
    print(mismatch_markdown(records), end="")
    return 0


def add_subcommand(sub) -> None:
    """Register ``biped5 sweep``, ``biped5 long-walk`` and ``biped5 mismatch``."""
    sweep = sub.add_parser("sweep", help="push-recovery envelope: torque x onset phase x mode",
                           description="Each case is a full closed-loop run with a push on joint 1; onsets "
                                       "are spread over one gait cycle (1st to 2nd impact) of each mode's "
                                       "undisturbed walk.")
    sweep.add_argument("--grid", choices=tuple(GRIDS), default="small",
                       help="small: 3 torques x 2 onsets (minutes); paper: +-100..600 N m x 8 onsets")
    sweep.add_argument("--torques", type=_floats, metavar="T1,T2,...", help="override the grid's torques [N m]")
    sweep.add_argument("--dsp-onsets", type=int, metavar="N", help="onsets inside the DSP (override)")
    sweep.add_argument("--ssp-onsets", type=int, metavar="N", help="onsets inside the SSP (override)")
    sweep.add_argument("--modes", type=_modes, default=list(MODES), metavar="M1,M2")
    sweep.add_argument("--push-duration", type=float, default=PUSH_DURATION, metavar="S")
    sweep.add_argument("--after", type=float, default=AFTER_PUSH, metavar="S", help="simulated time after the push ends")
    sweep.add_argument("--out", type=Path, default=Path("out/sweep"), metavar="DIR",
                       help="default folder of the outputs (sweep.json, sweep.csv, sweep.png)")
    sweep.add_argument("--json", type=Path, metavar="PATH")
    sweep.add_argument("--csv", type=Path, metavar="PATH")
    sweep.add_argument("--png", type=Path, metavar="PATH")
    sweep.add_argument("--markdown", type=Path, metavar="PATH", help="largest survivable push per onset (markdown table)")
    sweep.add_argument("--resume", action="store_true", help="keep the finished cases of an existing --json file")
    _add_contact_option(sweep)
    _add_parallel_options(sweep)
    sweep.set_defaults(func=cmd_sweep)

    long = sub.add_parser("long-walk", help="long undisturbed walk: spread of step length and period")
    long.add_argument("--duration", type=float, default=60.0, metavar="S")
    long.add_argument("--mode", choices=MODES, default="adaptive")
    long.add_argument("--skip-steps", type=int, default=2, metavar="N", help="start-up steps left out of 'steady'")
    long.add_argument("--json", type=Path, metavar="PATH")
    long.add_argument("--log", type=Path, metavar="PATH.npz")
    long.add_argument("--quiet", action="store_true")
    _add_contact_option(long)
    long.set_defaults(func=cmd_long_walk)

    mismatch = sub.add_parser("mismatch", help="plant model != controller model (torso mass, inertias)")
    mismatch.add_argument("--duration", type=float, default=6.0, metavar="S")
    mismatch.add_argument("--modes", type=_modes, default=list(MODES), metavar="M1,M2")
    mismatch.add_argument("--json", type=Path, metavar="PATH")
    mismatch.add_argument("--markdown", type=Path, metavar="PATH")
    _add_contact_option(mismatch)
    _add_parallel_options(mismatch)
    mismatch.set_defaults(func=cmd_mismatch)
