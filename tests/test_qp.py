"""QpWorkspace (the ProxSuite adapter) on small seeded random convex QPs."""

from __future__ import annotations

import numpy as np
import pytest

from biped5.errors import SolverError
from biped5.qp import QpWorkspace, complementarity

INF = 1e20


def random_qp(seed: int, n: int = 8, n_in: int = 6):
    """A strictly convex QP with two-sided and one-sided rows and a box, feasible at x0."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    H = A @ A.T + 0.1 * np.eye(n)
    g = rng.normal(scale=5.0, size=n)  # large enough that many constraints are active
    C = rng.normal(size=(n_in, n))
    x0 = rng.uniform(-0.2, 0.2, size=n)
    l = C @ x0 - rng.uniform(0.05, 0.5, size=n_in)
    u = C @ x0 + rng.uniform(0.05, 0.5, size=n_in)
    l[: n_in // 3] = -INF  # some rows one-sided
    l_box = -0.3 - rng.uniform(0, 0.3, size=n)
    u_box = 0.3 + rng.uniform(0, 0.3, size=n)
    return H, g, C, l, u, l_box, u_box


def kkt_residuals(qp, solution):
    """(stationarity, primal infeasibility, complementarity), each an inf-norm."""
    H, g, C, l, u, l_box, u_box = qp
    x, z, z_box = solution.x, solution.z, solution.z_box
    stationarity = np.abs(H @ x + g + C.T @ z + z_box).max()
    Cx = C @ x
    primal = max(np.maximum(Cx - u, 0).max(), np.maximum(l - Cx, 0).max(),
                 np.maximum(x - u_box, 0).max(), np.maximum(l_box - x, 0).max())
    comp = complementarity(C, x, l, u, z, l_box, u_box, z_box)
    return stationarity, primal, comp


@pytest.mark.parametrize("seed", range(5))
def test_kkt_residuals(seed):
    qp = random_qp(seed)
    workspace = QpWorkspace(8, 6)
    solution = workspace.solve(*qp)
    assert solution.solved, solution.status
    assert solution.iterations >= 0
    stationarity, primal, comp = kkt_residuals(qp, solution)
    assert stationarity < 1e-6
    assert primal < 1e-6
    assert comp < 1e-6
    # The test QPs are meant to exercise active rows and active bounds.
    assert np.abs(solution.z).max() > 1e-3


@pytest.mark.parametrize("seed", range(5))
def test_warm_start_matches_cold_solve(seed):
    """A sequence of slightly perturbed QPs (as in an SQP): warm == cold, no more iterations."""
    H, g, C, l, u, l_box, u_box = random_qp(seed)
    rng = np.random.default_rng(100 + seed)
    warm = QpWorkspace(8, 6)
    assert warm.solve(H, g, C, l, u, l_box, u_box).solved
    for _ in range(3):  # (the first re-solve is cold anyway: see test_first_warm_start_pays_off)
        g = g + rng.normal(scale=1e-3, size=g.size)
        u = u + rng.uniform(0, 1e-3, size=u.size)
        warm_solution = warm.solve(H, g, C, l, u, l_box, u_box, warm_start=True)
        cold_solution = QpWorkspace(8, 6).solve(H, g, C, l, u, l_box, u_box)
        assert warm_solution.solved and cold_solution.solved
        np.testing.assert_allclose(warm_solution.x, cold_solution.x, atol=1e-6)
        np.testing.assert_allclose(warm_solution.z, cold_solution.z, atol=1e-5)
        assert warm_solution.iterations <= cold_solution.iterations
    # Same workspace with the warm start switched off gives the same answer too.
    again = warm.solve(H, g, C, l, u, l_box, u_box, warm_start=False)
    np.testing.assert_allclose(again.x, cold_solution.x, atol=1e-6)


def test_box_multipliers_active_somewhere():
    active = [np.abs(QpWorkspace(8, 6).solve(*random_qp(seed)).z_box).max() > 1e-3 for seed in range(5)]
    assert any(active)


def test_first_warm_start_pays_off():
    H, g, C, l, u, l_box, u_box = random_qp(0)
    workspace = QpWorkspace(8, 6)
    first = workspace.solve(H, g, C, l, u, l_box, u_box)
    again = workspace.solve(H, g, C, l, u, l_box, u_box)  # same QP, warm: (almost) nothing to do
    assert again.iterations < first.iterations
    assert again.iterations <= 1


def test_shape_mismatch_raises_solver_error():
    H, g, C, l, u, l_box, u_box = random_qp(0)
    workspace = QpWorkspace(8, 6)
    with pytest.raises(SolverError):
        workspace.solve(H[:7, :7], g[:7], C[:, :7], l, u, l_box[:7], u_box[:7])
    with pytest.raises(SolverError):
        workspace.solve(H, g, C[:5], l[:5], u[:5], l_box, u_box)
    # after the refusals the workspace still works
    assert workspace.solve(H, g, C, l, u, l_box, u_box).solved
