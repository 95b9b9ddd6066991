"""The QP layer: one problem type, one solution type, and the ProxSuite adapter (the only
module that imports proxsuite).

``QpProblem`` is a plain dataclass the SQP builds; a backend is a class with
``__init__(n, n_in, eps_abs=...)`` and ``solve_problem(problem, warm_start=True) ->
QpSolution``, registered in ``BACKENDS`` by name. ``QpWorkspace`` (ProxQP dense) builds its
problem once, then updates its matrices and warm-starts from the previous primal-dual
solution; it is the default and the only backend biped5 requires. Optional backends
(DAQP, PIQP) register themselves from ``biped5.qp_backends`` when installed, for the bench
and for walks whose settings name one (``sqp.qp_backend`` imports that module on first use).

Determinism: two runs of the same closed loop must give bit-identical results, so this
module loads ProxSuite's portable (SSE2) build and solves on one OpenMP thread; see
``_import_proxsuite`` and ``_one_openmp_thread``.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import os
import sys
import types
import warnings

import numpy as np

from .errors import SolverError


def _import_proxsuite():
    """Import proxsuite, making it load its portable build rather than the AVX2/AVX-512 one.

    Why: ProxSuite (0.8) keeps the LDLT factor of its KKT system in memory aligned to only
    16 bytes (``SimdAlignedSystemAlloc::min_align`` is min(alignof(max_align_t), SIMD
    width)), while the vectorised kernels of its AVX2/AVX-512 builds split their loops at
    32/64-byte boundaries. The factor's address modulo 64, i.e. wherever malloc happens to
    put that block (an mmap at page + 16, or a spot in the heap, which glibc picks by
    a threshold that grows whenever a large block is freed), thus changes the rounding of
    every solve by ~1e-16; warm starts and the closed loop grow that into different torques
    (two ``run_walk`` calls in one process differed: docs/model_choices.md, C19). In
    the portable build the vector width is 16 bytes, which every allocation meets, so
    results no longer depend on memory placement, at little cost in time for QPs of this
    size (``biped5 bench`` times them).

    ``proxsuite/__init__`` picks the build from ``proxsuite.instructionset``; a stand-in
    reporting no AVX is put in its place for the import. If proxsuite was already imported
    by someone else, its choice stands (``DETERMINISTIC`` then says whether it is portable).
    """
    if "proxsuite" not in sys.modules:
        key = "proxsuite.instructionset"
        stand_in = types.ModuleType(key)
        stand_in.has_AVX512F = stand_in.has_AVX2 = lambda: False
        previous = sys.modules.get(key)
        sys.modules[key] = stand_in
        try:
            import proxsuite
        finally:
            if previous is None:
                sys.modules.pop(key, None)
            else:
                sys.modules[key] = previous
    import proxsuite

    loaded = getattr(proxsuite, "_submodule", None)
    name = getattr(loaded, "__name__", "")
    return proxsuite, not name.endswith(("_avx2", "_avx512"))


proxsuite, DETERMINISTIC = _import_proxsuite()
if not DETERMINISTIC:
    warnings.warn("proxsuite was imported before biped5 and loaded its AVX build: QP results, hence "
                  "closed-loop runs, may differ between two runs of the same config", RuntimeWarning, stacklevel=2)


def _openmp_runtime():
    """The OpenMP runtime ProxSuite linked, if it is loaded (RTLD_NOLOAD: never loads one)."""
    if not hasattr(os, "RTLD_NOLOAD"):  # not a POSIX dlopen
        return None
    for name in ("libgomp.so.1", "libomp.so.5", "libomp.so", "libiomp5.so", "libomp.dylib", "libiomp5.dylib"):
        try:
            library = ctypes.CDLL(name, mode=os.RTLD_NOLOAD | os.RTLD_LAZY)
        except OSError:
            continue
        if hasattr(library, "omp_set_num_threads") and hasattr(library, "omp_get_max_threads"):
            return library
    return None


_OPENMP = _openmp_runtime()


@contextlib.contextmanager
def _one_openmp_thread():
    """Run the block with one OpenMP thread in this thread, then restore the setting.

    Eigen inside ProxSuite splits its matrix products over omp_get_max_threads() threads
    and the split changes the rounding, so a fixed count keeps results independent of the
    machine's core count and of OMP_NUM_THREADS; one is also the fastest for these QPs
    (``biped5 bench`` times the QPs).
    """
    if _OPENMP is None:
        yield
        return
    previous = _OPENMP.omp_get_max_threads()
    _OPENMP.omp_set_num_threads(1)
    try:
        yield
    finally:
        _OPENMP.omp_set_num_threads(previous)


def complementarity(C, x, l, u, z, l_box, u_box, z_box, infinity: float = 1e19) -> float:
    """Largest |multiplier x slack| of the rows and the box (ProxQP's signs: z > 0 on an
    active upper bound, < 0 on a lower one; a multiplier on an infinite bound counts in full;
    NaN if any entry is NaN)."""
    value, multiplier = np.concatenate((C @ x, x)), np.concatenate((z, z_box))
    lower, upper = np.concatenate((l, l_box)), np.concatenate((u, u_box))
    upper_gap = np.where(upper >= infinity, 1.0, upper - value)
    lower_gap = np.where(lower <= -infinity, 1.0, value - lower)
    return float(np.max(np.abs(np.concatenate((np.maximum(multiplier, 0) * upper_gap,
                                               np.minimum(multiplier, 0) * lower_gap)))))


def _check_finite(**arrays) -> None:
    """Raise a SolverError naming the first array with NaN/inf entries (NaN only for the
    bounds l, u, l_box, u_box, which may be +-inf)."""
    for name, value in arrays.items():
        bound = name in ("l", "u", "l_box", "u_box")
        bad = np.isnan(value) if bound else ~np.isfinite(value)
        if bad.any():
            raise SolverError(f"non-finite QP data: {name} has {np.count_nonzero(bad)} "
                              f"{'NaN' if bound else 'NaN/inf'} entries")


@dataclasses.dataclass(frozen=True)
class QpProblem:
    """min 1/2 x'Hx + g'x  s.t.  l <= C x <= u,  l_box <= x <= u_box (+-1e20: no bound)."""

    H: np.ndarray
    g: np.ndarray
    C: np.ndarray
    l: np.ndarray
    u: np.ndarray
    l_box: np.ndarray
    u_box: np.ndarray

    @property
    def n(self) -> int:
        return self.g.size

    @property
    def n_in(self) -> int:
        return self.u.size

    def arrays(self) -> tuple[np.ndarray, ...]:
        return self.H, self.g, self.C, self.l, self.u, self.l_box, self.u_box


@dataclasses.dataclass(frozen=True)
class QpSolution:
    """Result of one QP: primal x, inequality multipliers z, box multipliers, status."""

    x: np.ndarray
    z: np.ndarray
    z_box: np.ndarray
    solved: bool
    status: str
    iterations: int
    solves: int = 1  # engine solves it took (a failed warm start is solved again cold)


class QpWorkspace:
    """min 1/2 x'Hx + g'x  s.t.  l <= C x <= u,  l_box <= x <= u_box  (ProxQP dense, H diagonal).

    Args:
        n: number of variables; n_in: number of inequality rows.
        eps_abs: absolute tolerance (ProxSuite's default 1e-3 is too lax; we set it).
        max_iter: iteration cap of ProxQP; max_iter_in: cap on its inner iterations.
        eps_primal_inf: tolerance of its primal infeasibility certificate.
        diagonal_hessian: H is diagonal (ProxQP then reads only its diagonal; faster).
    """

    def __init__(self, n: int, n_in: int, eps_abs: float = 1e-8, eps_rel: float = 0.0,
                 max_iter: int = 300, diagonal_hessian: bool = False, max_iter_in: int = 1500,
                 eps_primal_inf: float = 1e-12) -> None:
        self.n, self.n_in = n, n_in
        dense = proxsuite.proxqp.dense
        hessian = dense.HessianType.Diagonal if diagonal_hessian else dense.HessianType.Dense
        self._qp = dense.QP(n, 0, n_in, True, hessian)
        self._qp.settings.eps_abs = eps_abs
        self._qp.settings.eps_rel = eps_rel
        self._qp.settings.max_iter = max_iter
        self._qp.settings.max_iter_in = max_iter_in
        self._qp.settings.verbose = False
        # Our QPs are feasible by construction (every row has a slack); ProxQP's
        # infeasibility certificate misfires on them at its default 1e-4, so demand more.
        self._qp.settings.eps_primal_inf = eps_primal_inf
        self._qp.settings.eps_dual_inf = 1e-12
        self._initialised = False
        self.complementarity_tolerance = 1e2 * eps_abs

    def solve_problem(self, problem: QpProblem, warm_start: bool = True) -> QpSolution:
        """Solve a QpProblem (the backend interface)."""
        return self.solve(*problem.arrays(), warm_start=warm_start)

    def solve(self, H, g, C, l, u, l_box, u_box, warm_start: bool = True) -> QpSolution:
        """Solve (first call: init; later: update + warm start from the last result)."""
        if H.shape != (self.n, self.n) or C.shape != (self.n_in, self.n):
            raise SolverError(f"QP of size ({self.n}, {self.n_in}) given H {H.shape}, C {C.shape}")
        qp = self._qp
        H, g, C, l, u, l_box, u_box = (np.asarray(x, dtype=float) for x in (H, g, C, l, u, l_box, u_box))
        # ProxQP does not check: on a NaN it runs to max_iter x max_iter_in inner
        # iterations and returns NaN. Bounds may be +-inf, not NaN.
        # (one sum per kind first: finite data sum to a finite number, bounds without NaN to
        # a number; only otherwise the arrays are searched, for the message)
        with np.errstate(invalid="ignore", over="ignore"):  # (inf - inf: searched below)
            plausible = np.isfinite(H.sum() + g.sum() + C.sum()) and not np.isnan(l.sum() + u.sum() + l_box.sum()
                                                                                 + u_box.sum())
        if not plausible:
            _check_finite(H=H, g=g, C=C, l=l, u=u, l_box=l_box, u_box=u_box)
        guess = proxsuite.proxqp.InitialGuess
        with _one_openmp_thread():
            try:  # never leak the engine's exception types
                warm = warm_start and self._initialised
                if not self._initialised:  # a warm start needs a previous result: none yet
                    qp.settings.initial_guess = guess.NO_INITIAL_GUESS
                    qp.init(H, g, None, None, C, l, u, l_box, u_box)
                    self._initialised = True
                else:  # the guess must be set before update(), which acts on it
                    qp.settings.initial_guess = (guess.WARM_START_WITH_PREVIOUS_RESULT if warm_start
                                                 else guess.NO_INITIAL_GUESS)
                    qp.update(H, g, None, None, C, l, u, l_box, u_box, update_preconditioner=True)
                qp.solve()
                solves = 1
                # One cold retry when a warm start fails, or "succeeds" off the optimum:
                # warm-started from a neighbouring QP's primal-dual point, ProxQP (0.8) can
                # stop with stationarity met but complementarity far from zero, off the
                # cold answer.
                results = qp.results
                if warm and (results.info.status != proxsuite.proxqp.PROXQP_SOLVED or not complementarity(
                        C, results.x, l, u, results.z[:self.n_in], l_box, u_box, results.z[self.n_in:])
                        <= self.complementarity_tolerance):  # (a NaN retries too)
                    # a fresh init: after a failed solve ProxQP's proximal parameters are spent
                    # (a plain cold solve() of the same workspace can take far more
                    # iterations than a new one needs)
                    qp.settings.initial_guess = guess.NO_INITIAL_GUESS
                    qp.init(H, g, None, None, C, l, u, l_box, u_box)
                    qp.solve()
                    solves = 2
            except Exception as error:
                raise SolverError(f"ProxQP raised: {error}") from None
        results = qp.results
        info, x, z = results.info, results.x.copy(), results.z
        solved = info.status == proxsuite.proxqp.PROXQP_SOLVED and np.isfinite(x).all()
        return QpSolution(x, z[: self.n_in].copy(), z[self.n_in:].copy(), bool(solved), info.status.name,
                          int(info.iter), solves)


#: QP backends by name; ``biped5.qp_backends`` adds the optional ones it can import.
BACKENDS: dict[str, type] = {"proxqp": QpWorkspace}
