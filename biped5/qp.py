"""The ProxSuite adapter: the only module that imports proxsuite.

``QpWorkspace`` builds a dense ProxQP problem of fixed size once, then ``solve`` updates
its matrices and warm-starts from the previous primal-dual solution.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import proxsuite

from .errors import SolverError


def _aligned(array: np.ndarray, alignment: int = 64) -> np.ndarray:
    """A C-contiguous float copy whose data starts on an ``alignment``-byte boundary.

    ProxSuite's vectorised kernels round differently depending on where the input data
    sits in memory, so the same QP could give results differing by ~1e-16 (and a closed
    loop amplifies that). Aligned inputs make every solve bit-for-bit repeatable.
    """
    array = np.asarray(array, dtype=float)
    buffer = np.empty(array.nbytes + alignment, dtype=np.uint8)
    offset = (-buffer.ctypes.data) % alignment
    out = buffer[offset:offset + array.nbytes].view(float).reshape(array.shape)
    out[...] = array
    return out


@dataclasses.dataclass(frozen=True)
class QpSolution:
    """Result of one QP: primal x, inequality multipliers z, box multipliers, status."""

    x: np.ndarray
    z: np.ndarray
    z_box: np.ndarray
    solved: bool
    status: str
    iterations: int


class QpWorkspace:
    """min 1/2 x'Hx + g'x  s.t.  l <= C x <= u,  l_box <= x <= u_box  (ProxQP dense, H diagonal).

    Args:
        n: number of variables; n_in: number of inequality rows.
        eps_abs: absolute tolerance (ProxSuite's default 1e-3 is too lax; we set it).
        max_iter: iteration cap of ProxQP.
        diagonal_hessian: H is diagonal (ProxQP then reads only its diagonal; faster).
    """

    def __init__(self, n: int, n_in: int, eps_abs: float = 1e-8, eps_rel: float = 0.0,
                 max_iter: int = 1000, diagonal_hessian: bool = False) -> None:
        self.n, self.n_in = n, n_in
        dense = proxsuite.proxqp.dense
        hessian = dense.HessianType.Diagonal if diagonal_hessian else dense.HessianType.Dense
        self._qp = dense.QP(n, 0, n_in, True, hessian)
        self._qp.settings.eps_abs = eps_abs
        self._qp.settings.eps_rel = eps_rel
        self._qp.settings.max_iter = max_iter
        self._qp.settings.verbose = False
        # Our QPs are feasible by construction (every row has a slack); ProxQP's
        # infeasibility certificate misfires on them at its default 1e-4, so demand more.
        self._qp.settings.eps_primal_inf = 1e-12
        self._qp.settings.eps_dual_inf = 1e-12
        self._initialised = False

    def solve(self, H, g, C, l, u, l_box, u_box, warm_start: bool = True) -> QpSolution:
        """Solve (first call: init; later: update + warm start from the last result)."""
        if H.shape != (self.n, self.n) or C.shape != (self.n_in, self.n):
            raise SolverError(f"QP of size ({self.n}, {self.n_in}) given H {H.shape}, C {C.shape}")
        qp = self._qp
        H, g, C, l, u, l_box, u_box = (_aligned(x) for x in (H, g, C, l, u, l_box, u_box))
        guess = proxsuite.proxqp.InitialGuess
        if not self._initialised:  # a warm start needs a previous result: none yet
            qp.settings.initial_guess = guess.NO_INITIAL_GUESS
            qp.init(H, g, None, None, C, l, u, l_box, u_box)
            self._initialised = True
        else:  # the guess must be set before update(), which acts on it
            qp.settings.initial_guess = guess.WARM_START_WITH_PREVIOUS_RESULT if warm_start else guess.NO_INITIAL_GUESS
            qp.update(H, g, None, None, C, l, u, l_box, u_box, update_preconditioner=True)
        try:
            qp.solve()
            if qp.results.info.status != proxsuite.proxqp.PROXQP_SOLVED and warm_start:
                qp.settings.initial_guess = guess.NO_INITIAL_GUESS  # one cold retry
                qp.solve()
        except Exception as error:  # never leak the engine's exception types
            raise SolverError(f"ProxQP raised: {error}") from None
        info = qp.results.info
        status = str(info.status).split(".")[-1]
        solved = info.status == proxsuite.proxqp.PROXQP_SOLVED and np.all(np.isfinite(qp.results.x))
        return QpSolution(qp.results.x.copy(), qp.results.z[: self.n_in].copy(),
                          qp.results.z[self.n_in:].copy(), bool(solved), status, int(info.iter))
