"""The NMPC problem, its sensitivities, the SQP against SLSQP, config checks, fallback."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from biped5 import qp as qp_module
from biped5.controller import NmpcController
from biped5.dynamics import bias_forces
from biped5.errors import ConfigError, SolverError
from biped5.model import FOOT_LENGTH, GRAVITY, double_support_posture, load_model
from biped5.nmpc import (BALANCE_MODES, MODES, SOFT_CONSTRAINTS, WEIGHT_H, O, HorizonProblem, NmpcConfig,
                         capture_point)
from biped5.plant import Plant, PlantConfig, Push
from biped5.prediction import MOTORS_AFTER_IMPACT, Predictor, torque_index
from biped5.slsqp import solve_slsqp
from biped5.sqp import SolveReport, SolveStatus, SqpSettings, SqpSolver
from biped5.state import Phase, PlantState
from biped5.terrain import FLAT, Terrain

CONFIG = NmpcConfig()


@pytest.fixture(scope="module")
def biped():
    return load_model()


@pytest.fixture(scope="module")
def states(biped):
    """DSP at rest, then two states recorded from a short closed-loop run: mid-swing with
    the swing ankle still behind the stance ankle (V = 1) and after it passed it (V = 2)."""
    q0 = double_support_posture(-0.10, 0.70, 0.3)
    zero = np.zeros(5)
    anchor = biped.kinematics(q0, zero).swing_ankle
    dsp = PlantState(0.0, Phase.DSP, q0, zero, 0.0, anchor, 0)
    plant, controller = Plant(biped), NmpcController(biped)
    found = {}
    state = dsp
    history = []
    while state.phase == Phase.DSP or not (state.phase == Phase.DSP and "ssp_passed" in found):
        run = plant.simulate(controller, state, 0.02)  # walk in 20 ms chunks to the first landing
        assert not run.fell, run.fall_reason
        if run.final_state.phase == Phase.DSP and state.phase == Phase.SSP:
            break
        state = run.final_state
        history.append(state)
        tip = biped.kinematics(state.q, state.v).swing_ankle
        if state.phase == Phase.SSP and tip[1] > 0.01:
            if tip[0] < 0 or tip[0] >= 0.05:  # (just past the pass, a V = 2 state is still rising)
                found.setdefault("ssp_passed" if tip[0] >= 0 else "ssp_behind", state)
            else:
                found.setdefault("ssp_at_pass", state)
        assert state.t < 1.5, "the closed-loop run should take its first step"
    assert {"ssp_behind", "ssp_passed", "ssp_at_pass"} <= set(found), "the run should swing past the stance foot"
    # the last SSP state before the landing: its horizon crosses the touchdown
    return {"dsp": dsp, "ssp_behind": found["ssp_behind"], "ssp_passed": found["ssp_passed"],
            "ssp_at_pass": found["ssp_at_pass"], "ssp_landing": history[-1]}


ALL_STATES = ("dsp", "ssp_behind", "ssp_passed", "ssp_landing")


def problem_at(biped, state, terrain=FLAT, config=CONFIG) -> HorizonProblem:
    problem = HorizonProblem(biped, config, PlantConfig(terrain=terrain))
    problem.set_state(state)
    return problem


def gravity_guess(biped, state) -> np.ndarray:
    """Gravity-compensation torques, held over the control horizon [N m]."""
    gravity = np.tile(bias_forces(biped.model, biped.data, state.q, np.zeros(5)), CONFIG.n_c)
    return np.append(gravity, np.zeros(CONFIG.n_u - gravity.size))


def perturbed_guess(biped, state, seed=0) -> np.ndarray:
    return gravity_guess(biped, state) + np.random.default_rng(seed).normal(0.0, 5.0, CONFIG.n_u)


def central_difference(function, U, eps):
    """d function / dU by central differences, function returning an array; (..., n_u)."""
    columns = []
    for k in range(U.size):
        step = np.zeros(U.size)
        step[k] = eps
        columns.append((np.asarray(function(U + step)) - np.asarray(function(U - step))) / (2 * eps))
    return np.stack(columns, axis=-1)


def assert_jacobian_close(analytic, numeric, rtol=1e-6):
    scale = max(np.abs(analytic).max(), 1e-8)
    assert np.abs(analytic - numeric).max() <= rtol * scale, np.abs(analytic - numeric).max() / scale


# ------------------------------------------------------------------ the swing clearance (C52)
def block(ev, name) -> np.ndarray:
    start, stop = next((a, b) for n, a, b in ev.blocks if n == name)
    return np.arange(start, stop)


@pytest.mark.parametrize("name", ("ssp_behind", "ssp_passed"))
def test_the_swing_clearance_row_is_its_floor_and_its_jacobian_matches(biped, states, name):
    """C52: y_e >= c (1 - (x_e / w)^2)^2 while |x_e| < w, at every SSP sample: the row read
    against the problem's own swing-ankle rows (y_e from the floor row, x_e from the step
    limit's), its Jacobian against central differences; absent when c = 0."""
    c, w = 0.03, 0.4  # wide enough that samples fall inside and outside the floor
    config = dataclasses.replace(CONFIG, swing_clearance=c, swing_clearance_width=w)
    problem = problem_at(biped, states[name], config=config)
    U = perturbed_guess(biped, states[name], seed=2)
    ev = problem.evaluate(U)
    rows = block(ev, "SSP swing clearance")
    height = -ev.constraint[block(ev, "SSP tip_z min")]
    x = ev.constraint[block(ev, "SSP tip_x max")] + problem.step_limit
    floor = np.where(np.abs(x) < w, c * (1 - (x / w) ** 2) ** 2, 0.0)
    np.testing.assert_allclose(ev.constraint[rows], floor - height, rtol=0, atol=1e-12)
    assert floor.max() > 0  # the floor acts at some sample
    numeric = central_difference(lambda u: problem.evaluate(u, derivatives=False).constraint[rows], U, 1e-3)
    assert_jacobian_close(ev.constraint_jac[rows], numeric)
    plain = problem_at(biped, states[name]).evaluate(U)
    assert "SSP swing clearance" not in [n for n, _, _ in plain.blocks]


@pytest.mark.parametrize("field, value", (("swing_clearance", -0.01), ("swing_clearance", 0.09),
                                          ("swing_clearance_width", 0.0), ("swing_clearance", float("nan"))))
def test_bad_swing_clearances_are_refused_by_name(field, value):
    with pytest.raises(ConfigError, match=field):
        NmpcConfig(**{field: value})


# ------------------------------------------------------------------ the integrators (C8)
@pytest.mark.parametrize("name", ("dsp", "ssp_behind", "ssp_passed"))
def test_the_integrators_converge_at_their_order(biped, states, name):
    """One control interval under the same torques, against the midpoint rule on 256
    substeps: doubling the substeps divides semi-implicit Euler's error by about 2 (first
    order) and the explicit midpoint rule's by about 4 (second order); at the default
    substeps the midpoint rule's error is the smaller by far."""
    state = states[name]
    U = perturbed_guess(biped, state)

    def first_interval(integrator, substeps):
        rollout = Predictor(biped, CONFIG.dt, CONFIG.n_p, CONFIG.n_c, substeps, integrator=integrator).rollout(
            state.phase, state.q, state.v, U, state.rear_anchor, False, False, stance_ankle_x=state.stance_ankle_x)
        return np.concatenate((rollout.q[0], rollout.v[0]))

    reference = first_interval("midpoint", 256)
    errors = {(integrator, n): np.abs(first_interval(integrator, n) - reference).max()
              for integrator in ("euler", "midpoint") for n in (2, 4, 8)}
    for n in (2, 4):
        assert 1.5 < errors["euler", n] / errors["euler", 2 * n] < 2.5, errors
        assert 3.0 < errors["midpoint", n] / errors["midpoint", 2 * n] < 5.0, errors
    assert errors["midpoint", CONFIG.prediction_substeps] < 0.2 * errors["euler", CONFIG.prediction_substeps], errors


def test_the_prediction_substeps_follow_the_balance_mode(biped):
    """C8: unset, the substeps are the balance mode's (2 static, 4 dynamic), also when the
    mode is changed on a config; set, they are what is set."""
    assert NmpcConfig().prediction_substeps == 2
    dynamic = dataclasses.replace(NmpcConfig(), balance="dynamic")
    assert dynamic.prediction_substeps == 4
    assert HorizonProblem(biped, dynamic).predictor.substeps == 4
    assert NmpcConfig(balance="dynamic", substeps=2).prediction_substeps == 2
    with pytest.raises(ConfigError, match=r"substeps must be an integer in \[1, 200\] \(or unset"):
        NmpcConfig(substeps=2.5)


def test_the_fixed_baseline_follows_the_balance_mode(biped, states):
    """Fixed mode, unset: L_fix is the balance mode's undisturbed step (0.24 m static, 0.40 m
    dynamic) and D7 is off only in static balance (the paper's baseline); adaptive keeps D7 in
    both; set values are what is set, in either mode. The step limit uses that L_fix, and
    static fixed mode's cost has no reach term."""
    static, dynamic = NmpcConfig(mode="fixed"), NmpcConfig(mode="fixed", balance="dynamic")
    assert (static.fixed_step, dynamic.fixed_step) == (0.24, 0.40)
    assert (static.reach, dynamic.reach, NmpcConfig().reach, NmpcConfig(balance="dynamic").reach) == (0, 1, 1, 1)
    assert NmpcConfig(mode="fixed", reach_weight=0.5, fixed_step_length=0.3).reach == 0.5
    assert NmpcConfig(balance="dynamic", mode="fixed", fixed_step_length=0.3).fixed_step == 0.3
    problem = HorizonProblem(biped, dataclasses.replace(CONFIG, mode="fixed"))
    problem.set_state(states["ssp_behind"])
    assert problem.step_limit == 0.24  # flat ground, the swing ankle behind the stance ankle
    U = perturbed_guess(biped, states["ssp_behind"], seed=2)
    plain = HorizonProblem(biped, dataclasses.replace(CONFIG, mode="fixed", reach_weight=0.0))
    plain.set_state(states["ssp_behind"])
    assert problem.evaluate(U).linear == plain.evaluate(U).linear
    with pytest.raises(ConfigError, match=r"fixed_step_length must be a finite number > 0 m \(or unset"):
        NmpcConfig(fixed_step_length=0.0)


def test_an_unknown_integrator_is_refused_by_name():
    with pytest.raises(ConfigError, match="integrator must be one of euler, midpoint"):
        NmpcConfig(integrator="rk4")


# ------------------------------------------------------------------ sensitivities
@pytest.mark.parametrize("integrator", ("euler", "midpoint"))
@pytest.mark.parametrize("name", ALL_STATES)
def test_rollout_sensitivities_match_finite_differences(biped, states, name, integrator):
    state = states[name]
    predictor = Predictor(biped, CONFIG.dt, CONFIG.n_p, CONFIG.n_c, CONFIG.prediction_substeps, integrator=integrator)
    U = perturbed_guess(biped, state)

    def run(U, derivatives=False):
        return predictor.rollout(state.phase, state.q, state.v, U, state.rear_anchor, derivatives,
                                 stance_ankle_x=state.stance_ankle_x)

    rollout = run(U, True)
    assert rollout.dq_dU.shape == (CONFIG.n_p, 5, U.size) == rollout.dv_dU.shape
    eps = 1e-3  # [N m]
    assert_jacobian_close(rollout.dq_dU, central_difference(lambda x: run(x).q, U, eps))
    assert_jacobian_close(rollout.dv_dU, central_difference(lambda x: run(x).v, U, eps))
    # Moves beyond the prediction's reach have no effect on the first interval.
    assert np.all(rollout.dq_dU[0][:, 5:5 * CONFIG.n_c] == 0)
    if name == "ssp_landing":  # the horizon crosses the impact: event time, eq. (5), relabelling
        assert rollout.impact is not None and np.any(rollout.phase == Phase.DSP)
        for field in ("landing", "landing_velocity", "landing_impulse", "rear_impulse"):
            assert_jacobian_close(getattr(rollout.impact, field + "_dU"),
                                  central_difference(lambda x: getattr(run(x).impact, field), U, eps))
        assert_jacobian_close(rollout.ankle_torque_dU, central_difference(lambda x: run(x).ankle_torque, U, eps))
    # ground reactions on both feet (contact-cone rows) and their sensitivities
    assert_jacobian_close(rollout.contact_force_dU, central_difference(lambda x: run(x).contact_force, U, eps))
    assert np.all(rollout.contact_force[:, 1] > 0)  # the stance foot carries the robot
    if state.phase == Phase.DSP:
        assert np.all(rollout.rear_normal_force > 0)  # at rest on both feet
    else:
        assert np.all(rollout.contact_force[rollout.force_phase == Phase.SSP, 2:] == 0)


def test_the_post_touchdown_move_acts_from_the_predicted_touchdown_on(biped, states):
    """C37: the five entries after the moves set the torques from a predicted touchdown on
    (the first is the new stance ankle's): before it nothing moves, after it the DSP does;
    with only the ankle entry non-zero it is the model before C37 (post_touchdown_move=False)."""
    state = states["ssp_landing"]
    n_c = CONFIG.n_c
    new = Predictor(biped, CONFIG.dt, CONFIG.n_p, n_c, CONFIG.prediction_substeps)
    old = Predictor(biped, CONFIG.dt, CONFIG.n_p, n_c, CONFIG.prediction_substeps, post_touchdown_move=False)
    assert (new.n_u, old.n_u) == (CONFIG.n_u, 5 * n_c + 1) == (5 * n_c + 5, 5 * n_c + 1)
    U = perturbed_guess(biped, state)

    def run(predictor, U):
        return predictor.rollout(state.phase, state.q, state.v, U, state.rear_anchor, True,
                                 stance_ankle_x=state.stance_ankle_x)

    rollout = run(new, U)
    assert rollout.impact is not None
    after = rollout.phase == Phase.DSP  # the intervals that end after the touchdown
    tail = slice(5 * n_c, None)
    assert np.all(rollout.dq_dU[~after][:, :, tail] == 0) and np.all(rollout.dv_dU[~after][:, :, tail] == 0)
    assert np.abs(rollout.dv_dU[after][:, :, tail]).max() > 1e-4  # the DSP after it follows them
    legacy = U.copy()
    legacy[5 * n_c + 1:] = 0.0
    reference = run(old, legacy[:5 * n_c + 1])
    for field in ("q", "v", "contact_force", "ankle_torque"):
        np.testing.assert_allclose(getattr(run(new, legacy), field), getattr(reference, field), rtol=1e-12, atol=1e-12)


def test_the_torques_after_a_predicted_touchdown_are_held_to_the_limit(biped, states):
    """After a touchdown the prediction applies MOTORS_AFTER_IMPACT @ move + the post-touchdown
    move (C37): a sum of entries each within U's box, so rows hold it within the limit. With
    every entry in its box, a torque 150 N m over is a row violated by 150, and from one 20 N m
    over the SQP brings it back (whatever else the landing's rows leave violated: issue 28's
    conflicts); without the rows (the setting off) nothing bounds it."""
    state, n_c, limit = states["ssp_landing"], CONFIG.n_c, CONFIG.torque_limit
    problem = problem_at(biped, state)

    def torques_after(U):
        rollout = problem.predictor.rollout(state.phase, state.q, state.v, U, state.rear_anchor, False,
                                            stance_ankle_x=state.stance_ankle_x)
        assert rollout.impact is not None
        first = torque_index(rollout.impact.substep // CONFIG.prediction_substeps, n_c)
        return first, np.array([MOTORS_AFTER_IMPACT @ U[5 * k:5 * k + 5] + U[5 * n_c:] for k in range(first, n_c)])

    def over_by(excess):
        """The guess with the new stance hip's torque (3) at the limit + excess after the
        touchdown: its entry at the limit, the moves' stance hip at the excess."""
        U = perturbed_guess(biped, state)
        first, _ = torques_after(U)
        source = int(np.flatnonzero(MOTORS_AFTER_IMPACT[3])[0])
        U[5 * n_c + 3] = limit
        for k in range(first, n_c):
            U[5 * k + source] = MOTORS_AFTER_IMPACT[3, source] * excess
        assert np.all(np.abs(U) <= limit)
        assert np.abs(torques_after(U)[1]).max() == pytest.approx(limit + excess)
        return U

    U = over_by(150.0)
    assert np.any(np.abs(problem.evaluate(U, derivatives=False).constraint - 150.0) < 1e-9)  # its row, in N m
    unbounded = HorizonProblem(biped, dataclasses.replace(CONFIG, post_touchdown_torque_limit=False))
    unbounded.set_state(state)
    assert not np.any(np.abs(unbounded.evaluate(U, derivatives=False).constraint - 150.0) < 1e-9)
    report = SqpSolver(problem).solve(over_by(20.0))
    assert report.status != SolveStatus.FAILED, report.message
    assert np.abs(torques_after(report.U)[1]).max() <= limit + 1e-6


@pytest.mark.parametrize("balance", BALANCE_MODES)
@pytest.mark.parametrize("name", ALL_STATES)
def test_problem_jacobians_match_finite_differences(biped, states, name, balance):
    problem = problem_at(biped, states[name], config=dataclasses.replace(CONFIG, balance=balance))
    U = perturbed_guess(biped, states[name], seed=1)
    ev = problem.evaluate(U, derivatives=True)
    assert ev.abs_jac.shape == (ev.abs_residual.size, problem.n_u)
    assert ev.constraint_jac.shape == (ev.constraint.size, problem.n_u)
    eps = 1e-3

    def values(U):
        other = problem.evaluate(U, derivatives=False)
        return np.concatenate((other.abs_residual, other.constraint, [other.linear]))

    numeric = central_difference(values, U, eps)
    n_a, n_g = ev.abs_residual.size, ev.constraint.size
    assert_jacobian_close(ev.abs_jac, numeric[:n_a])
    assert_jacobian_close(ev.constraint_jac, numeric[n_a:n_a + n_g])
    if states[name].phase == Phase.DSP:
        assert np.all(ev.linear_grad == 0) and np.all(numeric[-1] == 0)
    else:
        assert_jacobian_close(ev.linear_grad, numeric[-1])
    # the smoothed cost's gradient, and its Gauss-Newton Hessian is symmetric PSD
    assert_jacobian_close(ev.cost_gradient(), central_difference(lambda x: problem.evaluate(x, False).cost(), U, eps))
    hessian = ev.cost_hessian()
    np.testing.assert_allclose(hessian, hessian.T, atol=1e-12)
    assert np.linalg.eigvalsh(hessian).min() > 0
    # derivatives=False gives the same values
    plain = problem.evaluate(U, derivatives=False)
    np.testing.assert_allclose(plain.constraint, ev.constraint, rtol=0, atol=1e-12)
    assert plain.cost() == pytest.approx(ev.cost(), rel=1e-12)


@pytest.mark.parametrize("name", ALL_STATES)
def test_dynamic_balance_holds_the_capture_point_where_constraint_4_held_the_com(biped, states, name):
    """D8: each predicted sample's capture point x + xd sqrt(z / g) (the CoM's, from the
    stance ankle) is an output; in dynamic balance the two constraint-4 rows hold it within
    [back end, max_step_length + F_L] instead of the CoM within [back end, F_L]: the same
    rows, moved by exactly that, and nothing else."""
    U = perturbed_guess(biped, states[name], seed=4)
    static, dynamic = (problem_at(biped, states[name], config=dataclasses.replace(  # (one prediction for both)
        CONFIG, balance=balance, substeps=CONFIG.prediction_substeps)) for balance in BALANCE_MODES)
    ev, base = dynamic.evaluate(U, False), static.evaluate(U, False)
    rollout = dynamic.predictor.rollout(states[name].phase, states[name].q, states[name].v, U, states[name].rear_anchor,
                                        False, CONFIG.predict_touchdown, stance_ankle_x=states[name].stance_ankle_x)
    for i, (q, v) in enumerate(zip(rollout.q, rollout.v)):
        kin = biped.kinematics(q, v)
        expected = kin.com[0] + kin.com_velocity[0] * math.sqrt(kin.com[1] / GRAVITY)  # x + xd / omega
        assert ev.outputs[i, O["capture_x"]] == pytest.approx(expected, abs=1e-12)
        assert capture_point(kin.com, kin.com_velocity) == pytest.approx(expected, abs=1e-15)
    assert np.array_equal(ev.outputs, base.outputs)
    ahead = ev.outputs[:, O["capture_x"]] - ev.outputs[:, O["com_x"]]  # xd sqrt(z / g)
    moved = ev.constraint - base.constraint
    upper = ahead - CONFIG.max_step_length  # x <= F_L became xi <= F_L + max_step_length
    assert np.count_nonzero(moved) <= 2 * len(ahead)
    for rows in (upper, -ahead):  # and x >= back end became xi >= back end
        for value in rows:
            assert np.any(np.abs(moved - value) < 1e-12)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ("ssp_behind", "ssp_passed", "dsp"))
def test_the_reach_term_prices_the_distance_behind_the_stance_ankle(biped, states, name, mode):
    """D7: in V = 1, k w22 sum (x_b - x_e) over the single-support samples, with its gradient
    (fixed mode: its constant w22); nothing once the swing ankle has passed the stance ankle,
    nor in double support."""
    k = 0.7
    plain = HorizonProblem(biped, dataclasses.replace(CONFIG, mode=mode, reach_weight=0.0))
    reaching = HorizonProblem(biped, dataclasses.replace(CONFIG, mode=mode, reach_weight=k))
    plain.set_state(states[name])
    reaching.set_state(states[name])
    U = perturbed_guess(biped, states[name], seed=2)
    ev, base = reaching.evaluate(U), plain.evaluate(U)
    extra = ev.linear - base.linear
    if name != "ssp_behind":
        assert extra == 0 and np.array_equal(ev.linear_grad, base.linear_grad)
        return
    state = states[name]
    rollout = reaching.predictor.rollout(state.phase, state.q, state.v, U, state.rear_anchor, False,
                                         CONFIG.predict_touchdown, stance_ankle_x=state.stance_ankle_x)
    behind = -ev.outputs[rollout.phase == Phase.SSP, O["tip_x"]]
    assert behind.size and extra == pytest.approx(k * reaching.w22 * behind.sum(), rel=1e-12)
    assert_jacobian_close(ev.linear_grad, central_difference(lambda x: np.array([reaching.evaluate(x, False).linear]),
                                                              U, 1e-3)[0])


def test_the_step_limit_never_sends_a_swing_ankle_past_it_back(biped, states):
    """C51: in SSP the step limit is D3's (or the terrain's) reach or, if the swing ankle is
    already past it, the ankle's own x; so the tip_x rows hold the foot where it is instead
    of pulling it back as it lands (a foot moving back at touchdown slips)."""
    state = states["ssp_passed"]
    ankle_x = biped.kinematics(state.q, state.v).swing_ankle[0]
    assert ankle_x > 0.04
    default = problem_at(biped, state)
    assert default.step_limit == CONFIG.max_step_length
    short = problem_at(biped, state, config=dataclasses.replace(CONFIG, max_step_length=0.02))
    assert short.step_limit == ankle_x
    ev = short.evaluate(gravity_guess(biped, state), False)
    start, stop = next((a, b) for name, a, b in ev.blocks if name == "SSP tip_x max")
    np.testing.assert_allclose(ev.constraint[start:stop], ev.outputs[:stop - start, O["tip_x"]] - ankle_x, atol=1e-15)
    assert problem_at(biped, states["dsp"], config=dataclasses.replace(CONFIG, max_step_length=0.02)).step_limit == 0.02


@pytest.mark.parametrize("name", ["dsp", "ssp_behind"])
def test_the_hip_backoff_tightens_both_ends_of_the_hip_band_and_nothing_else(biped, states, name):
    """C17: each predicted sample's hip rows (y_hip >= hip_min, y_hip <= hip_max, as
    ``bound - y`` and ``y - bound``) grow by hip_backoff; every other row is unchanged."""
    backoff, U = 0.003, perturbed_guess(biped, states[name], seed=3)
    evaluations = []
    for hip_backoff in (0.0, backoff):
        problem = HorizonProblem(biped, dataclasses.replace(CONFIG, hip_backoff=hip_backoff))
        problem.set_state(states[name])
        evaluations.append(problem.evaluate(U, False))
    moved = evaluations[1].constraint - evaluations[0].constraint
    changed = np.abs(moved) > 1e-12
    assert changed.sum() == 2 * len(evaluations[0].outputs)  # two rows at each predicted sample
    assert np.allclose(moved[changed], backoff, rtol=0, atol=1e-12)


# ------------------------------------------------------------ heights above a slope
def sloped(rise: float) -> Terrain:
    """A ground of slope ``rise`` [-] (negative: falling) everywhere the robot reaches."""
    return Terrain(f"slope:{math.degrees(math.atan(rise))!r}@-5")


#: The stance ankle moved to world x = 0.37 m, where the test grounds are neither at 0 nor level.
MOVED = 0.37


@pytest.mark.parametrize("name", ("ssp_behind", "ssp_passed", "ssp_landing"))
def test_predicted_swing_heights_are_heights_above_the_ground_with_their_derivatives(biped, states, name):
    terrain = sloped(0.05)
    state = dataclasses.replace(states[name], stance_ankle_x=MOVED)
    predictor = Predictor(biped, CONFIG.dt, CONFIG.n_p, CONFIG.n_c, CONFIG.prediction_substeps)
    U = perturbed_guess(biped, state)

    def run(U, derivatives=False):
        return predictor.rollout(state.phase, state.q, state.v, U, None, derivatives,
                                 stance_ankle_x=state.stance_ankle_x, terrain=terrain)

    rollout = run(U, True)
    n_sub = CONFIG.prediction_substeps
    ground_under = []  # the ground's height under the swing ankle, from the stance ankle's
    for i in range(CONFIG.n_p):  # the sample starting interval i + 1 is the predicted state i
        k = (i + 1) * n_sub
        if k < rollout.force_phase.size and rollout.phase[i] == Phase.SSP and rollout.force_phase[k] == Phase.SSP:
            tip = biped.kinematics(rollout.q[i], rollout.v[i]).swing_ankle
            expected = terrain.height(MOVED) + tip[1] - terrain.height(MOVED + tip[0])
            assert rollout.swing_height[k] == pytest.approx(expected, abs=1e-12)
            ground_under.append(tip[1] - rollout.swing_height[k])
    assert ground_under and np.abs(ground_under).max() > 1e-3  # (not the flat ground's heights)
    ssp = rollout.force_phase == Phase.SSP
    numeric = central_difference(lambda x: run(x).swing_height[:ssp.size][ssp], U, 1e-3)
    assert_jacobian_close(rollout.swing_height_dU[ssp], numeric)
    assert_problem_jacobians_close(biped, state, U, terrain)


def assert_problem_jacobians_close(biped, state, U, terrain=FLAT):
    """The problem's constraint rows and linear cost (eq. 7's y_e) against central differences."""
    problem = problem_at(biped, state, terrain)
    ev = problem.evaluate(U, derivatives=True)

    def values(x):
        other = problem.evaluate(x, False)
        return np.concatenate((other.abs_residual, other.constraint, [other.linear]))

    numeric = central_difference(values, U, 1e-3)
    n_a = ev.abs_residual.size
    assert_jacobian_close(ev.abs_jac, numeric[:n_a])
    assert_jacobian_close(ev.constraint_jac, numeric[n_a:-1])
    assert_jacobian_close(ev.linear_grad, numeric[-1])


def _landing(predictor, state, U, derivatives=False, terrain=FLAT):
    return predictor.rollout(state.phase, state.q, state.v, U, None, derivatives,
                             stance_ankle_x=state.stance_ankle_x, terrain=terrain)


def test_the_predicted_touchdown_is_where_the_foot_meets_the_ground_it_lands_on(biped, states):
    """On a ground falling away ahead the predicted impact comes later than on flat ground
    (the foot 0.1 mm above the flat ground, descending), with the landing ankle on the lower
    ground (to the substep's linear interpolation); and the plant, under the same torques,
    lands then too (the prediction's 10 ms Euler steps against its 1 ms RK4)."""
    from biped5.log import LogRecorder

    state = states["ssp_landing"]
    predictor = Predictor(biped, CONFIG.dt, CONFIG.n_p, CONFIG.n_c, CONFIG.prediction_substeps)
    U = perturbed_guess(biped, state)  # (lands inside the horizon: test_rollout_sensitivities...)
    h = CONFIG.dt / CONFIG.prediction_substeps

    def touchdown(terrain):
        impact = _landing(predictor, state, U, terrain=terrain).impact
        assert impact is not None
        recorder = LogRecorder()
        run = Plant(biped, PlantConfig(contact="ideal", terrain=terrain, fall_margin=1.0)).simulate(  # (the
            # landing's time is the test: the paper's CoM rule would end the open-loop run after it)
            lambda t, s: U[5 * min(int((t - state.t) / CONFIG.dt + 1e-9), CONFIG.n_c - 1):][:5], state, 0.1,
            CONFIG.dt, recorder=recorder)
        assert not run.fell
        plant_time = recorder.finish().events("impact")[0] - state.t
        return impact, (impact.substep + impact.fraction) * h, plant_time

    flat, flat_time, flat_plant = touchdown(FLAT)
    assert abs(flat.landing[1]) < 1e-3 and abs(flat_time - flat_plant) < 0.003
    lower_ground = sloped(-0.02)
    lower, lower_time, lower_plant = touchdown(lower_ground)
    assert abs(lower_ground.clearance(state.stance_ankle_x, *lower.landing)[0]) < 1e-4
    assert lower.landing[1] < -0.004 and lower_time > flat_time + 0.01
    assert abs(lower_time - lower_plant) < 0.003


def test_the_touchdown_sensitivities_hold_on_a_slope(biped, states):
    """Through a predicted impact on a falling ground, the stance ankle away from x = 0: the
    event-time sensitivity carries the ground's slope; the problem's rows (the cones across
    the slope, the hip above the ground under it) against finite differences."""
    terrain = sloped(-0.02)
    state = dataclasses.replace(states["ssp_landing"], stance_ankle_x=MOVED)
    predictor = Predictor(biped, CONFIG.dt, CONFIG.n_p, CONFIG.n_c, CONFIG.prediction_substeps)
    U = perturbed_guess(biped, state)
    rollout = _landing(predictor, state, U, True, terrain)
    assert rollout.impact is not None
    eps = 1e-3
    assert_jacobian_close(rollout.dq_dU, central_difference(lambda x: _landing(predictor, state, x, terrain=terrain).q,
                                                            U, eps))
    for field in ("landing", "landing_velocity", "landing_impulse"):
        assert_jacobian_close(getattr(rollout.impact, field + "_dU"),
                              central_difference(lambda x: getattr(_landing(predictor, state, x, terrain=terrain).impact,
                                                                   field), U, eps))
    assert_problem_jacobians_close(biped, state, U, terrain)
    # the problem predicts this touchdown (its rollout reads the ground under the measured stance
    # ankle), its y_e is the height above that ground, its hip height the height above the
    # ground under the hip (the mean of a slope is the slope)
    from biped5.nmpc import O

    problem = problem_at(biped, state, terrain)
    outputs = problem.evaluate(U, False).outputs
    kinematic = problem.outputs(rollout.q, rollout.v, False)[0]
    moves = [O[name] for name in ("com_x", "com_vx", "tip_x", "tip_vx", "tip_vz", "hip_x")]
    np.testing.assert_allclose(outputs[:, moves], kinematic[:, moves], rtol=0, atol=1e-9)
    ssp = rollout.phase == Phase.SSP
    assert ssp.any() and not ssp.all()
    for i in np.flatnonzero(ssp):
        tip = (kinematic[i, O["tip_x"]], kinematic[i, O["tip_z"]])
        assert outputs[i, O["tip_z"]] == pytest.approx(terrain.clearance(MOVED, *tip)[0], abs=1e-9)
        hip = (kinematic[i, O["hip_x"]], kinematic[i, O["hip_z"]])
        assert outputs[i, O["hip_z"]] == pytest.approx(terrain.clearance(MOVED, *hip)[0], abs=1e-9)


# -------------------------------------------------------------- SQP against SLSQP
def check_report(report: SolveReport, problem: HorizonProblem) -> None:
    assert isinstance(report, SolveReport)
    assert math.isfinite(report.cost) and math.isfinite(report.violation) and report.violation >= 0
    assert report.status in (0, 1, 2)
    assert report.iterations >= 1
    assert report.wall_ms > 0
    assert report.U.shape == (problem.n_u,) and np.all(np.isfinite(report.U))
    assert np.all(np.abs(report.U) <= problem.config.torque_limit + 1e-9)
    # cost and violation are those of the returned U
    ev = problem.evaluate(report.U, derivatives=False)
    assert report.cost == pytest.approx(ev.cost(), rel=1e-9, abs=1e-9)
    assert report.violation == pytest.approx(ev.violation(), rel=1e-9, abs=1e-12)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("name", ("dsp", "ssp_behind", "ssp_passed", "ssp_landing"))
def test_slsqp_row_bound_holds_with_every_optional_row(biped, states, name, mode):
    """``STATE_ROWS_MAX`` is the state rows of the fullest sample (V = 2, fixed mode, C52 on:
    exactly that many blocks per SSP sample there), and ``slsqp.max_rows`` bounds the rows."""
    from biped5.nmpc import STATE_ROWS_MAX
    from biped5.slsqp import max_rows

    problem = HorizonProblem(biped, dataclasses.replace(CONFIG, mode=mode, swing_clearance=0.02))
    problem.set_state(states[name])
    for seed in range(3):
        ev = problem.evaluate(perturbed_guess(biped, states[name], seed=seed), derivatives=False)
        assert ev.constraint.size <= max_rows(problem)
        per_phase = {phase: sum(1 for block, _, _ in ev.blocks if block.startswith(phase + " ")) for phase in ("SSP", "DSP")}
        assert per_phase["SSP"] <= STATE_ROWS_MAX and per_phase["DSP"] <= 11, per_phase
        if name == "ssp_passed" and mode == "fixed":
            assert per_phase["SSP"] == STATE_ROWS_MAX, per_phase


#: States for the SLSQP cross-check. Not the one right before the landing: its horizon
#: crosses the touchdown and cannot be met, where SLSQP's line search stops
#: ("Positive directional derivative"); its derivatives are checked above.
SLSQP_STATES = ("dsp", "ssp_behind", "ssp_passed")


@pytest.fixture(scope="module")
def slsqp_reference(biped, states):
    """SLSQP's optimum per state from the gravity-compensation guess."""
    out = {}
    for name in SLSQP_STATES:
        problem = problem_at(biped, states[name])
        out[name] = solve_slsqp(problem, gravity_guess(biped, states[name]))
    return out


@pytest.mark.parametrize("name", SLSQP_STATES)
@pytest.mark.parametrize("settings", [SqpSettings(), SqpSettings(max_iterations=50)],
                         ids=["default", "max50"])
def test_sqp_reaches_slsqp_optimum(biped, states, slsqp_reference, name, settings):
    problem = problem_at(biped, states[name])
    solver = SqpSolver(problem, settings)
    report = solver.solve(gravity_guess(biped, states[name]))
    reference = slsqp_reference[name]
    check_report(report, problem)
    check_report(reference, problem)
    if name == "dsp":  # no touchdown in the horizon: a smooth NLP, SLSQP must converge, or
        # stop where its own line search cannot go on ("Positive directional derivative",
        # its mode 8) at a feasible point (violation <= 1e-6)
        assert (reference.status == SolveStatus.CONVERGED
                or ("directional derivative" in reference.message and reference.violation <= 1e-6)), reference.message
    assert report.status != SolveStatus.FAILED, report.message
    sqp_merit = solver.merit(problem.evaluate(report.U, derivatives=False))
    slsqp_merit = solver.merit(problem.evaluate(reference.U, derivatives=False))
    # the same NLP: SQP reaches SLSQP's optimum or a better one (the hybrid horizon may have
    # several local optima, e.g. landing inside the horizon or after it)
    assert sqp_merit <= slsqp_merit + 0.01 * abs(slsqp_merit), (sqp_merit, slsqp_merit)


@pytest.mark.parametrize("name", SLSQP_STATES)
def test_sqp_on_daqp_reaches_the_proxqp_optimum(biped, states, name):
    """``qp_backend = "daqp"``: every QP of the SQP on DAQP; the same NLP, so the same
    optimum's merit within 1 % (the QPs are solved to other tolerances), at a feasible point
    where ProxQP's is."""
    pytest.importorskip("daqp")
    solvers = {backend: SqpSolver(problem_at(biped, states[name]), SqpSettings(qp_backend=backend))
               for backend in ("proxqp", "daqp")}
    reports = {backend: solver.solve(gravity_guess(biped, states[name])) for backend, solver in solvers.items()}
    for backend, report in reports.items():
        check_report(report, solvers[backend].problem)
        assert report.status != SolveStatus.FAILED, (backend, report.message)
    merit = {b: solvers[b].merit(solvers[b].problem.evaluate(r.U, derivatives=False)) for b, r in reports.items()}
    assert merit["daqp"] == pytest.approx(merit["proxqp"], rel=0.01), merit
    if reports["proxqp"].violation <= 1e-6:
        assert reports["daqp"].violation <= 1e-6, reports["daqp"].violation


def test_an_optional_qp_backend_without_its_package_is_refused_by_name(monkeypatch):
    from biped5 import qp_backends

    monkeypatch.setitem(qp_backends.OPTIONAL, "fastqp", "no_such_qp_package")
    with pytest.raises(ConfigError, match="qp_backend 'fastqp' needs the 'no_such_qp_package' package"):
        SqpSettings(qp_backend="fastqp")
    with pytest.raises(ConfigError, match=r"qp_backend must be one of \[.*'daqp'.*'proxqp'"):
        SqpSettings(qp_backend="osqp")


def test_on_qp_hook_sees_every_sqp_iteration_and_changes_nothing(biped, states):
    """The public logging hook: one call per SQP iteration, with the QP of that step
    (the last one is ``last_qp``), and the same solve as without it."""
    guess = gravity_guess(biped, states["ssp_behind"])
    plain = SqpSolver(problem_at(biped, states["ssp_behind"])).solve(guess)
    seen = []
    hooked_solver = SqpSolver(problem_at(biped, states["ssp_behind"]), on_qp=lambda qp, sol: seen.append((qp, sol)))
    hooked = hooked_solver.solve(guess)
    assert len(seen) == hooked.iterations >= 1
    assert seen[-1][0] is hooked_solver.last_qp
    assert sum(sol.iterations for _, sol in seen) == hooked.qp_iterations
    assert np.array_equal(hooked.U, plain.U) and hooked.status == plain.status


@pytest.mark.parametrize("name, rejects", [("dsp", True), ("ssp_behind", False), ("ssp_landing", True)])
def test_full_steps_evaluated_with_derivatives_take_the_same_steps_in_fewer_evaluations(biped, states, name, rejects):
    """An accepted full step evaluated with derivatives is not evaluated again: the same
    QP steps and plan (the values of both evaluations agree to rounding), fewer evaluations.
    The DSP and landing states also reject such a full step at least once (then the shorter
    trials, and the next full step, are evaluated without derivatives)."""
    guess = gravity_guess(biped, states[name])
    reports, steps, plain = {}, {}, {}
    for flag in (False, True):
        problem = problem_at(biped, states[name])
        evaluate, plain[flag] = problem.evaluate, []
        problem.evaluate = lambda U, derivatives=True: (plain[flag].append(not derivatives), evaluate(U, derivatives))[1]
        seen = steps[flag] = []
        solver = SqpSolver(problem, SqpSettings(full_step_derivatives=flag),
                           on_qp=lambda qp, solution: seen.append(solution.x.copy()))
        reports[flag] = solver.solve(guess)
    assert reports[True].iterations == reports[False].iterations >= 2
    assert all(np.allclose(a, b, rtol=0, atol=1e-9) for a, b in zip(steps[True], steps[False]))
    assert np.allclose(reports[True].U, reports[False].U, rtol=0, atol=1e-9)
    assert reports[True].evaluations == len(plain[True]) < reports[False].evaluations
    assert any(plain[True]) == rejects  # a plain trial: only after a rejected full step with derivatives


def test_slsqp_respects_iteration_cap(biped, states):
    problem = problem_at(biped, states["ssp_behind"])
    report = solve_slsqp(problem, gravity_guess(biped, states["ssp_behind"]), max_iter=2)
    assert report.status == SolveStatus.FAILED and report.iterations <= 2
    assert math.isfinite(report.cost) and report.wall_ms > 0


def test_rti_and_single_iteration_reports(biped, states):
    for name in ("dsp", "ssp_behind"):
        problem = problem_at(biped, states[name])
        for settings in (SqpSettings(rti=True, max_iterations=1), SqpSettings(max_iterations=1)):
            check_report(SqpSolver(problem, settings).solve(gravity_guess(biped, states[name])), problem)


# ------------------------------------------------------------------ configuration
@pytest.mark.parametrize("changes, field", [
    ({"n_c": 6, "n_p": 5}, "n_c"),
    ({"dt": 0.0}, "dt"),
    ({"dt": -0.02}, "dt"),
    ({"w2_dsp": float("nan")}, "w2_dsp"),
    ({"w31": float("nan")}, "w31"),
    ({"mode": "clever"}, "mode"),
    ({"reach_weight": -1.0}, "reach_weight"),
    ({"reach_weight": float("inf")}, "reach_weight"),
    ({"hip_backoff": -0.001}, "hip_backoff"),
    ({"hip_backoff": 0.02}, "hip_backoff"),
    ({"hip_backoff": float("nan")}, "hip_backoff"),
    ({"soft_constraints": ("constraint 8",)}, "soft_constraints"),
    ({"soft_constraints": "constraint 7"}, "soft_constraints"),
    ({"soft_price": 0.0}, "soft_price"),
    ({"soft_price": 2e5}, "soft_price"),
])
def test_config_validation(changes, field):
    with pytest.raises(ConfigError, match=field):
        NmpcConfig(**changes)


def test_adaptive_weight_eq8():
    config = NmpcConfig()
    assert config.w22(0.0) == pytest.approx(config.eq8_h * math.e, rel=1e-12)
    xs = np.linspace(-0.2, FOOT_LENGTH, 41)
    weights = np.array([config.w22(x) for x in xs])
    assert np.all(np.isfinite(weights)) and np.all(np.diff(weights) > 0)
    # printed form: h exp((F_L + s) / (F_L + s - x_CoM))
    x = 0.07
    s = config.weight_s
    assert config.w22(x) == pytest.approx(config.eq8_h * math.exp((FOOT_LENGTH + s) / (FOOT_LENGTH + s - x)))
    dynamic = dataclasses.replace(config, balance="dynamic")
    fixed = NmpcConfig(mode="fixed")
    assert {fixed.w22(x) for x in xs} == {fixed.w22(0.0)}  # constant: no adaptive term
    assert fixed.w22(0.0) == config.w22(FOOT_LENGTH) == pytest.approx(config.eq8_h * math.exp(4.0))
    assert NmpcConfig(mode="fixed", fixed_w22_com_x=0.0).w22(0.1) == config.w22(0.0)  # the paper's h e
    # D9: at most the constraint penalty, reached continuously before the pole at F_L + s,
    # and held past it (the capture point passes the pole after a push)
    pole = FOOT_LENGTH + s
    mu = config.constraint_penalty
    x_cap = pole - pole / math.log(mu / config.eq8_h)  # where eq. 8 reaches mu
    assert config.w22(x_cap - 1e-6) == pytest.approx(mu, rel=1e-3) and config.w22(x_cap - 1e-6) < mu
    past = np.linspace(x_cap + 1e-9, pole + 0.5, 50)
    assert {config.w22(x) for x in past} == {mu}
    assert dynamic.w22(pole + 0.01) == mu == NmpcConfig(constraint_penalty=mu).w22(1.0)
    assert NmpcConfig(constraint_penalty=1e3, soft_price=1e2).w22(0.1) == 1e3  # a smaller penalty caps lower
    # h unset follows the balance mode; a set h stays through a change of mode
    assert config.weight_h is None and (config.eq8_h, dynamic.eq8_h) == (WEIGHT_H["static"], WEIGHT_H["dynamic"])
    assert dataclasses.replace(NmpcConfig(weight_h=70.0), balance="dynamic").eq8_h == 70.0


# ----------------------------------------------------------------------- fallback
def test_controller_falls_back_on_failed_status(biped, states, monkeypatch):
    controller = NmpcController(biped)
    plan = np.arange(15.0).reshape(3, 5)
    tail = 7.0 + np.arange(CONFIG.n_u - 15)  # the post-touchdown entries, kept
    controller.plan = np.append(plan.ravel(), tail)

    def failed(U0):
        return SolveReport(np.full(CONFIG.n_u, np.nan), SolveStatus.FAILED, 1, math.inf, 0.0, 0.1, 0, "forced failure")

    monkeypatch.setattr(controller.solver, "solve", failed)
    torque = controller(0.0, states["dsp"])
    np.testing.assert_array_equal(torque, plan[1])
    assert controller.failures == 1
    np.testing.assert_array_equal(controller.plan, np.append(np.vstack((plan[1:], plan[-1:])).ravel(), tail))
    torque = controller(0.02, states["dsp"])  # and again: the plan keeps shifting
    np.testing.assert_array_equal(torque, plan[2])
    assert controller.failures == 2


def test_controller_falls_back_when_qp_raises(biped, states, monkeypatch):
    controller = NmpcController(biped)
    plan = np.tile(gravity_guess(biped, states["ssp_behind"])[:5], (3, 1)) + np.arange(3.0)[:, None]
    controller.plan = np.append(plan.ravel(), np.zeros(CONFIG.n_u - 15))

    def raises(self, *args, **kwargs):
        raise SolverError("forced QP failure")

    monkeypatch.setattr(qp_module.QpWorkspace, "solve", raises)
    torque = controller(0.0, states["ssp_behind"])
    np.testing.assert_array_equal(torque, plan[1])
    assert controller.failures == 1
    report = controller.reports[-1]
    assert report.status == SolveStatus.FAILED and "forced QP failure" in report.message
    assert report.iterations >= 1 and report.wall_ms > 0 and math.isfinite(report.cost)


def test_a_qp_failing_after_an_accepted_step_stops_the_solve_at_that_iterate(biped, states, monkeypatch):
    """The first QP fails: no plan (FAILED). A later one fails: the solve stops (STOPPED) at
    the last accepted iterate, the plan one iteration gives, and the controller applies it."""
    guess = gravity_guess(biped, states["ssp_behind"])
    one = SqpSolver(problem_at(biped, states["ssp_behind"]), SqpSettings(max_iterations=1)).solve(guess)
    assert one.status == SolveStatus.ITERATION_CAP
    solver = SqpSolver(problem_at(biped, states["ssp_behind"]))
    step, calls = solver.qp_step, []

    def fails_after(first_good: int):
        def qp_step(ev):
            calls.append(None)
            if len(calls) > first_good:
                raise SolverError("forced QP failure")
            return step(ev)
        return qp_step

    for first_good, status in ((0, SolveStatus.FAILED), (1, SolveStatus.STOPPED)):
        calls.clear()
        monkeypatch.setattr(solver, "qp_step", fails_after(first_good))
        report = solver.solve(guess)
        assert report.status == status and report.iterations == first_good + 1
        assert "forced QP failure" in report.message
    np.testing.assert_array_equal(report.U, one.U)
    assert report.cost == one.cost and report.violation == one.violation


def test_controller_success_counts_no_failure(biped, states):
    controller = NmpcController(biped)
    torque = controller(0.0, states["dsp"])
    assert controller.failures == 0 and torque.shape == (5,)
    assert np.all(np.abs(torque) <= CONFIG.torque_limit)
    np.testing.assert_array_equal(torque, controller.plan[:5])
    check_report(controller.reports[-1], controller.applied_problem)


def test_liftoff_warm_start_carries_the_rear_load(biped, states):
    """At a lift-off the first guess is the DSP plan plus J^T lambda (clipped to the torque
    limit): under the unclipped sum the SSP acceleration equals the DSP one (the released
    foot does not drop); the solve right after a DSP -> SSP change starts from it."""
    from biped5 import dynamics

    dsp = states["dsp"]
    controller = NmpcController(biped)
    controller(0.0, dsp)  # a DSP solve: the plan to carry over
    plan = controller.plan.copy()
    lifted = PlantState(dsp.t, Phase.SSP, dsp.q, dsp.v, dsp.stance_ankle_x, None, 0)
    guess = controller.liftoff_guess(lifted)
    kin = biped.kinematics(dsp.q, dsp.v)
    held = dynamics.constrained_acceleration(biped, dsp.q, dsp.v, plan[:5], kin.swing_ankle)
    assert held.rear_force[1] > 50.0  # the rear foot carries load
    carried = plan[:5] + kin.swing_ankle_jacobian.T @ held.rear_force
    released = dynamics.free_acceleration(biped.model, biped.data, dsp.q, dsp.v, carried)
    np.testing.assert_allclose(released, held.qdd, atol=1e-8)
    plain = dynamics.free_acceleration(biped.model, biped.data, dsp.q, dsp.v, plan[:5])
    assert np.max(np.abs(plain - held.qdd)) > 1.0  # without it the legs accelerate at once
    limit = CONFIG.torque_limit
    np.testing.assert_allclose(guess[:5], np.clip(carried, -limit, limit))
    seen = []
    solve = controller.solver.solve
    controller.solver.solve = lambda U0: (seen.append(np.array(U0)), solve(U0))[1]
    controller(0.0, lifted)
    np.testing.assert_allclose(seen[0], guess)
    expected = controller.warm_start()
    controller(0.02, lifted)  # SSP after SSP: the shifted plan
    np.testing.assert_allclose(seen[1], expected)


def test_stance_foot_floor_is_its_own(biped, states):
    """stance_force_min bounds the stance foot's normal force, rear_force_min the rear foot's."""
    state = states["ssp_behind"]
    for floor in (20.0, 120.0):
        problem = HorizonProblem(biped, NmpcConfig(stance_force_min=floor))
        problem.set_state(state)
        U = gravity_guess(biped, state)
        rollout = problem.predictor.rollout(state.phase, state.q, state.v, U, None, False,
                                            stance_ankle_x=state.stance_ankle_x)
        rows, _ = problem._contact_rows(U, rollout)
        name, value, _ = rows[0]
        assert name == "stance normal force min"
        np.testing.assert_allclose(value, (floor - rollout.contact_force[:, 1]) / problem.weight)


def test_sqp_step_never_raises_the_l1_model(biped, states):
    """With more rows violated than the working set holds (``working_rows``, 30), the l1
    model can rise on the rows left out (a negative predicted decrease, once taken as
    convergence with the violation standing, at a lift-off): the step is then recomputed on
    every row, so the predicted decrease is >= 0 (choice C30)."""
    state = states["ssp_passed"]
    problem = problem_at(biped, state)
    U = gravity_guess(biped, state) + np.random.default_rng(4).normal(0.0, 15.0, problem.n_u)
    ev = problem.evaluate(U)
    solver = SqpSolver(problem, SqpSettings())
    assert np.sum(ev.constraint > 0) > SqpSettings().working_rows
    _, decrease, _ = solver.qp_step(ev)
    assert decrease >= -1e-6 * (1 + abs(solver.merit(ev))), decrease


@pytest.mark.parametrize("name", ("dsp", "ssp_behind", "ssp_passed"))
def test_constraint_blocks_tile_the_rows_and_name_the_most_violated(biped, states, name):
    """Evaluation.blocks cover the constraint vector in order, once each, under distinct
    names; the named blocks hold what they say; most_violated names the block of the
    largest row when it is violated, "" when no row is."""
    state = states[name]
    problem = problem_at(biped, state)
    U = gravity_guess(biped, state) + np.random.default_rng(1).normal(0.0, 20.0, problem.n_u)
    ev = problem.evaluate(U)
    names, starts, stops = zip(*ev.blocks)
    assert starts[0] == 0 and stops[-1] == ev.constraint.size and starts[1:] == stops[:-1]
    assert len(set(names)) == len(names) and all(b > a for a, b in zip(starts, stops))
    block = {n: ev.constraint[a:b] for n, a, b in ev.blocks}
    phase = state.phase.name
    ahead = ev.outputs[:block[f"{phase} torso max"].size]  # the samples in the measured phase come first
    np.testing.assert_allclose(block[f"{phase} torso max"],
                               ahead[:, O["torso"]] - (CONFIG.torso_limit - CONFIG.torso_backoff))
    np.testing.assert_allclose(block[f"{phase} knee1 min"], CONFIG.knee_min - ahead[:, O["knee1"]])
    rollout = problem.predictor.rollout(state.phase, state.q, state.v, U, state.rear_anchor, False,
                                        stance_ankle_x=state.stance_ankle_x)
    np.testing.assert_allclose(block["stance normal force min"],
                               (CONFIG.stance_force_min - rollout.contact_force[:, 1]) / problem.weight)
    soft = np.zeros(ev.constraint.size, dtype=bool) if ev.soft is None else ev.soft
    for is_soft, named in ((False, ev.most_violated()), (True, ev.most_violated_soft())):
        if not (soft == is_soft).any():
            assert named == ""
            continue
        row = int(np.argmax(np.where(soft == is_soft, ev.constraint, -np.inf)))
        assert ev.constraint[row] > 0 or is_soft  # (perturbed: some hard row is violated)
        assert (next(n for n, a, b in ev.blocks if a <= row < b) if ev.constraint[row] > 0 else "") == named
    relaxed = dataclasses.replace(ev, constraint=np.minimum(ev.constraint, -1e-3))
    assert relaxed.most_violated() == relaxed.most_violated_soft() == ""


def test_a_hard_step_within_the_stopping_tolerance_is_convergence_not_elastic(biped, states, monkeypatch):
    """A hard QP step whose predicted merit change is below the stopping tolerance, even
    slightly negative (the QP's own accuracy, at a converged plan), is taken: the solve
    converges on it instead of switching to the elastic QP; beyond the tolerance a
    negative decrease is replaced by the elastic QP's step, and only a hard QP without a
    solution sends the rest of the solve to the elastic QP."""
    state = states["ssp_behind"]  # (every row hard: the hard QP's path, which soft rows skip)
    solver = SqpSolver(problem_at(biped, state, config=dataclasses.replace(CONFIG, soft_constraints=())))
    ev = solver.problem.evaluate(solver.solve(gravity_guess(biped, state)).U)
    tolerance = solver.settings.tolerance * (1 + abs(solver.merit(ev)))
    calls = []
    elastic = solver._solve_elastic
    monkeypatch.setattr(solver, "_solve_elastic", lambda *args: calls.append(1) or elastic(*args))
    for factor, goes_elastic in ((-0.5, False), (-2.0, True)):
        monkeypatch.setattr(solver, "_predicted_decrease", lambda ev, dU, allowance=0.0: factor * tolerance)
        solver._elastic, calls[:] = False, []
        solver.qp_step(ev)
        assert bool(calls) is goes_elastic and solver._elastic is False, factor
    # a hard QP without a solution (an infeasible linearisation): elastic, for the rest of the solve
    solve_hard = solver._solve_hard

    def infeasible(ev, rows):
        dU, solution, rows = solve_hard(ev, rows)
        return dU, dataclasses.replace(solution, solved=False, status="PROXQP_PRIMAL_INFEASIBLE"), rows

    monkeypatch.setattr(solver, "_solve_hard", infeasible)
    solver._elastic, calls[:] = False, []
    solver.qp_step(ev)
    assert calls and solver._elastic is True


def test_violations_within_the_feasibility_tolerance_do_not_hold_up_the_stopping_test(biped, states):
    """The stopping test's merit prices only what a row exceeds ``feasibility_tolerance`` by:
    at a plan whose rows are all within it, the predicted decrease of a step is its cost
    decrease, where the exact l1 model would count mu times the rounding-level violation
    it removes; a row beyond the tolerance still counts."""
    state = states["ssp_behind"]
    solver = SqpSolver(problem_at(biped, state))
    ev = solver.problem.evaluate(solver.solve(gravity_guess(biped, state)).U)
    mu, tol = solver.problem.config.constraint_penalty, solver.settings.feasibility_tolerance
    dU = np.zeros(ev.U.size)
    for excess, counted in ((0.5 * tol, False), (10.0 * tol, True)):
        row = int(np.argmax(ev.constraint))
        constraint = np.minimum(ev.constraint, -1e-3)  # every row held, by 1 mm (or its unit)
        constraint[row] = excess  # but one
        shifted = dataclasses.replace(ev, constraint=constraint)
        # a step that removes that row's violation to first order, by the row's own gradient
        gradient = shifted.constraint_jac[row]
        step = -excess * gradient / (gradient @ gradient)
        exact = solver._predicted_decrease(shifted, step)
        allowed = solver._predicted_decrease(shifted, step, tol)
        cost_decrease = -(shifted.cost_gradient() @ step + 0.5 * step @ shifted.cost_hessian() @ step)
        assert exact == pytest.approx(cost_decrease + mu * excess, rel=1e-6)  # (the row met: linear)
        expected = cost_decrease + (mu * (excess - tol) if counted else 0.0)
        assert allowed == pytest.approx(expected, rel=1e-6, abs=mu * 1e-3 * tol), excess
    assert solver.converged(ev, dU, solver.merit(ev)) is True  # no step, nothing to gain


@pytest.mark.parametrize("name", ("dsp", "ssp_passed"))
def test_elastic_qp_on_fewer_slacks_has_the_full_elastic_optimum(biped, states, name):
    """C34: the elastic QP solved with slacks on the violated rows first, and on any hard
    row whose multiplier exceeds the slack price, reaches the optimum of the elastic QP with
    a slack on every row (its KKT conditions are those of the full QP), on fewer variables."""
    from biped5.sqp import build_qp

    state = states[name]
    problem = problem_at(biped, state)
    U = gravity_guess(biped, state) + np.random.default_rng(7).normal(0.0, 15.0, problem.n_u)
    ev = problem.evaluate(U)
    solver = SqpSolver(problem, SqpSettings())
    rows = np.arange(ev.constraint.size)
    assert 0 < np.sum(ev.constraint > 0) < rows.size  # some rows violated, not all
    dU, reduced, _ = solver._solve_elastic(ev, rows)
    cfg = problem.config
    full_qp = build_qp(ev, solver.settings, cfg.torque_limit, cfg.constraint_penalty, rows, rows, solver.prices(ev))
    full = qp_module.QpWorkspace(full_qp.n, full_qp.n_in, eps_abs=1e-10, max_iter=5000).solve_problem(full_qp)
    assert reduced.solved and full.solved
    assert reduced.x.size < full.x.size
    assert np.abs(dU - 100.0 * full.x[:problem.n_u]).max() < 1e-3  # [N m]
    # at the round cap it returns the rows its last QP was built on (the caller's fallback
    # to every row depends on them), from the working set of the 30 largest rows
    working = np.sort(np.argsort(-ev.constraint)[:30])
    for rounds in (1, 2):
        _, _, returned = solver._solve_elastic(ev, working, rounds=rounds)
        assert solver.last_qp.n_in == returned.size


def test_solver_keeps_few_elastic_workspaces(biped, states):
    from biped5.sqp import ELASTIC_WORKSPACES

    problem = problem_at(biped, states["ssp_passed"])
    solver = SqpSolver(problem, SqpSettings())
    for seed in range(6):  # perturbed guesses: elastic QPs of many sizes
        solver.solve(gravity_guess(biped, states["ssp_passed"]) + np.random.default_rng(seed).normal(0.0, 30.0, problem.n_u))
    elastic = [key for key in solver._workspaces if key[2]]
    assert 0 < len(elastic) <= ELASTIC_WORKSPACES


# ------------------------------------------------------------ push-robust contact rows
@pytest.mark.parametrize("name", ("dsp", "ssp_behind", "ssp_passed"))
def test_push_sensitivity_is_the_plants_response_to_a_torque_on_joint_1(biped, states, name):
    """Predictor.push_response is d(qdd, stance force, rear force)/d tau_1 of the plant's own
    reactions (exactly linear: central differences of 10 N m)."""
    state = states[name]
    problem = problem_at(biped, state)
    plant = Plant(biped)
    tau = gravity_guess(biped, state)[:5]

    def response(d):
        measured = plant.measure(state, tau, np.array([d, 0, 0, 0, 0.0]))
        return np.concatenate((measured["qdd"], measured["stance_force"], measured["rear_force"]))

    numeric = (response(10.0) - response(-10.0)) / 20.0
    qdd, force = problem.predictor.push_response(state.phase, state.q, state.v, state.rear_anchor)
    np.testing.assert_allclose(qdd, numeric[:5], rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(force, numeric[5:], rtol=1e-7, atol=1e-9)
    np.testing.assert_array_equal(problem.push_response[1], force)
    assert force[1] < 0  # a forward push unloads the stance foot


PUSH_STATES = ("dsp", "ssp_behind", "ssp_passed")


@pytest.fixture(scope="module")
def push_outcomes(biped, states):
    """{(state, push_margin): [fall reason or None under +D, under -D]}: the plan solved at
    the state with that push_margin, held by the plant under an unforeseen push of
    +-D = +-CONFIG.push_margin on joint 1 starting now."""
    from biped5.contact import cone_violation

    plant, D = Plant(biped), CONFIG.push_margin
    outcomes = {}
    for name in PUSH_STATES:
        state = states[name]
        for margin in (D, 0.0):
            config = NmpcConfig(push_margin=margin)
            problem = HorizonProblem(biped, config)
            problem.set_state(state)
            solver = SqpSolver(problem)
            report = solver.solve(gravity_guess(biped, state))
            ev = solver.last_evaluation  # its contact rows hold (in units of 1 % of the weight)
            contact = [ev.constraint[a:b] for n, a, b in ev.blocks if not n.startswith(("SSP ", "DSP "))]
            assert np.concatenate(contact).max() <= 1e-6
            reasons = []
            for d in (D, -D):
                measured = plant.measure(state, report.U[:5], np.array([d, 0, 0, 0, 0.0]))
                rear = measured["rear_force"] if state.phase == Phase.DSP else None
                reasons.append(cone_violation(measured["stance_force"], measured["ankle_torque"],
                                              plant.config.friction_coefficient, FOOT_LENGTH, rear))
            outcomes[name, margin] = reasons
    return outcomes


@pytest.mark.parametrize("name", PUSH_STATES)
def test_a_solved_plan_keeps_the_cone_under_a_push_of_push_margin(push_outcomes, name):
    """The torque the controller holds keeps the plant's feet in their wrench cones when an
    unforeseen push of +-push_margin on joint 1 starts now."""
    assert push_outcomes[name, CONFIG.push_margin] == [None, None]


def test_without_push_rows_some_plan_leaves_the_cone_under_the_push(push_outcomes):
    """The check above can fail: with push_margin = 0 a plan at one of the states tips,
    lifts or slides a foot under the same push (so the rows, not luck, keep it)."""
    assert any(push_outcomes[name, 0.0] != [None, None] for name in PUSH_STATES)


def _held_plan_outcomes(biped, state, every_move: bool) -> list:
    """[fall reason or None] under a push of +D, -D (D = CONFIG.push_margin) on joint 1
    starting now, while the plant holds the plan's n_c moves one after the other."""
    config = NmpcConfig(push_margin_every_move=every_move)
    problem = HorizonProblem(biped, config)
    problem.set_state(state)
    plan = SqpSolver(problem).solve(gravity_guess(biped, state)).U
    moves = plan[:5 * config.n_c].reshape(config.n_c, 5)
    outcomes = []
    for d in (CONFIG.push_margin, -CONFIG.push_margin):
        calls = iter(moves)
        push = Push(state.t, 1.0, (d, 0.0, 0.0, 0.0, 0.0))
        run = Plant(biped).simulate(lambda t, s: next(calls), state, config.n_c * config.dt, config.dt, (push,))
        outcomes.append(run.fall_reason)
    return outcomes


def test_every_move_of_a_dsp_plan_keeps_the_feet_in_their_cones_under_a_push(biped, states):
    """C32 over every move: the plant holding the whole DSP plan (60 ms, no re-solve) under
    +-push_margin on joint 1 keeps both feet in their cones; with the rows under the first
    move only, the later moves lift or slide a foot (the plan counted on moves it could not
    hold; in the closed loop it then put them off, solve after solve, and stalled). In SSP
    the rows follow the unpushed prediction, so there a held plan may still tip near the
    landing; the closed loop re-solves every 20 ms."""
    assert _held_plan_outcomes(biped, states["dsp"], every_move=True) == [None, None]
    assert _held_plan_outcomes(biped, states["dsp"], every_move=False) != [None, None]



# ------------------------------------------------------------------ graded push margin (C39)
#: A double support recorded in the 0.18 m/s walk before C39, at 3.18 s: the CoM 0.18 m
#: behind the front ankle and nearly at rest, torso and hip at their bounds (it stalled there).
SLOW_DSP = PlantState(3.18, Phase.DSP,
                      np.array([0.20307941988992448, -1.0241999550672631, 0.7740761204867391,
                                -0.4343114280487111, 1.1662537587952062]),
                      np.array([0.08641293175788681, -0.0784059031324609, -0.0058773022880388,
                                0.05012107056173701, 0.0042768346310328]),
                      0.5671925142628369, np.array([-0.2869327513763533, 5.578000894512769e-09]), 0)
SLOW = NmpcConfig(desired_speed=0.18)


def _end_speed(biped, config: NmpcConfig) -> tuple[float, SolveReport]:
    """The predicted CoM speed at the horizon's end [m/s] of the plan solved at SLOW_DSP."""
    problem = HorizonProblem(biped, config)
    problem.set_state(SLOW_DSP)
    report = SqpSolver(problem).solve(np.zeros(problem.n_u))
    return float(problem.evaluate(report.U).outputs[-1, O["com_vx"]]), report


def test_the_full_push_margin_forbids_accelerating_a_slow_wide_double_support(biped):
    """The stall C39 answers: with +-100 N m under every move no plan speeds the CoM up
    (it stops by the horizon's end); with half of it the plan accelerates."""
    full, _ = _end_speed(biped, SLOW)
    half, _ = _end_speed(biped, dataclasses.replace(SLOW, push_margin=50.0))
    assert abs(full) < 0.01 and half > 0.1


@pytest.mark.parametrize("price", [2.0, 1e4])
def test_the_controller_applies_the_relaxed_margin_only_when_it_pays_its_price(biped, price):
    """NmpcController in DSP: the relaxed plan (solved from the full one) is applied iff its
    cost plus the price of the 50 N m given up is below the full plan's; the margin the
    applied plan holds is what it reports (and logs)."""
    config = dataclasses.replace(SLOW, push_margin_price=price)
    controller = NmpcController(biped, config)
    torque = controller(SLOW_DSP.t, SLOW_DSP)
    _, full = _end_speed(biped, config)
    relaxed_problem = HorizonProblem(biped, dataclasses.replace(config, push_margin=50.0))
    relaxed_problem.set_state(SLOW_DSP)
    relaxed = SqpSolver(relaxed_problem).solve(full.U)
    pays = relaxed.cost + price * 50.0 < full.cost
    assert pays == (price == 2.0)  # the state is one where it pays at the default price
    assert controller.push_margin == (50.0 if pays else 100.0)
    np.testing.assert_allclose(torque, (relaxed if pays else full).U[:5], atol=1e-6)



@pytest.mark.parametrize("name", ["dsp", "ssp_behind", "ssp_passed"])
def test_push_rows_mark_exactly_the_rows_the_push_margin_adds(biped, states, name):
    """Evaluation.push_rows (what C39's check reads): removing them from the rows at
    push_margin = 100 N m leaves the rows at push_margin = 0, in order."""
    state = states[name]
    evaluations = []
    for margin in (100.0, 0.0):
        problem = HorizonProblem(biped, NmpcConfig(push_margin=margin))
        problem.set_state(state)
        evaluations.append(problem.evaluate(gravity_guess(biped, state), derivatives=False))
    pushed, plain = evaluations
    assert plain.push_rows.stop == plain.push_rows.start and pushed.push_rows.stop > pushed.push_rows.start
    kept = np.delete(pushed.constraint, np.arange(pushed.constraint.size)[pushed.push_rows])
    np.testing.assert_array_equal(kept, plain.constraint)

def test_without_a_price_the_controller_holds_the_full_margin_and_solves_once(biped):
    controller = NmpcController(biped, dataclasses.replace(SLOW, push_margin_price=0.0))
    controller(SLOW_DSP.t, SLOW_DSP)
    assert controller.relaxed is None and controller.push_margin == 100.0

# ------------------------------------------------------------------ push observer
@pytest.mark.parametrize("name", ("dsp", "ssp_behind", "ssp_passed"))
@pytest.mark.parametrize("push", (0.0, 80.0, -150.0))
def test_observer_finds_a_push_on_joint_1_in_one_control_period(biped, states, name, push):
    """The plant (RK4, 1 ms) holds the planned torque and a push for one control period;
    the observer, from the prediction it made (semi-implicit Euler, 10 ms), finds the push
    within 10 N m (the prediction model's own error), and resets after a phase change."""
    from biped5.observer import PushObserver
    from biped5.plant import Push

    state = states[name]
    problem = problem_at(biped, state)
    plan = SqpSolver(problem).solve(gravity_guess(biped, state)).U  # a plan that keeps the contacts
    observer = PushObserver(problem.predictor, CONFIG.dt)
    observer.expect(state, plan, problem.push_response[0])
    run = Plant(biped, PlantConfig(contact="ideal")).simulate(
        lambda t, s: plan[:5], state, CONFIG.dt, pushes=[Push(state.t, 1.0, (push, 0, 0, 0, 0))])
    assert run.final_state.phase == state.phase and run.final_state.t == pytest.approx(state.t + CONFIG.dt, abs=1e-12)
    assert observer.estimate(run.final_state)[0] == pytest.approx(push, abs=10.0)
    assert np.all(observer.disturbance()[1:] == 0)
    # a correction from a non-zero estimate: the same push is found again one period on
    later = run.final_state
    problem.set_state(later)
    plan = SqpSolver(problem).solve(plan).U
    observer.expect(later, plan, problem.push_response[0])
    run = Plant(biped, PlantConfig(contact="ideal")).simulate(
        lambda t, s: plan[:5], later, CONFIG.dt, pushes=[Push(later.t, 1.0, (push, 0, 0, 0, 0))])
    if run.final_state.phase == later.phase:
        assert observer.estimate(run.final_state)[0] == pytest.approx(push, abs=10.0)
    # not the state it predicted: after an impact (other stance leg or stance foot) no
    # estimate; after a lift-off (other phase, same stance ankle) or off the grid, the
    # estimate is kept as it was, uncorrected
    due = dataclasses.replace(later, t=later.t + CONFIG.dt)
    flipped = Phase.SSP if later.phase == Phase.DSP else Phase.DSP
    for other, expected in ((dataclasses.replace(due, phase=flipped, rear_anchor=np.zeros(2)), 50.0),
                            (dataclasses.replace(due, t=due.t - 0.005), 50.0),
                            (dataclasses.replace(due, stance_leg=1 - later.stance_leg), 0.0),
                            (dataclasses.replace(due, stance_ankle_x=later.stance_ankle_x + 0.3), 0.0)):
        observer.value = 50.0
        observer.expect(later, plan, problem.push_response[0])
        assert observer.estimate(other)[0] == expected
    observer.expect(later, plan, problem.push_response[0])
    assert observer.estimate(due)[0] != 0.0  # the state it predicted (however wrong): a correction


@pytest.mark.parametrize("dt, limit, name", [(0.0, 1000.0, "dt"), (float("nan"), 1000.0, "dt"),
                                             (0.02, -1.0, "limit"), (0.02, True, "limit")])
def test_observer_refuses_bad_settings_naming_them(biped, dt, limit, name):
    from biped5.observer import PushObserver

    with pytest.raises(ConfigError, match=f"PushObserver {name} must be"):
        PushObserver(HorizonProblem(biped, CONFIG).predictor, dt, limit)


@pytest.mark.parametrize("name", ("ssp_behind", "ssp_passed"))
def test_the_swing_rows_over_an_edge_have_their_derivatives(biped, states, name):
    """A step up whose landing zone's entry ramp lies under the predicted swing ankle: the
    swing rows read the lifted ground there (its height and slope nonzero), and every row
    and the cost match central differences."""
    state = states[name]
    cfg = CONFIG
    U = perturbed_guess(biped, state)
    tip_x = biped.kinematics(state.q, state.v).swing_ankle[0]
    edge = state.stance_ankle_x + tip_x + FOOT_LENGTH + cfg.edge_margin + 0.5 * cfg.edge_ramp
    terrain = Terrain(f"step:0.05@{float(edge)!r}")
    problem = problem_at(biped, state, terrain)
    ev = problem.evaluate(U, False)
    ssp = np.flatnonzero(ev.outputs[:, O["tip_x"]] > -1)[:3]  # the first predicted samples, in SSP
    x = state.stance_ankle_x + ev.outputs[ssp, O["tip_x"]]
    lifted, slope, _ = terrain.swing_ground(x, FOOT_LENGTH, cfg.edge_margin, cfg.edge_ramp, cfg.edge_lift, cfg.edge_tilt)
    assert np.all(lifted > 1e-3) and np.any(np.abs(slope) > 0.1)  # on the ramp
    np.testing.assert_allclose(ev.outputs[ssp, O["tip_z"]] + lifted,
                               ev.outputs[ssp, O["tip_ground_z"]] + terrain.height(x), atol=1e-12)
    assert_problem_jacobians_close(biped, state, U, terrain)


@pytest.mark.slow
def test_the_hard_qps_answer_does_not_move_with_the_qp_tolerance():
    """The hard QP is posed in units where ProxQP's tolerance means the same on every QP
    (``build_qp``: unit rows, the objective's curvature of order 1): on the hard QPs of a 2 s
    closed-loop walk, solved cold, its torques at ``qp_eps_abs`` 1e-6 are those at 1e-10 to
    0.2 N m (posed in the elastic QP's units, up to 3.5 N m apart on such a walk)."""
    from biped5 import sqp as sqp_module
    from biped5.scenario import WalkConfig, run_walk

    recorded = []
    hard = sqp_module.SqpSolver._solve_hard

    def recording(self, ev, rows):
        result = hard(self, ev, rows)
        recorded.append(self.last_qp)
        return result

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(sqp_module.SqpSolver, "_solve_hard", recording)
        run_walk(WalkConfig(duration=2.0))
    worst, compared = 0.0, 0
    for qp in recorded[::2]:
        tight, loose = (qp_module.QpWorkspace(qp.n, qp.n_in, eps_abs=eps, max_iter=1000).solve_problem(qp)
                        for eps in (1e-10, 1e-6))
        if tight.solved and loose.solved:
            worst, compared = max(worst, sqp_module.TORQUE_SCALE * np.abs(tight.x - loose.x).max()), compared + 1
    assert compared > 100
    assert worst < 0.2  # [N m]


@pytest.mark.parametrize("name", ("ssp_passed", "ssp_landing"))
def test_pass_grace_drops_constraint_7_at_the_samples_just_after_the_pass(biped, states, name):
    """V = 2 with ``pass_grace``: constraint 7's rows (yd_e <= 0) are those of the samples at
    least pass_grace after the pass, the time since it read as x_e / xd_e at the measured
    state; the rows kept are the full set's, and every other block is unchanged."""
    state = states[name]
    kin = biped.kinematics(state.q, state.v)
    since = kin.swing_ankle[0] / kin.swing_ankle_velocity[0]
    grace = min(since + 2.5 * CONFIG.dt, 0.5)  # the first two samples, if the pass was recent
    drop = int(np.sum(since + CONFIG.dt * np.arange(1, CONFIG.n_p + 1) < grace))
    assert drop == (2 if name == "ssp_passed" else 0)  # (near the landing the pass is long past)
    U = perturbed_guess(biped, state, seed=2)
    full = problem_at(biped, state).evaluate(U)
    graced = problem_at(biped, state, config=dataclasses.replace(CONFIG, pass_grace=grace)).evaluate(U)

    def block(ev, name):
        (start, stop), = [(a, b) for n, a, b in ev.blocks if n == name]
        return ev.constraint[start:stop], ev.constraint_jac[start:stop]

    rows, jac = block(full, "SSP tip_rise max")
    kept, kept_jac = block(graced, "SSP tip_rise max")
    assert kept.size == rows.size - drop
    np.testing.assert_array_equal(kept, rows[drop:])
    np.testing.assert_array_equal(kept_jac, jac[drop:])
    others = [n for n, _, _ in full.blocks if n != "SSP tip_rise max"]
    assert others == [n for n, _, _ in graced.blocks if n != "SSP tip_rise max"]
    for other in others:
        np.testing.assert_array_equal(block(full, other)[0], block(graced, other)[0])


# ------------------------------------------------------------------ soft rows (C53)
@pytest.mark.parametrize("name", ("ssp_behind", "ssp_passed", "ssp_landing"))
def test_the_soft_rows_are_their_families_priced_at_their_price(biped, states, name):
    """Evaluation.soft marks exactly the blocks of the families in ``soft_constraints``; the
    merit prices them at soft_price and every other row at mu; violation() is the hard rows'
    and soft_violation() the soft rows'; with no family soft the rows are the same, all hard."""
    state = states[name]
    problem = problem_at(biped, state)
    U = gravity_guess(biped, state) + np.random.default_rng(2).normal(0.0, 20.0, problem.n_u)
    ev = problem.evaluate(U)
    kinds = tuple(kind for family in CONFIG.soft_constraints for kind in SOFT_CONSTRAINTS[family])
    expected = np.zeros(ev.constraint.size, dtype=bool)
    for block_name, start, stop in ev.blocks:
        expected[start:stop] = block_name.split(" ", 1)[1].startswith(kinds) and block_name[:4] in ("SSP ", "DSP ")
    assert ev.soft.any() and np.array_equal(ev.soft, expected)
    solver = SqpSolver(problem)
    hard, soft = ev.constraint[~ev.soft], ev.constraint[ev.soft]
    expected_merit = (ev.cost() + CONFIG.constraint_penalty * np.maximum(hard, 0).sum()
                      + CONFIG.soft_price * np.maximum(soft, 0).sum())
    assert solver.merit(ev) == pytest.approx(expected_merit, rel=1e-12)
    assert ev.violation() == max(0.0, hard.max()) and ev.soft_violation() == max(0.0, soft.max())
    all_hard = problem_at(biped, state, config=dataclasses.replace(CONFIG, soft_constraints=())).evaluate(U)
    assert all_hard.soft is None and np.array_equal(all_hard.constraint, ev.constraint)
    assert all_hard.violation() == max(0.0, ev.constraint.max())


def test_at_the_pass_no_torque_holds_constraint_7_and_the_soft_rows_keep_the_qp_feasible(biped, states):
    """Just past the stance ankle the swing ankle still rises on its arc: at the walk's own
    plan there, the linearised rows with constraint 7 hard have no solution in U's box (the
    hard QP is infeasible, so every such solve went elastic). With the soft rows priced, the
    first QP of the iteration has a solution that holds every hard row (linearised) and
    lowers the merit model."""
    state = states["ssp_at_pass"]
    problem = problem_at(biped, state)
    solver = SqpSolver(problem)
    U = solver.solve(gravity_guess(biped, state)).U
    ev = problem.evaluate(U)
    all_hard = SqpSolver(problem_at(biped, state, config=dataclasses.replace(CONFIG, soft_constraints=())))
    ev_hard = all_hard.problem.evaluate(U)
    _, hard_solution, _ = all_hard._solve_hard(ev_hard, np.arange(ev_hard.constraint.size))
    assert not hard_solution.solved, "constraint 7 should be out of reach just past the pass"
    solver._elastic = False  # (as at a solve's start)
    dU, decrease, solution = solver.qp_step(ev)
    assert solution.solved and solver._elastic is False and decrease >= 0
    linearised = ev.constraint + ev.constraint_jac @ dU
    assert linearised[~ev.soft].max() <= 1e-6
