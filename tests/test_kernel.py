"""The compiled prediction kernel (``biped5.kernel``) against its Python reference
(``Predictor._integrate``): the same rollouts and SQP iterates to 1e-9, on states of a
closed-loop walk in both phases and through predicted touchdowns; and its refusals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from biped5.errors import ConfigError, ModelError
from biped5.kernel import compiled_kernel
from biped5.model import load_model
from biped5.nmpc import HorizonProblem, NmpcConfig
from biped5.prediction import Predictor
from biped5.sqp import SqpSolver
from biped5.state import Phase
from biped5.studies import bench

CONFIG = NmpcConfig()
ARRAYS = ("q", "v", "dq_dU", "dv_dU", "contact_force", "contact_force_dU", "ankle_torque", "ankle_torque_dU",
          "swing_height", "swing_height_dU")


@pytest.fixture(scope="module")
def biped():
    return load_model()


@pytest.fixture(scope="module")
def recorded():
    """Every 4th control step of the first 1.3 s of the undisturbed walk (DSP, the first
    single support and its landing) with the controller's warm start there."""
    return bench.record_states(1.3).states[::4]


def predictors(biped, integrator="euler"):
    return tuple(Predictor(biped, CONFIG.dt, CONFIG.n_p, CONFIG.n_c, CONFIG.prediction_substeps, kernel=kernel,
                           integrator=integrator) for kernel in ("python", "compiled"))


def relative_difference(reference, other) -> float:
    return float(np.max(np.abs(reference - other), initial=0.0) / (1.0 + np.max(np.abs(reference), initial=0.0)))


@pytest.mark.parametrize("integrator", ("euler", "midpoint"))
def test_compiled_rollouts_equal_the_python_reference(biped, recorded, integrator):
    python, compiled = predictors(biped, integrator)
    rng = np.random.default_rng(3)
    seen = {"dsp": 0, "ssp": 0, "impact": 0, "disturbed": 0}
    for k, record in enumerate(recorded):
        state = record.state
        for U in (record.guess, record.guess + rng.normal(0.0, 10.0, python.n_u)):
            disturbance = rng.normal(0.0, 20.0, 5) if k % 3 == 0 else None
            for derivatives in (True, False):
                args = (state.phase, state.q, state.v, U, state.rear_anchor, derivatives, True, disturbance)
                a = python.rollout(*args, stance_ankle_x=state.stance_ankle_x)
                b = compiled.rollout(*args, stance_ankle_x=state.stance_ankle_x)
                assert np.array_equal(a.phase, b.phase) and np.array_equal(a.force_phase, b.force_phase)
                for name in ARRAYS:
                    x, y = getattr(a, name), getattr(b, name)
                    assert (x is None) == (y is None), name
                    if x is not None:
                        assert x.shape == y.shape, name
                        assert relative_difference(x, y) < 1e-9, (name, relative_difference(x, y))
                assert (a.impact is None) == (b.impact is None)
                if a.impact is not None:
                    assert a.impact.substep == b.impact.substep
                    assert abs(a.impact.fraction - b.impact.fraction) < 1e-9
                    assert relative_difference(a.impact.landing_impulse, b.impact.landing_impulse) < 1e-9
                seen["dsp" if state.phase == Phase.DSP else "ssp"] += 1
                seen["impact"] += a.impact is not None
                seen["disturbed"] += disturbance is not None
    assert min(seen.values()) > 0, seen  # both phases, a predicted touchdown and a disturbance were compared


def test_sqp_iterates_equal_on_both_kernels(biped, recorded):
    """The same SQP solve (iterations, QPs, the plan to 1e-9 N m) on either kernel."""
    compared = 0
    for record in recorded[::3]:
        reports = []
        for kernel in ("python", "compiled"):
            problem = HorizonProblem(biped, dataclasses.replace(CONFIG, kernel=kernel))
            problem.set_state(record.state)
            iterates = []
            solver = SqpSolver(problem, on_qp=lambda qp, solution: iterates.append(solution.x.copy()))
            reports.append((solver.solve(record.guess), iterates))
        (a, steps_a), (b, steps_b) = reports
        assert a.iterations == b.iterations and len(steps_a) == len(steps_b)
        assert np.max(np.abs(a.U - b.U)) < 1e-9
        for x, y in zip(steps_a, steps_b):
            assert x.shape == y.shape and np.max(np.abs(x - y)) < 1e-9
        compared += 1
    assert compared >= 3


def test_the_compiled_kernel_needs_joints_about_y():
    model = pin.Model()
    model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "roll")
    with pytest.raises(ModelError, match="JointModelRY"):
        compiled_kernel(model)


def test_the_compiled_kernel_refuses_inconsistent_arrays(biped):
    kernel = compiled_kernel(biped.model)
    empty = np.zeros((0, 0))

    def integrate(n_total=20, taus=(3, 5), rear=(21, 2)):
        """One SSP pass without derivatives into 21 sample rows, 10 intervals; a field changed."""
        samples = np.zeros((21, 5))
        kernel.integrate(False, 0, 0, n_total, 2, 3, 0.01, False, False, np.zeros(5), np.zeros(5), empty, empty,
                         np.zeros(taus), np.zeros((15, 16)), np.zeros(5), np.zeros(2), 400.0, 40.0,
                         samples, samples, samples, np.zeros(rear), empty, empty, empty, empty, np.zeros(21),
                         np.zeros((21, 16)), np.zeros((10, 5)), np.zeros((10, 5)), empty, empty)

    integrate()  # the consistent call runs
    with pytest.raises(ValueError, match="inconsistent shapes"):  # a 4-joint torque for 5 joints
        integrate(taus=(3, 4))
    with pytest.raises(ValueError, match="wrong widths"):  # a rear-force array of 3 columns
        integrate(rear=(21, 3))
    with pytest.raises(ValueError, match="too small"):  # 30 substeps into 21 sample rows
        integrate(n_total=30)


def test_an_unknown_kernel_is_refused_by_name():
    with pytest.raises(ConfigError, match="kernel must be one of python, compiled"):
        NmpcConfig(kernel="fortran")
