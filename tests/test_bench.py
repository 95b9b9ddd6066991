"""``biped5 bench``: the quick benchmark returns every figure, finite, and the CLI writes it.

Speed is measured, never asserted: no test here compares a time with a bound.
"""

import json
import math

import numpy as np
import pytest

from biped5 import bench
from biped5.cli import main
from biped5.log import PHASE_DSP, PHASE_SSP
from biped5.model import double_support_posture
from biped5.plant import PlantState

TIMED = ("sqp_ms", "rti_ms", "slsqp_ms")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One quick run through the CLI; the dict run_benchmark(quick=True) returned and the
    JSON the CLI wrote (a spy on run_benchmark keeps it to one run of a few seconds)."""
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
        code = main(["bench", "--quick", "--quiet", "--json", str(path)])
    assert code == 0
    assert calls[0]["quick"] is True
    return calls[1], json.loads(path.read_text())


def positive(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value) and value > 0


@pytest.mark.slow
def test_quick_benchmark_has_every_key_finite_and_positive(quick):
    result, _ = quick
    for key in TIMED:
        for stat in ("median", "p95", "p99", "max"):
            assert positive(result[key][stat]), (key, stat, result[key][stat])
        assert result[key]["median"] <= result[key]["p95"] <= result[key]["p99"] <= result[key]["max"]
    for key in ("speedup_vs_slsqp", "scenario_wall_s", "realtime_factor"):
        assert positive(result[key]), (key, result[key])
    assert math.isclose(result["speedup_vs_slsqp"], result["slsqp_ms"]["median"] / result["sqp_ms"]["median"])
    assert result["recording"]["phases"]["DSP"] > 0 and result["recording"]["phases"]["SSP"] > 0
    rows = result["horizon_scaling"]
    assert rows and all(positive(r["median_ms"]) for r in rows)
    assert all(sum(r["status_counts"].values()) == r["states"] for r in rows)
    configs = {(r["n_p"], r["n_c"]) for r in rows}
    assert configs == set(bench.horizon_configs(quick=True))
    assert all(n_p < 40 and (n_c == 3 or n_c <= 10) for n_p, n_c in configs)  # quick skips these


@pytest.mark.slow
def test_quick_benchmark_optima_agree_and_profile_sums_to_one(quick):
    result, _ = quick
    diff = result["optimum_rel_diff"]
    assert math.isfinite(diff) and 0 <= diff < 0.01
    profile = result["profile"]
    fractions = [profile[key] for key in bench.PROFILE_GROUPS]
    assert all(math.isfinite(f) and 0 <= f <= 1 for f in fractions)
    assert math.isclose(sum(fractions), 1.0, rel_tol=1e-9)
    assert profile["qp_solve"] > 0 and profile["dynamics_and_derivatives"] > 0


@pytest.mark.slow
def test_cli_json_holds_the_same_figures(quick):
    result, written = quick
    for key in (*TIMED, "speedup_vs_slsqp", "optimum_rel_diff", "scenario_wall_s", "realtime_factor",
                "horizon_scaling", "profile"):
        assert key in written
    assert written["sqp_ms"] == pytest.approx(result["sqp_ms"])
    assert {"n_p", "n_c", "median_ms"} <= set(written["horizon_scaling"][0])


@pytest.mark.slow
def test_table_formats_a_result(quick):
    text = bench.format_table(quick[0])
    assert "SLSQP" in text and "horizon scaling" in text and "where the time goes" in text


def test_bad_state_count_is_refused(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["bench", "--states", "0"])
    assert exit_info.value.code == 2
    with pytest.raises(ValueError):
        bench.run_benchmark(states=0)


def _recorded(phases):
    q = double_support_posture(-0.10, 0.70, 0.3)
    states = []
    for k, phase in enumerate(phases):
        anchor = np.array([-0.3, 0.0]) if phase == PHASE_DSP else None
        states.append(bench.RecordedState(k, PlantState(0.02 * k, phase, q, np.zeros(5), 0.0, anchor), np.zeros(15), 1.0))
    return states


def test_pick_states_splits_the_phases_and_keeps_time_order():
    states = _recorded([PHASE_DSP] * 10 + [PHASE_SSP] * 3 + [PHASE_DSP] * 20)
    picked = bench.pick_states(states, 6)
    assert [s.index for s in picked] == sorted(s.index for s in picked)
    phases = [s.state.phase for s in picked]
    assert phases.count(PHASE_DSP) == 3 and phases.count(PHASE_SSP) == 3
    assert len(bench.pick_states(states, 10)) == 10  # SSP has only 3: DSP fills the rest
    assert len(bench.pick_states(states, 100)) == len(states)


def test_adapt_guess_truncates_or_holds_the_last_move():
    guess = np.arange(15.0)
    assert np.array_equal(bench.adapt_guess(guess, 2), guess[:10])
    longer = bench.adapt_guess(guess, 5).reshape(5, 5)
    assert np.array_equal(longer[:3].ravel(), guess) and np.array_equal(longer[4], guess[10:])


def test_horizon_configs():
    full = bench.horizon_configs(quick=False)
    assert full == [(5, 3), (10, 3), (20, 3), (40, 3), (5, 5), (10, 10), (20, 20), (40, 40)]
    assert bench.horizon_configs(quick=True) == [(5, 3), (10, 3), (20, 3), (5, 5), (10, 10)]
