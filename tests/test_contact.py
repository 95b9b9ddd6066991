"""biped5.contact and the physical plant: the contact wrench cone and the impact rules.

Short open-loop runs only (constant or PD torques, no NMPC). Each test states a physical
fact: a reaction outside the cone is a named fall at the sample where the logged forces
leave it (ideal mode: only reported); an impact whose old stance foot would pull goes
straight to single support with that foot moving up, the landing foot at rest, momentum
and angular momentum balanced and no kinetic energy gained; both-feet impacts match a
floating-base model constrained at both ankles; a hovering swing foot or a still double
support is a stall.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import scipy.optimize

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lagrangian_reference as ref  # noqa: E402

from biped5 import cli, contact, dynamics  # noqa: E402
from biped5.controller import NmpcController  # noqa: E402
from biped5 import model as bm  # noqa: E402
from biped5.errors import ConfigError  # noqa: E402
from biped5.log import LogRecorder, WalkLog  # noqa: E402
from biped5.plant import BELOW_GROUND, STALLED, STALLED_IN_DSP, Plant, PlantConfig  # noqa: E402
from biped5.state import Phase, PlantState  # noqa: E402
from biped5.config_io import load_config  # noqa: E402
from biped5.summary import SPEC_LIMIT_TOLERANCE, exceeded_spec_limits, summarize  # noqa: E402

MU = 0.7
F_L = bm.FOOT_LENGTH


@pytest.fixture(scope="module")
def biped():
    return bm.load_model()


@pytest.fixture(scope="module")
def floating(biped):
    return contact.FloatingBiped(biped)


def run(biped, state, duration, controller, **config):
    recorder = LogRecorder()
    result = Plant(biped, PlantConfig(**config)).simulate(controller, state, duration, recorder=recorder)
    return result, recorder.finish()


def weight(biped):
    return biped.total_mass * bm.GRAVITY


def gravity(biped, q):
    return dynamics.bias_forces(biped.model, biped.data, q, np.zeros(5))


# --------------------------------------------------------------------------- states
def hover_posture(biped, com_x=0.07):
    """SSP posture: stance knee bent 0.3 rad, torso upright, swing foot 6 cm up behind
    the stance ankle, the stance leg leaned so that the CoM is ``com_x`` ahead [m]."""
    def q_of(theta1):
        return bm.q_from_theta(np.array([theta1, theta1 - 0.3, 0.0, 0.1, 0.6]))

    theta1 = scipy.optimize.brentq(lambda t: biped.kinematics(q_of(t), np.zeros(5)).com[0] - com_x, -0.5, 0.8)
    return q_of(theta1)


def cone_measures(state_force, ankle_torque):
    """(Fn, CoP from the ankle, friction ratio), recomputed from logged values."""
    fn = state_force[1]
    return fn, -ankle_torque / fn, abs(state_force[0]) / fn


def torque_for_reaction(biped, state, force, cop):
    """Constant torque that makes the SSP stance reaction ``force`` (Ft, Fn) [N] with the CoP
    at ``cop`` [m] from the ankle, nearest to gravity compensation. The reaction is affine
    in the torque, so the map is read off with unit torques."""
    plant = Plant(biped, PlantConfig(contact="ideal"))

    def reaction(tau):
        return plant.measure(state, tau, np.zeros(5))["stance_force"]

    base = reaction(np.zeros(5))
    A = np.column_stack([reaction(e) - base for e in np.eye(5)])
    A = np.vstack((A, np.eye(1, 5)))  # third row: T1 itself
    b = np.array([force[0], force[1], -cop * force[1]]) - np.r_[base, 0.0]
    tau_g = gravity(biped, state.q)
    return tau_g + np.linalg.lstsq(A, b - A @ tau_g, rcond=None)[0]


CONE_CASES = [  # name, (Ft, Fn) in units of the weight, CoP [m]
    (contact.STANCE_LIFTS, (0.0, -0.1), 0.0),
    (contact.TIPS_OVER_TOE, (0.0, 1.0), 0.2),
    (contact.TIPS_OVER_HEEL, (0.0, 1.0), -0.03),
    (contact.FOOT_SLIPS, (0.9, 1.0), 0.07),
]


@pytest.mark.parametrize("reason, force, cop", CONE_CASES, ids=[c[0] for c in CONE_CASES])
def test_constant_torque_outside_the_cone_is_a_named_fall(biped, reason, force, cop):
    state = PlantState(0.0, Phase.SSP, hover_posture(biped), np.zeros(5))
    tau = torque_for_reaction(biped, state, np.array(force) * weight(biped), cop)
    result, log = run(biped, state, 0.05, lambda t, s: tau)
    assert result.fell and result.fall_reason == reason
    assert result.fall_time == 0.0 and log.n_samples == 1 and list(log.event_kind) == ["fall"]
    fn, cop_logged, ratio = cone_measures(log.stance_force[0], log.torque[0, 0])
    # the logged reaction really is outside the cone, in the named way
    if reason == contact.STANCE_LIFTS:
        assert fn < -0.05 * weight(biped)
    else:
        assert fn > 0.9 * weight(biped)
        assert {contact.TIPS_OVER_TOE: cop_logged > F_L, contact.TIPS_OVER_HEEL: cop_logged < 0,
                contact.FOOT_SLIPS: ratio > MU and 0 < cop_logged < F_L}[reason]
    # the ideal plant (pinned ankle) carries the same torque and only reports it
    ideal, ideal_log = run(biped, state, 0.01, lambda t, s: tau, contact="ideal")
    assert not ideal.fell and ideal_log.n_samples == 10
    np.testing.assert_allclose(ideal_log.stance_force[0], log.stance_force[0])


def test_reaction_just_inside_the_cone_is_no_fall(biped):
    state = PlantState(0.0, Phase.SSP, hover_posture(biped), np.zeros(5))
    tau = torque_for_reaction(biped, state, np.array([0.6, 1.0]) * weight(biped), 0.14)
    result, log = run(biped, state, 0.005, lambda t, s: tau)
    assert not result.fell, result.fall_reason
    fn, cop, ratio = cone_measures(log.stance_force[0], log.torque[0, 0])
    assert 0.6 - 1e-9 < ratio < MU and 0.13 < cop < F_L
    # and mu is the plant's: a lower one makes the same torque a slip
    slip, _ = run(biped, state, 0.005, lambda t, s: tau, friction_coefficient=0.5)
    assert slip.fell and slip.fall_reason == contact.FOOT_SLIPS


def test_fall_at_the_first_sample_the_logged_reaction_leaves_the_cone(biped):
    """Held gravity compensation plus 5 N m on the swing hip: the robot slowly pitches and
    the CoP walks to the toe. The physical plant falls exactly at the first sample where
    the ideal plant's logged CoP (-T1/Fn) passes F_L, not before."""
    q = hover_posture(biped)
    tau = gravity(biped, q) + np.array([0.0, 0.0, 0.0, 5.0, 0.0])
    state = PlantState(0.0, Phase.SSP, q, np.zeros(5))
    _, ideal = run(biped, state, 1.0, lambda t, s: tau, contact="ideal", stall_time=math.inf)
    fn, cop, ratio = cone_measures(ideal.stance_force.T, ideal.torque[:, 0])
    outside = (fn < 0) | (cop > F_L) | (cop < 0) | (ratio > MU)
    first = int(np.argmax(outside))
    assert outside.any() and 0.1 < ideal.t[first] < 0.9 and cop[first] > F_L
    result, log = run(biped, state, 1.0, lambda t, s: tau, stall_time=math.inf)
    assert result.fell and result.fall_reason == contact.TIPS_OVER_TOE
    assert result.fall_time == pytest.approx(ideal.t[first], abs=1e-12)
    np.testing.assert_allclose(log.q, ideal.q[: first + 1], atol=1e-12)  # same motion until then
    # the logged forces are the real ones: their sum is m (a_CoM + g), a_CoM by differences
    vc = ideal.com_velocity
    a_com = (-vc[4:] + 8 * vc[3:-1] - 8 * vc[1:-3] + vc[:-4]) / 12e-3  # 4th-order central
    total = ideal.stance_force[2:-2] + ideal.rear_force[2:-2]
    np.testing.assert_allclose(total, biped.total_mass * (a_com + [0.0, bm.GRAVITY]), atol=1e-3)


def static_dsp(biped, cop=0.07):
    """DSP posture at rest (feet 0.3 m apart, CoM between them) and the torque that holds it
    with no friction force and the front foot's CoP at ``cop`` [m]: tau = G - J^T (0, lz)."""
    q = bm.double_support_posture(-0.10, 0.70, 0.30)
    kin = biped.kinematics(q, np.zeros(5))
    J = kin.swing_ankle_jacobian
    g = gravity(biped, q)
    # front foot: Fn = m g - lz, T1 = g1 - J[1, 0] lz = -cop Fn
    lz = (cop * weight(biped) + g[0]) / (J[1, 0] + cop)
    return PlantState(0.0, Phase.DSP, q, np.zeros(5), 0.0, kin.swing_ankle, 0), g - J.T @ np.array([0.0, lz]), lz


def test_rear_foot_slips_and_lifts_in_double_support(biped):
    state, tau, lz = static_dsp(biped)
    assert 0.2 * weight(biped) < lz < 0.6 * weight(biped)
    J = biped.kinematics(state.q, state.v).swing_ankle_jacobian
    # a horizontal pull on the rear foot beyond mu lz: the rear foot slips
    slipping = tau - J.T @ np.array([0.8 * lz, 0.0])
    result, log = run(biped, state, 0.02, lambda t, s: slipping)
    assert result.fell and result.fall_reason == contact.REAR_SLIPS
    rear = log.rear_force[-1]
    assert rear[1] > 0 and abs(rear[0]) > MU * rear[1]
    fn, cop, ratio = cone_measures(log.stance_force[-1], log.torque[-1, 0])
    assert fn > 0 and 0 <= cop <= F_L and ratio <= MU  # the front foot is fine
    # lifting it (the torque would make it pull) ends the DSP, no fall
    lifting = tau - J.T @ np.array([0.0, -1.2 * lz])
    result, log = run(biped, state, 0.003, lambda t, s: lifting, fall_margin=1.0)
    assert log.event_kind[0] == "liftoff" and log.events("liftoff")[0] == 0.0
    assert np.all(log.phase == Phase.SSP) and np.all(log.rear_force == 0)
    assert result.fall_reason != contact.REAR_SLIPS


def test_zero_torque_dsp_falls_by_the_cone_no_later_than_ideal(biped):
    q = bm.double_support_posture(-0.15, 0.70, 0.3)
    state = PlantState(0.0, Phase.DSP, q, np.zeros(5), 0.0, biped.kinematics(q, np.zeros(5)).swing_ankle, 0)
    physical, _ = run(biped, state, 1.0, lambda t, s: np.zeros(5))
    ideal, log = run(biped, state, 1.0, lambda t, s: np.zeros(5), contact="ideal")
    assert physical.fell and ideal.fell and physical.fall_time <= ideal.fall_time
    k = int(np.searchsorted(log.t, physical.fall_time))
    dsp = log.phase[k] == Phase.DSP
    fn, cop, ratio = cone_measures(log.stance_force[k], log.torque[k, 0])
    rear_ratio = abs(log.rear_force[k, 0]) / log.rear_force[k, 1] if dsp else 0.0
    assert fn < 0 or ratio > MU or rear_ratio > MU  # zero T1: the CoP stays at the heel


# --------------------------------------------------------------------------- impact
def touchdown_state(biped, hip_x, angle_deg, speed=0.5, feet_apart=0.3):
    """Pre-impact state: swing ankle on the ground feet_apart ahead, moving at ``speed``
    [m/s] in direction ``angle_deg`` below the horizontal (min-norm joint velocity)."""
    q, _ = bm.relabel(bm.double_support_posture(hip_x, 0.70, feet_apart), np.zeros(5))
    J = biped.kinematics(q, np.zeros(5)).swing_ankle_jacobian
    angle = math.radians(angle_deg)
    return q, np.linalg.pinv(J) @ (speed * np.array([math.cos(angle), math.sin(angle)]))


def crouched_touchdown(biped):
    """A crouched, wide landing whose old stance foot the impact presses down (rare: in
    ordinary steps the impulse pushes the hip away from the rear foot)."""
    theta = np.array([0.528, -1.58, -0.2, -1.328, 0.0])
    hip_height = 0.41 * (math.cos(theta[0]) + math.cos(theta[1]))
    theta[4] = -math.acos((hip_height - 0.41 * math.cos(theta[3])) / 0.41)
    q = bm.q_from_theta(theta)
    J = biped.kinematics(q, np.zeros(5)).swing_ankle_jacobian
    angle = math.radians(-79)
    return q, np.linalg.pinv(J) @ (0.5 * np.array([math.cos(angle), math.sin(angle)]))


def momentum_about_landing_point(biped, q, v, landing_x):
    """Angular momentum [kg m^2/s] about the landing point of a fixed-base state at the
    stance ankle (reference model): L_B = L_A + x_B p_z with p the linear momentum."""
    p = biped.total_mass * biped.kinematics(q, v).com_velocity
    return ref.angular_momentum(q, v) + landing_x * p[1]


def test_impact_whose_rear_foot_would_pull_goes_straight_to_ssp(biped, floating):
    q, v = touchdown_state(biped, -0.10, -60)
    kin = biped.kinematics(q, v)
    assert abs(kin.swing_ankle[1]) < 1e-12 and kin.swing_ankle[0] == pytest.approx(0.3)
    _, _, rear_both_feet = contact.double_support_impact(biped, q, v)
    assert rear_both_feet[1] < -0.1  # eq. 5 would need the old stance foot to pull [N s]
    out = contact.resolve_impact(biped, floating, q, v, MU)
    assert out.rule == contact.IMPACT_TO_SSP and out.violation is None
    np.testing.assert_array_equal(out.rear_impulse, 0.0)
    assert out.rear_velocity[1] > 1e-3  # the old stance foot moves up
    assert out.landing_speed == pytest.approx(0.5)
    q_new, v_new = bm.relabel(q, out.joint_velocity)
    after = biped.kinematics(q_new, v_new)
    # in the new stance frame (landing ankle at rest) the new swing ankle is the old stance one
    np.testing.assert_allclose(after.swing_ankle, [-0.3, 0.0], atol=1e-12)
    np.testing.assert_allclose(after.swing_ankle_velocity, out.rear_velocity, atol=1e-12)
    # the landing ankle is at rest in the floating base too
    J_land = floating.swing_ankle_jacobian(q)
    np.testing.assert_allclose(J_land @ np.concatenate((out.rear_velocity, out.joint_velocity)), 0, atol=1e-12)
    # momentum: m dv_com = P_land (the only impulse); angular momentum about it is conserved
    dv_com = after.com_velocity - kin.com_velocity
    np.testing.assert_allclose(biped.total_mass * dv_com, out.landing_impulse, atol=1e-9)
    before_l = momentum_about_landing_point(biped, q, v, 0.3)
    assert ref.angular_momentum(q_new, v_new) == pytest.approx(before_l, abs=1e-9)
    # plastic: kinetic energy is lost, never gained (reference model, both frames at rest)
    assert ref.kinetic_energy(q_new, v_new) < ref.kinetic_energy(q, v) - 1e-3
    # the landing impulse pushes, inside the friction cone
    assert out.landing_impulse[1] > 0 and out.friction_ratio < MU


def test_preloaded_rear_foot_stays_down_while_its_total_impulse_pushes(biped, floating):
    """A finite impact (PlantConfig.impact_duration): the old stance foot keeps its load F_pre
    over tau, so rule (a) holds while P_rear + F_pre tau pushes, and (b) once it would pull."""
    q, v = touchdown_state(biped, -0.10, -60)
    _, _, rear = contact.double_support_impact(biped, q, v)
    assert rear[1] < -0.1
    enough = np.array([0.0, -rear[1] + abs(rear[0]) / MU + 0.05])  # outweighs the pull, within friction [N s]
    out = contact.resolve_impact(biped, floating, q, v, MU, rear_preload=enough)
    assert out.rule == contact.IMPACT_TO_DSP and out.violation is None
    np.testing.assert_allclose(out.rear_impulse, rear)  # eq. 5's impulses are unchanged
    short = np.array([0.0, -rear[1] - 0.05])
    assert contact.resolve_impact(biped, floating, q, v, MU, rear_preload=short).rule == contact.IMPACT_TO_SSP
    # a sideways preload beyond friction makes the rear foot slip
    sideways = enough + np.array([MU * (enough[1] + rear[1]) + abs(rear[0]) + 1.0, 0.0])
    assert contact.resolve_impact(biped, floating, q, v, MU, rear_preload=sideways).violation == contact.REAR_SLIPS_AT_IMPACT


def test_impact_whose_rear_foot_pushes_keeps_both_feet(biped, floating):
    q, v = crouched_touchdown(biped)
    assert abs(biped.kinematics(q, v).swing_ankle[1]) < 1e-12
    out = contact.resolve_impact(biped, floating, q, v, 1.5)
    assert out.rule == contact.IMPACT_TO_DSP and out.violation is None
    assert out.rear_impulse[1] > 0.5 and abs(out.rear_impulse[0]) < 1.5 * out.rear_impulse[1]
    v_eq5, landing = dynamics.impact_velocity(biped, q, v)
    np.testing.assert_array_equal(out.joint_velocity, v_eq5)
    np.testing.assert_array_equal(out.landing_impulse, landing)
    np.testing.assert_array_equal(out.rear_velocity, 0.0)
    # the same mu 0.7 as the paper's ground: the old stance foot slides at impact
    assert contact.resolve_impact(biped, floating, q, v, MU).violation in (
        contact.SLIPS_AT_IMPACT, contact.REAR_SLIPS_AT_IMPACT)
    # the plant: DSP on the new foot, rear anchor at the old stance ankle
    plant = Plant(biped, PlantConfig(friction_coefficient=1.5))
    new_state, outcome = plant.impact(PlantState(0.0, Phase.SSP, q, v, 0.2), q, v, 0.0)
    x_land = biped.kinematics(q, v).swing_ankle[0]
    assert new_state.phase == Phase.DSP and new_state.stance_leg == 1
    assert new_state.stance_ankle_x == pytest.approx(0.2 + x_land)
    np.testing.assert_allclose(new_state.rear_anchor, [-x_land, 0.0], atol=1e-12)
    # angular momentum about the landing point changes by the rear impulse's moment
    change = ref.angular_momentum(new_state.q, new_state.v) - momentum_about_landing_point(biped, q, v, x_land)
    assert change == pytest.approx(x_land * outcome.rear_impulse[1], abs=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_both_feet_impact_equals_a_floating_base_held_at_both_ankles(biped, floating, seed):
    """Eq. 5 with the momentum-balance rear impulse == a floating-base impact with both
    ankles constrained (an independent model: 7 coordinates, the rear impulse solved for)."""
    rng = np.random.default_rng(seed)
    q, _ = touchdown_state(biped, rng.uniform(-0.2, 0.0), -90, feet_apart=rng.uniform(0.2, 0.4))
    v = rng.normal(size=5)
    v_plus, landing, rear = contact.double_support_impact(biped, q, v)
    J = np.vstack((floating.stance_ankle_jacobian(), floating.swing_ankle_jacobian(q)))
    v_f, impulse = dynamics.plastic_impulse(floating.mass_matrix(q), J, np.concatenate((np.zeros(2), v)))
    np.testing.assert_allclose(v_f[:2], 0, atol=1e-12)
    np.testing.assert_allclose(v_f[2:], v_plus, atol=1e-10)
    np.testing.assert_allclose(impulse[:2], rear, atol=1e-9)
    np.testing.assert_allclose(impulse[2:], landing, atol=1e-9)


def test_floating_model_equals_the_urdf_with_a_planar_root(biped, floating):
    root = pin.JointModelComposite(2)
    root.addJoint(pin.JointModelPX())
    root.addJoint(pin.JointModelPZ())
    model = pin.buildModelFromUrdf(str(biped.urdf_path), root)
    data = model.createData()
    assert model.nv == floating.model.nv == 7
    rng = np.random.default_rng(3)
    for _ in range(3):
        x = np.concatenate((rng.normal(size=2), rng.uniform(-1, 1, 5)))
        upper = pin.crba(model, data, x)
        x0 = np.concatenate((np.zeros(2), x[2:]))  # the floating twin is translation invariant
        np.testing.assert_allclose(floating.mass_matrix(x[2:]), np.triu(upper) + np.triu(upper, 1).T, atol=1e-12)
        pin.computeJointJacobians(model, data, x0)
        pin.updateFramePlacements(model, data)
        J = pin.getFrameJacobian(model, data, model.getFrameId("swing_ankle"), pin.LOCAL_WORLD_ALIGNED)[[0, 2]]
        np.testing.assert_allclose(floating.swing_ankle_jacobian(x[2:]), J, atol=1e-12)
    # a modified model (mismatch studies) keeps its change in the twin
    heavy = biped.model.copy()
    heavy.inertias[3] = pin.Inertia(2 * heavy.inertias[3].mass, heavy.inertias[3].lever, heavy.inertias[3].inertia)
    twin = contact.FloatingBiped(bm.Biped(heavy))
    assert twin.mass_matrix(np.zeros(5))[0, 0] == pytest.approx(biped.total_mass + heavy.inertias[3].mass / 2)


def back_from(biped, q, v, dt=0.005):
    """The zero-torque SSP state dt [s] before (q, v) (RK4 backwards), foot above ground."""
    start = PlantState(0.0, Phase.SSP, q, v)
    return Plant(biped, PlantConfig(contact="ideal")).rk4(start, np.zeros(5), -dt)


def test_plant_lands_straight_in_single_support_and_logs_the_impact(biped, tmp_path):
    q_back, v_back = back_from(biped, *touchdown_state(biped, -0.10, -60))
    state = PlantState(0.0, Phase.SSP, q_back, v_back, 0.5, None, 0)
    assert biped.kinematics(q_back, v_back).swing_ankle[1] > 1e-3
    result, log = run(biped, state, 0.02, lambda t, s: np.zeros(5), fall_margin=1.0, impact_duration=0.0)
    assert not result.fell, result.fall_reason
    assert list(log.event_kind) == ["impact"] and list(log.impact_rule) == ["ssp"]
    t_impact = log.impact_time[0]
    assert t_impact == pytest.approx(0.005, abs=1e-4) and log.events("impact")[0] == t_impact
    after = log.t >= t_impact
    assert np.all(log.phase == Phase.SSP) and np.all(log.stance_leg[after] == 1)
    np.testing.assert_allclose(log.stance_ankle_x[after], 0.5 + 0.3, atol=1e-4)
    assert np.all(log.rear_force == 0)
    rising = log.points[after, 5]  # the old stance ankle, now the swing ankle: it leaves the ground
    assert rising[0, 1] == pytest.approx(0.0, abs=1e-9) and np.all(np.diff(rising[:4, 1]) > 0)
    assert log.impact_landing_speed[0] == pytest.approx(np.linalg.norm(log.impact_landing_velocity[0]))
    P = log.impact_landing_impulse[0]
    assert log.impact_friction_ratio[0] == pytest.approx(abs(P[0]) / P[1]) and P[1] > 0
    # one row per impact survives the NPZ round trip
    loaded = WalkLog.load(log.save(tmp_path / "impact.npz"))
    for key in ("impact_time", "impact_rule", "impact_landing_impulse", "impact_rear_velocity"):
        np.testing.assert_array_equal(loaded.arrays[key], log.arrays[key])
    summary = summarize(loaded)
    assert summary["impacts_to_ssp"] == 1
    assert summary["landing_speed_max"] == pytest.approx(log.impact_landing_speed[0])
    assert summary["impact_friction_ratio_max"] == pytest.approx(log.impact_friction_ratio[0])


def test_slip_at_impact_is_a_fall_only_in_the_physical_plant(biped):
    q, v = touchdown_state(biped, 0.0, -29)  # a shallow landing: |P_x| > mu P_z
    q_back, v_back = back_from(biped, q, v)
    state = PlantState(0.0, Phase.SSP, q_back, v_back)
    result, log = run(biped, state, 0.02, lambda t, s: np.zeros(5), fall_margin=1.0)
    assert result.fell and result.fall_reason == contact.SLIPS_AT_IMPACT
    assert list(log.event_kind) == ["impact", "fall"] and result.fall_time == log.impact_time[0]
    assert log.impact_friction_ratio[0] > MU and log.impact_landing_impulse[0, 1] > 0
    assert log.t[-1] == result.fall_time and log.phase[-1] == Phase.SSP and log.stance_leg[-1] == 0
    ideal, ideal_log = run(biped, state, 0.02, lambda t, s: np.zeros(5), fall_margin=1.0, contact="ideal")
    assert not ideal.fell and list(ideal_log.impact_rule) == ["dsp"]
    assert ideal_log.impact_friction_ratio[0] > MU  # reported only
    # the ideal plant keeps eq. 5 as before: both feet held after the impact
    assert ideal_log.phase[-1] == Phase.DSP and ideal_log.impact_rear_impulse[0, 1] != 0


# ---------------------------------------------------------------------------- stall
def test_hovering_swing_foot_is_a_stall(biped):
    q0 = hover_posture(biped)

    def hold(t, state):  # gravity compensation + PD: the swing foot hovers 6 cm up
        return gravity(biped, state.q) + 400.0 * (q0 - state.q) - 40.0 * state.v

    state = PlantState(0.0, Phase.SSP, q0, np.zeros(5))
    for stall_time in (0.5, 0.2):
        result, log = run(biped, state, 2.0, hold, stall_time=stall_time)
        assert result.fell and result.fall_reason == STALLED
        assert stall_time <= result.fall_time <= stall_time + 0.02
        assert np.ptp(log.points[:, 5, 0]) < 0.005 and log.points[:, 5, 1].min() > 0.05
        fn, cop, ratio = cone_measures(log.stance_force.T, log.torque[:, 0])
        assert np.all(fn > 0) and np.all((cop > 0) & (cop < F_L)) and ratio.max() < MU  # a valid stance


def test_swing_foot_moving_forward_is_no_stall(biped):
    q0 = hover_posture(biped)
    theta_goal = bm.theta_from_q(q0)

    def swing(t, state):  # the swing thigh and shank rotate forward at 0.5 rad/s
        goal = theta_goal - np.array([0, 0, 0, 0.5 * t, 0.5 * t])
        return gravity(biped, state.q) + 400.0 * (bm.q_from_theta(goal) - state.q) - 40.0 * state.v

    result, log = run(biped, PlantState(0.0, Phase.SSP, q0, np.zeros(5)), 0.7, swing)
    assert result.fall_reason != STALLED
    assert log.t[-1] > 0.6 and log.points[-1, 5, 0] - log.points[0, 5, 0] > 0.05


def test_still_double_support_is_a_stall(biped):
    state, _, lz = static_dsp(biped)

    def hold(t, s):
        J = biped.kinematics(s.q, s.v).swing_ankle_jacobian
        return gravity(biped, s.q) - J.T @ np.array([0.0, lz]) + 300.0 * (state.q - s.q) - 30.0 * s.v

    result, log = run(biped, state, 1.0, hold)
    assert result.fell and result.fall_reason == STALLED_IN_DSP
    assert 0.5 <= result.fall_time <= 0.52 and np.all(log.phase == Phase.DSP)
    assert np.ptp(log.com[:, 0]) < 0.005 and log.rear_force[:, 1].min() > 0.3 * weight(biped)
    never, _ = run(biped, state, 0.6, hold, stall_time=math.inf)
    assert not never.fell


def test_swing_foot_through_the_floor_is_a_fall_in_the_physical_plant(biped):
    q0 = hover_posture(biped)

    def drop(t, state):  # the stance side is held, the swing leg is let go: its foot drops
        return np.r_[(gravity(biped, state.q) + 400.0 * (q0 - state.q) - 40.0 * state.v)[:3], 0.0, 0.0]

    state = PlantState(0.0, Phase.SSP, q0, np.zeros(5))
    result, log = run(biped, state, 0.5, drop, fall_margin=1.0)
    assert result.fell and result.fall_reason == BELOW_GROUND
    assert -2e-3 < log.points[-1, 5, 1] < -1e-3 and log.points[-1, 5, 0] < 0  # behind, 1 mm down
    ideal, ideal_log = run(biped, state, 0.5, drop, fall_margin=1.0, contact="ideal")
    assert ideal_log.points[:, 5, 1].min() < -1e-3 and ideal.fall_reason != BELOW_GROUND


# ---------------------------------------------------------------------- config, summary
@pytest.mark.parametrize("field, value", [
    ("contact", "soft"), ("contact", None), ("friction_coefficient", 0.0), ("friction_coefficient", -0.5),
    ("friction_coefficient", math.nan), ("friction_coefficient", 3.0), ("foot_length", 0.0),
    ("foot_length", math.inf), ("foot_length", 1.0), ("stall_time", 0.0), ("stall_time", -1.0),
    ("stall_time", math.nan), ("stall_time", "0.5"), ("stall_time", True),
])
def test_bad_contact_config_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field) as error:
        PlantConfig(**{field: value})
    assert isinstance(error.value, ValueError)


def test_liftoff_offset_is_checked_against_the_configured_foot():
    PlantConfig(foot_length=0.25, liftoff_offset=0.2)
    with pytest.raises(ConfigError, match=r"liftoff_offset must be in \[0, 0.1\)"):
        PlantConfig(foot_length=0.1, liftoff_offset=0.12)
    assert PlantConfig().contact == "physical" and PlantConfig().friction_coefficient == MU
    assert PlantConfig(stall_time=math.inf).stall_time == math.inf


def test_cli_contact_and_mu_reach_plant_and_controller():
    args = cli.build_parser().parse_args(["walk", "--contact", "ideal", "--mu", "0.5"])
    config = cli.walk_config(args)
    assert config.plant.contact == "ideal"
    assert config.plant.friction_coefficient == 0.5  # the NMPC plans with the plant's (HorizonProblem.plant)
    assert NmpcController(bm.load_model(), config.nmpc, plant=config.plant).problem.plant.friction_coefficient == 0.5
    default = cli.walk_config(cli.build_parser().parse_args(["walk"]))
    assert default.plant.contact == "physical" and default.plant.friction_coefficient == MU
    assert cli.main(["walk", "--mu", "-1", "--duration", "0.1", "--quiet"]) == 2
    limit = cli.build_parser().parse_args(["push-limit", "--contact", "ideal"])
    assert limit.contact == "ideal"


def synthetic_log(biped, impacts=True):
    """Three samples: SSP loaded, SSP nearly unloaded (a wild CoP and ratio), DSP."""
    recorder = LogRecorder()
    w = weight(biped)
    rows = [  # phase, stance force, T1, rear force
        (Phase.SSP, (0.1 * w, w), -0.05 * w, (0.0, 0.0)),
        (Phase.SSP, (3.0, 1.0), 10.0, (0.0, 0.0)),  # 1 N: CoP -10 m, ratio 3, left out
        (Phase.DSP, (0.2 * w, 0.5 * w), -0.07 * 0.5 * w, (-0.3 * 0.5 * w, 0.5 * w)),
    ]
    for k, (phase, force, t1, rear) in enumerate(rows):
        recorder.sample(t=k * 1e-3, phase=phase, stance_leg=0, q=np.zeros(5), v=np.zeros(5),
                        torque=np.r_[t1, 0, 0, 0, 0], disturbance=np.zeros(5), stance_ankle_x=1.0,
                        points=np.zeros((6, 2)), com=np.zeros(2), com_velocity=np.zeros(2),
                        stance_force=force, stance_cop_x=1.0 - t1 / force[1], rear_force=rear,
                        support_min=0.0, support_max=1.0, support_margin=0.1, constraint_error=0.0)
    if impacts:
        for rule, speed, ratio in (("ssp", 0.4, 0.3), ("dsp", 0.6, 0.2)):
            recorder.impact(impact_time=0.0, impact_landing_x=0.3, impact_rule=rule, impact_landing_speed=speed,
                            impact_landing_velocity=(speed, 0.0), impact_landing_impulse=(ratio, 1.0),
                            impact_friction_ratio=ratio, impact_rear_impulse=(0.0, 0.0), impact_rear_velocity=(0.0, 0.0))
    return recorder.finish({"contact": "physical", "plant_total_mass": biped.total_mass})


def test_summary_reports_each_foot_where_it_is_loaded(biped):
    s = summarize(synthetic_log(biped))
    w = weight(biped)
    assert s["contact"] == "physical"
    assert s["normal_force_min"] == {"stance": 1.0, "rear": 0.5 * w}  # every sample counts here
    assert s["friction_ratio_max_by_foot"] == pytest.approx({"stance": 0.4, "rear": 0.3})
    assert s["friction_ratio_max"] == pytest.approx(0.4)
    assert s["cop_margin_min_by_foot"]["stance"] == pytest.approx(0.05) == s["cop_margin_min"]
    assert s["landing_speed_max"] == 0.6 and s["impact_friction_ratio_max"] == 0.3 and s["impacts_to_ssp"] == 1
    assert s["impacts_pulling"] == 0


def test_a_landing_that_pulls_is_counted_and_the_summary_stays_finite(biped):
    """A landing impulse with P_z <= 0 has no friction ratio (the log's inf): the summary's
    largest ratio is over the others, the pulling one is counted, and the summary is strict JSON."""
    log = synthetic_log(biped)
    log.arrays["impact_friction_ratio"][1] = math.inf
    s = summarize(log)
    assert s["impact_friction_ratio_max"] == 0.3 and s["impacts_pulling"] == 1
    json.dumps(s, allow_nan=False)


def test_summary_counts_the_samples_at_the_torque_limit_per_phase_and_joint(biped):
    log = synthetic_log(biped)
    torque = log.arrays["torque"]
    torque[0, 3] = -270.0  # SSP: the swing hip at the default limit,
    torque[1, 3] = 269.9  # within a tenth of it (not at it),
    torque[1, 0] = 269.995  # the ankle within the tolerance of it
    torque[2, 1] = 300.0  # DSP: the knee beyond it
    s = summarize(log)["torque_at_limit"]
    assert s["ssp"] == [0.5, 0.0, 0.0, 0.5, 0.0]
    assert s["dsp"] == [0.0, 1.0, 0.0, 0.0, 0.0]
    log.meta["config"] = {"nmpc": {"torque_limit": 300.0}}  # the run's own limit counts
    assert summarize(log)["torque_at_limit"] == {"ssp": [0.0] * 5, "dsp": [0.0, 1.0, 0.0, 0.0, 0.0]}
    single = WalkLog({k: v[:2] if v.shape[:1] == (3,) else v for k, v in log.arrays.items()}, {})  # SSP only
    assert summarize(single)["torque_at_limit"]["dsp"] is None  # no double-support sample


def test_summary_measures_each_spec_bound_against_the_runs_own_settings(biped):
    log = synthetic_log(biped)
    a = log.arrays
    a["q"][:] = (0.0, -0.5, 0.5, 0.0, 0.5)  # both knees flexed 0.5 rad, the torso upright
    a["points"][:, 2, 1] = (0.70, 0.685, 0.6795)  # the hip 0.5 mm under its 0.68 m at the DSP sample
    a["points"][:, 5, 1] = (0.05, 0.1002, 0.3)  # swing ankle 0.2 mm over h_m in SSP (not the DSP sample)
    a["com_velocity"][:, 0] = (0.3, 0.2, -0.01)
    a["torque"][0, 2] = -275.0
    s = summarize(log)
    limits = s["spec_limits"]
    assert limits["hip_height"]["range"] == [0.6795, 0.70]
    assert limits["hip_height"]["excess"] == pytest.approx(5e-4)
    assert limits["swing_height"]["range"] == [0.05, 0.1002] and limits["swing_height"]["excess"] == pytest.approx(2e-4)
    assert limits["com_speed"]["excess"] == pytest.approx(0.01) and limits["com_speed"]["bound"] == [0.0, None]
    assert limits["torque"]["excess"] == pytest.approx(5.0)
    assert limits["knee"]["excess"] == 0.0 and limits["torso"]["excess"] == 0.0
    assert not s["spec_limits_held"]
    assert exceeded_spec_limits(s) == ["com_speed by 0.01 m/s", "hip_height by 0.5 mm", "swing_height by 0.2 mm",
                                       "torque by 5 N m"]
    a["points"][2, 2, 1], a["points"][1, 5, 1], a["com_velocity"][2, 0], a["torque"][0, 2] = 0.68, 0.1, 0.0, 0.0
    a["points"][2, 2, 1] -= 0.5 * SPEC_LIMIT_TOLERANCE  # within the tolerance: held
    assert summarize(log)["spec_limits_held"] and exceeded_spec_limits(summarize(log)) == []
    log.meta["config"] = {"nmpc": {"hip_min": 0.69, "torso_limit": 0.01}}  # the run's own bounds count
    a["q"][:, 2] = 0.52  # the torso at q1 + q2 + q3 = 0.02 rad, over the run's 0.01
    limits = summarize(log)["spec_limits"]
    assert limits["hip_height"]["excess"] == pytest.approx(0.69 - 0.68 + 0.5 * SPEC_LIMIT_TOLERANCE)
    assert limits["torso"]["bound"] == [-0.01, 0.01] and limits["torso"]["excess"] == pytest.approx(0.01)
    log.meta["config"] = {"nmpc": {"torque_limit": 100.0, "knee_max": 0.4}}
    a["torque"][1, 4], a["support_margin"][1] = -120.0, -0.004  # over the run's torque limit; the CoM outside
    limits = summarize(log)["spec_limits"]
    assert limits["torque"]["bound"] == [-100.0, 100.0] and limits["torque"]["excess"] == pytest.approx(20.0)
    assert limits["knee"]["excess"] == pytest.approx(0.1)  # 0.5 rad flexion, the run's 0.4 at most
    assert limits["com_support_margin"]["excess"] == pytest.approx(0.004)
    a["q"][2, 1] = np.nan  # a run that ended on a non-finite state logs it: never a held bound
    s = summarize(log)
    assert s["spec_limits"]["knee"]["non_finite"] == 2 and s["spec_limits"]["knee"]["range"] == [0.5, 0.5]  # both knees
    assert s["spec_limits"]["torso"]["non_finite"] == 1 and not s["spec_limits_held"]
    assert "torso at 1 non-finite samples" in exceeded_spec_limits(s)
    single = WalkLog({k: v[2:] if v.shape[:1] == (3,) else v for k, v in log.arrays.items()}, {})  # DSP only
    assert summarize(single)["spec_limits"]["swing_height"] == {"bound": [0.0, 0.1], "range": None, "excess": 0.0,
                                                                "non_finite": 0}


def test_summary_counts_the_violated_solves_by_their_worst_block(biped):
    """violated_rows: the solves above the violation tolerance, by the block of their largest
    row, most frequent first; a log written before the names has None."""
    log = synthetic_log(biped)
    a = log.arrays
    a["nmpc_violation"] = np.array([0.0, 0.5, 1e-7, 2.0, 0.1])
    a["nmpc_violated_row"] = np.array(["", "SSP tip_rise max", "stance CoP toe", "SSP tip_rise max",
                                       "rear friction forward"])
    for key in ("nmpc_time", "nmpc_ms", "nmpc_cost"):
        a[key] = np.zeros(5)
    for key in ("nmpc_phase", "nmpc_status", "nmpc_iterations", "nmpc_qp_solves"):
        a[key] = np.ones(5, dtype=a[key].dtype)
    s = summarize(log)
    assert s["violated_rows"] == {"SSP tip_rise max": 2, "rear friction forward": 1}
    assert list(s["violated_rows"]) == ["SSP tip_rise max", "rear friction forward"]
    assert sum(s["violated_rows"].values()) == s["violated_solves"] == 3
    # the soft rows (C53) apart: their own count and blocks, the hard count unchanged
    a["nmpc_soft_violation"] = np.array([0.3, 0.0, 2e-6, 5e-7, 0.0])
    a["nmpc_soft_row"] = np.array(["SSP no hover", "", "SSP tip_rise max", "SSP no hover", ""])
    s = summarize(log)
    assert s["soft_violated_solves"] == 2 and s["violated_solves"] == 3
    assert s["soft_violated_rows"] == {"SSP no hover": 1, "SSP tip_rise max": 1}
    del a["nmpc_violated_row"], a["nmpc_soft_violation"], a["nmpc_soft_row"]
    s = summarize(log)
    assert s["violated_rows"] is None and s["soft_violated_solves"] is None and s["soft_violated_rows"] is None


def test_summary_of_a_log_without_impact_rows(biped, tmp_path):
    log = synthetic_log(biped, impacts=False)
    old = WalkLog({k: v for k, v in log.arrays.items() if not k.startswith("impact_")}, {})
    s = summarize(WalkLog.load(old.save(tmp_path / "old.npz")))
    assert s["landing_speed_max"] is None and s["impacts_to_ssp"] == 0 and s["contact"] is None
    assert s["cop_margin_min"] == pytest.approx(0.05)


def test_toml_plant_table_sets_the_contact_fields(tmp_path):
    path = tmp_path / "walk.toml"
    path.write_text('[plant]\ncontact = "ideal"\nfriction_coefficient = 0.5\nfoot_length = 0.2\nstall_time = inf\n')
    plant = load_config(path).plant
    assert (plant.contact, plant.friction_coefficient, plant.foot_length, plant.stall_time) == ("ideal", 0.5, 0.2, math.inf)
    path.write_text('[plant]\nfriction_coefficient = 5.0\n')
    with pytest.raises(ConfigError, match="friction_coefficient"):
        load_config(path)
