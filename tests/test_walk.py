"""Closed loop: one step of the NMPC walk on the plant, with physical assertions; the CLI."""

import json
import math

import numpy as np
import pytest

from biped5 import NmpcConfig, PlantConfig, WalkConfig, run_walk
from biped5.cli import main
from biped5.model import FOOT_LENGTH, load_model
from biped5.sqp import SolveStatus
from biped5.state import Phase
from log_physics import ground_force


@pytest.fixture(scope="module")
def one_step():
    """The undisturbed adaptive walk through its first step and into the next DSP."""
    return run_walk(WalkConfig(duration=0.9))


@pytest.mark.slow
def test_one_step_lands_ahead_with_limits_held(one_step):
    s, log = one_step.summary, one_step.log
    assert not s["fell"], s["fall_reason"]
    assert len(s["step_lengths"]) == 1
    assert 0.1 < s["step_lengths"][0] < 0.7  # a real step, not a shuffle
    assert list(log.arrays["event_kind"][:2]) == ["liftoff", "impact"]
    assert s["max_abs_torque"] <= NmpcConfig().torque_limit + 1e-9
    # soft state constraints: small logged violations are allowed, not hidden
    assert 0.675 <= s["hip_height_min"] and s["hip_height_max"] <= 0.72 + 1e-3
    assert s["swing_height_max"] <= 0.1 + 0.015
    assert s["com_support_margin_min"] > -0.01  # never a fall
    assert s["dsp_constraint_error_max"] < 1e-6
    # the ground reaction, recomputed from the CoM's motion, is the logged one; in single
    # support (one foot) it lies in the stance foot's cone, its CoP -T1 / Fn on the sole
    force = ground_force(log, load_model().total_mass)
    assert force.from_com.shape[0] > 0.8 * log.n_samples
    assert force.residual.max() < 0.05  # [N], against a weight of 801 N
    ssp = force.phase == Phase.SSP
    fx, fn = force.from_com[ssp].T
    assert ssp.sum() > 200 and fn.min() > 0 and np.all(np.abs(fx) <= 0.7 * fn)
    cop = -force.ankle_torque[ssp] / fn
    assert np.all((cop >= 0) & (cop <= FOOT_LENGTH))
    assert s["landing_speed_max"] <= 0.6 and s["impact_friction_ratio_max"] <= 0.7
    # and every SPEC bound the summary checks held, as measured at every 1 ms sample
    assert s["spec_limits_held"], {name: limit for name, limit in s["spec_limits"].items() if limit["excess"]}


def test_phase_and_status_enums_keep_the_logged_ints():
    """Logs store the enums as these ints (NPZ format unchanged, old logs read the same)."""
    assert [(p.name, int(p)) for p in Phase] == [("DSP", 0), ("SSP", 1)]
    assert [(s.name, int(s)) for s in SolveStatus] == [("CONVERGED", 0), ("ITERATION_CAP", 1), ("FAILED", 2),
                                                       ("STOPPED", 3)]


@pytest.mark.slow
def test_logged_phase_and_status_are_the_enums_values(one_step):
    log, reports = one_step.log, one_step.controller.reports
    assert log.phase.dtype == np.int8 and log.nmpc_status.dtype == np.int8
    assert all(isinstance(r.status, SolveStatus) for r in reports)
    assert [int(r.status) for r in reports] == log.nmpc_status.tolist()
    # the walk starts in DSP at rest and lifts off into SSP before its impact
    liftoff, impact = log.events("liftoff")[0], log.events("impact")[0]
    assert log.phase[0] == Phase.DSP
    assert np.all(log.phase[(log.t > liftoff) & (log.t < impact)] == Phase.SSP)
    counts = one_step.summary["nmpc_status_counts"]
    assert list(counts) == ["converged", "iteration_cap", "failed", "stopped"]
    assert counts == {s.name.lower(): sum(r.status == s for r in reports) for s in SolveStatus}


@pytest.mark.slow
def test_solve_figures_are_the_reports(one_step):
    """violated_solves, qp_solves_per_iteration and nmpc_ms's p99 are the controller's reports,
    as logged: the solves whose plan breaks a row by more than 1e-6, the QPs per SQP iteration."""
    s, reports = one_step.summary, one_step.controller.reports
    assert s["violated_solves"] == sum(r.violation > 1e-6 for r in reports)
    assert sum(s["violated_rows"].values()) == s["violated_solves"]  # each named by its worst block
    assert all(name.split()[0] in ("SSP", "DSP", "stance", "rear", "pushed", "swing", "touchdown", "torque")
               for name in s["violated_rows"])
    assert s["qp_solves_per_iteration"] == pytest.approx(sum(r.qp_solves for r in reports)
                                                         / sum(r.iterations for r in reports))
    assert all(r.qp_solves >= r.iterations for r in reports if r.status != SolveStatus.FAILED)
    t = s["nmpc_ms"]
    assert t["median"] <= t["p95"] <= t["p99"] <= t["max"]


@pytest.mark.slow
def test_one_step_moves_forward_at_about_the_desired_speed(one_step):
    com_vx = one_step.log.com_velocity[:, 0]
    assert np.all(com_vx > -0.05)  # xd_CoM >= 0 (soft)
    assert 0.15 < one_step.summary["mean_speed"] < 0.45


@pytest.mark.slow
def test_physical_legs_keep_identity_across_the_impact(one_step):
    log = one_step.log
    k = int(np.argmax(np.diff(log.stance_leg) != 0)) + 1
    # the new stance ankle is where the old swing ankle landed
    assert math.isclose(log.points[k, 0, 0], log.points[k - 1, 5, 0], abs_tol=2e-3)
    assert log.stance_leg[k] == 1 - log.stance_leg[k - 1]


@pytest.mark.slow
def test_cli_walk_writes_summary_and_log(tmp_path):
    summary, npz = tmp_path / "s.json", tmp_path / "l.npz"
    assert main(["walk", "--duration", "0.1", "--quiet", "--summary-json", str(summary), "--log", str(npz)]) == 0
    data = json.loads(summary.read_text())
    for key in ("fell", "fall_time", "fall_reason", "step_lengths", "step_times", "mean_speed", "max_abs_torque",
                "hip_height_min", "hip_height_max", "torso_angle_min", "torso_angle_max", "swing_height_max",
                "com_support_margin_min", "nmpc_ms", "qp_failures", "max_constraint_violation",
                "normal_force_min", "friction_ratio_max", "cop_margin_min"):
        assert key in data
    assert np.load(npz, allow_pickle=False)["t"].size == 100


@pytest.mark.parametrize("argv, field", [
    (["--horizon", "0"], "--horizon must be"),
    (["--mode", "fixed", "--control-horizon", "11"], "--control-horizon (11) must be <= n_p (10)"),
    (["--duration", "-1"], "--duration [s] must be"),
    (["--push-torque", "400", "--push-duration", "-0.2"], "--push-duration [s] must be"),
    (["--speed", "nan"], "--speed must be"),
])
def test_cli_rejects_bad_input_naming_the_option_typed(argv, field, capsys):
    assert main(["walk", "--quiet", *argv]) == 2
    err = capsys.readouterr().err
    assert field in err and len(err.strip().splitlines()) == 1


def test_toml_config_rejects_unknown_and_malformed(tmp_path):
    from biped5 import load_config
    from biped5.errors import ConfigError

    good = tmp_path / "good.toml"
    good.write_text('duration = 1.5\n[nmpc]\nmode = "fixed"\n')
    config = load_config(good)
    assert config.duration == 1.5 and config.nmpc.mode == "fixed"
    typo = tmp_path / "typo.toml"
    typo.write_text("[nmpc]\nw_21 = -100\n")
    with pytest.raises(ConfigError, match="w_21"):
        load_config(typo)
    broken = tmp_path / "broken.toml"
    broken.write_text("duration = = 3\n")
    with pytest.raises(ConfigError, match="malformed TOML"):
        load_config(broken)


def test_the_single_support_splits_at_the_pass(one_step):
    """WalkLog.single_supports: the first step's single support from its lift-off (CoM at
    x_b + dx) through the pass to the touchdown (the step's time), the swing foot starting
    at the initial rear ankle."""
    log = one_step.log
    (support,) = [s for s in log.single_supports() if s["end"] is not None]
    assert support["start"] < support["passed"] < support["end"]
    assert support["end"] == pytest.approx(log.step_times()[0], abs=1.5e-3)  # first sample after the impact
    assert support["com"]["start"] == pytest.approx(PlantConfig().liftoff_offset, abs=1e-4)
    assert support["com"]["start"] < support["com"]["passed"] < support["com"]["end"] <= FOOT_LENGTH
    assert support["swing_behind"] == pytest.approx(-0.30, abs=1e-9)  # C14's rear ankle
    assert 0 < support["swing_height_at_pass"] <= support["swing_height_max"]
    assert one_step.summary["single_supports"][0] == support


@pytest.mark.slow
def test_the_slow_end_of_the_speed_range_walks_through_its_double_supports():
    """--speed 0.15 (issue 11's low end) for 5 s: without C39 it stalls in its first double
    support (the full push margin forbids accelerating the slow CoM far behind the front
    ankle; C39's ablation in docs/model_choices.md). It walks, at the command within
    0.03 m/s from the first lift-off on, and some of its solves held the relaxed margin."""
    result = run_walk(WalkConfig(duration=5.0, nmpc=NmpcConfig(desired_speed=0.15)))
    s, a = result.summary, result.log.arrays
    assert not s["fell"] and len(s["step_lengths"]) >= 2
    assert s["relaxed_push_margin_steps"] > 0
    first = int(np.argmax(a["phase"] == Phase.SSP))
    speed = (a["com"][-1, 0] - a["com"][first, 0]) / (a["t"][-1] - a["t"][first])
    assert abs(speed - 0.15) < 0.03, speed


def test_a_log_from_before_c39_loads_and_summarises_without_the_margin_count(tmp_path):
    """Logs made before C39 have no nmpc_push_margin: they load and summarise, the count is
    None (not 0: nothing was measured); a new log counts its relaxed steps (0 here, at rest)."""
    from biped5.log import WalkLog
    from biped5.summary import summarize

    log = run_walk(WalkConfig(duration=0.04)).log
    assert summarize(log)["relaxed_push_margin_steps"] == 0
    assert np.all(log.arrays["nmpc_push_margin"] == NmpcConfig().push_margin)
    del log.arrays["nmpc_push_margin"]
    log.save(tmp_path / "old.npz")
    assert summarize(WalkLog.load(tmp_path / "old.npz"))["relaxed_push_margin_steps"] is None


@pytest.mark.parametrize("solve_at_pass", [False, True])
def test_solve_at_pass_solves_where_the_swing_ankle_passes_the_stance_ankle(solve_at_pass):
    """C6 with ``solve_at_pass``: the first solve with V = 2 of the first single support is
    at the first plant sample with the swing ankle past the stance ankle; without it, at the
    first control instant at or after that sample."""
    log = run_walk(WalkConfig(duration=0.7, nmpc=NmpcConfig(solve_at_pass=solve_at_pass))).log
    swing_x = log.points[:, 5, 0] - log.points[:, 0, 0]  # from the stance ankle [m]
    ssp = np.flatnonzero(log.phase == Phase.SSP)
    first = ssp[0] + np.flatnonzero(swing_x[ssp[0]:] >= 0)[0]  # (the first single support)
    t_pass = log.t[first]
    assert log.phase[first] == Phase.SSP and swing_x[first - 1] < 0
    after = log.nmpc_time[log.nmpc_time >= t_pass - 1e-12][0]
    if solve_at_pass:
        assert after == pytest.approx(t_pass, abs=1e-12)
        assert not math.isclose(t_pass / 0.02, round(t_pass / 0.02), abs_tol=1e-6)  # (off the grid)
    else:
        assert after == pytest.approx(0.02 * math.ceil(t_pass / 0.02 - 1e-9), abs=1e-9)
