"""biped5.model against the independent Lagrangian reference (tests/lagrangian_reference.py),
plus conventions (theta <-> q, relabelling), finite-difference checks of the kinematic
derivatives, the DSP posture helper and error handling of the URDF loader."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import lagrangian_reference as ref  # noqa: E402
from lagrangian_reference import central_fd  # noqa: E402

from biped5 import dynamics  # noqa: E402
from biped5 import model as bm  # noqa: E402
from biped5.errors import ConfigError, ModelError, StateError  # noqa: E402

REPO = Path(__file__).resolve().parent.parent
N_CONFIGS = 20
TOL = 1e-9


@pytest.fixture(scope="module")
def biped():
    return bm.load_model()


def random_states(seed: int, n: int = N_CONFIGS):
    """Seeded (q, v): joint angles over a wide range (incl. non-walking poses)."""
    rng = np.random.default_rng(seed)
    return [(rng.uniform(-1.5, 1.5, 5), rng.normal(0.0, 1.5, 5)) for _ in range(n)]




# ------------------------------------------------------------------ URDF == reference
def test_inertial_parameters_match_table(biped):
    assert biped.total_mass == pytest.approx(81.66, abs=1e-12)
    assert biped.total_mass == pytest.approx(ref.TOTAL_MASS, abs=1e-12)
    np.testing.assert_allclose(biped.link_lengths, ref.LENGTHS, atol=1e-15)


def test_mass_matrix_and_gravity_match_reference(biped):
    for q, _ in random_states(0):
        D = dynamics.mass_matrix(biped.model, biped.data, q)
        np.testing.assert_allclose(D, ref.mass_matrix_q(q), rtol=0, atol=TOL)
        G = dynamics.bias_forces(biped.model, biped.data, q, np.zeros(5))
        np.testing.assert_allclose(G, ref.gravity_q(q), rtol=0, atol=TOL)


def test_velocity_terms_match_reference(biped):
    """h(q, v) - G(q) = C(q, v) v from the closed-form Euler-Lagrange terms."""
    for q, v in random_states(1):
        h = dynamics.bias_forces(biped.model, biped.data, q, v)
        np.testing.assert_allclose(h, ref.bias_q(q, v), rtol=0, atol=TOL)


def test_mass_matrix_symmetric_positive_definite(biped):
    for q, _ in random_states(2):
        D = dynamics.mass_matrix(biped.model, biped.data, q)
        np.testing.assert_array_equal(D, D.T)
        eigenvalues = np.linalg.eigvalsh(D)
        assert eigenvalues.min() > 1e-3, eigenvalues


def test_kinematics_match_reference(biped):
    for q, v in random_states(3):
        kin = biped.kinematics(q, v)
        np.testing.assert_allclose(kin.com, ref.com(q), atol=TOL)
        np.testing.assert_allclose(kin.hip, ref.point("hip", q), atol=TOL)
        np.testing.assert_allclose(kin.swing_ankle, ref.point("swing_ankle", q), atol=TOL)
        np.testing.assert_allclose(kin.com_jacobian, ref.com_jacobian_q(q), atol=TOL)
        np.testing.assert_allclose(kin.hip_jacobian, ref.point_jacobian_q("hip", q), atol=TOL)
        np.testing.assert_allclose(kin.swing_ankle_jacobian, ref.point_jacobian_q("swing_ankle", q), atol=TOL)
        np.testing.assert_allclose(kin.com_velocity, ref.com_jacobian_q(q) @ v, atol=TOL)
        np.testing.assert_allclose(kin.swing_ankle_velocity, ref.point_jacobian_q("swing_ankle", q) @ v, atol=TOL)
        np.testing.assert_allclose(kin.swing_ankle_drift, ref.point_drift_q("swing_ankle", q, v), atol=TOL)
        np.testing.assert_allclose(biped.points(q), ref.all_points(q), atol=TOL)


def test_energy_matches_reference(biped):
    for q, v in random_states(4):
        kinetic, potential = biped.energy(q, v)
        assert kinetic == pytest.approx(ref.kinetic_energy(q, v), abs=TOL)
        assert potential == pytest.approx(ref.potential_energy(q), abs=TOL)


def test_upright_pose_geometry(biped):
    points = biped.points(np.zeros(5))
    expected = [(0, 0), (0, 0.41), (0, 0.82), (0, 1.32), (0, 0.41), (0, 0)]
    np.testing.assert_allclose(points, expected, atol=1e-15)
    # CoM height of the straight pose from Table I.
    height = (2 * 5.93 * 0.258 + 2 * 10.9 * 0.668 + 48 * 1.211) / 81.66  # both legs alike
    np.testing.assert_allclose(biped.kinematics(np.zeros(5), np.zeros(5)).com, (0, height), atol=1e-12)


def test_positive_angle_leans_forward(biped):
    """theta1 > 0 puts the knee ahead (+x); theta4 > 0 puts the swing knee behind."""
    points = biped.points(bm.q_from_theta([0.2, 0.2, 0.2, 0.2, 0.2]))
    assert points[1, 0] > 0 and points[2, 0] > points[1, 0] and points[4, 0] < points[2, 0]


# ------------------------------------------------------------------ conventions
def test_theta_q_conversions_are_inverse():
    rng = np.random.default_rng(5)
    for _ in range(N_CONFIGS):
        q = rng.uniform(-3, 3, 5)
        theta = bm.theta_from_q(q)
        np.testing.assert_allclose(theta, np.cumsum(q), atol=1e-14)
        np.testing.assert_allclose(bm.q_from_theta(theta), q, atol=1e-14)
        np.testing.assert_allclose(bm.theta_from_q(bm.q_from_theta(q)), q, atol=1e-14)
    np.testing.assert_allclose(bm.THETA_FROM_Q @ bm.Q_FROM_THETA, np.eye(5), atol=1e-15)


def test_relabel_twice_is_identity():
    for q, v in random_states(6):
        q2, v2 = bm.relabel(*bm.relabel(q, v))
        np.testing.assert_allclose(q2, q, atol=1e-14)
        np.testing.assert_allclose(v2, v, atol=1e-14)


def test_relabel_reverses_absolute_angles():
    for q, v in random_states(7, 5):
        q2, v2 = bm.relabel(q, v)
        np.testing.assert_allclose(bm.theta_from_q(q2), bm.theta_from_q(q)[::-1], atol=1e-14)
        np.testing.assert_allclose(bm.theta_from_q(v2), bm.theta_from_q(v)[::-1], atol=1e-14)


def test_relabel_preserves_world_points(biped):
    """Re-rooting at the old swing ankle keeps every physical point where it is."""
    # new point k is old point MAP[k]: stance ankle <- swing ankle, stance knee <- swing knee...
    mapping = [5, 4, 2, 3, 1, 0]
    for q, v in random_states(8):
        old = biped.points(q)
        q2, _ = bm.relabel(q, v)
        new_in_old_frame = biped.points(q2) + old[5]  # the new root is the old swing ankle
        np.testing.assert_allclose(new_in_old_frame, old[mapping], atol=1e-12)
        # CoM too, and potential energy shifts by m g (height of the new root).
        com_old = biped.kinematics(q, v).com
        np.testing.assert_allclose(biped.kinematics(q2, v).com + old[5], com_old, atol=1e-12)
        _, potential = biped.energy(q, v)
        _, potential2 = biped.energy(q2, v)
        assert potential2 == pytest.approx(potential - biped.total_mass * 9.81 * old[5][1], abs=1e-9)


def test_relabel_preserves_kinetic_energy_when_swing_ankle_at_rest(biped):
    """With the swing ankle at rest (as after impact) both roots are fixed points of the same
    motion, so re-rooting preserves the kinetic energy; in general it does not."""
    changed = 0
    for q, v in random_states(9):
        J = biped.kinematics(q, v).swing_ankle_jacobian
        v_rest = v - np.linalg.pinv(J) @ (J @ v)
        q2, v2 = bm.relabel(q, v_rest)
        assert biped.energy(q2, v2)[0] == pytest.approx(biped.energy(q, v_rest)[0], rel=1e-12, abs=1e-12)
        # the new swing ankle (old stance ankle) is at rest too
        np.testing.assert_allclose(biped.kinematics(q2, v2).swing_ankle_velocity, 0, atol=1e-12)
        q3, v3 = bm.relabel(q, v)
        changed += abs(biped.energy(q3, v3)[0] - biped.energy(q, v)[0]) > 1e-6
    assert changed == N_CONFIGS  # the check above is not vacuous


# ------------------------------------------------------------------ derivatives vs FD
def test_jacobians_match_finite_differences(biped):
    for q, v in random_states(10, 8):
        kin = biped.kinematics(q, v)
        np.testing.assert_allclose(kin.com_jacobian, central_fd(lambda x: biped.kinematics(x, v).com, q), atol=1e-8)
        np.testing.assert_allclose(kin.hip_jacobian, central_fd(lambda x: biped.kinematics(x, v).hip, q), atol=1e-8)
        np.testing.assert_allclose(kin.swing_ankle_jacobian,
                                   central_fd(lambda x: biped.kinematics(x, v).swing_ankle, q), atol=1e-8)


def test_velocity_derivatives_match_finite_differences(biped):
    for q, v in random_states(11, 8):
        kin = biped.kinematics(q, v, derivatives=True)
        fd_com = central_fd(lambda x: biped.kinematics(x, v).com_velocity, q)
        fd_tip = central_fd(lambda x: biped.kinematics(x, v).swing_ankle_velocity, q)
        np.testing.assert_allclose(kin.com_velocity_dq, fd_com, atol=1e-7)
        np.testing.assert_allclose(kin.swing_ankle_velocity_dq, fd_tip, atol=1e-7)
        # drift = dJ/dt v: derivative of J(q(t)) v along q' = v
        eps = 1e-6
        jac = lambda x: biped.kinematics(x, v).swing_ankle_jacobian  # noqa: E731
        fd_drift = (jac(q + eps * v) - jac(q - eps * v)) @ v / (2 * eps)
        np.testing.assert_allclose(kin.swing_ankle_drift, fd_drift, atol=1e-7)
        np.testing.assert_allclose(kin.swing_ankle_drift, kin.swing_ankle_velocity_dq @ v, atol=1e-10)


def test_kinematics_without_derivatives_leaves_them_none(biped):
    kin = biped.kinematics(np.zeros(5), np.zeros(5))
    assert kin.com_velocity_dq is None and kin.swing_ankle_velocity_dq is None


def test_swing_ankle_force_hessian_matches_finite_differences(biped):
    rng = np.random.default_rng(12)
    for q, v in random_states(12, 8):
        force = rng.normal(0, 300, 2)
        biped.kinematics(q, v)
        H = biped.swing_ankle_force_hessian(q, force)
        fd = central_fd(lambda x: biped.kinematics(x, v).swing_ankle_jacobian.T @ force, q)
        np.testing.assert_allclose(H, fd, atol=1e-6)
        np.testing.assert_allclose(H, H.T, atol=1e-12)


# ------------------------------------------------------------------ DSP posture
@pytest.mark.parametrize("hip_x, hip_height, feet_apart, torso", [
    (-0.15, 0.70, 0.30, 0.0), (0.0, 0.72, 0.20, 0.05), (-0.05, 0.68, 0.40, -0.05), (0.05, 0.75, 0.1, 0.0)])
def test_double_support_posture(biped, hip_x, hip_height, feet_apart, torso):
    q = bm.double_support_posture(hip_x, hip_height, feet_apart, torso)
    points = biped.points(q)
    theta = bm.theta_from_q(q)
    np.testing.assert_allclose(points[0], (0, 0), atol=1e-15)
    np.testing.assert_allclose(points[5], (-feet_apart, 0), atol=1e-12)
    np.testing.assert_allclose(points[2], (hip_x, hip_height), atol=1e-12)
    assert theta[2] == pytest.approx(torso, abs=1e-15)
    assert theta[0] - theta[1] > 0.1 and theta[4] - theta[3] > 0.1  # phi1, phi2 > 0
    # the knees lie ahead of the ankle-hip lines (2-D cross product sign)
    for ankle, knee in ((points[0], points[1]), (points[5], points[4])):
        leg, to_knee = points[2] - ankle, knee - ankle
        assert leg[0] * to_knee[1] - leg[1] * to_knee[0] < 0  # knee on the +x side of the line
    # link lengths preserved
    np.testing.assert_allclose(np.linalg.norm(points[1] - points[0]), 0.41, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(points[4] - points[5]), 0.41, atol=1e-12)


def test_double_support_posture_unreachable_raises():
    with pytest.raises(ConfigError, match="leg span"):
        bm.double_support_posture(0.0, 0.9, 0.3)
    with pytest.raises(ConfigError, match="leg span"):
        bm.double_support_posture(0.0, 0.70, 1.2)


# ------------------------------------------------------------------ bad input
def urdf_text() -> str:
    return bm.default_urdf_path().read_text()


def test_missing_urdf_raises(tmp_path):
    missing = tmp_path / "nope.urdf"
    with pytest.raises(ModelError, match="not found") as info:
        bm.load_model(missing)
    assert "nope.urdf" in str(info.value)


def test_malformed_urdf_raises(tmp_path):
    path = tmp_path / "broken.urdf"
    path.write_text(urdf_text()[:2000])  # truncated mid-document
    with pytest.raises(ModelError, match="malformed"):
        bm.load_model(path)


def test_wrong_root_element_raises(tmp_path):
    path = tmp_path / "not_a_robot.urdf"
    path.write_text("<?xml version='1.0'?><sdf/>")
    with pytest.raises(ModelError, match="<robot>"):
        bm.load_model(path)


def test_renamed_joints_raise(tmp_path):
    text = urdf_text()
    assert text.count('name="swing_knee"') == 1
    path = tmp_path / "renamed.urdf"
    path.write_text(text.replace('name="swing_knee"', 'name="right_knee"'))
    with pytest.raises(ModelError, match="joints must be") as info:
        bm.load_model(path)
    assert "right_knee" in str(info.value) and "renamed.urdf" in str(info.value)


def test_wrong_joint_axis_raises(tmp_path):
    text = urdf_text()
    head, tail = text.split('<joint name="stance_knee"', 1)
    tail = tail.replace('<axis xyz="0 1 0"/>', '<axis xyz="1 0 0"/>', 1)
    path = tmp_path / "axis.urdf"
    path.write_text(head + '<joint name="stance_knee"' + tail)
    with pytest.raises(ModelError, match=r"revolute about \+y"):
        bm.load_model(path)


def test_missing_frame_raises(tmp_path):
    text = urdf_text()
    start = text.index('<joint name="swing_ankle_frame"')
    end = text.index("</robot>")
    path = tmp_path / "no_tip.urdf"
    path.write_text(text[:start] + text[end:])
    with pytest.raises(ModelError, match="swing_ankle"):
        bm.load_model(path)


def test_nan_state_raises():
    q = np.zeros(5)
    q[2] = np.nan
    with pytest.raises(StateError, match="finite"):
        bm.check_state(q, np.zeros(5))
    with pytest.raises(StateError, match="v must be finite"):
        bm.check_state(np.zeros(5), np.array([0, 0, np.inf, 0, 0]))
    with pytest.raises(StateError, match="shape"):
        bm.check_state(np.zeros(4))


# ------------------------------------------------------------------ data lookup
def test_default_urdf_path_exists_and_loads():
    path = bm.default_urdf_path()
    assert path.is_file() and path.name == "biped5.urdf"
    assert path.read_bytes() == (REPO / "models" / "urdf" / "biped5.urdf").read_bytes()
    assert tuple(bm.load_model().model.names)[1:] == bm.JOINT_NAMES


def test_packaged_urdf_is_preferred(tmp_path, monkeypatch):
    """An installed wheel ships biped5/data/biped5.urdf; the lookup must find it there."""
    data = tmp_path / "biped5" / "data"
    data.mkdir(parents=True)
    (data / "biped5.urdf").write_text(urdf_text())
    monkeypatch.setattr(bm.resources, "files", lambda package: tmp_path / package)
    assert bm.default_urdf_path() == data / "biped5.urdf"


def test_wheel_force_include_matches_lookup():
    tomllib = pytest.importorskip("tomllib")
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    include = config["tool"]["hatch"]["build"]["targets"]["wheel"]["force-include"]
    assert include["models/urdf/biped5.urdf"] == "biped5/data/biped5.urdf"


@pytest.mark.parametrize("name", ["torso", "hip"])
def test_body_push_points_and_their_jacobians(name):
    """The torso CoM sits d3 = 0.391 m up the torso from the hip; each point's Jacobian is the
    derivative of its position (central finite differences)."""
    biped = bm.load_model()
    q = bm.q_from_theta(np.array([0.1, -0.05, 0.02, -0.2, -0.1]))
    position, jacobian = biped.body_point(q, name)
    hip = biped.kinematics(q, np.zeros(5)).hip
    theta3 = bm.theta_from_q(q)[2]
    lever = 0.391 if name == "torso" else 0.0
    np.testing.assert_allclose(position, hip + lever * np.array([np.sin(theta3), np.cos(theta3)]), atol=1e-12)
    h = 1e-6
    numeric = np.column_stack([(biped.body_point(q + h * e, name)[0] - biped.body_point(q - h * e, name)[0]) / (2 * h)
                               for e in np.eye(5)])
    np.testing.assert_allclose(jacobian, numeric, atol=1e-8)
    with pytest.raises(ValueError, match="push point must be one of torso, hip"):
        biped.body_point(q, "head")
