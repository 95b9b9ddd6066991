"""Timing of the dynamics kernels and of the plant (a script, not a test).

Usage: python benchmarks/bench_dynamics.py [--repeat N] [--json PATH]

Prints microseconds per call (best of N timeit repeats, each auto-ranged to >= 0.2 s) of
the SSP and DSP forward dynamics with and without derivatives, and the wall time to
simulate 1 s of the plant in DSP (PD + gravity compensation) and in SSP (zero torque).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
import timeit
from pathlib import Path

import numpy as np

try:
    import biped5  # noqa: F401
except ImportError:  # run from a source checkout without installing
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import pinocchio as pin  # noqa: E402

from biped5 import dynamics  # noqa: E402
from biped5 import model as bm  # noqa: E402
from biped5.log import LogRecorder  # noqa: E402
from biped5.plant import Plant, PlantConfig  # noqa: E402
from biped5.state import Phase, PlantState  # noqa: E402


def per_call_us(fun, repeat: int) -> float:
    timer = timeit.Timer(fun)
    number, _ = timer.autorange()
    number = max(number, 1)
    while True:  # at least 0.2 s per repeat
        elapsed = timer.timeit(number)
        if elapsed >= 0.2:
            break
        number *= 2
    best = min([elapsed] + timer.repeat(repeat=repeat - 1, number=number))
    return best / number * 1e6


def wall_seconds(fun, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fun()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5, help="timeit repeats (best is reported)")
    parser.add_argument("--json", type=Path, metavar="PATH", help="also write the figures as JSON")
    args = parser.parse_args()
    repeat = max(args.repeat, 1)

    biped = bm.load_model()
    model, data = biped.model, biped.data
    rng = np.random.default_rng(0)

    # SSP state: a walking-like pose with some motion
    q_ssp = bm.q_from_theta([0.12, 0.06, 0.0, -0.30, -0.15])
    v_ssp = rng.normal(0, 1, 5)
    tau = rng.normal(0, 50, 5)
    # DSP state: the paper-like initial posture, velocity tangent to the constraint
    q_dsp = bm.double_support_posture(-0.15, 0.70, 0.3)
    kin = biped.kinematics(q_dsp, np.zeros(5))
    J = kin.swing_ankle_jacobian
    v_dsp = rng.normal(0, 1, 5)
    v_dsp -= np.linalg.pinv(J) @ (J @ v_dsp)
    anchor = kin.swing_ankle.copy()

    kernels = [
        ("SSP free_acceleration (ABA)", lambda: dynamics.free_acceleration(model, data, q_ssp, v_ssp, tau)),
        ("SSP free_acceleration_derivatives", lambda: dynamics.free_acceleration_derivatives(model, data, q_ssp, v_ssp, tau)),
        ("DSP constrained_acceleration", lambda: dynamics.constrained_acceleration(biped, q_dsp, v_dsp, tau, anchor)),
        ("DSP constrained_acceleration derivs", lambda: dynamics.constrained_acceleration(biped, q_dsp, v_dsp, tau, anchor, derivatives=True)),
        ("DSP numpy KKT reference", lambda: dynamics.constrained_acceleration_kkt(biped, q_dsp, v_dsp, tau, anchor)),
        ("DSP numpy KKT reference derivs", lambda: dynamics.constrained_acceleration_kkt(biped, q_dsp, v_dsp, tau, anchor, derivatives=True)),
        ("impact_velocity", lambda: dynamics.impact_velocity(biped, q_ssp, v_ssp)),
        ("Biped.kinematics", lambda: biped.kinematics(q_ssp, v_ssp)),
        ("Biped.kinematics derivatives=True", lambda: biped.kinematics(q_ssp, v_ssp, derivatives=True)),
    ]

    # ideal contact, no stall watch: the zero-torque runs time the integrator, not a walk
    plant = Plant(biped, PlantConfig(step=1e-3, contact="ideal", stall_time=math.inf))
    gravity_rear = np.array([0.0, 300.0])

    def pd(t, state):
        if state.phase != Phase.DSP:
            return np.zeros(5)
        gravity = dynamics.bias_forces(model, data, state.q, np.zeros(5))
        jac = biped.kinematics(state.q, state.v).swing_ankle_jacobian
        return gravity - jac.T @ gravity_rear + 800.0 * (q_dsp - state.q) - 80.0 * state.v

    dsp_state = PlantState(0.0, Phase.DSP, q_dsp, np.zeros(5), 0.0, anchor, 0)
    # zero torque SSP that stays up and does not strike for 1 s (see tests/test_plant.py)
    ssp_state = PlantState(0.0, Phase.SSP, *swinging_leg_state(biped))

    def run(controller, state):
        result = plant.simulate(controller, state, 1.0, recorder=LogRecorder())
        assert not result.fell, result.fall_reason

    print(f"biped5 dynamics benchmark  (python {platform.python_version()}, pinocchio {pin.__version__}, "
          f"numpy {np.__version__}, {os.cpu_count()} CPUs, best of {repeat})")
    kernel_us = {name: per_call_us(fun, repeat) for name, fun in kernels}
    print(f"{'kernel':40s} {'us/call':>10s}")
    print("-" * 51)
    for name, us in kernel_us.items():
        print(f"{name:40s} {us:10.1f}")
    print()
    sim_repeat = max(1, min(repeat, 3))
    plant_s = {"DSP, PD + gravity compensation": wall_seconds(lambda: run(pd, dsp_state), sim_repeat),
               "SSP, zero torque": wall_seconds(lambda: run(lambda t, s: np.zeros(5), ssp_state), sim_repeat)}
    print(f"{'plant, 1 s simulated, 1 kHz RK4':40s} {'wall s':>10s}")
    print("-" * 51)
    for name, seconds in plant_s.items():
        print(f"{name:40s} {seconds:10.3f}")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({"kernel_us": kernel_us, "plant_wall_s_per_simulated_s": plant_s,
                                         "repeat": repeat, "pinocchio": pin.__version__}, indent=2))


def swinging_leg_state(biped):
    """Straight pose plus its two oscillatory (swing-leg) linear modes (gravity stiffness by
    central differences of G, then the generalized eigenproblem with the mass matrix)."""
    import scipy.linalg

    model, data = biped.model, biped.data
    q0, eps = np.zeros(5), 1e-6
    stiffness = np.column_stack([
        (dynamics.bias_forces(model, data, q0 + eps * e, q0) - dynamics.bias_forces(model, data, q0 - eps * e, q0))
        / (2 * eps) for e in np.eye(5)])
    stiffness = 0.5 * (stiffness + stiffness.T)
    w, vectors = scipy.linalg.eigh(-stiffness, dynamics.mass_matrix(model, data, q0))
    modes = [vectors[:, k] / vectors[np.argmax(np.abs(vectors[:, k])), k] for k in (0, 1)]
    omegas = np.sqrt(-w[:2])
    return 0.15 * (modes[0] - modes[1]), 0.15 * (omegas[0] * modes[0] + omegas[1] * modes[1])


if __name__ == "__main__":
    main()
