"""Robustness (issue #6): bit-identical reruns, injected solver faults, interrupted runs and
bad input at every public entry.

Closed-loop runs are short (0.2 s of walking) except the determinism
checks (0.5 s, in this process and in a fresh one).
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import biped5
from biped5 import NmpcConfig, WalkConfig, load_config, run_walk
from biped5 import qp as qp_module
from biped5.cli import main
from biped5.controller import NmpcController
from biped5.errors import ConfigError, ModelError, SolverError
from biped5.log import LogRecorder, WalkLog
from biped5.model import default_urdf_path, double_support_posture, load_model
from biped5.nmpc import HorizonProblem
from biped5.plant import Plant, PlantConfig, Push
from biped5.prediction import Predictor
from biped5.qp import QpSolution, QpWorkspace
from biped5.sqp import SolveStatus, SqpSettings
from biped5.state import Phase, PlantState

#: Log arrays that are wall-clock measurements, hence never equal between two runs.
TIMINGS = {"nmpc_ms"}
SHORT = 0.2  # [s] of walking for the fault-injection runs
# The fallback (the shifted previous plan) is not contact-aware: with every 4th QP made to
# fail, the physical plant may end the run by a cone violation (e.g. the rear foot
# slipping), which would hide what these tests check, the accounting of the failures. They
# run on the ideal plant.
FAULT_RUN = dict(duration=SHORT, plant=PlantConfig(contact="ideal"))


def log_digest(log: WalkLog) -> str:
    """SHA-256 of every non-timing array of a log (names, dtypes, shapes and bytes)."""
    digest = hashlib.sha256()
    for name in sorted(set(log.arrays) - TIMINGS):
        array = np.ascontiguousarray(log.arrays[name])
        digest.update(f"{name}:{array.dtype.str}:{array.shape}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


# ==================================================================== determinism
@pytest.fixture(scope="module")
def twice():
    """(log, summary) of the same config run twice in this process. The first run's
    controller is dropped before the second starts, as in a script: freeing its QP
    workspaces raises glibc's mmap threshold, so the second run's large blocks (ProxQP's
    LDLT storage) come from the heap at other alignments. That is what made the second
    of two runs differ before biped5.qp loaded the portable build (choice C19)."""
    runs = []
    for _ in range(2):
        result = run_walk(WalkConfig(duration=0.5))
        runs.append((result.log, result.summary))
        del result
    return runs


def test_the_portable_proxsuite_build_is_loaded():
    """ProxSuite's AVX2/AVX-512 builds round differently depending on where malloc puts the
    LDLT factor (see biped5.qp._import_proxsuite); the portable build does not."""
    assert qp_module.DETERMINISTIC
    assert qp_module.proxsuite._submodule.__name__.rsplit(".", 1)[-1] == "proxsuite_pywrap"


def test_a_solve_leaves_the_openmp_thread_count_as_it_was():
    runtime = qp_module._OPENMP
    if runtime is None:
        pytest.skip("no OpenMP runtime loaded")
    before = runtime.omp_get_max_threads()
    try:
        runtime.omp_set_num_threads(3)
        n, n_in = 4, 2
        solution = QpWorkspace(n, n_in).solve(np.eye(n), np.ones(n), np.ones((n_in, n)), np.full(n_in, -1e20),
                                              np.ones(n_in), -np.ones(n), np.ones(n))
        assert solution.solved
        assert runtime.omp_get_max_threads() == 3
    finally:
        runtime.omp_set_num_threads(before)


@pytest.mark.slow
def test_same_config_twice_in_one_process_gives_identical_logs(twice):
    (first, first_summary), (second, second_summary) = twice
    assert first.arrays.keys() == second.arrays.keys()
    for name in sorted(set(first.arrays) - TIMINGS):
        a, b = first.arrays[name], second.arrays[name]
        assert a.dtype == b.dtype and a.shape == b.shape, name
        assert np.array_equal(a, b), f"log array '{name}' differs between two runs"
    without_timing = [{k: v for k, v in s.items() if k != "nmpc_ms"} for s in (first_summary, second_summary)]
    assert without_timing[0] == without_timing[1]
    assert first_summary["nmpc_solves"] > 20 and len(first.events("liftoff")) == 1  # into SSP


@pytest.mark.slow
def test_same_config_in_a_fresh_process_gives_identical_logs(twice):
    """Another interpreter, another hash seed and another OMP_NUM_THREADS: same bytes."""
    script = ("import sys; sys.path.insert(0, sys.argv[1]); import test_robustness as t; "
              "from biped5 import WalkConfig, run_walk; "
              "print(t.log_digest(run_walk(WalkConfig(duration=0.5)).log))")
    root = Path(biped5.__file__).resolve().parent.parent
    env = dict(os.environ, PYTHONHASHSEED="12345", OMP_NUM_THREADS="3",
               PYTHONPATH=os.pathsep.join([str(root)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]))
    out = subprocess.run([sys.executable, "-c", script, str(Path(__file__).resolve().parent)],
                         env=env, capture_output=True, text=True, timeout=600, check=True)
    assert out.stdout.strip().splitlines()[-1] == log_digest(twice[0][0])


# ======================================================================== faults
def every(k: int):
    """A predicate true on calls k, 2k, 3k, ... of the function it is asked about."""
    counter = itertools.count(1)
    return lambda: next(counter) % k == 0


def assert_failures_reported(result, expected: int | None = None, message: str = "") -> int:
    """The run went on to the end; its failed solves (no plan: the shifted one applied) and
    stopped ones (the last accepted iterate applied) are counted the same way everywhere.
    Returns the number of solves a failure ended, either way."""
    log, summary, controller = result.log, result.summary, result.controller
    assert not summary["fell"], summary["fall_reason"]
    assert log.t[-1] == pytest.approx(SHORT - 1e-3)  # the whole run, no early stop
    assert np.all(np.isfinite(log.torque))
    failed = [r for r in controller.reports if r.status == SolveStatus.FAILED]
    stopped = [r for r in controller.reports if r.status == SolveStatus.STOPPED]
    assert controller.failures == len(failed) and len(failed) + len(stopped) >= 1
    assert summary["qp_failures"] == controller.failures
    assert summary["nmpc_status_counts"]["failed"] == controller.failures
    assert summary["nmpc_status_counts"]["stopped"] == len(stopped)
    assert int(np.sum(log.nmpc_status == SolveStatus.FAILED)) == controller.failures
    assert int(np.sum(log.nmpc_status == SolveStatus.STOPPED)) == len(stopped)
    assert summary["nmpc_solves"] == len(controller.reports)
    # every failure is the injected kind, or (rarely) a QP the solver could not finish
    ended = failed + stopped
    assert any(message in r.message for r in ended), [r.message for r in ended]
    assert all(message in r.message or r.message.startswith("QP ") for r in ended), [r.message for r in ended]
    if expected is not None:
        assert len(ended) == expected
    return len(ended)


def inject_qp_faults(monkeypatch, fault):
    """Make every 4th QpWorkspace.solve call fail in the given way; returns the count."""
    original = QpWorkspace.solve
    due = every(4)
    injected = []

    def solve(self, *args, **kwargs):
        if not due():
            return original(self, *args, **kwargs)
        injected.append(1)
        if fault == "raise":
            raise SolverError("injected QP fault")
        return QpSolution(np.zeros(self.n), np.zeros(self.n_in), np.zeros(self.n), False,
                          "PROXQP_MAX_ITER_REACHED", 1000)

    monkeypatch.setattr(QpWorkspace, "solve", solve)
    return injected


@pytest.mark.slow
def test_unsolved_qps_fall_back_and_are_counted(monkeypatch):
    injected = inject_qp_faults(monkeypatch, "unsolved")
    result = run_walk(WalkConfig(**FAULT_RUN))
    # a failed hard QP is retried in its elastic form, and a failed elastic QP ends its SQP
    # solve at once: at most one failed solve per injection
    assert 1 <= assert_failures_reported(result, None, "PROXQP_MAX_ITER_REACHED") <= len(injected)


@pytest.mark.slow
def test_raising_qps_fall_back_and_the_cli_summary_reports_them(monkeypatch, tmp_path, capsys):
    injected = inject_qp_faults(monkeypatch, "raise")
    summary_path = tmp_path / "summary.json"
    assert main(["walk", "--duration", str(SHORT), "--contact", "ideal", "--quiet", "--summary-json",
                 str(summary_path)]) == 0
    summary = json.loads(summary_path.read_text())
    ended = summary["nmpc_status_counts"]["failed"] + summary["nmpc_status_counts"]["stopped"]
    assert ended == len(injected) >= 1  # each raise ends its solve: with no plan or at its last iterate
    assert summary["nmpc_status_counts"]["failed"] == summary["qp_failures"]
    assert f"failed solves {summary['qp_failures']}" in capsys.readouterr().out


def nan_problem_jacobians(monkeypatch):
    original = HorizonProblem.evaluate
    due = every(3)

    def evaluate(self, U, derivatives=True):
        ev = original(self, U, derivatives)
        if derivatives and due():
            ev = dataclasses.replace(ev, abs_jac=np.full_like(ev.abs_jac, np.nan),
                                     constraint_jac=np.full_like(ev.constraint_jac, np.nan))
        return ev

    monkeypatch.setattr(HorizonProblem, "evaluate", evaluate)


def nan_rollout_sensitivities(monkeypatch):
    original = Predictor.rollout
    due = every(3)

    def rollout(self, *args, **kwargs):
        result = original(self, *args, **kwargs)
        if result.dq_dU is not None and due():
            result = dataclasses.replace(result, dq_dU=np.full_like(result.dq_dU, np.nan))
        return result

    monkeypatch.setattr(Predictor, "rollout", rollout)


@pytest.mark.slow
@pytest.mark.parametrize("inject", [nan_problem_jacobians, nan_rollout_sensitivities])
def test_nan_sensitivities_fall_back_quickly(monkeypatch, inject):
    """NaN never reaches ProxQP (which would spin on it for a long time instead of failing)."""
    inject(monkeypatch)
    original = QpWorkspace.solve
    proxqp_inputs = []

    def spy(self, *args, **kwargs):
        if all(np.all(~np.isnan(np.asarray(a, float))) for a in args):
            proxqp_inputs.append(True)
        return original(self, *args, **kwargs)

    monkeypatch.setattr(QpWorkspace, "solve", spy)
    start = time.perf_counter()
    result = run_walk(WalkConfig(**FAULT_RUN))
    assert time.perf_counter() - start < 60
    assert_failures_reported(result, message="non-finite")
    assert proxqp_inputs  # the clean QPs were still solved


@pytest.mark.parametrize("name", ["H", "g", "C", "l", "u_box"])
def test_qp_rejects_nan_data_at_once(name):
    n, n_in = 6, 4
    data = dict(H=np.eye(n), g=np.ones(n), C=np.ones((n_in, n)), l=np.full(n_in, -np.inf),
                u=np.ones(n_in), l_box=-np.ones(n), u_box=np.full(n, np.inf))
    workspace = QpWorkspace(n, n_in)
    assert workspace.solve(**data).solved  # infinite bounds are fine
    data[name] = data[name].copy()
    data[name].flat[1] = np.nan
    start = time.perf_counter()
    with pytest.raises(SolverError, match=f"non-finite QP data: {name} "):
        workspace.solve(**data)
    assert time.perf_counter() - start < 0.1


def test_qp_rejects_infinite_matrix_entries():
    n, n_in = 3, 1
    with pytest.raises(SolverError, match="non-finite QP data: C"):
        QpWorkspace(n, n_in).solve(np.eye(n), np.ones(n), np.array([[1.0, np.inf, 0.0]]), np.zeros(1),
                                   np.ones(1), -np.ones(n), np.ones(n))


# ------------------------------------------------------------- falls and interrupts
def patch_controller(monkeypatch, after: int, then):
    """NmpcController.__call__ behaves normally ``after`` times, then calls ``then``."""
    original = NmpcController.__call__
    calls = itertools.count(1)

    def call(self, t, state):
        if next(calls) <= after:
            return original(self, t, state)
        return then(self, t, state)

    monkeypatch.setattr(NmpcController, "__call__", call)


def raise_(error):
    def then(*args):
        raise error
    return then


@pytest.mark.slow
def test_a_fall_is_a_result_with_its_log_and_summary(monkeypatch):
    patch_controller(monkeypatch, 2, lambda self, t, state: np.zeros(5))  # then limp
    result = run_walk(WalkConfig(duration=1.5))
    summary, log = result.summary, result.log
    assert summary["fell"] and 0.04 < summary["fall_time"] < 1.5
    assert any(word in summary["fall_reason"] for word in ("hip height", "support area", "foot", "stalled"))
    assert log.t[-1] == pytest.approx(summary["fall_time"])
    assert log.events("fall") == pytest.approx([summary["fall_time"]])
    assert summary["nmpc_solves"] == 2 and log.meta["fell"]
    json.dumps(summary)  # still JSON-able


def dsp_start():
    biped = load_model()
    q = double_support_posture(-0.15, 0.70, 0.3)
    anchor = biped.kinematics(q, np.zeros(5)).swing_ankle
    return biped, PlantState(0.0, Phase.DSP, q, np.zeros(5), 0.0, anchor, 0)


def test_simulate_keeps_the_samples_when_the_controller_raises():
    biped, state = dsp_start()
    calls = itertools.count(1)

    def controller(t, state):
        if next(calls) == 4:
            raise RuntimeError("controller bug")
        return np.zeros(5)

    recorder = LogRecorder()
    with pytest.raises(RuntimeError, match="controller bug"):
        Plant(biped).simulate(controller, state, 1.0, 0.02, recorder=recorder)
    log = recorder.finish()
    assert log.n_samples == 3 * 20  # three control periods of 1 ms samples
    np.testing.assert_allclose(log.t, np.arange(60) * 1e-3, atol=1e-12)


def test_simulate_keeps_the_samples_on_keyboard_interrupt_from_progress():
    biped, state = dsp_start()

    def progress(t):
        if t >= 0.05 - 1e-9:
            raise KeyboardInterrupt

    recorder = LogRecorder()
    with pytest.raises(KeyboardInterrupt):
        Plant(biped).simulate(lambda t, s: np.zeros(5), state, 1.0, recorder=recorder, progress=progress)
    log = recorder.finish()
    assert log.n_samples == 50 and log.t[-1] == pytest.approx(0.049)


@pytest.mark.slow
@pytest.mark.parametrize("error", [RuntimeError("callback failed"), KeyboardInterrupt()])
def test_run_walk_attaches_the_partial_result(monkeypatch, error):
    patch_controller(monkeypatch, 3, raise_(error))
    with pytest.raises(type(error)) as info:
        run_walk(WalkConfig(duration=1.0))
    partial = info.value.partial_result
    assert partial.log.n_samples == 3 * 20  # three control periods before the fourth call
    assert partial.summary["nmpc_solves"] == 3 == len(partial.controller.reports)
    assert partial.summary["duration"] == pytest.approx(0.059)
    assert type(error).__name__ in partial.log.meta["interrupted"]
    assert partial.log.meta["fell"] is False


@pytest.mark.slow
def test_cli_ctrl_c_saves_partial_outputs_in_one_line_and_exits_130(monkeypatch, tmp_path, capsys):
    patch_controller(monkeypatch, 3, raise_(KeyboardInterrupt()))
    log_path, summary_path = tmp_path / "out" / "log.npz", tmp_path / "out" / "summary.json"
    code = main(["walk", "--duration", "1", "--log", str(log_path), "--summary-json", str(summary_path), "--quiet"])
    err = capsys.readouterr().err
    assert code == 130 and err.count("\n") == 1 and "interrupted at t = 0.059 s; partial outputs written" in err
    summary = json.loads(summary_path.read_text())
    assert summary["nmpc_solves"] == 3 and summary["fell"] is False
    assert summary["interrupted"] is True and summary["stop_time"] == pytest.approx(0.059)
    log = WalkLog.load(log_path)
    assert log.n_samples == 60 and "KeyboardInterrupt" in log.meta["interrupted"]


@pytest.fixture
def python_sigint():
    """SIGINT with Python's own handler for the test (a background job may start with it ignored)."""
    import signal

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield signal.SIGINT
    signal.signal(signal.SIGINT, previous)


def test_a_sigint_is_raised_at_the_check_a_second_at_once_and_the_handler_restored(python_sigint):
    import signal

    from biped5.interrupt import interrupt_between_steps

    with interrupt_between_steps() as interrupt:
        os.kill(os.getpid(), python_sigint)
        time.sleep(0.01)  # the handler has run: noted, nothing raised
        assert interrupt.pending
        with pytest.raises(KeyboardInterrupt):
            interrupt.check()
        interrupt.check()  # once only
        os.kill(os.getpid(), python_sigint)
        time.sleep(0.01)
        with pytest.raises(KeyboardInterrupt):  # a second Ctrl-C before a check: at once
            os.kill(os.getpid(), python_sigint)
            time.sleep(0.01)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    with pytest.raises(KeyboardInterrupt):  # one after the last check: when the block ends
        with interrupt_between_steps():
            os.kill(os.getpid(), python_sigint)
            time.sleep(0.01)


def test_a_sigint_outside_the_main_thread_or_under_another_handler_is_left_alone(python_sigint):
    import signal
    import threading

    from biped5.interrupt import interrupt_between_steps

    seen = []
    thread = threading.Thread(target=lambda: seen.append(interrupt_between_steps().__enter__().pending is False
                                                         and signal.getsignal(signal.SIGINT)))
    thread.start()
    thread.join()
    assert seen == [signal.default_int_handler]
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    with interrupt_between_steps() as interrupt:
        os.kill(os.getpid(), python_sigint)
        time.sleep(0.01)
        interrupt.check()  # ignored, as the user asked
    assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN


@pytest.mark.slow
def test_a_ctrl_c_that_a_library_swallows_still_stops_the_walk_at_the_next_step(monkeypatch, python_sigint):
    """Python's handler raises wherever the interpreter checks, also inside a call that
    clears the errors it sees; the run's handler only notes it, the loop raises it."""
    def swallowing_library(self, t, state):
        os.kill(os.getpid(), python_sigint)
        try:
            time.sleep(0.01)  # the signal is handled in here
        except KeyboardInterrupt:
            pass
        return np.zeros(5)

    patch_controller(monkeypatch, 3, swallowing_library)
    with pytest.raises(KeyboardInterrupt) as info:
        run_walk(WalkConfig(duration=1.0))
    log = info.value.partial_result.log
    assert log.n_samples == 3 * 20 + 1 and log.t[-1] == pytest.approx(0.060)  # the step the torque was for


# ===================================================================== bad input
@pytest.mark.parametrize("make, message", [
    (lambda: NmpcConfig(dt=0.2), r"dt must be in \(0, 0.1\] s"),
    (lambda: NmpcConfig(dt=math.nan), r"dt must be a finite number > 0"),
    (lambda: NmpcConfig(dt=math.inf), r"dt must be a finite number > 0"),
    (lambda: NmpcConfig(n_c=0), r"n_c must be an integer in \[1, 200\]"),
    (lambda: NmpcConfig(n_p=201), r"n_p must be an integer in \[1, 200\]"),
    (lambda: NmpcConfig(n_p=10.0), r"n_p must be an integer in \[1, 200\]"),
    (lambda: NmpcConfig(substeps=0), r"substeps must be an integer in \[1, 200\]"),
    (lambda: NmpcConfig(n_c=4, n_p=3), r"n_c \(4\) must be <= n_p \(3\)"),
    (lambda: NmpcConfig(w2_dsp=math.inf), r"w2_dsp must be finite"),
    (lambda: NmpcConfig(w11=-math.inf), r"w11 must be finite"),
    (lambda: NmpcConfig(w32="100"), r"w32 must be finite"),
    (lambda: NmpcConfig(mode="Adaptive"), r"mode must be 'adaptive' or 'fixed', got 'Adaptive'"),
    (lambda: NmpcConfig(mode=None), r"mode must be 'adaptive' or 'fixed'"),
    (lambda: NmpcConfig(balance="Dynamic"), r"balance must be 'static' or 'dynamic', got 'Dynamic'"),
    (lambda: WalkConfig(nmpc=NmpcConfig(balance="dynamic"), plant=PlantConfig(contact="ideal")),
     r"balance 'dynamic' needs contact 'physical' \(the plant's\), got contact 'ideal'"),
    (lambda: NmpcConfig(hip_backoff=0.03), r"hip_backoff must be in \[0, \(hip_max - hip_min\) / 2\) m, got 0.03"),
    (lambda: NmpcConfig(desired_speed=0.0), r"desired_speed must be in \(0, 1\] m/s"),
    (lambda: NmpcConfig(desired_speed=1.2), r"desired_speed must be in \(0, 1\] m/s"),
    (lambda: NmpcConfig(torque_limit=-1.0), r"torque_limit must be a finite number > 0"),
    (lambda: NmpcConfig(constraint_penalty=math.inf), r"constraint_penalty must be a finite number > 0"),
    (lambda: NmpcConfig(knee_min=math.nan), r"0 < knee_min < knee_max"),
    (lambda: NmpcConfig(hip_min=0.75), r"0 < hip_min < hip_max"),
    (lambda: WalkConfig(nmpc=NmpcConfig(fixed_w22_com_x=0.2)), r"fixed_w22_com_x must be in \[0, 0.15\] m .*, got 0.2"),
    (lambda: NmpcConfig(fixed_w22_com_x=math.nan), r"fixed_w22_com_x must be a finite number >= 0 m"),
    (lambda: WalkConfig(nmpc=NmpcConfig(cop_margin=0.1), plant=PlantConfig(foot_length=0.1)),
     r"cop_margin must be in \[0, 0.05\) m \(half the plant's foot_length\)"),
    (lambda: WalkConfig(nmpc=NmpcConfig(friction_margin=0.5), plant=PlantConfig(friction_coefficient=0.4)),
     r"friction_margin must be in \[0, 0.4\)"),
    (lambda: NmpcConfig(push_margin_every_move=1), r"push_margin_every_move must be true or false, got 1"),
    (lambda: NmpcConfig(push_margin_price=-1.0), r"push_margin_price must be a finite number >= 0 per N m"),
    (lambda: NmpcConfig(push_margin_relaxed=1.0), r"push_margin_relaxed must be in \[0, 1\), got 1.0"),
    (lambda: NmpcConfig(pass_grace=-0.01), r"pass_grace must be in \[0, 0.5\] s, got -0.01"),
    (lambda: NmpcConfig(solve_at_pass=1), r"solve_at_pass must be true or false, got 1"),
    (lambda: NmpcConfig(n_p=True, n_c=1), r"n_p must be an integer"),
    (lambda: NmpcConfig(rear_force_min=math.nan), r"rear_force_min"),
    (lambda: NmpcConfig(rear_force_min=-5.0), r"rear_force_min"),
    (lambda: SqpSettings(max_iterations=0), r"max_iterations must be an integer in \[1, 1000\]"),
    (lambda: SqpSettings(max_iterations=2.0), r"max_iterations must be an integer in \[1, 1000\]"),
    (lambda: SqpSettings(tolerance=0.0), r"tolerance must be a finite number > 0"),
    (lambda: SqpSettings(step_tolerance=math.nan), r"step_tolerance must be a finite number > 0"),
    (lambda: SqpSettings(proximal=-1.0), r"proximal must be a finite number > 0"),
    (lambda: SqpSettings(trust_radius=math.inf), r"trust_radius must be a finite number > 0"),
    (lambda: SqpSettings(qp_eps_abs=-1e-7), r"qp_eps_abs must be a finite number > 0"),
    (lambda: SqpSettings(max_iterations=True), r"max_iterations must be an integer"),
    (lambda: SqpSettings(tolerance="1e-6"), r"tolerance must be a finite number > 0"),
    (lambda: SqpSettings(armijo=math.nan), r"armijo"),
    (lambda: SqpSettings(armijo=1.5), r"armijo"),
    (lambda: SqpSettings(working_rows=0), r"working_rows"),
    (lambda: SqpSettings(working_rows=-5), r"working_rows"),
    (lambda: SqpSettings(rti="no"), r"rti"),
    (lambda: PlantConfig(event_tolerance=0.0), r"event_tolerance \[s\] must be a finite number in \(0, 0.001\]"),
    (lambda: PlantConfig(event_tolerance=0.01), r"event_tolerance \[s\] must be a finite number in \(0, 0.001\]"),
    (lambda: PlantConfig(step=math.inf), r"plant step \[s\] must be a finite number in \(0, 0.01\]"),
    (lambda: PlantConfig(liftoff_offset=-0.1), r"liftoff_offset must be in \[0, 0.15\) m"),
    (lambda: PlantConfig(fall_margin=math.nan), r"fall_margin \[m\] must be a finite number"),
    (lambda: PlantConfig(fall_hip_height=-1.0), r"fall_hip_height \[m\] must be a finite number"),
    (lambda: PlantConfig(baumgarte=biped5.dynamics.Baumgarte(math.nan, 20.0)), r"baumgarte"),
    (lambda: PlantConfig(baumgarte={"alpha": 5.0}), r"baumgarte"),
    (lambda: WalkConfig(duration=-1.0), r"duration \[s\] must be a finite number in \(0, 3600.0\]"),
    (lambda: WalkConfig(duration=0.0), r"duration \[s\] must be a finite number in \(0, 3600.0\]"),
    (lambda: WalkConfig(duration=math.inf), r"duration \[s\] must be a finite number in \(0, 3600.0\]"),
    (lambda: WalkConfig(duration=7200.0), r"duration \[s\] must be a finite number in \(0, 3600.0\]"),
    (lambda: WalkConfig(push_torque=math.nan), r"push_torque must be finite in \[-5000, 5000\] N m"),
    (lambda: WalkConfig(push_torque=1e4), r"push_torque must be finite in \[-5000, 5000\] N m"),
    (lambda: WalkConfig(push_force=math.inf), r"push_force must be finite in \[-20000, 20000\] N"),
    (lambda: WalkConfig(push_point="head"), r"push_point must be one of torso, hip, got 'head'"),
    (lambda: Push(0.0, 0.1, force=math.nan), r"push force must be a finite number"),
    (lambda: WalkConfig(push_torque=400.0, push_duration=-0.2), r"push_duration \[s\] must be a finite number in \(0"),
    (lambda: WalkConfig(push_torque=400.0, push_duration=0.0), r"push_duration \[s\] must be a finite number in \(0"),
    (lambda: WalkConfig(push_torque=400.0, push_start=-1.0), r"push_start must be >= 0 s"),
    (lambda: WalkConfig(hip_height=0.9), r"hip_height must be in \[0.3, 0.82\] m"),
    (lambda: WalkConfig(feet_apart=-0.1), r"feet_apart must be in \[0.0, 0.8\] m"),
    (lambda: WalkConfig(hip_x=math.nan), r"hip_x must be in \[-0.8, 0.4\] m"),
    (lambda: WalkConfig(push_torque="400"), r"push_torque"),
    (lambda: WalkConfig(push_duration=-0.2), r"push_duration"),
    (lambda: WalkConfig(urdf=5), r"urdf"),
    (lambda: WalkConfig(nmpc={"mode": "fixed"}), r"nmpc"),
])
def test_config_entries_name_the_field_and_its_range(make, message):
    with pytest.raises(ConfigError, match=message):
        make()


@pytest.fixture
def toml(tmp_path):
    def write(text: str | bytes) -> Path:
        path = tmp_path / "walk.toml"
        if isinstance(text, bytes):
            path.write_bytes(text)
        else:
            path.write_text(text)
        return path
    return write


@pytest.mark.parametrize("text, message", [
    ("durration = 1.0\n", r"unknown key 'durration' in .*walk.toml \(did you mean 'duration'\?\); allowed: \["),
    ("[nmcp]\nmode = 'fixed'\n", r"unknown key 'nmcp' .*\(did you mean 'nmpc'\?\)"),
    ("[sqp]\nmax_iteration = 3\n", r"unknown key 'max_iteration' in \[sqp\] .*\(did you mean 'max_iterations'\?\)"),
    ("[plant]\nstepp = 0.001\n", r"unknown key 'stepp' in \[plant\] .*\(did you mean 'step'\?\)"),
    ("[nmpc]\nzzz = 1\n", r"unknown key 'zzz' in \[nmpc\] of .*; allowed: \[.*'constraint_penalty'"),
    ("[nmpc]\nn_p = 'ten'\n", r"n_p must be an integer in \[1, 200\], got 'ten'"),
    ("[nmpc]\nmode = 'clever'\n", r"mode must be 'adaptive' or 'fixed'"),
    ("[sqp]\nmax_iterations = 0\n", r"max_iterations must be an integer in \[1, 1000\]"),
    ("[plant]\nstep = -0.001\n", r"plant step \[s\] must be a finite number in \(0, 0.01\]"),
    ("duration = -3.0\n", r"duration \[s\] must be a finite number in \(0, 3600.0\]"),
    ("push_torque = 400.0\npush_duration = -0.2\n", r"push_duration"),
    ("duration = 1.0\n[nmpc\n", r"walk.toml: malformed TOML"),
    ("duration = 'three'\n", r"duration \[s\] must be a finite number"),
    ("plant = 3\n", r"\[plant\]"),
    ("[plant.baumgarte]\nalfa = 5.0\n", r"unknown key 'alfa' .*\(did you mean 'alpha'\?\)"),
    ("[plant.baumgarte]\nalpha = nan\n", r"baumgarte.alpha must be a finite number"),
    ("urdf = 5\n", r"urdf"),
    (b"duration = 1.0 # \xff\n", r"walk.toml"),
])
def test_toml_config_rejects_bad_keys_and_values(toml, text, message):
    with pytest.raises(ConfigError, match=message):
        load_config(toml(text))


def test_toml_config_missing_file_and_misspelt_override(toml, tmp_path):
    with pytest.raises(ConfigError, match="config file not found: .*nope.toml"):
        load_config(tmp_path / "nope.toml")
    with pytest.raises(ConfigError, match="config file not found"):
        load_config(tmp_path)  # a directory
    with pytest.raises(ConfigError, match=r"did you mean 'duration'"):
        load_config(toml("push_torque = 0.0\n"), durration=2.0)


@pytest.mark.parametrize("edit, message", [
    (None, r"URDF file not found: .*robot.urdf"),
    (lambda text: text[:2000], r"robot.urdf: malformed URDF"),
    (lambda text: text.replace('name="stance_knee"', 'name="left_knee"'), r"joints must be .*left_knee"),
])
def test_run_walk_with_a_bad_urdf_raises_model_error(tmp_path, edit, message):
    path = tmp_path / "robot.urdf"
    if edit is not None:
        path.write_text(edit(default_urdf_path().read_text()))
    with pytest.raises(ModelError, match=message):
        run_walk(WalkConfig(duration=0.1, urdf=str(path)))


@pytest.mark.parametrize("argv, field", [
    (["--push-torque", "400", "--push-start", "-1"], "--push-start must be >= 0 s"),
    (["--push-torque", "nan"], "--push-torque must be finite"),
    (["--push-torque", "1e5"], "--push-torque must be finite in [-5000, 5000] N m"),
    (["--horizon", "201"], "--horizon must be an integer in [1, 200]"),
    (["--control-horizon", "0"], "--control-horizon must be an integer in [1, 200]"),
    (["--horizon", "3", "--control-horizon", "5"], "--control-horizon (5) must be <= --horizon (3)"),
    (["--speed", "inf"], "--speed must be in (0, 1] m/s"),
    (["--duration", "0"], "--duration [s] must be"),
    (["--duration", "4000"], "--duration [s] must be"),
    (["--mu", "0"], "--mu [-] must be"),
    (["--config", "no/such/file.toml"], "config file not found"),
])
def test_cli_rejects_bad_options_with_exit_code_2(argv, field, capsys):
    assert main(["walk", "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("biped5: error: ") and field in err


def test_cli_names_a_misspelt_config_key(tmp_path, capsys):
    path = tmp_path / "typo.toml"
    path.write_text("[nmpc]\ndesired_sped = 0.2\n")
    assert main(["walk", "--quiet", "--config", str(path)]) == 2
    assert "did you mean 'desired_speed'" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["walk", "--mode", "clever"], "invalid choice: 'clever'"),
    (["walk", "--duration", "three"], "invalid float value: 'three'"),
    (["walk", "--horizon", "2.5"], "invalid int value: '2.5'"),
    (["walk", "--no-such-option"], "unrecognized arguments"),
])
def test_cli_parser_errors_exit_with_code_2(argv, message, capsys):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2
    assert message in capsys.readouterr().err


def test_toml_nested_table_builds_its_dataclass(toml):
    config = load_config(toml("[plant.baumgarte]\nalpha = 5.0\n"))
    assert config.plant.baumgarte == biped5.dynamics.Baumgarte(5.0, 20.0)
