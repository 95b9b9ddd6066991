"""Rewrite the generated blocks of the README and of docs/ (results, benchmarks,
robustness, ablations, and the manual's tables of settings, summary keys and log arrays)
and the docs figures from fresh runs, so that numbers and code cannot drift apart.

Usage (from the repository root, with biped5 installed):

    python docs/regenerate.py                 # every run (~30 min on 2 cores), then render
    python docs/regenerate.py --only walk bench   # rerun some jobs, keep the others' results
    python docs/regenerate.py --resume        # rerun only the jobs without a result yet
    python docs/regenerate.py --render        # no run: re-render from docs/results.json

Each job is a documented command (the tables' "command" column is its text) run as a
subprocess that writes JSON; the results of every job go to ``docs/results.json`` (its
``command`` and wall time too), and the marked blocks of the documents in ``DOCUMENTS``
(``<!-- generated: NAME -->`` ... ``<!-- end generated: NAME -->``) are rendered from that
file, and the manual's reference tables from the code itself (the config dataclasses'
defaults, the log's arrays); ``tests/test_docs.py`` holds the files to both. Runs are
deterministic, so a fresh run reproduces every figure except wall-clock timings, which
move with the machine's load.
"""

from __future__ import annotations

import argparse
import collections
import concurrent.futures as cf
import dataclasses
import datetime
import json
import math
import os
import re
import shlex
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
#: The environment before anything here imported biped5 (whose import sets the kernel pins).
_ENVIRONMENT_AT_START = dict(os.environ)
RESULTS = ROOT / "docs" / "results.json"
FIGURES = Path("docs") / "figures"
WORK = Path("out") / "regenerate"
DOCUMENTS = {"README.md": ("summary",),  # which generated blocks each document holds
             "docs/results.md": ("results", "runs", "draws", "benchmarks"),
             "docs/robustness.md": ("robustness",),
             "docs/model_choices.md": ("ablations",),
             "docs/usage.md": ("settings", "summary_keys", "log_arrays"),
             "docs/terrain.md": ("terrain", "terrain_onsets")}
CODE_PATHS = ("biped5", "benchmarks", "models", "pyproject.toml", "hatch_build.py")  # what decides a run's numbers


@dataclasses.dataclass(frozen=True)
class Job:
    """One documented command; ``{json}`` / ``{work}`` in its arguments are filled in."""

    name: str
    commands: tuple[tuple[str, ...], ...]
    alone: bool = False  # timing or its own parallelism: run with nothing beside it

    def argvs(self, work: Path) -> list[list[str]]:
        fill = {"json": str(work / f"{self.name}.json"), "work": str(work)}
        return [[part.format(**fill) for part in command] for command in self.commands]

    def shown(self) -> str:
        """The command as the docs show it (no output paths)."""
        texts = []
        for command in self.commands:
            parts, skip = [], False
            for part in command:
                if skip:
                    skip = False
                    continue
                if part in ("--summary-json", "--json", "--log", "--out") and "{" in command[command.index(part) + 1]:
                    skip = True
                    continue
                if part != "--quiet":
                    parts.append(part)
            texts.append(shlex.join(parts))
        return " && ".join(texts)


def _walk(name: str, *options: str, alone: bool = False) -> Job:
    return Job(name, (("biped5", "walk", "--quiet", *options, "--summary-json", "{json}"),), alone)


def _variant_runs(variants: dict, runs: dict) -> dict:
    """{prefix + suffix: walk options}: each run (suffix: its options) under each variant
    (prefix: the options that select it, last)."""
    return {prefix + suffix: (*options, *variant) for prefix, variant in variants.items()
            for suffix, options in runs.items()}


def _dynamic_sweep(name: str, *options: str, modes: str = "adaptive") -> Job:
    """Issue 29's body-push sweep in dynamic balance, in ``modes``, with ``options``."""
    return Job(name, (("biped5", "sweep", "--quiet", "--grid", "paper", "--push", "force", "--balance", "dynamic",
                       "--modes", modes, "--magnitudes=-200,-75,150,300", *options, "--out", f"{{work}}/{name}",
                       "--json", "{json}"),), alone=True)


def _limit(name: str, *options: str) -> Job:
    return Job(name, (("biped5", "push-limit", *options, "--json", "{json}"),))


SPEED_JOBS = {  # the issue's range, its ends and inside; the ends also without C32's push margin
    "speed_0.15": ("--speed", "0.15"), "speed_0.18": ("--speed", "0.18"), "speed_0.2": ("--speed", "0.2"),
    "speed_0.25": ("--speed", "0.25"), "speed_0.35": ("--speed", "0.35"), "speed_0.4": ("--speed", "0.4"),
    "speed_0.42": ("--speed", "0.42"),
    "speed_0.45": ("--speed", "0.45"), "speed_0.15_no_margin": ("--speed", "0.15", "--push-margin", "0"),
    "speed_0.45_no_margin": ("--speed", "0.45", "--push-margin", "0"),
    "speed_0.45_close_start": ("--speed", "0.45", "--config", "docs/variants/start_feet_0.2.toml"),
    "speed_0.5_close_start": ("--speed", "0.5", "--config", "docs/variants/start_feet_0.2.toml")}
FIXED_SPEED_JOBS = {"fixed_0.2": ("--mode", "fixed", "--speed", "0.2"), "fixed_0.4": ("--mode", "fixed", "--speed", "0.4")}
EQ8_H_JOBS = {f"eq8_h{h}": ("--config", f"docs/variants/eq8_h{h}.toml") for h in (200, 120, 50)}  # eq. 8's knob
REACH = ("--config", "docs/ablations/d7_no_reach.toml")  # D7 off (the paper's V = 1 cost; D7 is on by default)
REACH_JOBS = {"reach": REACH, "reach_0.15": ("--speed", "0.15", *REACH), "reach_0.4": ("--speed", "0.4", *REACH),
              "reach_0.45": ("--speed", "0.45", *REACH), "reach_control_2": ("--control-horizon", "2", *REACH),
              "reach_horizon_5": ("--horizon", "5", "--control-horizon", "3", *REACH),
              "reach_push_100": ("--push-torque", "100", *REACH)}
HOVER = ("--config", "docs/variants/no_hover_band_hm.toml")  # C23's band at h_m (an option)
HOVER_JOBS = {"hover_band": HOVER, "hover_band_horizon_20": ("--horizon", "20", *HOVER)}
PASS = ("--config", "docs/variants/solve_at_pass.toml")  # C6's solve at the pass, with h = 300 (an option)
PASS_JOBS = {"pass_walk": ("--duration", "20", *PASS), "pass_0.15": ("--speed", "0.15", *PASS),
             "pass_0.45": ("--speed", "0.45", *PASS),
             "pass_0.45_close_start": ("--speed", "0.45", "--config", "docs/variants/solve_at_pass_start_feet_0.2.toml"),
             **{f"pass_eps_{e}": ("--config", f"docs/variants/solve_at_pass_eps_{e}.toml") for e in ("1e-6", "1e-10")}}
#: the default settings at 100x looser and tighter QP tolerances (issue 28's invariance test)
EPS_JOBS = {f"eps_{e}": ("--config", f"docs/variants/qp_eps_{e}.toml") for e in ("1e-6", "1e-10")}
#: The default 20 s walk with its QPs on DAQP (issue 28's other invariance test; timed alone)
DAQP_JOBS = {"qp_daqp": ("--duration", "20", "--config", "docs/variants/qp_daqp.toml")}
SUBSTEP_JOBS = {f"substeps_{n}": ("--config", f"docs/variants/prediction_substeps_{n}.toml") for n in (4, 8)}  # C8
#: C8's explicit midpoint rule (an option) in both balance modes, and the dynamic walks at 2 Euler substeps
MIDPOINT = ("--config", "docs/variants/integrator_midpoint.toml")
SUBSTEPS_2 = ("--config", "docs/variants/prediction_substeps_2.toml")  # dynamic balance's former default
CLEARANCE = ("--config", "docs/variants/swing_clearance.toml")  # C52 (an option), with Euler
CLEARANCE_MIDPOINT = ("--config", "docs/variants/swing_clearance_midpoint.toml")  # C52 with the midpoint rule
CLEARANCE_JOBS = _variant_runs(
    {"clearance": CLEARANCE, "clearance_midpoint": CLEARANCE_MIDPOINT},
    {"_walk": ("--duration", "20"), "_0.15": ("--speed", "0.15"), "_0.45": ("--speed", "0.45"),
     "_fixed": ("--mode", "fixed"), "_dynamic": ("--duration", "16", "--balance", "dynamic"),
     "_step_up": ("--terrain", "step:0.05@1.0"), "_step_down": ("--terrain", "step:-0.05@1.0"),
     "_stairs": ("--terrain", "stairs:0.05,0.30,5@1.0")})
INTEGRATOR_JOBS = {"midpoint": MIDPOINT, "midpoint_0.15": ("--speed", "0.15", *MIDPOINT),
                   "midpoint_0.45": ("--speed", "0.45", *MIDPOINT),
                   **_variant_runs({"midpoint": MIDPOINT, "substeps_2": SUBSTEPS_2},
                                   {"_dynamic": ("--duration", "16", "--balance", "dynamic"),
                                    "_dynamic_0.4": ("--speed", "0.4", "--balance", "dynamic"),
                                    "_dynamic_body_push_30": ("--push-force", "150", "--balance", "dynamic"),
                                    "_dynamic_body_push_back_15": ("--push-force", "-75", "--balance", "dynamic")})}
HORIZON_JOBS = {  # other horizons than D4's n_p = 10, n_c = 3 (the paper's n_p = 5: ablation_D4)
    "horizon_8": ("--horizon", "8"), "horizon_8_push_100": ("--horizon", "8", "--push-torque", "100"),
    "horizon_15": ("--horizon", "15"), "horizon_20": ("--horizon", "20"),
    "control_1": ("--control-horizon", "1"), "control_2": ("--control-horizon", "2"),
    "control_5": ("--control-horizon", "5")}
#: body pushes at the torso's CoM for 0.2 s from 1.46 s: +-30 N s and +60 N s
BODY_PUSH_JOBS = {"body_push_30": "150", "body_push_back_30": "-150", "body_push_60": "300"}
#: D8, dynamic balance (an option): issue 29's 16 s walk, eq. 8's h at the static default,
#: other speeds, and torso pushes of +30 N s and -15 N s (0.2 s) at 1.46 s
DYNAMIC = ("--balance", "dynamic")
DYNAMIC_JOBS = {"dynamic": ("--duration", "16", *DYNAMIC),
                "dynamic_fixed": ("--duration", "16", "--mode", "fixed", *DYNAMIC),
                "dynamic_h500": ("--duration", "10", "--config", "docs/variants/dynamic_h500.toml"),
                "dynamic_0.2": ("--duration", "10", "--speed", "0.2", *DYNAMIC),
                "dynamic_0.4": ("--duration", "10", "--speed", "0.4", *DYNAMIC),
                "dynamic_body_push_30": ("--duration", "10", "--push-force", "150", *DYNAMIC),
                "dynamic_body_push_back_15": ("--duration", "10", "--push-force", "-75", *DYNAMIC)}
#: issue 30's terrains, each walked 10 s: label, spec
TERRAIN_JOBS = {"terrain_slope_up": ("slope 5 deg up from x = 0.6 m", "slope:5@0.6"),
                "terrain_slope_down": ("slope 5 deg down from x = 0.6 m", "slope:-5@0.6"),
                "terrain_step_up": ("step 5 cm up at x = 1 m", "step:0.05@1.0"),
                "terrain_step_down": ("step 5 cm down at x = 1 m", "step:-0.05@1.0"),
                "terrain_step_down_0.9": ("step 5 cm down at x = 0.9 m", "step:-0.05@0.9"),
                "terrain_step_down_1.1": ("step 5 cm down at x = 1.1 m", "step:-0.05@1.1"),
                "terrain_stairs": ("5 stairs of 5 cm every 0.30 m from x = 1 m", "stairs:0.05,0.30,5@1.0"),
                "terrain_stairs_down": ("5 stairs of 5 cm down every 0.30 m from x = 1 m", "stairs:-0.05,0.30,5@1.0"),
                "terrain_stairs_down_1.1": ("5 stairs of 5 cm down every 0.30 m from x = 1.1 m",
                                            "stairs:-0.05,0.30,5@1.1")}
#: the edge terrains walked from six onsets each (x of the first edge [m]): how often a
#: terrain is walked, where one run is one draw; a spec already in TERRAIN_JOBS is that job
TERRAIN_ONSETS = ("0.9", "0.95", "1.0", "1.05", "1.1", "1.15")
TERRAIN_ONSET_KINDS = {"stairs_up": ("5 stairs of 5 cm up every 0.30 m", "stairs:0.05,0.30,5@{}"),
                       "stairs_down": ("5 stairs of 5 cm down every 0.30 m", "stairs:-0.05,0.30,5@{}"),
                       "step_up": ("a 5 cm step up", "step:0.05@{}"),
                       "step_down": ("a 5 cm step down", "step:-0.05@{}")}


def terrain_onset_jobs() -> dict[str, dict[str, str]]:
    """{kind's label: {spec: the job that walks it}} for every kind and onset."""
    by_spec = {spec: name for name, (_, spec) in TERRAIN_JOBS.items()}
    return {label: {form.format(x): by_spec.get(form.format(x), f"terrain_{kind}_{x}") for x in TERRAIN_ONSETS}
            for kind, (label, form) in TERRAIN_ONSET_KINDS.items()}


#: the README's terrain rows: issue 30's five
TERRAIN_README = ("terrain_slope_up", "terrain_slope_down", "terrain_step_up", "terrain_step_down", "terrain_stairs")
#: walks run as draws (``biped5 draws``, 8 starts 0.1 mm apart in the hip's x): (label, options)
DRAW_JOBS = {"draws_walk": ("default, 10 s", ()),
             **{f"draws_eps_{e}": (f"default, QP tolerance {e}, 10 s", ("--config", f"docs/variants/qp_eps_{e}.toml"))
                for e in ("1e-6", "1e-10")},
             "draws_daqp": ("default, QPs on DAQP, 10 s", ("--config", "docs/variants/qp_daqp.toml")),
             # C53's ablation: constraint 7 and C23's rows hard, as before it
             "draws_all_rows_hard": ("every row hard (C53 off), 10 s", ("--config", "docs/variants/all_rows_hard.toml")),
             "draws_fixed": ("fixed step, 10 s", ("--mode", "fixed")),
             "draws_ideal": ("ideal contact, 10 s", ("--contact", "ideal")),
             "draws_speed_0.45": ("0.45 m/s, 10 s", ("--config", "docs/variants/speed_0.45.toml")),
             "draws_step_up": ("5 cm step up at x = 1 m, 10 s", ("--config", "docs/variants/terrain_step_up.toml")),
             "draws_dynamic": ("dynamic balance, 16 s", ("--balance", "dynamic", "--duration", "16")),
             "draws_dynamic_all_rows_hard": ("dynamic balance, every row hard (C53 off), 16 s",
                                             ("--balance", "dynamic", "--duration", "16",
                                              "--config", "docs/variants/all_rows_hard.toml")),
             "draws_dynamic_push_30": ("dynamic balance, +30 N s at the torso at 1.46 s, 10 s",
                                       ("--config", "docs/variants/dynamic_push_30.toml")),
             "draws_dynamic_push_back_15": ("dynamic balance, -15 N s at the torso at 1.46 s, 10 s",
                                            ("--config", "docs/variants/dynamic_push_back_15.toml")),
             # the onsets of the dynamic sweep where its pushes fall, each run as long as the sweep's
             "draws_dynamic_push_back_15_ssp1": ("dynamic balance, -15 N s at the sweep's SSP 1/3 onset (1.700 s)",
                                                 ("--config", "docs/variants/dynamic_push_back_15_ssp1.toml",
                                                  "--duration", "3.4")),
             "draws_dynamic_push_back_15_ssp2": ("dynamic balance, -15 N s at the sweep's SSP 2/3 onset (1.900 s)",
                                                 ("--config", "docs/variants/dynamic_push_back_15_ssp2.toml",
                                                  "--duration", "3.6")),
             "draws_dynamic_push_30_ssp1": ("dynamic balance, +30 N s at the sweep's SSP 1/3 onset (1.700 s)",
                                            ("--config", "docs/variants/dynamic_push_30_ssp1.toml", "--duration", "3.4"))}


def _draws(name: str, *options: str) -> Job:
    duration = () if "--duration" in options else ("--duration", "10")
    return Job(name, (("biped5", "draws", "--quiet", *duration, *options, "--json", "{json}"),), alone=True)


JOBS = (
    _walk("paper_walk"),
    _walk("walk", "--duration", "20", alone=True),  # alone: its NMPC times are the README's
    _walk("walk_ideal", "--duration", "10", "--contact", "ideal", alone=True),
    _walk("walk_fixed", "--duration", "10", "--mode", "fixed"),
    *(_walk(name, "--duration", "10", *options) for name, options in SPEED_JOBS.items()),
    *(_walk(name, "--duration", "10", *options) for name, options in HORIZON_JOBS.items()),
    *(_walk(name, "--duration", "10", *options) for name, options in FIXED_SPEED_JOBS.items()),
    *(_walk(name, "--duration", "10", *options) for name, options in EQ8_H_JOBS.items()),
    *(_walk(name, "--duration", "10", *options) for name, options in SUBSTEP_JOBS.items()),
    *(_walk(name, "--duration", "10", *options) for name, options in REACH_JOBS.items()),
    *(_walk(name, "--duration", "10", *options) for name, options in HOVER_JOBS.items()),
    *(_walk(name, *(() if "--duration" in options else ("--duration", "10")), *options,
            alone=name in ("pass_walk", *DAQP_JOBS))  # (alone: their NMPC times are set against the default walk's)
      for name, options in {**PASS_JOBS, **EPS_JOBS, **DAQP_JOBS, **INTEGRATOR_JOBS, **CLEARANCE_JOBS}.items()),
    *(_walk(name, "--duration", "10", "--push-force", force) for name, force in BODY_PUSH_JOBS.items()),
    *(_walk(name, *options) for name, options in DYNAMIC_JOBS.items()),
    *(_walk(name, "--duration", "10", "--terrain", spec) for name, (_, spec) in TERRAIN_JOBS.items()
      if name != "terrain_stairs"),
    Job("terrain_stairs", (("biped5", "walk", "--quiet", "--duration", "10", "--terrain", TERRAIN_JOBS["terrain_stairs"][1],
                            "--summary-json", "{json}", "--log", "{work}/terrain_stairs.npz"),
                           ("biped5", "plot", "{work}/terrain_stairs.npz", "--out", str(FIGURES / "stairs")))),
    *(_walk(name, "--duration", "10", "--terrain", spec) for jobs in terrain_onset_jobs().values()
      for spec, name in jobs.items() if name not in TERRAIN_JOBS),
    _walk("push_adaptive", "--duration", "3.5", "--push-torque", "400"),
    _walk("push_100", "--duration", "10", "--push-torque", "100"),
    _walk("push_fixed", "--duration", "3.5", "--push-torque", "400", "--mode", "fixed"),
    _walk("push_adaptive_ideal", "--duration", "3.5", "--push-torque", "400", "--contact", "ideal"),
    _walk("push_fixed_ideal", "--duration", "3.5", "--push-torque", "400", "--mode", "fixed", "--contact", "ideal"),
    _limit("limit_adaptive", "--mode", "adaptive"),
    _limit("limit_fixed", "--mode", "fixed"),
    _limit("limit_adaptive_ideal", "--mode", "adaptive", "--contact", "ideal"),
    _limit("limit_fixed_ideal", "--mode", "fixed", "--contact", "ideal"),
    _limit("limit_adaptive_backward", "--mode", "adaptive", "--sign", "-1"),
    _limit("limit_fixed_backward", "--mode", "fixed", "--sign", "-1"),
    *(_walk(name, "--duration", "10", *options) for name, options in (
        ("ablation_D1", ("--config", "docs/ablations/d1_w21_zero.toml")),
        ("ablation_D3", ("--config", "docs/ablations/d3_no_step_cap.toml")),
        ("ablation_D4", ("--horizon", "5", "--control-horizon", "3")),
        ("ablation_D5", ("--speed", "0.2", "--config", "docs/ablations/d5_paper_dsp_speed_weight.toml")),
        ("ablation_D6", ("--speed", "0.4", "--config", "docs/ablations/d6_no_stance_floor.toml")),
        ("ablation_C24", ("--config", "docs/ablations/c24_no_touchdown_prediction.toml")),
        ("ablation_C37", ("--horizon", "15", "--config", "docs/ablations/c37_no_post_touchdown_move.toml")),
        ("ablation_C31", ("--speed", "0.2", "--config", "docs/ablations/c31_no_liftoff_warm_start.toml")),
        ("ablation_C32", ("--push-torque", "100", "--config", "docs/ablations/c32_no_push_margin.toml")),
        ("ablation_C39", ("--speed", "0.15", "--config", "docs/ablations/c39_full_margin_always.toml")),
        ("push_back_100", ("--push-torque", "-100", "--push-start", "1.294")),
        ("ablation_C32_moves", ("--push-torque", "-100", "--push-start", "1.294",
                                "--config", "docs/ablations/c32_first_move_only.toml")))),
    *(_draws(name, *options) for name, (_, options) in DRAW_JOBS.items()),
    Job("long_walk", (("biped5", "long-walk", "--quiet", "--duration", "60", "--json", "{json}"),)),
    Job("mismatch", (("biped5", "mismatch", "--quiet", "--duration", "6", "--json", "{json}"),)),
    Job("figures", (("biped5", "walk", "--quiet", "--duration", "10", "--summary-json", "{json}",
                     "--log", "{work}/figures.npz"),
                    ("biped5", "plot", "{work}/figures.npz", "--out", str(FIGURES)))),
    Job("sweep", (("biped5", "sweep", "--quiet", "--grid", "paper", "--out", "{work}/sweep", "--json", "{json}",
                   "--png", str(FIGURES / "push_envelope.png")),), alone=True),
    Job("sweep_force", (("biped5", "sweep", "--quiet", "--grid", "paper", "--push", "force", "--magnitudes=-400,-200,200,400,600",
                         "--out", "{work}/sweep_force",
                         "--json", "{json}", "--png", str(FIGURES / "push_envelope_force.png")),), alone=True),
    # both modes (issue 29 compares them); the prediction variants in adaptive mode only
    _dynamic_sweep("sweep_force_dynamic", "--png", str(FIGURES / "push_envelope_force_dynamic.png"),
                   modes="adaptive,fixed"),
    _dynamic_sweep("sweep_force_dynamic_midpoint", *MIDPOINT),
    _dynamic_sweep("sweep_force_dynamic_substeps_2", *SUBSTEPS_2),
    Job("bench", (("biped5", "bench", "--quiet", "--qp", "daqp", "--json", "{json}"),), alone=True),
    Job("bench_dynamics", (("python", "benchmarks/bench_dynamics.py", "--json", "{json}"),), alone=True),
    Job("solve_classes", (("python", "benchmarks/solve_classes.py", "--duration", "4", "--json", "{json}"),),
        alone=True),
    Job("bench_line_search", (("python", "benchmarks/bench_line_search.py", "--json", "{json}"),), alone=True),
)


# ------------------------------------------------------------------------- running
def _executable(name: str) -> str:
    """The biped5 / python of the interpreter running this script (its venv)."""
    if name == "python":
        return sys.executable
    beside = Path(sys.executable).with_name(name)
    return str(beside) if beside.exists() else name


def run_job(job: Job, work: Path) -> dict:
    """Run a job's commands; its JSON result with the command shown and the wall time."""
    start = time.perf_counter()
    for argv in job.argvs(work):
        completed = subprocess.run([_executable(argv[0]), *argv[1:]], cwd=ROOT, capture_output=True, text=True)
        if completed.returncode != 0:
            tail = "\n".join(completed.stderr.strip().splitlines()[-5:])
            raise RuntimeError(f"{job.name}: `{shlex.join(argv)}` exited {completed.returncode}: {tail}")
    result = json.loads((ROOT / work / f"{job.name}.json").read_text())
    return {"command": job.shown(), "wall_s": round(time.perf_counter() - start, 1), "code": _code_version(),
            "cpu": _cpu(), "result": result}


def _cpu() -> str:
    """The machine the job ran on: its CPU model, and whether the ``biped5`` command pins
    the numeric kernels there (``biped5.numerics``; a user's own OPENBLAS_CORETYPE or
    NPY_DISABLE_CPU_FEATURES in this environment is what its children then run)."""
    from biped5.numerics import OPT_OUT, PINNED_VARIABLES, X86_V3_FLAGS, cpu_flags, cpu_model

    own = [name for name in (*PINNED_VARIABLES, OPT_OUT) if name in _ENVIRONMENT_AT_START]
    if own:
        kernels = "kernels set by " + ", ".join(own)
    else:
        kernels = "x86-64-v3 kernels" if X86_V3_FLAGS <= cpu_flags() else "its own kernels"
    return f"{cpu_model()} ({kernels})"


def _code_version() -> dict:
    def git(*args):
        out = subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)
        return out.stdout.strip() if out.returncode == 0 else None

    return {"commit": git("rev-parse", "HEAD"),  # dirty: the code (not the docs) differs from it
            "dirty": bool(git("status", "--porcelain", "--untracked-files=no", "--", *CODE_PATHS))}


def run_jobs(jobs: list[Job], results: dict, work: Path, workers: int = 2) -> list[str]:
    """Run the jobs (two side by side, the ``alone`` ones by themselves); each result is
    saved into ``results`` and docs/results.json as soon as it is in, so an interrupted
    regeneration loses only the jobs still running. Returns the names of the jobs that failed."""
    (ROOT / work).mkdir(parents=True, exist_ok=True)
    failed = []

    def take(job: Job, future: cf.Future) -> None:
        try:
            results["jobs"][job.name] = future.result()
            print(f"  {job.name}: {results['jobs'][job.name]['wall_s']:.0f} s", file=sys.stderr, flush=True)
        except Exception as error:  # keep going: the other jobs' results stay good
            failed.append(job.name)
            print(f"  {job.name}: FAILED ({error})", file=sys.stderr, flush=True)
        save_results(results)

    shared = [j for j in jobs if not j.alone]
    with cf.ThreadPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_job, job, work): job for job in shared}
        for future in cf.as_completed(futures):
            take(futures[future], future)
    for job in (j for j in jobs if j.alone):
        with cf.ThreadPoolExecutor(max_workers=1) as pool:
            take(job, pool.submit(run_job, job, work))
    return failed


def save_results(results: dict) -> None:
    results["generated"] = datetime.date.today().isoformat()
    tmp = RESULTS.with_suffix(".tmp")
    tmp.write_text(json.dumps(results, indent=1, sort_keys=True, allow_nan=False) + "\n")
    os.replace(tmp, RESULTS)


def load_results() -> dict:
    return json.loads(RESULTS.read_text()) if RESULTS.is_file() else {"jobs": {}}


# ------------------------------------------------------------------------ rendering
def _f(value, spec: str = ".3f", missing: str = "-") -> str:
    return missing if value is None else format(value, spec)


def _outcome(s: dict) -> str:
    if s["fell"]:
        return f"falls at {s['fall_time']:.3f} s: {s['fall_reason']}"
    return f"walks, {len(s['step_lengths'])} steps"


def _steps(s: dict) -> str:
    lengths = s["step_lengths"]
    if not lengths:
        return "no step"
    rest = lengths[1:] or lengths
    mean = sum(rest) / len(rest)
    std = math.sqrt(sum((x - mean) ** 2 for x in rest) / len(rest))
    return f"{min(lengths):.3f}-{max(lengths):.3f} m, {mean:.3f} +- {std:.3f} m after the first"


def _cone(s: dict) -> str:
    from biped5 import PlantConfig

    held = (s["normal_force_min"]["stance"] >= 0 and (s["normal_force_min"]["rear"] or 0) >= 0
            and s["friction_ratio_max"] <= PlantConfig().friction_coefficient and s["cop_margin_min"] >= 0)
    return (f"{'held' if held else 'NOT held'}: Fn >= {s['normal_force_min']['stance']:.0f} N (stance), "
            f">= {_f(s['normal_force_min']['rear'], '.0f')} N (rear), friction ratio <= {s['friction_ratio_max']:.3f}, "
            f"CoP >= {1e3 * s['cop_margin_min']:.0f} mm inside the sole")


def _landings(s: dict) -> str:
    n = len(s["step_lengths"])
    return (f"<= {_f(s['landing_speed_max'], '.2f')} m/s, impulse friction ratio <= "
            f"{_f(s['impact_friction_ratio_max'], '.2f')}, {s['impacts_to_ssp']} of {n} landings to SSP at once")


def _swing_hip_at_limit(s: dict) -> str:
    """The swing hip's share of single-support samples at the torque limit ('' if not summarised)."""
    from biped5.model import JOINT_NAMES

    shares = (s.get("torque_at_limit") or {}).get("ssp")
    if not shares:
        return ""
    share = shares[JOINT_NAMES.index("swing_hip")]
    return f"the swing hip at the limit in {100 * share:.0f} % of the single-support samples"


def _spec_verdict(s: dict) -> str:
    """The summary's SPEC verdict (``biped5.summary.spec_verdict``; '' for one made before the key)."""
    from biped5.summary import spec_verdict

    return spec_verdict(s)


def _limits(s: dict) -> str:
    at_limit, verdict = _swing_hip_at_limit(s), _spec_verdict(s)
    return (f"torques <= {s['max_abs_torque']:.0f} N m" + (f" ({at_limit})" if at_limit else "")
            + f", hip [{s['hip_height_min']:.3f}, {s['hip_height_max']:.3f}] m, "
            f"torso [{math.degrees(s['torso_angle_min']):.1f}, {math.degrees(s['torso_angle_max']):.1f}] deg, "
            f"swing foot <= {_f(s['swing_height_max'])} m, CoM margin >= {s['com_support_margin_min']:.3f} m"
            + (f"; {verdict}" if verdict else ""))


def _bounds(s: dict) -> str:
    """The hip band, swing height and landing speed a run reached (the bounds a gait variant moves)."""
    landing = s["landing_speed_max"]
    return (f"hip [{s['hip_height_min']:.3f}, {s['hip_height_max']:.3f}] m, swing foot <= {_f(s['swing_height_max'])} m, "
            + ("no landing" if landing is None else f"landings <= {landing:.2f} m/s"))


def _shown_steps(steps: list) -> str:
    """'n steps of min-max m' (one step: its length)."""
    if len(steps) == 1:
        return f"1 step of {steps[0]:.3f} m"
    return f"{len(steps)} steps" + (f" of {min(steps):.3f}-{max(steps):.3f} m" if steps else "")


def _speed_run(s: dict, command: str, details: str = "") -> str:
    """A walk of the speed rows: its outcome, steps, the swing hip's share at the torque limit,
    ``details`` and the SPEC verdict."""
    speed, shown, at_limit = f"{s['mean_speed']:.3f} m/s", _shown_steps(s["step_lengths"]), _swing_hip_at_limit(s)
    verdict = _spec_verdict(s)
    return (f"`{command}`: " + (f"falls at {s['fall_time']:.2f} s ({s['fall_reason']}; {speed} until then) after {shown}"
                                if s["fell"] else f"walks at {speed}, {shown}")
            + "".join(f", {part}" for part in (at_limit, details) if part) + (f"; {verdict}" if verdict else ""))


def _walk_command(command: str) -> str:
    """The walk of a job's command (the ``figures`` job also plots: ``walk && plot``)."""
    return command.split(" && ")[0]


def _touchdown_com(s: dict) -> str:
    """How far the CoM got on the stance foot by the touchdowns, and the least support margin."""
    ends = [x["com"]["end"] for x in s.get("single_supports") or [] if x["end"] is not None]
    at = f"CoM at the touchdowns {min(ends):.3f}-{max(ends):.3f} m ahead of the stance ankle, " if ends else ""
    return at + f"support margin >= {s['com_support_margin_min']:.3f} m"


def _after_push(s: dict, push_start: float) -> str:
    if s["fell"]:
        return _outcome(s)
    after = [x for x, t in zip(s["step_lengths"], s["step_times"]) if t > push_start]
    return "survives" + (f", next step {after[0]:.3f} m" if after else "")


def _nmpc(s: dict) -> str:
    t = s["nmpc_ms"]
    return f"median {t['median']:.1f} ms, p95 {t['p95']:.0f} ms, max {t['max'] / 1e3:.2f} s"


def _largest_push(job: dict) -> str:
    return f"{job['result']['largest_survived']:+.1f} N m"


def provenance(jobs: dict) -> str:
    """Which code the jobs ran on: one commit, or each commit with its jobs."""
    by_commit: dict[str, list[str]] = {}
    for name, job in sorted(jobs.items()):
        code = job.get("code") or {}
        label = (code.get("commit") or "unknown")[:10] + (" with uncommitted code changes" if code.get("dirty") else "")
        label += f" on {job['cpu']}" if job.get("cpu") else ""  # (older results record no CPU)
        by_commit.setdefault(label, []).append(name)
    if len(by_commit) == 1:
        return f"every job on commit {next(iter(by_commit))}"
    most = max(by_commit, key=lambda label: len(by_commit[label]))
    return (f"every job on commit {most} but "
            + "; ".join(f"{', '.join(names)} on commit {label}" for label, names in by_commit.items() if label != most))


def _single_supports(summary: dict) -> str:
    """Ranges over the run's complete single supports (``WalkLog.single_supports``)."""
    done = [s for s in summary.get("single_supports") or [] if s["end"] is not None and s["passed"] is not None]
    if not done:
        return "-"

    def span(values, unit, digits):
        low, high = min(values), max(values)
        return f"{low:.{digits}f}-{high:.{digits}f} {unit}" if f"{low:.{digits}f}" != f"{high:.{digits}f}" \
            else f"{low:.{digits}f} {unit}"

    return (f"{len(done)} supports: V = 1 {span([s['passed'] - s['start'] for s in done], 's', 3)}, "
            f"V = 2 {span([s['end'] - s['passed'] for s in done], 's', 3)}; CoM "
            + ", ".join(span([s["com"][k] for s in done], "m", 3) for k in ("start", "passed", "end")))


def _force_envelope(force: dict) -> str:
    """A body-push sweep in one cell: runs survived per mode, largest impulses survived."""
    return ("survived: " + ", ".join(f"{m} {n['survived']} of {sum(n.values())}" for m, n in force["counts"].items())
            + "; largest impulse survived in any slot: "
            + ", ".join(f"{m} {min((v['negative'] or 0) for v in slots.values()):+.0f} / "
                        f"{max((v['positive'] or 0) for v in slots.values()):+.0f} N s"
                        for m, slots in force["max_survivable_impulse"].items())
            + " ([robustness.md](robustness.md))")


def render_results(jobs: dict) -> str:
    """docs/results.md: the default walk on both contact models against the paper, the
    pushes, the push envelope in one line, the 60 s walk and the NMPC time."""
    r = {name: job["result"] for name, job in jobs.items()}
    c = {name: job["command"] for name, job in jobs.items()}
    walk, ideal = r["walk"], r["walk_ideal"]
    sweep = r["sweep"]
    counts = {m: sweep["counts"][m]["survived"] for m in sweep["counts"]}
    forward = {m: max((v["positive"] or 0) for v in slots.values()) for m, slots in sweep["max_survivable"].items()}
    backward = {m: min((v["negative"] or 0) for v in slots.values()) for m, slots in sweep["max_survivable"].items()}
    longw = r["long_walk"]
    steady = longw["steady"]["step_length"]
    rows = [
        ("undisturbed walk", "2 steps shown", f"20 s: {_outcome(walk)}", f"10 s: {_outcome(ideal)}",
         f"`{c['walk']}` (`{c['walk_ideal']}`)"),
        ("step length", "0.43 m", _steps(walk), _steps(ideal), "same"),
        ("dynamic balance (D8), 16 s", "-", f"{_outcome(r['dynamic'])}, {_steps(r['dynamic'])}, {r['dynamic']['mean_speed']:.3f} m/s; SPEC bounds {_exceeded(r['dynamic'])} "
         "(constraint 4 replaced by the capture point's rows)", "-",
         f"`{c['dynamic']}`"),
        ("single support: behind (V = 1), passed (V = 2); CoM from the stance ankle at lift-off, pass, touchdown",
         "-", _single_supports(walk), _single_supports(ideal), "same (`single_supports` of the summary)"),
        ("forward speed (command 0.3 m/s)", "~0.3 m/s", f"{walk['mean_speed']:.3f} m/s", f"{ideal['mean_speed']:.3f} m/s",
         "same"),
        ("contact cone, every 1 ms sample", "(pinned ankles)", _cone(walk), _cone(ideal), "same"),
        ("landings", "-", _landings(walk), _landings(ideal), "same"),
        ("limits (SPEC 3)", "held", _limits(walk), _limits(ideal), "same"),
        ("NMPC time per control step (closed loop)", "0.2 s (MATLAB)", _nmpc(walk), _nmpc(ideal),
         f"`{c['walk']}` (`{c['walk_ideal']}`)"),
        ("undisturbed walk, fixed step (the baseline), 10 s", "-",
         f"{_outcome(r['walk_fixed'])}, {_steps(r['walk_fixed'])}, CoM margin >= "
         f"{r['walk_fixed']['com_support_margin_min']:.3f} m", "-", f"`{c['walk_fixed']}`"),
        ("paper push, 400 N m at 1.46 s, adaptive", "survives, next step 0.32 m",
         _after_push(r["push_adaptive"], 1.46), _after_push(r["push_adaptive_ideal"], 1.46),
         f"`{c['push_adaptive']}` (`... --contact ideal`)"),
        ("push of 100 N m at 1.46 s (C32's push margin), 10 s, adaptive", "-", _after_push(r["push_100"], 1.46)
         + (f", {len(r['push_100']['step_lengths'])} steps" if not r["push_100"]["fell"] else ""), "-", f"`{c['push_100']}`"),
        ("paper push, fixed step", "falls", _after_push(r["push_fixed"], 1.46), _after_push(r["push_fixed_ideal"], 1.46),
         f"`{c['push_fixed']}`"),
        ("largest push survived at 1.46 s, forward (+)", "-",
         f"adaptive {_largest_push(jobs['limit_adaptive'])}, fixed {_largest_push(jobs['limit_fixed'])}",
         f"adaptive {_largest_push(jobs['limit_adaptive_ideal'])}, fixed {_largest_push(jobs['limit_fixed_ideal'])}",
         "`biped5 push-limit --mode M [--contact ideal]`"),
        ("largest push survived at 1.46 s, backward (-)", "-",
         f"adaptive {_largest_push(jobs['limit_adaptive_backward'])}, fixed {_largest_push(jobs['limit_fixed_backward'])}", "-",
         "`biped5 push-limit --mode M --sign -1`"),
        (f"push envelope, {len(sweep['magnitudes'])} torques x {sweep['dsp_onsets'] + sweep['ssp_onsets']} phase-matched onsets",
         "-", "survived: " + ", ".join(f"{m} {n} of {sum(sweep['counts'][m].values())}" for m, n in counts.items())
         + "; largest push survived in any slot: " + ", ".join(f"{m} {backward[m]:+.0f} / {v:+.0f} N m"
                                                             for m, v in forward.items())
         + " ([robustness.md](robustness.md))", "-", f"`{c['sweep']}`"),
        *((f"body push at the torso's CoM, {r[name]['push_impulse']:+.0f} N s over 0.2 s at 1.46 s, 10 s", "-",
           _after_push(r[name], 1.46) + (f", {len(r[name]['step_lengths'])} steps" if not r[name]["fell"] else ""), "-",
           f"`{c[name]}`") for name in BODY_PUSH_JOBS),
        ("body-push envelope, forces at the torso's CoM x the paper grid's onsets", "-",
         _force_envelope(r["sweep_force"]), "-", f"`{c['sweep_force']}`"),
        ("the same in dynamic balance (D8)", "-", _force_envelope(r["sweep_force_dynamic"]), "-",
         f"`{c['sweep_force_dynamic']}`"),
        ("60 s walk", "-", (_outcome(longw) if longw["fell"] else "no fall")
         + f", {longw['n_steps']} steps, {_f(steady['mean'], '.4f')} +- {_f(steady['std'], '.4f')} m (steady), "
         f"{longw['mean_speed']:.3f} m/s", "-", f"`{c['long_walk']}`"),
    ]
    lines = ["| quantity | paper | biped5, physical contact | biped5, ideal contact | command |", "|---|---|---|---|---|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    paper = r["paper_walk"]
    lines += ["", f"The paper's 3 s scenario without the push (`{c['paper_walk']}`, the golden run the tests "
              f"rerun): {_outcome(paper)}, steps {', '.join(f'{x:.3f}' for x in paper['step_lengths'])} m, "
              f"{paper['mean_speed']:.3f} m/s.", "", f"Code and machine: {provenance(jobs)}."]
    return "\n".join(lines)


def _exceeded(s: dict) -> str:
    """The SPEC bounds a walk exceeded, short: 'held', 'hip_height by 0.44 mm, ...', or 'not
    checked' for a summary without ``spec_limits`` (a study's)."""
    from biped5.summary import exceeded_spec_limits

    if "spec_limits" not in s:
        return "not checked"
    return ", ".join(exceeded_spec_limits(s)) or "held"


def _step_range(steps: list, unit: str) -> str:
    """'n of min-max' ('1 of x', '0')."""
    if not steps:
        return "0"
    span = f"{steps[0]:.3f}" if len(steps) == 1 else f"{min(steps):.3f}-{max(steps):.3f}"
    return f"{len(steps)} of {span}{unit}"


def _run_cells(s: dict) -> list[str]:
    """A walk's short cells: outcome, steps, speed, hip, swing foot, landings, swing hip at
    the torque limit, CoM at the touchdowns, SPEC bounds exceeded."""
    from biped5.model import JOINT_NAMES

    steps = s["step_lengths"]
    outcome = f"falls at {s['fall_time']:.2f} s: {s['fall_reason']}" if s["fell"] else "walks"
    shown = _step_range(steps, "")
    landing = s["landing_speed_max"]
    shares = (s.get("torque_at_limit") or {}).get("ssp")
    at_limit = f"{100 * shares[JOINT_NAMES.index('swing_hip')]:.0f} %" if shares else "-"
    ends = [x["com"]["end"] for x in s.get("single_supports") or [] if x["end"] is not None]
    com = f"{min(ends):.3f}-{max(ends):.3f}" if ends else "-"
    return [outcome, shown, f"{s['mean_speed']:.3f}", f"{s['hip_height_min']:.3f}-{s['hip_height_max']:.3f}",
            _f(s["swing_height_max"]), "-" if landing is None else f"{landing:.2f}", at_limit, com, _exceeded(s)]


RUN_COLUMNS = ("command", "outcome", "steps [m]", "speed [m/s]", "hip [m]", "swing foot max [m]",
               "landing max [m/s]", "swing hip at limit", "CoM at touchdowns [m]", "SPEC bounds exceeded")


def _run_table(title: str, names: tuple[str, ...], jobs: dict) -> list[str]:
    lines = [f"**{title}**", "", "| " + " | ".join(RUN_COLUMNS) + " |", "|" + "---|" * len(RUN_COLUMNS)]
    for name in names:
        cells = [f"`{_walk_command(jobs[name]['command'])}`", *_run_cells(jobs[name]["result"])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines + [""]


def render_runs(jobs: dict) -> str:
    """docs/results.md: every other walk, one row each, grouped by what it varies."""
    from biped5 import NmpcConfig

    nmpc = NmpcConfig()  # the defaults the titles name
    groups = [
        ("Speed commands (adaptive, 10 s; default 0.3 m/s)", ("figures", *SPEED_JOBS)),
        (f"Fixed step, the baseline (L_fix {nmpc.fixed_step:g} m, 10 s)", ("walk_fixed", *FIXED_SPEED_JOBS)),
        (f"Eq. 8's h, the paper's step-length knob (default {nmpc.eq8_h:g}, 10 s)", ("figures", *EQ8_H_JOBS)),
        (f"Euler substeps of the prediction per 20 ms (C8, static balance's default {nmpc.prediction_substeps}, 10 s)", ("figures", *SUBSTEP_JOBS)),
        ("The prediction's explicit midpoint rule (C8's `integrator = \"midpoint\"`, 2 substeps), static then "
         "dynamic balance, and the dynamic walks at 2 Euler substeps, static balance's default (10 s unless said; "
         "the default runs: the first row and the dynamic group, at 4 Euler substeps)", ("figures", *INTEGRATOR_JOBS)),
        ("C52's swing clearance (`swing_clearance = 0.02`, width 0.1 m), with the default prediction and with the "
         "midpoint rule (10 s unless said; the runs without it: the default rows of the other groups)",
         tuple(CLEARANCE_JOBS)),
        ("D7 off, the paper's V = 1 cost (`reach_weight = 0`; default 1; 10 s)", tuple(REACH_JOBS)),
        (f"C23's no-hover band up to h_m (`touchdown_height = 0.1`; default {nmpc.touchdown_height:g} m; 10 s)",
         ("figures", *HOVER_JOBS)),
        (f"Horizons (default n_p = {nmpc.n_p}, n_c = {nmpc.n_c}; the paper's n_p = 5, n_c = 3 first; 10 s)",
         ("ablation_D4", *HORIZON_JOBS)),
        ("Pushes on joint 1 (0.2 s long)", ("push_100", "push_back_100", "push_adaptive", "push_fixed")),
        (f"Dynamic balance (D8, `--balance dynamic`; eq. 8's h {NmpcConfig(balance='dynamic').eq8_h:g} there, "
         "the static default 500 second; torso pushes for 0.2 s at 1.46 s last)", tuple(DYNAMIC_JOBS)),
    ]
    groups.insert(3, (f"The solve at the pass (C6's `solve_at_pass`, with C9's `pass_grace` = 0.04 s and eq. 8's h = 300: "
                      f"`{PASS[1]}`; the QP tolerance 100x looser and tighter last; 10 s unless said)",
                      (*PASS_JOBS, *EPS_JOBS, *DAQP_JOBS)))
    lines = []
    for title, names in groups:
        lines += _run_table(title, names, jobs)
        if names[0] == "pass_walk":
            lines += [_pass_comparison(jobs), ""]
    return "\n".join(lines).rstrip("\n")


def _step_differences(reference: dict, other: dict, duration: float = 10.0) -> tuple[int, int, float]:
    """(steps of each walk within ``duration``, the largest difference of the steps both took [mm])."""
    def steps(s):
        return [x for x, t in zip(s["step_lengths"], s["step_times"]) if t <= duration]

    a, b = steps(reference), steps(other)
    n = min(len(a), len(b))
    return len(a), len(b), 1e3 * max((abs(x - y) for x, y in zip(a[:n], b[:n])), default=0.0)


def _pass_comparison(jobs: dict) -> str:
    """The default settings against the solve at the pass: issue 28's invariance test (the steps
    of the first 10 s at `qp_eps_abs` 1e-6 and 1e-10 against the default 1e-8), then the 20 s
    walks' violated solves and NMPC times."""
    parts = []
    for label, reference, prefix in (("the default settings", "walk", "eps"),
                                     ("the settings with the solve at the pass", "pass_walk", "pass_eps")):
        pairs = [_step_differences(jobs[reference]["result"], jobs[f"{prefix}_{e}"]["result"]) for e in ("1e-6", "1e-10")]
        steps = ", ".join(f"{b}" for _, b, _ in pairs)
        parts.append(f"{label} take {pairs[0][0]} steps at 1e-8 and {steps} at 1e-6 and 1e-10, the steps taken by "
                     f"both differing by up to {max(d for _, _, d in pairs):.1f} mm")
    daqp = _step_differences(jobs["walk"]["result"], jobs["qp_daqp"]["result"])
    parts.append(f"with its QPs on DAQP (`qp_backend = \"daqp\"`) the default settings take {daqp[1]} steps, "
                 f"differing by up to {daqp[2]:.1f} mm")
    solves = []
    for label, name in (("the default settings", "walk"), ("with the solve at the pass", "pass_walk"),
                        ("the default settings on DAQP", "qp_daqp")):
        r = jobs[name]["result"]
        ms = r["nmpc_ms"]
        solves.append(f"{label}, {r['violated_solves']} of {r['nmpc_solves']} solves violated, NMPC median "
                      f"{ms['median']:.1f} ms, p99 {ms['p99']:.0f} ms, max {ms['max']:.0f} ms")
    return ("Against the QP tolerance (`[sqp] qp_eps_abs`, default 1e-8) and the QP engine, the first 10 s: " + "; ".join(parts)
            + " (issue 28 asks for the same steps within 2 mm). The 20 s walks, each run alone: "
            + "; ".join(solves) + ".")


#: The README's rows: a label, the job.
SUMMARY_ROWS = (
    ("the paper's scenario without the push, 3 s", "paper_walk"),
    ("default walk, 20 s", "walk"),
    ("ideal contact (the paper's pinned ankles), 10 s", "walk_ideal"),
    ("fixed step (the paper's baseline), 10 s", "walk_fixed"),
    ("the paper's horizon n_p = 5, 10 s", "ablation_D4"),
    ("speed command 0.15 m/s, 10 s", "speed_0.15"),
    ("speed command 0.2 m/s, 10 s", "speed_0.2"),
    ("speed command 0.4 m/s, 10 s", "speed_0.4"),
    ("speed command 0.45 m/s, 10 s", "speed_0.45"),
    ("100 N m push at 1.46 s, 10 s", "push_100"),
    ("the paper's 400 N m push, adaptive", "push_adaptive"),
    ("the paper's 400 N m push, fixed step", "push_fixed"),
    ("body push 30 N s forward at the torso", "body_push_30"),
    ("body push 30 N s backward at the torso", "body_push_back_30"),
    ("dynamic balance (`--balance dynamic`), 16 s", "dynamic"),
    ("dynamic balance, body push 30 N s forward", "dynamic_body_push_30"),
    ("dynamic balance, body push 15 N s backward", "dynamic_body_push_back_15"),
    ("60 s walk", "long_walk"),
    *((f"{TERRAIN_JOBS[name][0]}, 10 s", name) for name in TERRAIN_README),
)


def render_summary(jobs: dict) -> str:
    """The README's table: one row per key walk, short cells."""
    lines = ["| run | command | steps | speed [m/s] | SPEC bounds exceeded | falls |", "|---|---|---|---|---|---|"]
    for label, name in SUMMARY_ROWS:
        s = jobs[name]["result"]
        shown = _step_range(s["step_lengths"], " m")
        falls = f"at {s['fall_time']:.2f} s: {s['fall_reason']}" if s["fell"] else "no"
        lines.append(f"| {label} | `{_walk_command(jobs[name]['command'])}` | {shown} | {s['mean_speed']:.3f} | "
                     f"{_exceeded(s)} | {falls} |")
    sweep, force, walk = jobs["sweep"], jobs["sweep_force"], jobs["walk"]["result"]
    dynamic = jobs["sweep_force_dynamic"]

    def survived(job):
        return ", ".join(f"{m} {c['survived']} of {sum(c.values())}" for m, c in job["result"]["counts"].items())

    lines += ["", f"Push envelope (`{sweep['command']}`): survived {survived(sweep)} pushes;",
              f"in body pushes (`{force['command']}`) {survived(force)};",
              f"in dynamic balance (`{dynamic['command']}`) {survived(dynamic)}.",
              paper_push_trace(jobs),
              f"NMPC time per control step of the 20 s walk: median {walk['nmpc_ms']['median']:.1f} ms, "
              f"p99 {walk['nmpc_ms']['p99']:.0f} ms; {walk['violated_solves']} of {walk['nmpc_solves']} solves end "
              f"with a hard row violated{_most_violated(walk)}, {walk['soft_violated_solves']} with a soft row "
              f"broken (C53), {walk['qp_solves_per_iteration']:.2f} QPs per SQP iteration."]
    return "\n".join(lines)


def _most_violated(summary: dict, shown: int = 3) -> str:
    """" (most in: NAME n, ...)" from the summary's ``violated_rows`` ("" if it has none)."""
    rows = sorted((summary.get("violated_rows") or {}).items(), key=lambda row: (-row[1], row[0]))[:shown]
    return f" (most in: {', '.join(f'`{name}` {count}' for name, count in rows)})" if rows else ""


def bench_iterations_cap(b: dict) -> str:
    caps = sorted({h["max_iterations"] for h in b["horizon_scaling"] if h["capped"]})
    return "/".join(str(c) for c in caps) or "-"


def _horizon_row(h: dict) -> str:
    """One horizon-scaling entry: time per solve, iterations, the largest QP dimensions."""
    variables, rows = (max(sizes) for sizes in zip(*h["qp_sizes"])) if h["qp_sizes"] else (0, 0)
    return (f"n_p {h['n_p']}, n_c {h['n_c']}: {h['median_ms']:.0f} ms{'*' if h['capped'] else ''} "
            f"({h['iterations_median']:.0f} it, QPs up to {variables} variables x {rows} rows)")


def _benchmark_script(name: str):
    """benchmarks/NAME.py as a module (the scripts are not a package)."""
    import importlib.util

    spec = importlib.util.spec_from_file_location(name, ROOT / "benchmarks" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def render_benchmarks(jobs: dict) -> str:
    b, d = jobs["bench"]["result"], jobs["bench_dynamics"]["result"]
    q, s, p = b["qp_replay"], b["scenario"], b["profile"]
    goal = {k: ("met" if g["met"] else "**missed**") for k, g in b["goals"].items()}
    lines = [f"`{jobs['bench']['command']}` ({jobs['bench']['wall_s']:.0f} s on the code of "
             f"{(b.get('code') or {}).get('commit', '?')[:10]}) measures in one process: NMPC solves on "
             f"{b['recording']['states']} states recorded from the undisturbed walk, full SQP and real-time "
             "iteration (RTI) on ProxSuite against SciPy SLSQP on the same NLP with the same analytical "
             "derivatives; every QP of those solves replayed on ProxQP cold and warm and on the optional "
             "backends installed; the closed loop; horizon scaling; a profile.", "",
             "| solver | median | p95 | p99 | max [ms] | vs SLSQP |", "|---|---|---|---|---|---|"]
    solvers = [("sqp_ms", f"SQP (ProxQP, to convergence; {b.get('kernel', 'python')} kernel)"),
               ("rti_ms", "RTI (one QP)"), ("slsqp_ms", "SciPy SLSQP")]
    if "sqp_python_kernel_ms" in b:  # the compiled kernel's reference, on the same states
        solvers.insert(1, ("sqp_python_kernel_ms", "SQP on the Python kernel (its reference)"))
    for key, label in solvers:
        t = b[key]
        lines.append(f"| {label} | {t['median']:.1f} | {t['p95']:.1f} | {t['p99']:.1f} | {t['max']:.1f} | "
                     f"{b['slsqp_ms']['median'] / t['median']:.1f}x |")
    lines += ["", f"| QP replay ({q['qps']} QPs, {min(q['variables'])}-{max(q['variables'])} variables x "
              f"{q['rows'][0]}-{q['rows'][1]} rows, {q['elastic']} elastic) | median [ms] | p95 | "
              "iterations (median) | median ms / median iterations [us] | max torque diff to ProxQP cold [N m] |",
              "|---|---|---|---|---|---|"]
    for name, backend in q["backends"].items():
        diff, it = backend["torque_diff"], backend["iterations"]
        per = it and it["median"] and 1e3 * backend["solve_ms"]["median"] / it["median"]
        lines.append(f"| {name} | {backend['solve_ms']['median']:.2f} | {backend['solve_ms']['p95']:.2f} | "
                     f"{_f(it and it['median'], '.0f')} | {_f(per, '.0f')} | {_f(diff and diff['max'], '.4f')} |")
    lines += ["", "| issue 10 goal | measured | bound | |", "|---|---|---|---|"]
    for key, g in b["goals"].items():
        lines.append(f"| {key} | {_f(g['value'], '.4g')} {g['unit']} | {g['sense']} {g['bound']:g} | {goal[key]} |")
    cold = q["cold_reference_error"]
    kernel = ""
    if "kernel_speedup" in b:
        kernel = (f"The compiled kernel's SQP is {b['kernel_speedup']:.2f}x the Python reference's (median over "
                  f"median, same states, same process); their plans differ by at most "
                  f"{b['kernel_plan_diff_max']:.1e} N m. ")
    lines += ["", kernel + f"The torque difference's resolution: ProxQP cold at eps_abs against itself at eps_abs / 100 "
              f"differs by up to {_f(cold and cold['max'], '.4f')} N m. SQP and SLSQP reach the same optimum "
              f"where both meet every constraint (relative merit difference median {b['optimum_rel_diff']:.1e}, "
              f"max {b['optimum_rel_diff_max']:.1e}; SQP lower or equal on "
              f"{100 * b['sqp_lower_merit_fraction']:.0f} % of the states). Closed loop: the 3 s paper scenario"
              + (f" (the push ends it at {s['fall_time']:.2f} s)" if s["fell"] else "")
              + f" runs at real-time factor {s['realtime_factor']:.2f} ({s['simulated_s']:.2f} s simulated in "
              f"{s['wall_s']:.2f} s, NMPC median {s['nmpc_ms']['median']:.1f} ms per control step)"
              + (f"; on the Python kernel the same walk takes {b['scenario_python_kernel']['wall_s']:.2f} s (NMPC "
                 f"median {b['scenario_python_kernel']['nmpc_ms']['median']:.1f} ms)" if "scenario_python_kernel" in b
                 else "") + ".", "",
              f"**Where the time goes** (cProfile, {p['solves']} SQP solves): QP solve {100 * p['qp_solve']:.0f} %, "
              f"outputs/costs/constraint rows {100 * p['outputs_and_constraints']:.0f} %, rollout and sensitivity "
              f"chain {100 * p['rollout_and_sensitivities']:.0f} %, Pinocchio dynamics {100 * p['dynamics']:.0f} %, "
              f"QP assembly {100 * p['qp_assembly']:.0f} %. Per solve: {p['calls_per_solve']['qp_step']:.0f} SQP "
              f"iterations, {p['calls_per_solve']['qp_solve']:.0f} QP solves, {p['calls_per_solve']['evaluate']:.0f} "
              f"evaluations at {p['profiled_ms_per_call']['evaluate']:.1f} ms (profiled).", "",
              "Horizon scaling (SQP per solve, median over the states solved; * capped at "
              f"{bench_iterations_cap(b)} SQP iterations): "
              + "; ".join(_horizon_row(h) for h in b["horizon_scaling"]) + ".", ""]
    k, plant = d["kernel_us"], d["plant_wall_s_per_simulated_s"]
    lines.append(f"`{jobs['bench_dynamics']['command']}` (per-call cost, best of {d['repeat']}): DSP on "
                 f"`pin.constraintDynamics` {k['DSP constrained_acceleration']:.1f} us "
                 f"({k['DSP constrained_acceleration derivs']:.1f} us with derivatives) against "
                 f"{k['DSP numpy KKT reference']:.1f} us ({k['DSP numpy KKT reference derivs']:.1f} us) for the numpy "
                 f"KKT reference, SSP ABA {k['SSP free_acceleration (ABA)']:.1f} us "
                 f"({k['SSP free_acceleration_derivatives']:.1f} us with derivatives); 1 s of plant simulation "
                 f"{plant['DSP, PD + gravity compensation']:.2f} s wall in DSP, {plant['SSP, zero torque']:.2f} s in SSP.")
    ls = jobs["bench_line_search"]["result"]
    base, new = ls["baseline"], ls["full_step_derivatives"]
    lines += ["", f"`{jobs['bench_line_search']['command']}` (C38, one process, {ls['states']} recorded states x "
              f"{ls['repeat']}): SQP median {new['median_ms']:.1f} ms with the full step evaluated with derivatives "
              f"against {base['median_ms']:.1f} ms without ({base['median_ms'] / new['median_ms']:.2f}x; DSP "
              f"{base['median_ms_DSP']:.1f} -> {new['median_ms_DSP']:.1f} ms, SSP {base['median_ms_SSP']:.1f} -> "
              f"{new['median_ms_SSP']:.1f} ms), evaluations per solve {base['evaluations_per_solve']:.1f} -> "
              f"{new['evaluations_per_solve']:.1f}; the plans differ by at most {ls['plan_max_diff_Nm']:.1e} N m."]
    c, solve_classes = jobs["solve_classes"]["result"], _benchmark_script("solve_classes")
    lines += ["", f"The closed loop's solves by the state they start from (`{jobs['solve_classes']['command']}`; "
              "above h_m - backoff: the swing ankle higher than the backed-off bound, C17; "
              f"near the ground: below {100 * solve_classes.NEAR_GROUND:.0f} cm; plan lands: the solved plan's horizon crosses "
              "a predicted touchdown):", "", solve_classes.format_table(c)]
    return "\n".join(lines)


def capture_bound(walk: dict) -> dict:
    """The impulse one step can recover (capturability of the linear inverted pendulum with a
    finite foot, Koolen et al.): J_max = m w (l e^(-w dt_s) + r), w = sqrt(g / z), with m the
    robot's mass [kg], z its CoM height in the initial posture [m], l the longest step and dt_s
    the shortest single support of the walk ``walk`` (a summary) [m, s], r the sole length [m]."""
    import biped5
    from biped5.model import FOOT_LENGTH, GRAVITY
    from biped5.scenario import initial_state

    biped, config = biped5.load_model(), biped5.WalkConfig()
    state = initial_state(biped, config)
    z = float(biped.kinematics(state.q, state.v).com[1])
    w = math.sqrt(GRAVITY / z)
    step = max(walk["step_lengths"])
    swing = _shortest_single_support(walk)
    bound = biped.total_mass * w * (step * math.exp(-w * swing) + FOOT_LENGTH)
    return {"mass": biped.total_mass, "com_height": z, "omega": w, "step": step, "swing": swing, "bound": bound}


def _shortest_single_support(walk: dict) -> float:
    """The shortest completed single support of a walk (a summary) [s]."""
    return min(ss["end"] - ss["start"] for ss in walk["single_supports"] if ss.get("end") is not None)


def _impulses(force: dict) -> str:
    """A body-push sweep's impulses, force x duration [N s] ("-40, +40")."""
    return ", ".join(f"{t * force['push_duration']:+g}" for t in force["magnitudes"])


def paper_push_trace(jobs: dict) -> str:
    """Why the paper's 400 N m push ends both modes on the ideal plant: the single support
    after it, from its lift-off to the fall, against the 20 s walk's shortest one."""
    shortest = _shortest_single_support(jobs["walk"]["result"])
    parts = []
    for name, mode in (("push_adaptive_ideal", "adaptive"), ("push_fixed_ideal", "fixed")):
        s = jobs[name]["result"]
        last = s["single_supports"][-1] if s["single_supports"] else None
        if not s["fell"] or last is None or last["end"] is not None:
            parts.append(f"{mode} {_outcome(s)}")
            continue
        parts.append(f"{mode}: lift-off {last['start']:.3f} s, fall {s['fall_time']:.3f} s ({s['fall_time'] - last['start']:.3f} s, "
                     f"the swing foot at most {1e3 * last['swing_height_max']:.0f} mm up)")
    return "\n".join([  # (lines of at most 300 characters: the README's rule)
        f"The paper's 400 N m push on the ideal plant, traced (`{jobs['push_adaptive_ideal']['command']}`, `--mode fixed`):",
        "; ".join(parts) + ".",
        f"The single support after the pushed double support ends with the CoM past the toe sooner than the 20 s walk's "
        f"shortest single support, {shortest:.3f} s: no swing of this controller lands in time, and on pinned ankles "
        "constraint 4 left is a fall."])


def _share_of_bound(force: dict, bound: dict) -> str:
    """Each mode's largest survived body-push impulse as a share of J_max ("adaptive 56%, ...")."""
    def largest(entry):
        return max(abs(entry["positive"] or 0), abs(entry["negative"] or 0))

    return ", ".join(f"{mode} {max(map(largest, slots.values())) / bound['bound']:.0%}"
                     for mode, slots in force["max_survivable_impulse"].items())


def _dynamic_envelope(job: dict) -> list[str]:
    """docs/robustness.md: the body-push envelope in dynamic balance (D8)."""
    from biped5.studies.push_sweep import sweep_markdown

    force = job["result"]
    return [f"**Body-push envelope in dynamic balance** (`{job['command']}`, {job['wall_s']:.0f} s wall; D8): "
            f"the onsets over each mode's own dynamic gait, forces {', '.join(f'{t:+g}' for t in force['magnitudes'])} N "
            f"(impulses {_impulses(force)} N s).", "",
            "![body-push envelope, dynamic balance](figures/push_envelope_force_dynamic.png)", "",
            sweep_markdown(force).rstrip("\n"), "", *_modes_compared(force)]


def _modes_compared(sweep: dict) -> list[str]:
    """Issue 29's test of foot placement: adaptive against fixed over a sweep, in all and
    slot by slot (the runs survived in each onset slot); [] for a one-mode sweep."""
    from biped5.studies.push_sweep import survived

    counts = sweep["counts"]
    if set(counts) != {"adaptive", "fixed"}:
        return []
    alive = {(c["mode"], c["slot"]): 0 for c in sweep["cases"]}
    for case in sweep["cases"]:
        alive[case["mode"], case["slot"]] += survived(case)
    slots = sorted({slot for _, slot in alive}, key=lambda slot: next(c["onset"] for c in sweep["cases"]
                                                                     if c["slot"] == slot and c["mode"] == "adaptive"))
    fewer = [f"{slot} ({alive['adaptive', slot]} against {alive['fixed', slot]})" for slot in slots
             if alive["adaptive", slot] < alive["fixed", slot]]
    a, f = counts["adaptive"]["survived"], counts["fixed"]["survived"]
    ratio = f"{a / f:.2f} times as many" if f else "fixed none"
    return [f"Adaptive survives {a} of {sum(counts['adaptive'].values())} pushes, fixed {f} of "
            f"{sum(counts['fixed'].values())} ({ratio}); slots where adaptive survives fewer than fixed: "
            f"{', '.join(fewer) or 'none'}. Per impulse: adaptive {_survived_onsets(sweep)}; fixed "
            f"{_survived_onsets(sweep, 'fixed')}.", ""]


def _survived_onsets(sweep: dict, mode: str = "adaptive") -> str:
    """'+30 N s at 8 of 8 onsets, -15 N s at 6 of 8, ...': per impulse, the onsets ``mode`` survived."""
    from biped5.studies.push_sweep import survived

    cases = [c for c in sweep["cases"] if c["mode"] == mode]
    parts = []
    for impulse in sorted({c["impulse"] for c in cases}, key=lambda j: (j < 0, abs(j))):
        these = [c for c in cases if c["impulse"] == impulse]
        alive = sum(1 for c in these if survived(c))
        parts.append(f"{impulse:+g} N s at {alive} of {len(these)} onsets")
    return ", ".join(parts)


def _dynamic_variants(jobs: dict) -> list[str]:
    """docs/robustness.md: the dynamic envelope with the prediction's other integrators (C8)."""
    lines = []
    for name, what in (("sweep_force_dynamic", "the default prediction (semi-implicit Euler, 4 substeps in dynamic balance)"),
                       ("sweep_force_dynamic_midpoint", "the explicit midpoint rule (C8's `integrator`, 2 substeps)"),
                       ("sweep_force_dynamic_substeps_2", "2 Euler substeps (static balance's default)")):
        job = jobs[name]
        counts = job["result"]["counts"]["adaptive"]
        lines.append(f"- {what} (`{job['command']}`, {job['wall_s']:.0f} s wall): survived {counts['survived']} of "
                     f"{sum(counts.values())}; {_survived_onsets(job['result'])}.")
    return ["The same envelope as the prediction gets closer to the plant (docs/notes/nmpc_well_posedness.md, "
            "\"The prediction's integrator\"):", *lines, ""]


def render_robustness(jobs: dict) -> str:
    from biped5.studies.mismatch import mismatch_markdown
    from biped5.studies.push_sweep import sweep_markdown

    sweep, force, cycles = jobs["sweep"]["result"], jobs["sweep_force"]["result"], []
    bound = capture_bound(jobs["walk"]["result"])
    for mode, g in sweep["gait"].items():
        period = g["next_impact"] - g["impact"]
        cycles.append(f"{mode} {g['impact']:.3f} -> {g['next_impact']:.3f} s (period {period:.3f} s, "
                      f"DSP {(g['liftoff'] - g['impact']) / period:.0%})")
    longw = jobs["long_walk"]["result"]
    L, T = longw["steady"]["step_length"], longw["steady"]["step_period"]
    return "\n".join([
        f"**Push envelope** (`{jobs['sweep']['command']}`, {sweep['contact']} contact, {jobs['sweep']['wall_s']:.0f} s "
        f"wall): a {sweep['push_duration']} s push on joint 1, onsets spread over one cycle of each mode's own "
        f"undisturbed walk, slot by slot; torques {', '.join(f'{t:+g}' for t in sweep['magnitudes'])} N m. "
        f"The cycles: {'; '.join(cycles)}.", "",
        "![push envelope](figures/push_envelope.png)", "",
        sweep_markdown(sweep).rstrip("\n"), "",
        f"**Body-push envelope** (`{jobs['sweep_force']['command']}`, {jobs['sweep_force']['wall_s']:.0f} s wall): "
        f"the same onsets, a horizontal force at the torso's centre of mass for {force['push_duration']} s, forces "
        f"{', '.join(f'{t:+g}' for t in force['magnitudes'])} N (impulses "
        f"{_impulses(force)} N s).", "",
        "![body-push envelope](figures/push_envelope_force.png)", "",
        sweep_markdown(force).rstrip("\n"), "",
        *_dynamic_envelope(jobs["sweep_force_dynamic"]),
        *_dynamic_variants(jobs),
        f"**The bound beside the envelope**: one step recovers at most J_max = m w (l e^(-w dt_s) + r), "
        f"w = sqrt(g / z) (capturability of the linear inverted pendulum with a finite foot). For this robot "
        f"(m = {bound['mass']:.2f} kg, z = {bound['com_height']:.3f} m in the initial posture, w = {bound['omega']:.2f} 1/s) "
        f"with the 20 s default walk's longest step l = {bound['step']:.3f} m and shortest single support "
        f"dt_s = {bound['swing']:.3f} s, and the sole r = 0.15 m: J_max = {bound['bound']:.0f} N s. The body-push "
        f"envelope's largest survived impulse is {_share_of_bound(force, bound)} of it; in dynamic balance "
        f"{_share_of_bound(jobs['sweep_force_dynamic']['result'], bound)}.", "",
        f"**Long walk** (`{jobs['long_walk']['command']}`, {jobs['long_walk']['wall_s']:.0f} s wall): "
        + (_outcome(longw) if longw["fell"] else "**no fall**")
        + f", {longw['n_steps']} steps of {_f(L['mean'], '.4f')} +- {_f(L['std'], '.4f')} m "
        f"({_f(L['min'], '.3f')}-{_f(L['max'], '.3f')} m, the first {longw['steady']['skipped_steps']} left out), "
        f"period {_f(T['mean'], '.3f')} +- {_f(T['std'], '.3f')} s, {longw['mean_speed']:.3f} m/s.", "",
        f"**Model mismatch** (`{jobs['mismatch']['command']}`: the plant's model changed, the controller's nominal):", "",
        mismatch_markdown(jobs["mismatch"]["result"]["cases"]).rstrip("\n"),
    ])


ABLATIONS = (  # job, what is switched off, the run it is compared with
    ("ablation_D1", "D1 off: `w21 = 0`", "figures"),
    ("reach", "D7 off: `reach_weight = 0`", "figures"),
    ("ablation_D3", "D3 off: `max_step_length = 0.6`", "figures"),
    ("ablation_D4", "D4 off: the paper's `--horizon 5 --control-horizon 3`", "figures"),
    ("ablation_C24", "C24 off: `predict_touchdown = false`", "figures"),
    ("ablation_C37", "C37 off at n_p = 15: `post_touchdown_move = false`", "horizon_15"),
    ("ablation_D5", "D5 off at 0.2 m/s: `w3_dsp = 100`", "speed_0.2"),
    ("ablation_C31", "C31 off at 0.2 m/s: `liftoff_warm_start = false`", "speed_0.2"),
    ("ablation_D6", "D6 off at 0.4 m/s: `stance_force_min = 20`", "speed_0.4"),
    ("ablation_C32", "C32 off, 100 N m push at 1.46 s: `push_margin = 0`", "push_100"),
    ("ablation_C39", "C39 off at 0.15 m/s: `push_margin_price = 0`", "speed_0.15"),
    ("ablation_C32_moves", "C32 on the first move only, -100 N m push at 1.294 s: `push_margin_every_move = false`",
     "push_back_100"),
)


def _walk_result(s: dict) -> str:
    shown, verdict = _shown_steps(s["step_lengths"]), _spec_verdict(s)
    outcome = (f"falls at {s['fall_time']:.2f} s ({s['fall_reason']}) after {shown}" if s["fell"]
               else f"walks 10 s: {shown}, {s['mean_speed']:.3f} m/s")
    return outcome + (f" ({verdict})" if verdict else "")


def render_ablations(jobs: dict) -> str:
    lines = ["| ablation (10 s) | command | result | with it |", "|---|---|---|---|"]
    for name, label, reference in ABLATIONS:
        lines.append(f"| {label} | `{jobs[name]['command']}` | {_walk_result(jobs[name]['result'])} | "
                     f"{_walk_result(jobs[reference]['result'])} |")
    return "\n".join(lines)


# ---------------------------------------------------------- the manual's reference tables
#: docs/usage.md's settings: "table.key" -> what it is, with its unit (a key not here is
#: listed with a pointer to its dataclass's docstring; the defaults come from the code).
SETTINGS = {
    "duration": "simulated time [s]",
    "push_torque": "push on joint 1, the stance ankle [N m]; 0: none (SPEC section 4: 400)",
    "push_start": "push onset [s] (paper: 1.46)",
    "push_duration": "push length [s] (paper: 0.2)",
    "push_force": "body push: a horizontal force at `push_point` [N] (+ forward; 0: none); impulse push_force x push_duration",
    "push_point": "where the body push acts: `torso` (the torso's centre of mass) or `hip`",
    "hip_x": "initial double support at rest: the hip's x from the front ankle [m]",
    "hip_height": "initial hip height [m]",
    "feet_apart": "initial distance from the rear to the front ankle [m] (choice C14)",
    "urdf": "robot file; not set: the packaged `models/urdf/biped5.urdf` (a relative path is taken from the TOML's folder)",
    "nmpc.dt": "control period Delta t [s]; each torque is held over it (zero-order hold)",
    "nmpc.n_p": "prediction horizon n_p [control periods] (paper: 5; deviation D4)",
    "nmpc.n_c": "control horizon n_c [moves]; the last move is held to the horizon's end",
    "nmpc.substeps": "integrator substeps per control period in the prediction; unset: the balance mode's, 2 static, 4 dynamic (C8)",
    "nmpc.swing_clearance": "C52: in SSP the swing ankle passes the stance ankle at least this high [m] (0: off)",
    "nmpc.swing_clearance_width": "C52: the clearance's floor spans this far either side of the stance ankle [m]",
    "nmpc.integrator": "the prediction's integrator: `\"euler\"` (semi-implicit, first order) or `\"midpoint\"` "
                       "(explicit midpoint, second order, two dynamics calls per substep; C8)",
    "nmpc.desired_speed": "commanded CoM speed xd^d [m/s], in (0, 1]",
    "nmpc.mode": "`\"adaptive\"` (eq. 8's weight on the landing) or `\"fixed\"` (the paper's fixed-step baseline, C16)",
    "nmpc.fixed_step_length": "L_fix, the fixed mode's step [m]; unset: the balance mode's undisturbed adaptive step (0.24 static, 0.40 dynamic: C16)",
    "nmpc.fixed_w22_com_x": "fixed mode: its constant w22 is eq. 8 at this CoM position ahead of the stance ankle [m] (C16)",
    "nmpc.max_step_length": "single support: the swing ankle at most this far ahead of the stance ankle [m] (D3)",
    "nmpc.w1_dsp": "eq. 6, torque weight [1/(N m)^2]",
    "nmpc.w2_dsp": "eq. 6, CoM position weight [1/m]",
    "nmpc.w3_dsp": "eq. 6, CoM speed weight [s/m] (paper: 100; D5)",
    "nmpc.w11": "eq. 7, V = 1 (swing ankle behind the stance ankle), torque weight [1/(N m)^2]",
    "nmpc.w21": "eq. 7, V = 1, swing height weight [1/m]; negative rewards height (paper: 0; D1)",
    "nmpc.w31": "eq. 7, V = 1, CoM speed weight [s/m]",
    "nmpc.w12": "eq. 7, V = 2 (swing ankle passed), torque weight [1/(N m)^2]; w22 is eq. 8",
    "nmpc.w32": "eq. 7, V = 2, CoM speed weight [s/m]",
    "nmpc.reach_weight": "D7: in V = 1, this times w22 on the swing ankle's distance behind the stance ankle [-]; 0: off (the paper's); unset: 1, but 0 in static fixed mode (the paper's baseline)",
    "nmpc.weight_h": "eq. 8's h [-]; unset: the balance mode's (500 static, 50 dynamic: D8)",
    "nmpc.balance": "`\"static\"` (constraint 4: the CoM over the support area) or `\"dynamic\"` (the capture point within reach of a step, lift-off by the controller: D8; physical contact only)",
    "nmpc.weight_s": "eq. 8's s [m]",
    "nmpc.torso_limit": "torso angle bound [rad] (SPEC constraint 1: 3 deg)",
    "nmpc.knee_min": "least knee flexion [rad] (constraint 1)",
    "nmpc.knee_max": "largest knee flexion [rad] (constraint 1)",
    "nmpc.hip_min": "least hip height [m] (constraint 3)",
    "nmpc.hip_max": "largest hip height [m] (constraint 3)",
    "nmpc.swing_height_max": "h_m, the swing ankle's largest height [m] (constraints 5, 6)",
    "nmpc.torque_limit": "joint torque bound [N m] (constraint 8)",
    "nmpc.constraint_penalty": "mu, the exact l1 penalty's price of one unit of constraint violation [-] (C10)",
    "nmpc.soft_constraints": "the constraints that are soft (C53): each row a slack priced `soft_price` in every QP, "
                             "broken where holding it costs more; of `\"constraint 7\"`, `\"landing speed\"`, "
                             "`\"landing approach\"`, `\"no hover\"` (C23's rows); `[]`: every row hard",
    "nmpc.soft_price": "the soft rows' price per m/s of violation and sample [-], at most `constraint_penalty` (C53)",
    "nmpc.rear_force_min": "least normal force on every foot in contact [N] (D2)",
    "nmpc.stance_force_min": "least normal force on the stance foot (SSP) and the front foot (DSP) [N] (D6)",
    "nmpc.friction_margin": "the predicted friction ratio stays below mu minus this [-] (C22)",
    "nmpc.cop_margin": "the predicted CoP stays this far inside the sole [m] (C22)",
    "nmpc.push_margin": "D: the held torque keeps the feet in their cones under an unforeseen +-D on joint 1 [N m]; 0: off (C32)",
    "nmpc.push_margin_every_move": "C32's rows under every move of the plan; false: under the first move only",
    "nmpc.push_margin_price": "C39: price of giving up push margin in a slow double support [cost per N m]; 0: the full margin always",
    "nmpc.push_margin_relaxed": "C39: the relaxed margin's fraction of `push_margin` [-], in [0, 1)",
    "nmpc.estimate_push": "hold the push observer's estimate in the prediction (C33; it is logged either way)",
    "nmpc.landing_speed_max": "C23: largest swing-ankle speed component at the ground [m/s]",
    "nmpc.landing_speed_slope": "C23: the landing speed bound grows by this per m of height [1/s]",
    "nmpc.approach_slope": "C23: the approach direction rows' growth with height [1/s]",
    "nmpc.touchdown_speed_min": "C23: least descent speed at the ground in V = 2 [m/s] (no hovering)",
    "nmpc.touchdown_height": "C23: the no-hover row's band, from the ground up [m]",
    "nmpc.predict_touchdown": "from single support the horizon crosses a predicted touchdown (C24)",
    "nmpc.liftoff_warm_start": "at a lift-off, start from the DSP plan plus the rear foot's reaction as torques (C31)",
    "nmpc.solve_at_pass": "solve again at the first plant step where the swing ankle has passed the stance ankle (V = 1 to 2), not at the next control instant only (C6)",
    "nmpc.pass_grace": "constraint 7's descent (V = 2) only at the samples at least this long after the pass, read as x_e / xd_e [s]; 0: at every sample (C9)",
    "nmpc.position_smoothing": "eps of the smoothed position |.| of eq. 6 [m] (C20)",
    "nmpc.speed_smoothing": "eps of the smoothed speed |.| of eqs. 6-7 [m/s] (C20)",
    "nmpc.swing_height_backoff": "the predicted swing height is held this far below h_m [m] (C17)",
    "nmpc.torso_backoff": "the predicted torso angle is held this far inside its bound [rad]",
    "nmpc.hip_backoff": "the predicted hip height is held this far inside [`hip_min`, `hip_max`] [m] (C17)",
    "nmpc.kernel": "`\"compiled\"` (C++ substep loop, C36) or `\"python\"` (its reference)",
    "nmpc.post_touchdown_move": "after a predicted touchdown the torques get five decision variables of their own (C37)",
    "nmpc.post_touchdown_torque_limit": "rows hold the post-touchdown knee and hip torques within `torque_limit` (C37)",
    "nmpc.hip_ground_window": "on terrain the hip band is measured from the ground's mean over this window under the hip [m] (C50)",
    "nmpc.edge_margin": "an edge's landing zone (heels whose sole would cross it) widened by this on both sides [m] (C48)",
    "nmpc.edge_ramp": "width of the smoothstep ramps joining a zone's lifted ground to the ground [m] (C48)",
    "nmpc.edge_lift": "over a landing zone the swing rows' ground is the edge's top plus this [m] (C48)",
    "nmpc.edge_tilt": "the lifted ground falls forward across the zone by this slope [-] (C48)",
    "nmpc.liftoff_offset": "dx: eq. 6's CoM target ahead of the stance ankle [m]",
    "nmpc.friction_coefficient": "mu the controller plans with [-]",
    "nmpc.impact_duration": "tau the controller assumes for an impact [s] (C25)",
    "sqp.max_iterations": "SQP iterations per solve, at most",
    "sqp.rti": "real-time iteration: one QP, full step, no line search (use with `max_iterations = 1`)",
    "sqp.tolerance": "stop when the QP's predicted merit decrease is below tolerance (1 + |merit|) [-]",
    "sqp.feasibility_tolerance": "that decrease counts only what each row exceeds this by, in the row's unit",
    "sqp.step_tolerance": "or when the accepted step is below this [N m]",
    "sqp.proximal": "rho, the proximal weight on the step [1/(N m)^2]",
    "sqp.trust_radius": "largest change of each torque per iteration [N m]",
    "sqp.qp_eps_abs": "ProxQP's absolute tolerance, in the QP's scaled units (torques in 100 N m) [-] (C13)",
    "sqp.armijo": "the line search's sufficient-decrease fraction [-]",
    "sqp.qp_backend": "QP backend: `\"proxqp\"` (always installed), or `\"daqp\"`, `\"piqp\"` with `pip install \".[bench]\"`",
    "sqp.working_rows": "constraint rows in each QP's working set (C18); not set: every row",
    "sqp.full_step_derivatives": "evaluate the full step with derivatives while full steps are accepted (C38)",
    "plant.step": "RK4 step [s]; the plant samples (and the log records) at 1/step",
    "plant.liftoff_offset": "dx: the rear foot lifts off when x_CoM >= x_b + dx [m] (SPEC section 2); eq. 6's CoM target too",
    "plant.event_tolerance": "impact and lift-off times located to this [s]",
    "plant.fall_margin": "a fall when the CoM is this far outside the support area [m] (ideal contact's criterion)",
    "plant.fall_hip_height": "a fall when the hip drops below this [m]",
    "plant.end_dsp_on_pull": "end the double support when the rear foot would pull (always so in the physical mode)",
    "plant.baumgarte.alpha": "DSP drift control, Baumgarte's alpha [1/s] (C4)",
    "plant.baumgarte.beta": "DSP drift control, Baumgarte's beta [1/s] (C4)",
    "plant.terrain.spec": "the ground: `flat`, `slope:DEG@X`, `step:H@X`, `stairs:RISE,RUN,N@X`, `points:X,H;...` (docs/terrain.md)",
    "plant.terrain.points": "or the ground through these `[x, height]` points [m] (spec `flat` then)",
    "plant.contact": "`\"physical\"` (a reaction outside a foot's wrench cone is a fall) or `\"ideal\"` (pinned ankles)",
    "plant.friction_coefficient": "mu of the ground [-], which the controller plans with too (`--mu`)",
    "plant.foot_length": "F_L, heel (at the ankle) to toe [m]: the support area and the CoP range",
    "plant.stall_time": "no forward progress for this long is a fall, `stalled` [s]; inf: never",
    "plant.impact_duration": "tau, how long an impact lasts [s]: the old stance foot keeps its load over it (C25)",
}


def _default_text(value) -> str:
    """A default as a TOML value, floats to 6 digits."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, float):
        text = format(value, ".6g")
        return text if any(c in text for c in ".ein") else text + ".0"  # a float stays a float
    if isinstance(value, tuple):
        return "[" + ", ".join(_default_text(item) for item in value) + "]"
    return str(value)


def _cell(text: str) -> str:
    """Text for a markdown table cell (a '|' would end the cell)."""
    return text.replace("|", "\\|")


def _settings_rows(obj, prefix: str, owner: str, nested_tables: bool = True) -> list[tuple[str, str, str]]:
    """(key, default, meaning) of a config dataclass, its nested dataclasses' keys after its
    own (or none: ``nested_tables`` False)."""
    rows, nested = [], []
    for field in dataclasses.fields(obj):
        value = getattr(obj, field.name)
        if dataclasses.is_dataclass(value):
            if nested_tables:
                nested.append((field.name, value))
            continue
        key = f"{prefix}{field.name}"
        meaning = _cell(SETTINGS.get(key, f"see the `{owner}` docstring"))
        rows.append((key, "not set" if value is None else f"`{_default_text(value)}`", meaning))
    for name, value in nested:
        rows += _settings_rows(value, f"{prefix}{name}.", type(value).__name__)
    return rows


def render_settings(jobs: dict) -> str:
    """docs/usage.md: every key of a config file, its default (the code's) and meaning."""
    from biped5 import WalkConfig

    config = WalkConfig()
    tables = [("top level", "WalkConfig", config, ""), ("[nmpc]", "NmpcConfig", config.nmpc, "nmpc."),
              ("[sqp]", "SqpSettings", config.sqp, "sqp."), ("[plant]", "PlantConfig", config.plant, "plant.")]
    lines = []
    for title, owner, obj, prefix in tables:
        rows = _settings_rows(obj, prefix, owner, nested_tables=bool(prefix))
        lines += [f"**{title}** (`{owner}`, `biped5/{_module_of(obj)}.py`)", "", "| key | default | meaning |",
                  "|---|---|---|"]
        lines += [f"| `{key.removeprefix(prefix)}` | {default} | {meaning} |" for key, default, meaning in rows]
        lines.append("")
    return "\n".join(lines).rstrip("\n")


def _module_of(obj) -> str:
    return type(obj).__module__.rsplit(".", 1)[-1]


#: docs/usage.md's summary keys, in the order shown (a key a summary has and this lacks is
#: listed last, with a pointer to ``scenario.summarize``).
SUMMARY_KEYS = {
    "fell": "whether the run ended in a fall",
    "fall_time": "when [s] (null if none)",
    "fall_reason": "why: a contact condition (`stance foot lifts`, `foot tips over the toe`, ... docs/contact.md), "
                   "a knee, the hip or the torso top on the ground, `stalled`, the hip too low; with ideal contact "
                   "the CoM outside the support area",
    "interrupted": "stopped by Ctrl-C or an error: the summary covers what was simulated",
    "stop_time": "time of the last sample [s]",
    "duration": "simulated time covered [s]",
    "step_lengths": "every step, L = x_b(after) - x_b(before) [m]",
    "step_times": "the impact time of each step [s]",
    "single_supports": "per single support: `start`, `passed` (the swing ankle reaches the stance ankle: V = 1 -> 2), "
                       "`end` [s]; `com` at each, from the stance ankle [m]; `swing_behind`, `swing_height_at_pass`, "
                       "`swing_height_max` [m]",
    "mean_speed": "CoM x travelled over the duration [m/s]",
    "max_abs_torque": "largest |torque| applied [N m]",
    "torque_at_limit": "`{ssp, dsp}`: per joint (stance ankle, stance knee, stance hip, swing hip, swing knee), the "
                       "share of that phase's samples at the torque limit [-]",
    "spec_limits": "per SPEC section 3 bound (torso, knee, com_speed, hip_height, com_support_margin, swing_height, "
                   "torque): `bound`, `range` reached over every 1 ms sample, `excess`, `non_finite` (SI units; C40)",
    "spec_limits_held": "every bound of `spec_limits` within 1e-4 of its unit, no non-finite sample",
    "hip_height_min": "least hip height above the ground under it [m] (on terrain: its mean under the hip, docs/terrain.md)",
    "hip_height_max": "largest hip height above the ground under it [m]",
    "torso_angle_min": "least torso angle [rad]",
    "torso_angle_max": "largest torso angle [rad]",
    "swing_height_max": "largest swing-ankle height above the ground in single support [m] (on terrain: as the cap reads it)",
    "swing_height_min": "least swing-ankle clearance in single support [m] (negative: through the floor or below an edge's top)",
    "terrain": "the ground's spec (`flat`, `slope:...`, ...; `points` for a list of points), docs/terrain.md",
    "edge_landings": "landings whose sole lay across an edge of the terrain (a fall in the physical mode)",
    "com_support_margin_min": "least signed distance of the CoM inside the support area [m]",
    "push_impulse": "the body push's impulse, push_force x push_duration [N s] (0: none)",
    "impacts_pulling": "landings whose impulse would pull the foot (P_z <= 0: no friction ratio; a fall)",
    "com_outside_support_time": "time the CoM projection spent outside the support area (constraint 4 left) [s]",
    "dsp_constraint_error_max": "largest |Phi| of the rear-foot constraint in double support [m]",
    "nmpc_ms": "NMPC wall time per control step: `median`, `p95`, `p99`, `max` [ms]",
    "nmpc_solves": "control steps solved",
    "nmpc_status_counts": "solves by status: `converged`, `iteration_cap`, `failed` (the shifted previous plan applied), `stopped` (a QP failed after an accepted step: the last accepted iterate applied)",
    "qp_failures": "failed solves (the shifted previous plan was applied)",
    "max_constraint_violation": "largest hard-constraint violation of an applied plan (in the rows' units)",
    "violated_solves": "solves whose applied plan breaks a hard constraint row by more than 1e-6 (in the row's unit)",
    "violated_rows": "`{block: count}`: the violated solves by the constraint block of their largest hard row (phase, output, `max`/`min`; `DSP hip_z min` is the hip band after a predicted touchdown)",
    "soft_violated_solves": "solves whose applied plan breaks a soft row (C53: priced, not held) by more than 1e-6 m/s",
    "soft_violated_rows": "`{block: count}`: those solves by the block of their largest soft row (`SSP tip_rise max` is constraint 7 after the pass)",
    "qp_solves_per_iteration": "QPs solved per SQP iteration (hard, working-set and elastic QPs, cold retries)",
    "relaxed_push_margin_steps": "control steps whose applied plan held the relaxed push margin (C39)",
    "contact": "the plant's contact model",
    "normal_force_min": "`{stance, rear}`: least normal force of that foot in contact [N]",
    "friction_ratio_max": "largest |Ft|/Fn of either foot [-] (loaded samples only: the 1 % rule, docs/contact.md)",
    "friction_ratio_max_by_foot": "`{stance, rear}`: the same per foot [-]",
    "cop_margin_min": "least distance of the stance foot's CoP inside the sole [m]",
    "cop_margin_min_by_foot": "`{stance}`: the same [m]",
    "landing_speed_max": "largest swing-ankle speed at an impact [m/s]",
    "impact_friction_ratio_max": "largest |P_x|/P_z of a landing impulse [-]",
    "impacts_to_ssp": "impacts that went straight to single support (rule (b), docs/contact.md)",
    "versions": "biped5, pin, proxsuite and numpy versions of the run",
    "platform": "the CPU and the numeric kernels the run used (C35)",
}


def render_summary_keys(jobs: dict) -> str:
    """docs/usage.md: the keys of a walk's summary, as the paper walk's summary has them."""
    keys = list(jobs["paper_walk"]["result"])
    shown = [k for k in SUMMARY_KEYS if k in keys] + sorted(k for k in keys if k not in SUMMARY_KEYS)
    lines = ["| key | meaning |", "|---|---|"]
    lines += [f"| `{k}` | {_cell(SUMMARY_KEYS.get(k, 'see `summarize`'))} |" for k in shown]
    return "\n".join(lines)


#: docs/usage.md's log arrays (the units of ``biped5/log.py``).
LOG_ARRAYS = {
    "t": "time [s]",
    "phase": "0 DSP, 1 SSP",
    "stance_leg": "0: leg A is the stance leg, 1: leg B (physical legs keep their identity across relabellings)",
    "q": "joint angles q1..q5 [rad] (SPEC section 1)",
    "v": "joint velocities [rad/s]",
    "torque": "the controller's torque held on each joint [N m]",
    "disturbance": "external generalized torque T_ext [N m]",
    "stance_ankle_x": "x_b [m]",
    "points": "stance ankle, stance knee, hip, torso top, swing knee, swing ankle, world (x, height) [m]",
    "com": "centre of mass [m]",
    "com_velocity": "[m/s]",
    "stance_force": "ground reaction on the stance foot (x, vertical) [N]",
    "stance_cop_x": "the stance foot's centre of pressure [m]",
    "rear_force": "ground reaction on the rear foot in DSP, 0 in SSP [N]",
    "support_min": "support area's rear edge [m]",
    "support_max": "support area's front edge [m]",
    "support_margin": "signed distance of the CoM x to the nearest edge [m]",
    "constraint_error": "|Phi| of the DSP rear-foot constraint, 0 in SSP [m]",
    "event_time": "[s]",
    "event_kind": "`liftoff`, `impact`, `push_start`, `push_end`, `fall`",
    "impact_time": "[s]",
    "impact_landing_x": "world x of the landing ankle [m]",
    "impact_rule": "`dsp`: both feet stay (rule (a)); `ssp`: straight to single support (b)",
    "impact_landing_speed": "|swing ankle velocity| just before [m/s]",
    "impact_landing_velocity": "swing ankle velocity just before (x, vertical) [m/s]",
    "impact_landing_impulse": "ground impulse on the landing foot (x, vertical) [N s]",
    "impact_friction_ratio": "|P_x| / P_z of the landing impulse [-]",
    "impact_rear_impulse": "ground impulse on the old stance foot [N s] (0 for `ssp`)",
    "impact_rear_velocity": "old stance ankle velocity just after [m/s] (0 for `dsp`)",
    "nmpc_time": "control instant [s]",
    "nmpc_phase": "0 DSP, 1 SSP",
    "nmpc_status": "0 converged, 1 iteration cap, 2 failed (the shifted previous plan applied), 3 stopped (the last accepted iterate applied)",
    "nmpc_iterations": "SQP iterations",
    "nmpc_cost": "cost of the applied plan",
    "nmpc_violation": "largest hard-constraint violation of the applied plan",
    "nmpc_ms": "wall time of the solve [ms]",
    "nmpc_qp_solves": "QPs the solve solved",
    "nmpc_violated_row": "the constraint block of the applied plan's largest violated hard row (empty: none), e.g. `DSP hip_z min`",
    "nmpc_soft_violation": "largest violation of a soft row (C53) of the applied plan [m/s]",
    "nmpc_soft_row": "its block (empty: none), e.g. `SSP tip_rise max`",
    "nmpc_push_estimate": "the push observer's torque on joint 1 [N m] (C33)",
    "nmpc_push_margin": "the push margin the applied plan holds [N m] (C39)",
}


def render_log_arrays(jobs: dict) -> str:
    """docs/usage.md: the arrays of a walk log (``biped5.log``), one row per sample, event,
    impact or control step."""
    from biped5 import log

    groups = [("sample", {k: shape for k, (shape, _) in log.SAMPLE_FIELDS.items()}),
              ("event", {k: () for k in log.EVENT_FIELDS}),
              ("impact", {k: shape for k, (shape, _) in log.IMPACT_FIELDS.items()}),
              ("control step", {k: () for k in log.NMPC_FIELDS})]
    lines = ["| array | one row per | shape of a row | meaning |", "|---|---|---|---|"]
    for per, fields in groups:
        for name, shape in fields.items():
            lines.append(f"| `{name}` | {per} | {'x'.join(map(str, shape)) or '-'} | "
                         f"{_cell(LOG_ARRAYS.get(name, 'see `biped5/log.py`'))} |")
    return "\n".join(lines)


def render_terrain(jobs: dict) -> str:
    """docs/terrain.md: the terrain walks, one row each, with their landings across an edge."""
    lines = ["| terrain | command | outcome | steps [m] | speed [m/s] | landings across an edge | SPEC bounds exceeded |",
             "|---|---|---|---|---|---|---|"]
    for name, (label, _) in TERRAIN_JOBS.items():
        s = jobs[name]["result"]
        outcome = f"falls at {s['fall_time']:.2f} s: {s['fall_reason']}" if s["fell"] else "walks 10 s"
        lines.append(f"| {label} | `{_walk_command(jobs[name]['command'])}` | {outcome} | "
                     f"{_step_range(s['step_lengths'], '')} | {s['mean_speed']:.3f} | {s['edge_landings']} | "
                     f"{_exceeded(s)} |")
    return "\n".join(lines)


def render_draws(jobs: dict) -> str:
    """docs/results.md: walks run as draws, what the draws share."""
    lines = ["| walk | command | walk the whole run | with every SPEC bound held | steps after the first [m] | "
             "falls | violated solves, median | NMPC p99 [ms], median |", "|---|---|---|---|---|---|---|---|"]
    for name, (label, _) in DRAW_JOBS.items():
        t = jobs[name]["result"]["tally"]
        if t["errors"] == t["draws"]:
            lines.append(f"| {label} | `{jobs[name]['command']}` | every draw failed: "
                         f"{jobs[name]['result']['draws'][0]['error']} | | | | | |")
            continue
        span = t["steps_after_first"]
        falls = "; ".join(f"{n}x {reason}" for reason, n in sorted(collections.Counter(t["falls"]).items())) or "none"
        lines.append(f"| {label} | `{jobs[name]['command']}` | {t['walked']} of {t['draws']} | {t['held']} of "
                     f"{t['draws']} | {'-' if span is None else f'{span[0]:.3f}-{span[1]:.3f}'} | {falls} | "
                     f"{t['violated_solves_median']:g} | {t['nmpc_p99_ms_median']:.0f} |")
    return "\n".join(lines)


def render_terrain_onsets(jobs: dict) -> str:
    """docs/terrain.md: each edge terrain walked from TERRAIN_ONSETS, counted."""
    lines = [f"| terrain, first edge at x = {', '.join(TERRAIN_ONSETS)} m | walks 10 s | walks with every SPEC bound "
             "held | falls |", "|---|---|---|---|"]
    for label, runs in terrain_onset_jobs().items():
        results = {spec.rpartition("@")[2]: jobs[name]["result"] for spec, name in runs.items()}
        walked = [x for x, s in results.items() if not s["fell"]]
        held = [x for x in walked if _exceeded(results[x]) == "held"]
        falls = "; ".join(f"x = {x}: {s['fall_reason']} at {s['fall_time']:.2f} s" for x, s in results.items()
                          if s["fell"]) or "none"
        lines.append(f"| {label} | {len(walked)} of {len(results)} | {len(held)} of {len(results)}"
                     f"{' (x = ' + ', '.join(held) + ')' if held else ''} | {falls} |")
    return "\n".join(lines)


RENDERERS = {"draws": render_draws, "terrain": render_terrain, "terrain_onsets": render_terrain_onsets, "summary": render_summary, "results": render_results, "runs": render_runs,
             "benchmarks": render_benchmarks, "robustness": render_robustness, "ablations": render_ablations,
             "settings": render_settings, "summary_keys": render_summary_keys, "log_arrays": render_log_arrays}


def block_pattern(name: str) -> re.Pattern:
    return re.compile(rf"(<!-- generated: {name} [^>]*-->\n)(.*?)(<!-- end generated: {name} -->)", re.S)


def render_document(text: str, blocks: tuple[str, ...], jobs: dict) -> str:
    """The document with each marked block replaced by its rendering."""
    for name in blocks:
        pattern = block_pattern(name)
        if not pattern.search(text):
            raise SystemExit(f"no '<!-- generated: {name} ... -->' block to fill")
        body = RENDERERS[name](jobs)
        text = pattern.sub(lambda m: m.group(1) + body + "\n" + m.group(3), text)
    return text


def render_all(results: dict) -> dict[str, str]:
    """{document path: its text re-rendered from ``results``}."""
    return {path: render_document((ROOT / path).read_text(), blocks, results["jobs"])
            for path, blocks in DOCUMENTS.items()}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0],
                                     formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    parser.add_argument("--only", nargs="+", choices=[j.name for j in JOBS], metavar="JOB",
                        help=f"rerun these jobs only: {', '.join(j.name for j in JOBS)}")
    parser.add_argument("--resume", action="store_true", help="rerun only the jobs docs/results.json lacks")
    parser.add_argument("--render", action="store_true", help="no run: re-render from docs/results.json")
    parser.add_argument("--work", type=Path, default=WORK, help="folder for the jobs' own outputs")
    parser.add_argument("--workers", type=int, default=2, help="jobs run side by side")
    args = parser.parse_args(argv)
    results = load_results()
    if not args.render:
        jobs = [j for j in JOBS if (args.only is None or j.name in args.only)
                and not (args.resume and j.name in results["jobs"])]
        print(f"running {len(jobs)} jobs: {', '.join(j.name for j in jobs)}", file=sys.stderr, flush=True)
        failed = run_jobs(jobs, results, args.work, args.workers)
        if failed:
            print(f"not rendered: {', '.join(failed)} failed (their earlier results, if any, are not "
                  "from this code); fix and rerun them with --only", file=sys.stderr)
            return 1
        results = load_results()  # render what the file holds (its key order), as --render and the tests do
    missing = [j.name for j in JOBS if j.name not in results["jobs"]]
    if missing:
        print(f"not rendered: no result yet for {', '.join(missing)}", file=sys.stderr)
        return 1
    for path, text in render_all(results).items():
        (ROOT / path).write_text(text)
        print(f"rendered {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
