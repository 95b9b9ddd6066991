"""How far the prediction is from the plant in one control interval, per integrator (C8; a script).

Usage: python benchmarks/prediction_error.py [--duration S] [--substeps 1 2 4 8 16] [--json PATH]

Walks the default scenario for S seconds (3 by default), then at every single-support control
instant whose torque the plant held unchanged for the next 20 ms, predicts that interval with
the held torque (``Predictor``, no touchdown) and compares the end state with the plant's
logged one. Prints, per integrator and substep count, the largest and the median joint-angle
[rad] and joint-speed [rad/s] error.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

try:
    import biped5  # noqa: F401
except ImportError:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from biped5 import WalkConfig, run_walk  # noqa: E402
from biped5.model import load_model  # noqa: E402
from biped5.prediction import INTEGRATORS, Predictor  # noqa: E402
from biped5.state import Phase  # noqa: E402


def held_intervals(log, dt: float) -> list[tuple[int, int]]:
    """(i, j): log rows at a single-support control instant t_i and at t_i + dt, the torque
    held unchanged between them (no replan, no phase change)."""
    t, tau = log.t, log.torque
    starts = np.flatnonzero(np.any(np.diff(tau, axis=0) != 0, axis=1)) + 1
    on_grid = np.abs(np.round(t[starts] / dt) * dt - t[starts]) < 1e-9
    pairs = []
    for i in starts[on_grid & (log.phase[starts] == Phase.SSP)]:
        j = int(np.searchsorted(t, t[i] + dt - 1e-9))
        if (j < len(t) and abs(t[j] - t[i] - dt) < 1e-6 and log.phase[j] == Phase.SSP
                and np.all(tau[i:j] == tau[i])):
            pairs.append((int(i), j))
    return pairs


def errors(log, pairs, biped, dt: float, integrator: str, substeps: int) -> dict:
    predictor = Predictor(biped, dt, 1, 1, substeps, integrator=integrator)
    q_err, v_err = [], []
    for i, j in pairs:
        U = np.zeros(predictor.n_u)
        U[:5] = log.torque[i]
        rollout = predictor.rollout(Phase.SSP, log.q[i], log.v[i], U, None, False, False,
                                    stance_ankle_x=float(log.stance_ankle_x[i]))
        q_err.append(np.abs(rollout.q[0] - log.q[j]).max())
        v_err.append(np.abs(rollout.v[0] - log.v[j]).max())
    return {"q_max": float(np.max(q_err)), "q_median": float(np.median(q_err)),
            "v_max": float(np.max(v_err)), "v_median": float(np.median(v_err))}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=3.0, help="walk length [s] (default 3)")
    parser.add_argument("--substeps", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--json", type=Path, help="write the figures as JSON")
    args = parser.parse_args(argv)
    if not args.duration > 0 or min(args.substeps) < 1:
        parser.error("--duration must be > 0 s and every --substeps >= 1")
    config = WalkConfig(duration=args.duration)
    log = run_walk(config).log
    dt = config.nmpc.dt
    pairs = held_intervals(log, dt)
    if not pairs:
        parser.error("the walk has no single-support control interval with a held torque: walk longer")
    biped = load_model()
    result = {"intervals": len(pairs), "dt": dt,
              "errors": {f"{integrator} {n}": errors(log, pairs, biped, dt, integrator, n)
                         for integrator in INTEGRATORS for n in args.substeps}}
    print(f"{len(pairs)} single-support intervals of {dt * 1e3:g} ms, prediction against the plant:")
    print("integrator  substeps  q max [rad]  q median  v max [rad/s]  v median")
    for key, e in result["errors"].items():
        integrator, n = key.split()
        print(f"{integrator:10s}  {n:>8s}  {e['q_max']:11.2e}  {e['q_median']:8.2e}  {e['v_max']:13.2e}  {e['v_median']:8.2e}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
