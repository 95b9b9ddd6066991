"""``biped5 bench``: the quick benchmark returns every figure, finite, and the CLI writes it;
the QP replay and the optional backends (DAQP, PIQP: skipped when not installed).

Speed is measured, never asserted: no test here compares a time with a bound.
"""

import json
import math

import numpy as np
import pytest

from biped5.studies import bench
from biped5.cli import main
from biped5.model import double_support_posture
from biped5.state import Phase, PlantState

TIMED = ("sqp_ms", "rti_ms", "slsqp_ms")
OPTIONAL_INSTALLED = sorted(name for name, status in bench.known_qp_backends().items()
                            if status == "installed" and name != "proxqp")


def needs_backend(name: str) -> None:
    """Skip unless the optional QP backend registered (its package imported)."""
    if name not in OPTIONAL_INSTALLED:
        pytest.skip(f"QP backend {name} not installed (pip install {name})")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One quick run through the CLI, replaying the QPs on proxqp and every installed
    optional backend; the dict run_benchmark(quick=True) returned and the JSON the CLI
    wrote (a spy on run_benchmark keeps it to one quick run)."""
    path = tmp_path_factory.mktemp("bench") / "out" / "bench.json"
    calls = []
    original = bench.run_benchmark

    def spy(**kwargs):
        calls.append(kwargs)
        result = original(**kwargs)
        calls.append(result)
        return result

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(bench, "run_benchmark", spy)
        code = main(["bench", "--quick", "--quiet", "--json", str(path), "--qp", "proxqp", *OPTIONAL_INSTALLED])
    assert code == 0
    assert calls[0]["quick"] is True
    assert list(calls[0]["qp_backends"]) == ["proxqp", *OPTIONAL_INSTALLED]
    return calls[1], json.loads(path.read_text())


def positive(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


@pytest.mark.slow
def test_quick_benchmark_has_every_key_finite_and_positive(quick):
    result, _ = quick
    for key in TIMED:
        for stat in ("median", "p95", "p99", "max", "mean"):
            assert positive(result[key][stat]), (key, stat, result[key][stat])
        assert result[key]["median"] <= result[key]["p95"] <= result[key]["p99"] <= result[key]["max"]
    for key in ("speedup_vs_slsqp", "scenario_wall_s", "realtime_factor"):
        assert positive(result[key]), (key, result[key])
    assert math.isclose(result["speedup_vs_slsqp"], result["slsqp_ms"]["median"] / result["sqp_ms"]["median"])
    assert result["recording"]["phases"]["DSP"] > 0 and result["recording"]["phases"]["SSP"] > 0
    assert result["sqp_evaluations"]["median"] >= 1 and result["sqp_iterations"]["median"] >= 1
    scenario = result["scenario"]
    assert positive(scenario["nmpc_ms"]["median"]) and scenario["nmpc_ms"]["n"] == scenario["nmpc_solves"]
    rows = result["horizon_scaling"]
    assert rows and all(positive(r["median_ms"]) for r in rows)
    assert all(sum(r["status_counts"].values()) == r["states"] for r in rows)
    configs = {(r["n_p"], r["n_c"]) for r in rows}
    assert configs == set(bench.horizon_configs(quick=True))
    assert all(n_p < 40 and (n_c == 3 or n_c <= 10) for n_p, n_c in configs)  # quick skips these
    for row in rows:
        assert math.isclose(sum(row["groups"][key] for key in bench.PROFILE_GROUPS), 1.0, rel_tol=1e-9)
        assert math.isclose(sum(row["split"].values()), 1.0, rel_tol=1e-9)
        assert row["qp_solves"] >= 1 and positive(row["ms_per_qp"]) and row["qp_sizes"]
        assert all(n >= 5 * row["n_c"] and m >= 1 for n, m in row["qp_sizes"])


@pytest.mark.slow
def test_quick_benchmark_replays_the_qps_on_every_backend(quick):
    result, _ = quick
    replay = result["qp_replay"]
    assert replay["qps"] >= result["sqp_iterations"]["median"]  # one QP per SQP iteration of every solve
    assert list(replay["backends"]) == ["proxqp_cold", "proxqp_warm", *OPTIONAL_INSTALLED]
    own = replay["in_solver"]["failures"]  # QPs ProxQP found infeasible in the SQP itself
    for name, row in replay["backends"].items():  # ProxQP again where it did; another engine may solve them
        assert row["failures"] == own if name.startswith("proxqp") else row["failures"] <= own, name
        for stat in ("median", "p95", "p99", "max"):
            assert positive(row["solve_ms"][stat]), (name, stat)
        assert row["solve_ms"]["n"] == replay["qps"]
        assert row["iterations"]["median"] >= 0 and row["iterations"]["max"] >= row["iterations"]["median"]
        diff = row["torque_diff"]
        assert math.isfinite(diff["max"]) and 0 <= diff["p95"] <= diff["max"], name
        assert diff["max"] < 1.0, name  # the same QPs, the same torques (a loose sanity bound [N m])
        assert math.isfinite(row["torque_diff_tight"]["max"]) and row["torque_diff_tight"]["max"] < 1.0, name
    assert replay["backends"]["proxqp_cold"]["torque_diff"]["max"] == 0.0  # the reference itself
    warm = result["qp_warm_cold_max_torque_diff"]
    assert math.isfinite(warm) and warm >= 0
    assert warm == replay["backends"]["proxqp_warm"]["torque_diff"]["max"]
    assert math.isfinite(result["qp_warm_cold_in_solver_max_torque_diff"])
    assert math.isfinite(replay["cold_reference_error"]["max"])
    assert set(result["goals"]) == {goal[0] for goal in bench.GOALS}
    for name, goal in result["goals"].items():  # each verdict is its value against its bound
        assert math.isfinite(goal["value"]), name
        value, bound = goal["value"], goal["bound"]
        assert goal["met"] is (value <= bound if goal["sense"] == "<=" else value >= bound), name


@pytest.mark.slow
def test_quick_benchmark_optima_agree_and_profile_sums_to_one(quick):
    result, _ = quick
    diff = result["optimum_rel_diff"]
    assert math.isfinite(diff) and 0 <= diff < 0.01
    profile = result["profile"]
    fractions = [profile[key] for key in bench.PROFILE_GROUPS]
    assert all(math.isfinite(f) and 0 <= f <= 1 for f in fractions)
    assert math.isclose(sum(fractions), 1.0, rel_tol=1e-9)
    assert profile["qp_solve"] > 0 and profile["dynamics"] > 0 and profile["rollout_and_sensitivities"] > 0
    assert profile["outputs_and_constraints"] > 0 and profile["qp_assembly"] > 0
    assert profile["dynamics_and_derivatives"] == profile["dynamics"]  # issue 5's names stay
    assert math.isclose(profile["sensitivities_and_problem"],
                        profile["rollout_and_sensitivities"] + profile["outputs_and_constraints"])
    assert math.isclose(sum(profile["by_module"].values()), 1.0, rel_tol=1e-9)
    assert {"nmpc.py", "sqp.py", "qp.py", "prediction.py"} <= set(profile["by_module"])
    calls = profile["calls_per_solve"]
    assert calls["evaluate"] >= calls["qp_step"] >= 1 and calls["qp_solve"] >= calls["qp_step"]
    assert all(positive(v) for v in profile["profiled_ms_per_call"].values())


@pytest.mark.slow
def test_cli_json_holds_the_same_figures(quick):
    result, written = quick
    for key in (*TIMED, "speedup_vs_slsqp", "optimum_rel_diff", "scenario_wall_s", "realtime_factor",
                "horizon_scaling", "profile", "qp_replay", "qp_warm_cold_max_torque_diff",
                "qp_warm_cold_in_solver_max_torque_diff", "goals"):
        assert key in written
    assert written["sqp_ms"] == pytest.approx(result["sqp_ms"])
    assert written["rti_ms"]["p99"] == pytest.approx(result["rti_ms"]["p99"])
    assert written["qp_warm_cold_max_torque_diff"] == pytest.approx(result["qp_warm_cold_max_torque_diff"])
    assert {"n_p", "n_c", "median_ms"} <= set(written["horizon_scaling"][0])


@pytest.mark.slow
def test_table_formats_a_result(quick):
    text = bench.format_table(quick[0])
    assert "SLSQP" in text and "horizon scaling" in text and "where the time goes" in text
    assert "replayed" in text and "proxqp_warm" in text and "goals" in text
    assert all(name in text for name in OPTIONAL_INSTALLED)


def test_bad_state_count_is_refused(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "--states", "0"])
    assert exit_info.value.code == 2
    with pytest.raises(ValueError):
        bench.run_benchmark(states=0)


def test_bad_qp_backend_is_refused_with_the_known_names(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "--quick", "--qp", "proxqp", "osqp"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert "unknown QP backend 'osqp'" in err and "proxqp" in err and "daqp" in err and "piqp" in err
    with pytest.raises(SystemExit):
        main(["bench", "--qp"])  # --qp needs a name
    with pytest.raises(ValueError, match="unknown QP backend"):
        bench.run_benchmark(quick=True, qp_backends=["nope"])  # refused before any work


def test_a_known_backend_not_installed_says_how_to_install(monkeypatch, capsys):
    from biped5 import qp_backends

    monkeypatch.setitem(qp_backends.OPTIONAL, "fakeqp", "fakeqp-package")
    assert "not installed" in bench.known_qp_backends()["fakeqp"]
    with pytest.raises(ValueError, match="pip install fakeqp-package"):
        bench.check_qp_backends(["fakeqp"])
    with pytest.raises(SystemExit):
        main(["bench", "--qp", "fakeqp"])
    assert "not installed" in capsys.readouterr().err
    assert bench.check_qp_backends(["proxqp", "proxqp"]) == ["proxqp"]


def _recorded(phases):
    q = double_support_posture(-0.10, 0.70, 0.3)
    states = []
    for k, phase in enumerate(phases):
        anchor = np.array([-0.3, 0.0]) if phase == Phase.DSP else None
        states.append(bench.RecordedState(k, PlantState(0.02 * k, phase, q, np.zeros(5), 0.0, anchor), np.zeros(15), 1.0))
    return states


def test_pick_states_splits_the_phases_and_keeps_time_order():
    states = _recorded([Phase.DSP] * 10 + [Phase.SSP] * 3 + [Phase.DSP] * 20)
    picked = bench.pick_states(states, 6)
    assert [s.index for s in picked] == sorted(s.index for s in picked)
    phases = [s.state.phase for s in picked]
    assert phases.count(Phase.DSP) == 3 and phases.count(Phase.SSP) == 3
    assert len(bench.pick_states(states, 10)) == 10  # SSP has only 3: DSP fills the rest
    assert len(bench.pick_states(states, 100)) == len(states)


def test_adapt_guess_truncates_or_holds_the_last_move():
    guess = np.arange(15.0)
    assert np.array_equal(bench.adapt_guess(guess, 2), guess[:10])
    longer = bench.adapt_guess(guess, 5).reshape(5, 5)
    assert np.array_equal(longer[:3].ravel(), guess) and np.array_equal(longer[4], guess[10:])


def test_adapt_guess_keeps_the_entries_after_the_moves():
    guess = np.append(np.arange(15.0), 99.0)  # 3 moves + the after-impact ankle torque
    assert np.array_equal(bench.adapt_guess(guess, 2), np.append(guess[:10], 99.0))
    assert np.array_equal(bench.adapt_guess(guess, 4, 21), np.concatenate((guess[:15], guess[10:15], [99.0])))
    assert np.array_equal(bench.adapt_guess(np.arange(15.0), 3, 16), np.append(np.arange(15.0), 0.0))  # padded
    assert bench.adapt_guess(guess, 3, 15).size == 15


def test_horizon_configs():
    full = bench.horizon_configs(quick=False)
    assert full == [(5, 3), (10, 3), (20, 3), (40, 3), (5, 5), (10, 10), (20, 20)]
    assert bench.horizon_configs(quick=True) == [(5, 3), (10, 3), (20, 3), (5, 5), (10, 10)]


# ------------------------------------------------------------------ QP replay and backends
@pytest.fixture(scope="module")
def recorded_qps():
    """The QPs of the SQP solves on two hand-made states (DSP, SSP), from zero torques."""
    import dataclasses

    from biped5.model import load_model
    from biped5.nmpc import HorizonProblem, NmpcConfig

    biped = load_model()
    n_u = HorizonProblem(biped, NmpcConfig()).n_u
    states = [dataclasses.replace(s, guess=np.zeros(n_u)) for s in _recorded([Phase.DSP, Phase.SSP])]
    return bench.record_qps(biped, states)


def test_recorded_qps_are_one_per_sqp_iteration(recorded_qps):
    assert recorded_qps and {r.state_index for r in recorded_qps} <= {0, 1}
    for rec in recorded_qps:
        qp = rec.problem
        # the hard QP in U alone, or the elastic one with a slack on some rows of its set (C34)
        assert qp.H.shape == (qp.n, qp.n) and qp.C.shape == (qp.n_in, qp.n) and rec.n_u <= qp.n <= rec.n_u + qp.n_in
        slacks = qp.C[:, rec.n_u:]
        assert np.all(np.sum(slacks == -1.0, axis=0) == 1) and np.count_nonzero(slacks) == slacks.shape[1]
        assert rec.solution.x.shape == (qp.n,)


@pytest.mark.parametrize("backends", [(), ("proxqp",), *[(name,) for name in ("daqp", "piqp")]])
def test_replay_agrees_with_proxqp_cold(recorded_qps, backends):
    for name in backends:
        if name != "proxqp":
            needs_backend(name)
    replay = bench.replay_qps(recorded_qps, backends)
    expected = ["proxqp_cold", "proxqp_warm", *[name for name in backends if name != "proxqp"]]
    assert list(replay["backends"]) == expected
    assert replay["qps"] == len(recorded_qps)
    own = replay["in_solver"]["failures"]  # QPs ProxQP found infeasible in the SQP itself
    for name, row in replay["backends"].items():  # ProxQP again where it did; another engine may solve them
        assert row["failures"] == own if name.startswith("proxqp") else row["failures"] <= own, name
        assert row["solve_ms"]["n"] == len(recorded_qps) and positive(row["solve_ms"]["median"])
        assert row["torque_diff"]["max"] < 0.05, (name, row["torque_diff"])  # [N m]
    assert replay["backends"]["proxqp_warm"]["torque_diff"]["max"] < 0.05  # warm = cold


def _random_qp(seed: int, n: int = 8, n_in: int = 6):
    """A strictly convex QP with two-sided and one-sided rows and a box, feasible at x0."""
    from biped5.qp import QpProblem

    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n))
    C = rng.normal(size=(n_in, n))
    x0 = rng.uniform(-0.2, 0.2, size=n)
    l = C @ x0 - rng.uniform(0.05, 0.5, size=n_in)
    l[: n_in // 3] = -1e20
    return QpProblem(A @ A.T + 0.1 * np.eye(n), rng.normal(scale=5.0, size=n), C, l,
                     C @ x0 + rng.uniform(0.05, 0.5, size=n_in), np.full(n, -0.4), np.append(np.full(n - 1, 0.4), 1e20))


@pytest.mark.parametrize("name", ["daqp", "piqp"])
def test_optional_backend_meets_the_kkt_conditions_and_matches_proxqp(name):
    needs_backend(name)
    from biped5 import qp_backends
    from biped5.qp import BACKENDS, QpWorkspace

    assert name in qp_backends.AVAILABLE and BACKENDS[name] is qp_backends.AVAILABLE[name]
    backend = BACKENDS[name](8, 6, eps_abs=1e-9)
    for seed in range(4):  # one instance reused: the later solves are updates
        qp = _random_qp(seed)
        solution = backend.solve_problem(qp)
        assert solution.solved, solution.status
        reference = QpWorkspace(8, 6, eps_abs=1e-10).solve_problem(qp)
        assert np.max(np.abs(solution.x - reference.x)) < 1e-6
        stationarity = qp.H @ solution.x + qp.g + qp.C.T @ solution.z + solution.z_box  # ProxQP's signs
        assert np.max(np.abs(stationarity)) < 1e-6
        assert np.max(qp.C @ solution.x - qp.u) < 1e-7 and np.max(qp.l_box - solution.x) < 1e-7
        assert solution.z_box[-1] <= 1e-9  # the infinite upper bound carries no multiplier


def test_optional_backend_refuses_a_wrong_size_or_non_finite_qp():
    available = OPTIONAL_INSTALLED
    if not available:
        pytest.skip("neither daqp nor piqp is installed")
    from biped5.errors import SolverError
    from biped5.qp import BACKENDS

    qp = _random_qp(0)
    for name in available:
        with pytest.raises(SolverError, match="size"):
            BACKENDS[name](7, 6).solve_problem(qp)
        bad = bench.QpProblem(qp.H, np.full(8, np.nan), qp.C, qp.l, qp.u, qp.l_box, qp.u_box)
        with pytest.raises(SolverError, match="non-finite"):
            BACKENDS[name](8, 6).solve_problem(bad)


def _benchmark_script(name: str):
    """benchmarks/NAME.py as a module (the scripts are not a package)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(name, path)
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    return script


def test_bench_qp_script_runs(tmp_path, capsys):
    """benchmarks/bench_qp.py (the QP replay alone) on a short recording."""
    script = _benchmark_script("bench_qp")
    out = tmp_path / "replay.json"
    assert script.main(["--states", "2", "--record-duration", "0.2", "--qp", "proxqp", "--json", str(out)]) == 0
    assert "proxqp_warm" in capsys.readouterr().out
    assert json.loads(out.read_text())["backends"]["proxqp_cold"]["failures"] == 0
    with pytest.raises(SystemExit):
        script.main(["--qp", "nope"])


def test_line_search_script_compares_the_two_settings_on_the_same_states(tmp_path, capsys):
    """benchmarks/bench_line_search.py: both settings solve the same states to the same plans
    (C38 changes which evaluations carry derivatives, not the iterates), the default with
    fewer evaluations."""
    script = _benchmark_script("bench_line_search")
    out = tmp_path / "line_search.json"
    assert script.main(["--states", "4", "--repeat", "1", "--record-duration", "0.5", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["states"] == 4 and result["plan_max_diff_Nm"] < 1e-6
    assert result["full_step_derivatives"]["evaluations_per_solve"] < result["baseline"]["evaluations_per_solve"]
    assert "| baseline |" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        script.main(["--states", "0"])


def test_solve_classes_script_sorts_every_solve_once(tmp_path, capsys):
    """benchmarks/solve_classes.py: each solve of a short walk falls in exactly one class by
    its measured state, and the classes' time shares add up to the NMPC time."""
    script = _benchmark_script("solve_classes")
    cap = 0.088
    assert script.solve_class(Phase.DSP, 0.05, -0.2, cap) == script.CLASSES[0]
    assert [script.solve_class(Phase.SSP, z, -0.1, cap) for z in (0.01, 0.05, 0.09)] == list(script.CLASSES[1:4])
    assert [script.solve_class(Phase.SSP, z, 0.1, cap) for z in (0.05, 0.01)] == list(script.CLASSES[4:6])
    out = tmp_path / "classes.json"
    assert script.main(["--duration", "0.6", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    classes = result["classes"]
    assert sum(c["solves"] for c in classes.values()) == result["solves"] >= 30  # 0.02 s apart, and
    assert result["unmatched_solves"] == 0  # one more at each phase change
    assert sum(c["time_share"] for c in classes.values()) == pytest.approx(1.0)
    assert classes["DSP"]["solves"] >= 15 and any(name.startswith("SSP") for name in classes)
    assert "| DSP |" in capsys.readouterr().out and result["speed"] == 0.3
    config = tmp_path / "slow.toml"
    config.write_text("[nmpc]\ndesired_speed = 0.25\n")
    assert script.main(["--duration", "0.1", "--config", str(config), "--json", str(out)]) == 0
    assert json.loads(out.read_text())["speed"] == 0.25  # the file's settings reach the walk
    for bad in (["--duration", "-1"], ["--config", str(tmp_path / "none.toml")], ["--speed", "-3"]):
        with pytest.raises(SystemExit):
            script.main(bad)


def test_prediction_error_script_measures_each_integrator_against_the_plant(tmp_path, capsys):
    """benchmarks/prediction_error.py: on the single-support intervals of a short walk, the
    prediction's error shrinks with the substeps, about 4x per doubling for the midpoint
    rule and 2x for Euler, and the midpoint rule is the closer at the same substeps."""
    script = _benchmark_script("prediction_error")
    out = tmp_path / "error.json"
    assert script.main(["--duration", "0.8", "--substeps", "2", "4", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    e = result["errors"]
    assert result["intervals"] >= 5
    assert 1.5 < e["euler 2"]["q_max"] / e["euler 4"]["q_max"] < 2.5
    assert 3.0 < e["midpoint 2"]["q_max"] / e["midpoint 4"]["q_max"] < 5.0
    assert e["midpoint 2"]["q_max"] < 0.2 * e["euler 2"]["q_max"]
    assert "midpoint" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        script.main(["--substeps", "0"])
