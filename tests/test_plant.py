"""biped5.plant: energy conservation at the order of RK4, the DSP constraint under a PD
controller, impact time against an independent bisection reference, event bookkeeping,
lift-off, fall detection, input validation and the NPZ log round trip.

The PD controllers here do not keep the ground reaction in the feet's contact wrench cone
(e.g. the ankle torque pulls the CoP behind the heel), so the tests of the pinned-ankle
dynamics run the "ideal" contact mode; tests/test_contact.py covers the physical one."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lagrangian_reference as ref  # noqa: E402

from biped5 import dynamics  # noqa: E402
from biped5 import model as bm  # noqa: E402
from biped5.errors import ConfigError, StateError  # noqa: E402
from biped5.log import LogRecorder, WalkLog  # noqa: E402
from biped5.plant import Plant, PlantConfig, Push  # noqa: E402
from biped5.state import Phase, PlantState  # noqa: E402


@pytest.fixture(scope="module")
def biped():
    return bm.load_model()


def zero_torque(t, state):
    return np.zeros(5)


def total_energy(biped, q, v):
    return sum(biped.energy(q, v))


def run(biped, state, duration, controller=zero_torque, **config):
    recorder = LogRecorder()
    result = Plant(biped, PlantConfig(**config)).simulate(controller, state, duration, recorder=recorder)
    return result, recorder.finish()


# ------------------------------------------------------------------ SSP energy
def swinging_leg_state():
    """Zero-torque SSP start with the swing leg swinging and its foot off the ground.

    The straight pose is an equilibrium whose linearisation D qdd + K q = 0 has two
    oscillatory modes (the swing leg bending at the knee) and three unstable ones (the
    stance leg and torso toppling). Exciting only the two oscillatory modes keeps the
    body up and the swing foot just above the ground (and never descending ahead of the
    stance foot, so no impact) for 1 s, while the leg swings at the two modes' frequencies
    (omega = sqrt(-w) of the generalized eigenproblem below) and the stance side starts to
    topple.
    """
    q0 = np.zeros(5)
    w, vectors = scipy.linalg.eigh(-ref.gravity_stiffness_q(q0), ref.mass_matrix_q(q0))
    assert np.sum(w < 0) == 2  # -omega^2 of the two oscillatory modes, listed first
    modes = [vectors[:, k] / vectors[np.argmax(np.abs(vectors[:, k])), k] for k in (0, 1)]
    omegas = np.sqrt(-w[:2])
    q = 0.15 * (modes[0] - modes[1])
    v = 0.15 * (omegas[0] * modes[0] + omegas[1] * modes[1])
    return PlantState(0.0, Phase.SSP, q, v)


def test_ssp_zero_torque_conserves_energy_at_rk4_order(biped):
    state = swinging_leg_state()
    e0 = total_energy(biped, state.q, state.v)
    drifts = {}
    for step in (2e-3, 1e-3):
        # the swing foot swings back and forth without progress: no stall check here
        result, log = run(biped, state, 1.0, step=step, stall_time=math.inf)
        assert not result.fell and len(log.event_time) == 0, (result.fall_reason, log.event_kind)
        assert result.final_state.t == pytest.approx(1.0, abs=1e-12)
        assert np.all(log.phase == Phase.SSP)
        energies = [total_energy(biped, q, v) for q, v in zip(log.q, log.v)]
        energies.append(total_energy(biped, result.final_state.q, result.final_state.v))
        drifts[step] = np.max(np.abs(np.array(energies) - e0))
        # the motion is not trivial: the swing leg swings, its foot stays off the ground
        swing = log.points[:, 5]
        assert np.ptp(swing[:, 0]) > 0.05 and swing[:, 1].min() > 0
        assert np.abs(log.v).max() > 1.0
    assert drifts[1e-3] < 1e-6
    assert 10 < drifts[2e-3] / drifts[1e-3] < 22  # RK4: error ~ h^4


# ------------------------------------------------------------------ DSP under PD control
def pd_controller(biped, reference, rear_push=300.0, kp=800.0, kd=80.0):
    """PD on all joints + gravity compensation; -J^T (0, rear_push) makes the rear foot
    carry rear_push [N] so that it never pulls."""

    def controller(t, state):
        if state.phase != Phase.DSP:
            return np.zeros(5)
        gravity = dynamics.bias_forces(biped.model, biped.data, state.q, np.zeros(5))
        J = biped.kinematics(state.q, state.v).swing_ankle_jacobian
        return gravity - J.T @ np.array([0.0, rear_push]) + kp * (reference(t) - state.q) - kd * state.v

    return controller


def dsp_state(biped, q):
    anchor = biped.kinematics(q, np.zeros(5)).swing_ankle
    return PlantState(0.0, Phase.DSP, q, np.zeros(5), 0.0, anchor, 0)


@pytest.mark.slow
def test_dsp_pd_keeps_constraint(biped):
    def reference(t):
        return bm.double_support_posture(-0.15 + 0.03 * np.sin(np.pi * t),
                                         0.70 + 0.04 * np.sin(1.6 * np.pi * t), 0.3)

    state = dsp_state(biped, reference(0.0))
    # the CoM sways back and forth: no stall check
    result, log = run(biped, state, 5.0, pd_controller(biped, reference), contact="ideal", stall_time=math.inf)
    assert not result.fell, result.fall_reason
    assert result.final_state.t == pytest.approx(5.0)
    assert np.all(log.phase == Phase.DSP) and len(log.event_time) == 0
    assert log.constraint_error.max() < 1e-6
    # the rear ankle stays where it was put (world frame) and the motion is non-trivial
    np.testing.assert_allclose(log.points[:, 5], np.tile(state.rear_anchor, (log.n_samples, 1)), atol=1e-6)
    hip_height = log.points[:, 2, 1]
    assert np.ptp(hip_height) > 0.06
    assert log.rear_force[:, 1].min() > 0  # the rear foot pushes throughout
    # the two feet carry the robot: mean vertical reaction = m g (no net vertical motion)
    total_vertical = log.stance_force[:, 1] + log.rear_force[:, 1]
    assert np.mean(total_vertical) == pytest.approx(biped.total_mass * 9.81, rel=1e-2)


# ------------------------------------------------------------------ impact
FALLING_FORWARD = (np.array([0.12, 0.06, 0.0, -0.30, -0.15]), np.array([0.4, 0.3, 0.2, 0.0, 0.0]))


def reference_impact(q, v, h=5e-5, t_max=0.5):
    """Impact time and landing point by an independent fine RK4 of the reference model
    (zero torque), then bisection of the crossing step on the tip height."""
    tau = np.zeros(5)

    def step(q_, v_, dt):
        def f(x, y):
            return ref.free_acceleration_q(x, y, tau)
        k1q, k1v = v_, f(q_, v_)
        k2q, k2v = v_ + 0.5 * dt * k1v, f(q_ + 0.5 * dt * k1q, v_ + 0.5 * dt * k1v)
        k3q, k3v = v_ + 0.5 * dt * k2v, f(q_ + 0.5 * dt * k2q, v_ + 0.5 * dt * k2v)
        k4q, k4v = v_ + dt * k3v, f(q_ + dt * k3q, v_ + dt * k3v)
        return q_ + dt / 6 * (k1q + 2 * k2q + 2 * k3q + k4q), v_ + dt / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)

    def struck(q_):
        tip = ref.point("swing_ankle", q_)
        return tip[1] <= 0 and tip[0] > 0

    t = 0.0
    while t < t_max:
        q_next, v_next = step(q, v, h)
        if struck(q_next):
            low, high = 0.0, h
            while high - low > 1e-10:
                middle = 0.5 * (low + high)
                if struck(step(q, v, middle)[0]):
                    high = middle
                else:
                    low = middle
            q_hit, v_hit = step(q, v, high)
            return t + high, q_hit, v_hit
        q, v, t = q_next, v_next, t + h
    raise AssertionError("no impact in the reference integration")


def test_impact_time_events_and_relabelling(biped):
    theta, thetad = FALLING_FORWARD
    q, v = bm.q_from_theta(theta), bm.q_from_theta(thetad)
    kin = biped.kinematics(q, v)
    assert kin.swing_ankle[0] > 0 and kin.swing_ankle[1] > 0.01 and kin.swing_ankle_velocity[1] < 0
    t_ref, q_hit, v_hit = reference_impact(q, v)
    landing = ref.point("swing_ankle", q_hit)
    assert abs(landing[1]) < 1e-9 and 0.05 < t_ref < 0.25

    state = PlantState(0.0, Phase.SSP, q, v, stance_ankle_x=0.5, stance_leg=0)
    calls = []

    def controller(t, s):
        calls.append((t, s.phase))
        return np.zeros(5)

    result, log = run(biped, state, t_ref + 0.05, controller, end_dsp_on_pull=False, contact="ideal")
    assert not result.fell, result.fall_reason
    assert list(log.event_kind) == ["impact"]
    t_impact = log.events("impact")[0]
    assert abs(t_impact - t_ref) < 1e-4

    before, after = log.t < t_impact, log.t >= t_impact
    assert before.sum() > 50 and after.sum() > 5
    assert np.all(log.phase[before] == Phase.SSP) and np.all(log.phase[after] == Phase.DSP)
    assert np.all(log.stance_leg[before] == 0) and np.all(log.stance_leg[after] == 1)
    np.testing.assert_allclose(log.stance_ankle_x[before], 0.5)
    np.testing.assert_allclose(log.stance_ankle_x[after], 0.5 + landing[0], atol=1e-5)
    # the first DSP sample is the post-impact state at the impact instant
    first = np.argmax(after)
    assert log.t[first] == pytest.approx(t_impact, abs=1e-12)
    # world points are continuous across the impact (same robot, new labels)
    mapping = [5, 4, 2, 3, 1, 0]
    np.testing.assert_allclose(log.points[first], log.points[first - 1][mapping], atol=0.01)
    # the new rear foot is the old stance ankle, at rest; the old swing foot stopped too
    final = result.final_state
    assert final.phase == Phase.DSP and final.stance_leg == 1
    np.testing.assert_allclose(final.rear_anchor, (-landing[0], 0.0), atol=1e-5)
    post = biped.kinematics(log.q[first], log.v[first])
    np.testing.assert_allclose(post.swing_ankle_velocity, 0, atol=1e-9)
    # time keeping: samples on the 1 ms grid plus the impact instant; the controller is
    # called on the 20 ms grid (zero-order hold) and once more right after the impact
    off_grid = np.abs(log.t / 1e-3 - np.round(log.t / 1e-3)) > 1e-9
    np.testing.assert_allclose(log.t[off_grid], [t_impact], atol=1e-12)
    assert result.final_state.t == pytest.approx(round((t_ref + 0.05) / 1e-3) * 1e-3, abs=1e-12)
    call_times = np.array([c[0] for c in calls])
    expected = np.sort(np.concatenate((np.arange(0, result.final_state.t - 1e-9, 0.02), [t_impact])))
    np.testing.assert_allclose(call_times, expected, atol=1e-12)
    assert [c[1] for c in calls if c[0] >= t_impact] == [Phase.DSP] * int(np.sum(call_times >= t_impact))
    # energy: conserved in flight, lost at the impact
    e0 = total_energy(biped, q, v)
    flight = [total_energy(biped, a, b) for a, b in zip(log.q[before], log.v[before])]
    assert np.max(np.abs(np.array(flight) - e0)) < 1e-6
    # (potential energy is measured from the stance ankle's height: both ankles are at 0)
    assert total_energy(biped, log.q[first], log.v[first]) < e0 - 1e-3


# ------------------------------------------------------------------ lift-off and falls
@pytest.mark.parametrize("dx", [0.02, 0.04])
def test_liftoff_when_com_reaches_front_foot(biped, dx):
    def reference(t):
        return bm.double_support_posture(-0.08 + 0.2 * min(t / 0.6, 1.0), 0.70, 0.3)

    result, log = run(biped, dsp_state(biped, reference(0.0)), 1.0, pd_controller(biped, reference),
                      liftoff_offset=dx, contact="ideal")
    assert "liftoff" in list(log.event_kind)
    t_lift = log.events("liftoff")[0]
    dsp, ssp = log.t < t_lift, log.t >= t_lift
    assert np.all(log.phase[dsp] == Phase.DSP) and log.phase[np.argmax(ssp)] == Phase.SSP
    assert np.all(log.com[dsp, 0] < dx) and np.all(log.rear_force[dsp, 1] > 0)
    # lift-off was located, not just detected at the next sample
    first = np.argmax(ssp)
    assert log.t[first] == pytest.approx(t_lift, abs=1e-12)
    assert log.com[first, 0] == pytest.approx(dx, abs=1e-6)
    assert log.rear_force[first, 1] == 0 and log.constraint_error[first] == 0


class LiftingWhenTold:
    """The PD controller of these tests, deciding the lift-off itself: at its first control
    instant at or after ``lift_time`` [s] (a controller with ``decides_liftoff``)."""

    decides_liftoff = True

    def __init__(self, controller, lift_time: float) -> None:
        self.controller, self.lift_time, self.asked = controller, lift_time, []

    def __call__(self, t, state):
        return self.controller(t, state)

    def lifts_off(self, state) -> bool:
        self.asked.append(state.t)
        return state.t >= self.lift_time - 1e-12


def test_a_controller_that_decides_the_liftoff_lifts_the_rear_foot_when_it_says(biped):
    """With ``decides_liftoff`` the CoM rule is off (the CoM passes x_b + dx in double
    support) and the rear foot lifts off at the control instant the controller says so."""
    def reference(t):
        return bm.double_support_posture(-0.08 + 0.2 * min(t / 0.6, 1.0), 0.70, 0.3)

    controller = LiftingWhenTold(pd_controller(biped, reference), lift_time=0.6)
    result, log = run(biped, dsp_state(biped, reference(0.0)), 1.0, controller, contact="ideal")
    assert log.events("liftoff") == pytest.approx([0.6], abs=1e-12)
    dsp = log.t < 0.6
    assert np.all(log.phase[dsp] == Phase.DSP) and np.all(log.phase[~dsp] == Phase.SSP)
    assert log.com[dsp, 0].max() > PlantConfig().liftoff_offset + 0.02  # well past SPEC's rule
    assert controller.asked == pytest.approx(np.arange(0.0, 0.61, 0.02), abs=1e-9)  # each DSP control instant


class ReplanningAt:
    """A controller (``inner``) whose plan is void from ``time`` on until it is asked again:
    ``replans`` says so at every plant step in between (``Controller``)."""

    def __init__(self, inner, time: float) -> None:
        self.inner, self.time, self.asked, self.done = inner, time, [], False

    def __call__(self, t, state):
        self.asked.append(t)
        if t >= self.time - 1e-12:
            self.done = True
        return self.inner(t, state)

    def replans(self, state) -> bool:
        return state.t >= self.time - 1e-12 and not self.done


def test_a_controller_whose_plan_is_void_is_asked_again_at_the_next_plant_step(biped):
    """``replans`` true after a plant step: the plant asks the controller at once (at that
    step's end, off the control grid), and then on the grid again."""
    def reference(t):
        return bm.double_support_posture(-0.08, 0.70, 0.3)

    controller = ReplanningAt(pd_controller(biped, reference), time=0.0335)
    run(biped, dsp_state(biped, reference(0.0)), 0.1, controller, contact="ideal")
    step = PlantConfig().step
    first_after = math.ceil(0.0335 / step - 1e-9) * step  # the first plant step's end at or after it
    assert controller.asked == pytest.approx([0.0, 0.02, first_after, 0.04, 0.06, 0.08], abs=1e-9)


def test_zero_torque_from_upright_dsp_falls(biped):
    state = dsp_state(biped, bm.double_support_posture(-0.15, 0.70, 0.3))
    result, log = run(biped, state, 3.0, contact="ideal")
    assert result.fell
    assert 0 < result.fall_time < 1.0
    assert "hip height" in result.fall_reason or "CoM projection" in result.fall_reason
    assert log.events("fall") == pytest.approx([result.fall_time])
    assert log.t[-1] == pytest.approx(result.fall_time)
    last_hip = log.points[-1, 2, 1]
    assert last_hip < 0.5 or log.support_margin[-1] < -0.01
    assert log.points[0, 2, 1] == pytest.approx(0.70)


def test_non_finite_controller_output_raises(biped):
    state = dsp_state(biped, bm.double_support_posture(-0.15, 0.70, 0.3))
    with pytest.raises(StateError, match="controller"):
        Plant(biped).simulate(lambda t, s: np.full(5, np.nan), state, 0.1)


# ------------------------------------------------------------------ validation
def test_push_validation():
    with pytest.raises(ConfigError, match="duration"):
        Push(1.0, -0.2)
    with pytest.raises(ConfigError, match="duration"):
        Push(1.0, 0.0)
    with pytest.raises(ConfigError, match="start"):
        Push(float("nan"), 0.2)
    with pytest.raises(ConfigError, match="duration"):
        Push(1.0, float("nan"))
    with pytest.raises(ConfigError, match="torque"):
        Push(1.0, 0.2, (400.0, np.nan, 0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="torque"):
        Push(1.0, 0.2, (400.0, 0.0))
    push = Push(1.46, 0.2)
    assert push.end == pytest.approx(1.66)
    np.testing.assert_array_equal(push.torque_at(1.5), (400, 0, 0, 0, 0))
    np.testing.assert_array_equal(push.torque_at(1.7), np.zeros(5))


def test_plant_state_validation():
    with pytest.raises(StateError, match="finite"):
        PlantState(0.0, Phase.SSP, np.array([0, np.nan, 0, 0, 0]), np.zeros(5))
    with pytest.raises(StateError, match="finite"):
        PlantState(0.0, Phase.SSP, np.zeros(5), np.array([0, 0, 0, np.inf, 0]))
    with pytest.raises(StateError, match="rear_anchor"):
        PlantState(0.0, Phase.DSP, np.zeros(5), np.zeros(5))
    with pytest.raises(StateError, match="phase"):
        PlantState(0.0, 7, np.zeros(5), np.zeros(5))


@pytest.mark.parametrize("step", [0.0, -1e-3, float("nan"), 0.5])
def test_non_positive_or_huge_plant_step_raises(step):
    with pytest.raises(ConfigError, match="plant step"):
        PlantConfig(step=step)


def test_control_period_must_be_a_multiple_of_the_step(biped):
    state = dsp_state(biped, bm.double_support_posture(-0.15, 0.70, 0.3))
    with pytest.raises(ConfigError, match="multiple"):
        Plant(biped).simulate(zero_torque, state, 0.1, control_period=0.0205)


def test_push_is_applied_in_the_plant(biped):
    """A push on joint 1 shows in the disturbance log exactly over its window and pitches
    the robot forward compared with the same run without it."""
    q = bm.double_support_posture(-0.05, 0.70, 0.3)
    reference = lambda t: q  # noqa: E731
    state = dsp_state(biped, q)
    push = Push(0.05, 0.05, (100.0, 0.0, 0.0, 0.0, 0.0))
    recorder = LogRecorder()
    Plant(biped, PlantConfig(contact="ideal")).simulate(pd_controller(biped, reference), state, 0.12,
                                                        pushes=[push], recorder=recorder)
    log = recorder.finish()
    active = (log.t >= 0.05) & (log.t < 0.1)
    assert abs(active.sum() - 50) <= 1
    np.testing.assert_array_equal(log.disturbance[active, 0], 100.0)
    np.testing.assert_array_equal(log.disturbance[~active], 0.0)
    assert list(log.event_kind[:2]) == ["push_start", "push_end"]
    _, quiet = run(biped, state, 0.12, pd_controller(biped, reference), contact="ideal")
    assert log.com[-1, 0] > quiet.com[-1, 0] + 1e-4


# ------------------------------------------------------------------ log round trip
def test_log_save_load_round_trip(biped, tmp_path):
    q = bm.double_support_posture(-0.15, 0.70, 0.3)
    state = dsp_state(biped, q)
    recorder = LogRecorder()
    Plant(biped, PlantConfig(contact="ideal")).simulate(pd_controller(biped, lambda t: q), state, 0.05,
                          pushes=[Push(0.01, 0.01, (50.0, 0, 0, 0, 0))], recorder=recorder)
    recorder.nmpc(nmpc_time=0.0, nmpc_phase=0, nmpc_status=0, nmpc_iterations=3, nmpc_cost=1.5, nmpc_push_estimate=0.0,
                  nmpc_push_margin=100.0,
                  nmpc_violation=0.5, nmpc_ms=12.0, nmpc_qp_solves=4, nmpc_violated_row="DSP hip_z min",
                  nmpc_soft_violation=0.2, nmpc_soft_row="SSP tip_rise max")
    meta = {"scenario": "round trip", "fall_time": None, "gains": [800.0, 80.0], "nested": {"dx": 0.02}}
    log = recorder.finish(meta)
    path = log.save(tmp_path / "sub" / "walk.npz")
    with np.load(path, allow_pickle=False) as raw:  # readable without pickle
        assert all(raw[k].dtype != object for k in raw.files)
    loaded = WalkLog.load(path)
    assert loaded.meta == meta
    assert set(loaded.arrays) == set(log.arrays)
    for key, value in log.arrays.items():
        assert loaded.arrays[key].dtype == value.dtype, key
        np.testing.assert_array_equal(loaded.arrays[key], value, err_msg=key)
    assert loaded.n_samples == 50
    np.testing.assert_array_equal(loaded.events("push_start"), [0.01])
    assert loaded.q.shape == (50, 5) and loaded.points.shape == (50, 6, 2)


def _ssp_state(q):
    return PlantState(0.0, Phase.SSP, np.asarray(q, float), np.zeros(5), 0.0, None, 0)


def test_physical_falls_are_physical_events_and_the_com_rule_is_the_ideal_plants(biped):
    """SPEC section 5: in the physical mode a CoM outside the support area is no fall (the
    margin is recorded), a knee, the hip or the torso top on the ground is; with pinned ankles
    (ideal) the paper's rule stands."""
    physical, ideal = Plant(biped), Plant(biped, PlantConfig(contact="ideal"))
    state = _ssp_state(bm.q_from_theta(np.array([0.05, -0.05, 0.0, -0.2, -0.1])))
    weight = biped.total_mass * 9.81
    measured = physical.measure(state, np.zeros(5), np.zeros(5))
    assert physical.fall_reason(state, measured) is None and ideal.fall_reason(state, measured) is None
    # the same reactions (inside the cone) with the CoM projection 5 cm ahead of the toe
    outside = {**measured, "margin": -0.05, "stance_force": np.array([0.0, weight]), "ankle_torque": -0.5 * weight * 0.15}
    assert physical.fall_reason(state, outside) is None
    assert "CoM projection 0.050 m outside" in ideal.fall_reason(state, outside)
    # a knee on the ground: the stance shank tipped 95 deg forward (the swing leg up, clear)
    kneeling = _ssp_state(bm.q_from_theta(np.array([math.radians(95), 0.3, 0.0, 3.0, 3.0])))
    on_ground = {**physical.measure(kneeling, np.zeros(5), np.zeros(5)),
                 "stance_force": np.array([0.0, weight]), "ankle_torque": -0.5 * weight * 0.15}
    assert on_ground["points"][1, 1] < 0  # the stance knee
    assert physical.fall_reason(kneeling, on_ground) == "stance knee on the ground"


@pytest.mark.parametrize("point", ["torso", "hip"])
def test_a_body_push_adds_its_impulse_to_the_robots_momentum(biped, point):
    """A horizontal force F at a torso point for D, through that point's Jacobian (J^T F):
    over the push the robot's horizontal momentum changes by the ground's impulse plus F D
    (the momentum balance m dv_CoM = (F_ground + F) dt, with the logged reactions)."""
    q = bm.double_support_posture(-0.05, 0.70, 0.3)
    state = dsp_state(biped, q)
    force, start, duration = 60.0, 0.03, 0.05
    push = Push(start, duration, (0.0,) * 5, force, point)
    _, jacobian = biped.body_point(q, point)
    np.testing.assert_allclose(push.generalized_force(0.04, biped, q), jacobian[0] * force, rtol=1e-12)
    assert np.all(push.generalized_force(0.09, biped, q) == 0) and push.impulse == pytest.approx(3.0)
    recorder = LogRecorder()
    Plant(biped, PlantConfig(contact="ideal")).simulate(pd_controller(biped, lambda t: q), state, 0.1,
                                                        pushes=[push], recorder=recorder)
    log = recorder.finish()
    mass = biped.total_mass

    def momentum_change_minus_ground_impulse(t0, t1):
        k = (log.t >= t0 - 1e-9) & (log.t <= t1 + 1e-9)
        t, ground = log.t[k], (log.stance_force + log.rear_force)[k, 0]
        return mass * (log.com_velocity[k][-1, 0] - log.com_velocity[k][0, 0]) - np.trapezoid(ground, t)

    # (1 %: the reactions jump where the push starts and ends, which the trapezoid rule halves)
    assert momentum_change_minus_ground_impulse(start, start + duration) == pytest.approx(force * duration, rel=1e-2)
    assert abs(momentum_change_minus_ground_impulse(0.0, start - 1e-3)) < 1e-3 * force * duration


# ------------------------------------------------------------------------- terrain
def _falling_landing(biped):
    """FALLING_FORWARD from a stance ankle at x = 0.5 m: (state, world x of its landing [m],
    time of its impact on flat ground [s])."""
    theta, thetad = FALLING_FORWARD
    q, v = bm.q_from_theta(theta), bm.q_from_theta(thetad)
    t_ref, q_hit, _ = reference_impact(q, v)
    return PlantState(0.0, Phase.SSP, q, v, stance_ankle_x=0.5), 0.5 + float(ref.point("swing_ankle", q_hit)[0]), t_ref


def test_a_landing_with_its_sole_across_an_edge_is_a_fall(biped):
    """A step down 7 cm ahead of where the foot lands (the ground under the ankle unchanged):
    the impact is the flat ground's, and the sole lies across the edge, a fall in the
    physical mode; the ideal plant walks on and the summary counts the landing."""
    from biped5.plant import SOLE_ACROSS_EDGE
    from biped5.summary import _edge_landings
    from biped5.terrain import Terrain

    state, landing_x, t_ref = _falling_landing(biped)
    terrain = Terrain(f"step:-0.02@{landing_x + 0.07!r}")
    def landings_across(terrain):  # the ideal plant's run, its log recording the terrain as a walk's does
        result, log = run(biped, state, t_ref + 0.05, terrain=terrain, end_dsp_on_pull=False, contact="ideal")
        assert not result.fell and list(log.event_kind) == ["impact"]
        assert log.impact_landing_x[0] == pytest.approx(landing_x, abs=1e-5)
        log.meta["config"] = {"plant": {"terrain": {"spec": terrain.spec, "points": []}}}
        return _edge_landings(log)

    assert landings_across(terrain) == 1
    result, _ = run(biped, state, t_ref + 0.05, terrain=terrain)
    assert result.fell and result.fall_reason == SOLE_ACROSS_EDGE
    assert result.fall_time == pytest.approx(t_ref, abs=1e-4)
    assert landings_across(Terrain(f"step:-0.02@{landing_x + 0.16!r}")) == 0  # the edge just past the toe


def test_a_swing_toe_below_an_edge_top_stubs_it(biped):
    """A 3 cm step up 7 cm ahead of the landing: the toe meets the riser before the ankle
    reaches the ground, a fall before the flat ground's impact."""
    from biped5.plant import TOE_STUBS
    from biped5.terrain import Terrain

    state, landing_x, t_ref = _falling_landing(biped)
    result, _ = run(biped, state, t_ref + 0.05, terrain=Terrain(f"step:0.03@{landing_x + 0.07!r}"))
    assert result.fell and result.fall_reason == TOE_STUBS and result.fall_time < t_ref - 0.005


@pytest.mark.parametrize("degrees, slips", [(0.0, False), (20.0, True), (-20.0, False)])
def test_the_stance_foots_cone_is_written_across_the_slope_under_it(biped, degrees, slips):
    """A reaction of 0.3 W forward and W up: inside the cone (mu = 0.7) on flat ground and on
    a slope falling ahead, outside on one rising 20 deg (|F_t| / F_n = 0.745 across it)."""
    from biped5.contact import FOOT_SLIPS
    from biped5.terrain import Terrain

    plant = Plant(biped, PlantConfig(terrain=Terrain(f"slope:{degrees!r}@-5")))
    state = _ssp_state(bm.q_from_theta(np.array([0.05, -0.05, 0.0, -0.2, -0.1])))
    weight = biped.total_mass * 9.81
    measured = {**plant.measure(state, np.zeros(5), np.zeros(5)), "stance_force": np.array([0.3 * weight, weight]),
                "ankle_torque": -0.05 * weight}
    assert plant.fall_reason(state, measured) == (FOOT_SLIPS if slips else None)


@pytest.mark.parametrize("point", ["torso", "hip"])
def test_a_body_pushs_generalized_torque_is_the_gradient_of_its_work(biped, point):
    """tau = J(q)^T F: for a virtual displacement dq the push does the work F . dp(q); the
    generalized torque is d(F . p(q))/dq, against central differences at a general posture."""
    q = bm.q_from_theta(np.array([0.15, -0.2, 0.05, -0.3, -0.1]))
    push = Push(0.0, 0.2, torque=(0.0,) * 5, force=150.0, point=point)
    tau = push.generalized_force(0.1, biped, q)
    force = push.force_at(0.1)

    def work(q):
        return force @ biped.body_point(q, point)[0]

    h = 1e-6
    numeric = np.array([(work(q + h * e) - work(q - h * e)) / (2 * h) for e in np.eye(5)])
    np.testing.assert_allclose(tau, numeric, rtol=1e-7, atol=1e-6)
    assert np.abs(tau).max() > 10  # a push that does work on the joints
