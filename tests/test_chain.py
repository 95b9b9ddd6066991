"""biped5.chain (closed-form, vectorised planar kinematics) against Pinocchio (Biped.kinematics,
centroidal dynamics) and finite differences."""

from __future__ import annotations

import numpy as np
import pytest

from biped5 import dynamics
from biped5.chain import PlanarChain
from biped5.model import load_model


@pytest.fixture(scope="module")
def biped():
    return load_model()


@pytest.fixture(scope="module")
def chain(biped):
    return PlanarChain(biped.model, ("hip", "swing_ankle"))


def random_states(n=7, seed=3):
    rng = np.random.default_rng(seed)
    return rng.uniform(-1.2, 1.2, (n, 5)), rng.normal(0, 2, (n, 5)), rng.normal(0, 20, (n, 5))


def test_points_equal_pinocchio(biped, chain):
    q, v, a = random_states()
    out = chain.evaluate(q, v, a, derivatives=True)
    hip, tip, com = (chain.index(n) for n in ("hip", "swing_ankle", "com"))
    assert chain.total_mass == pytest.approx(biped.total_mass, rel=1e-15)
    for n in range(len(q)):
        kin = biped.kinematics(q[n], v[n], derivatives=True)
        np.testing.assert_allclose(out.position[n, hip], kin.hip, atol=1e-14)
        np.testing.assert_allclose(out.position[n, tip], kin.swing_ankle, atol=1e-14)
        np.testing.assert_allclose(out.position[n, com], kin.com, atol=1e-14)
        np.testing.assert_allclose(out.velocity[n, tip], kin.swing_ankle_velocity, atol=1e-13)
        np.testing.assert_allclose(out.velocity[n, com], kin.com_velocity, atol=1e-13)
        np.testing.assert_allclose(out.position_dq[n, tip], kin.swing_ankle_jacobian, atol=1e-14)
        np.testing.assert_allclose(out.position_dq[n, com], kin.com_jacobian, atol=1e-14)
        np.testing.assert_allclose(out.position_dq[n, hip], kin.hip_jacobian, atol=1e-14)
        np.testing.assert_allclose(out.velocity_dq[n, tip], kin.swing_ankle_velocity_dq, atol=1e-12)
        np.testing.assert_allclose(out.velocity_dq[n, com], kin.com_velocity_dq, atol=1e-12)
        # the total ground reaction m (a_com - g) equals Pinocchio's centroidal dynamics
        force, (f_dq, f_dv, f_da) = dynamics.ground_reaction(biped, q[n], v[n], a[n], derivatives=True)
        m = chain.total_mass
        np.testing.assert_allclose(m * out.acceleration[n, com] + [0, m * 9.81], force, atol=1e-10)
        np.testing.assert_allclose(m * out.acceleration_dq[n, com], f_dq, atol=1e-9)
        np.testing.assert_allclose(m * out.acceleration_dv[n, com], f_dv, atol=1e-9)
        np.testing.assert_allclose(m * out.acceleration_da[n, com], f_da, atol=1e-9)


def test_one_point_at_one_state_equals_evaluate(chain):
    q, v, _ = random_states(50, seed=11)
    out = chain.evaluate(q, v)
    for k in range(len(chain.names)):
        for n in range(len(q)):
            position, velocity = chain.point(k, q[n], v[n])
            np.testing.assert_array_equal(position, out.position[n, k])  # bit for bit: the walks rely on it
            np.testing.assert_array_equal(velocity, out.velocity[n, k])
        stacked = chain.point(k, q, v)  # the rollout's touchdown search: every substep at once
        np.testing.assert_array_equal(stacked[0], out.position[:, k])
        np.testing.assert_array_equal(stacked[1], out.velocity[:, k])


def test_derivatives_match_finite_differences(chain):
    q, v, a = random_states(3, seed=5)
    out = chain.evaluate(q, v, a, derivatives=True)
    eps = 1e-6
    for j in range(5):
        e = np.zeros(5)
        e[j] = eps
        plus, minus = chain.evaluate(q + e, v, a), chain.evaluate(q - e, v, a)
        np.testing.assert_allclose(out.position_dq[..., j], (plus.position - minus.position) / (2 * eps), atol=1e-8)
        np.testing.assert_allclose(out.velocity_dq[..., j], (plus.velocity - minus.velocity) / (2 * eps), atol=1e-7)
        np.testing.assert_allclose(out.acceleration_dq[..., j],
                                   (plus.acceleration - minus.acceleration) / (2 * eps), atol=1e-6)
        plus, minus = chain.evaluate(q, v + e, a), chain.evaluate(q, v - e, a)
        np.testing.assert_allclose(out.velocity_dv[..., j], (plus.velocity - minus.velocity) / (2 * eps), atol=1e-8)
        np.testing.assert_allclose(out.acceleration_dv[..., j],
                                   (plus.acceleration - minus.acceleration) / (2 * eps), atol=1e-6)


def test_rejects_a_non_planar_chain():
    import pinocchio as pin

    from biped5.errors import ModelError

    model = pin.Model()
    model.addJoint(0, pin.JointModelRX(), pin.SE3.Identity(), "rx")
    with pytest.raises(ModelError, match="revolute-y"):
        PlanarChain(model, ())
