"""Robustness studies (issue 6): push sweep, long walk, model mismatch, draws."""

import csv
import dataclasses
import json
import re

import numpy as np
import pytest

from biped5 import WalkConfig, run_walk
from biped5.cli import main
from biped5.errors import ConfigError
from biped5.log import WalkLog
from biped5.studies import draws, executor, mismatch, push_sweep
from biped5.studies.push_sweep import PushCase


def _events_log(events):
    return WalkLog({"event_time": np.array([t for t, _ in events]), "event_kind": np.array([k for _, k in events]),
                    "t": np.zeros(0), "stance_ankle_x": np.zeros(0)}, {})


def test_gait_cycle_from_events_and_onsets():
    log = _events_log([(0.31, "liftoff"), (0.69, "impact"), (0.70, "push_start"), (1.31, "liftoff"),
                       (1.67, "impact"), (2.27, "liftoff")])
    cycle = push_sweep.gait_cycle(log, "fixed")
    assert (cycle.impact, cycle.liftoff, cycle.next_impact) == (0.69, 1.31, 1.67)
    assert cycle.period == pytest.approx(0.98)
    onsets = cycle.onsets(2, 1)
    assert onsets == [0.845, 1.155, 1.49]
    assert [cycle.phase(t)[1] for t in onsets] == ["DSP", "DSP", "SSP"]
    cases = push_sweep.build_cases({"fixed": {**cycle.__dict__}}, [-100.0, 100.0], 2, 1, after=1.5)
    assert len(cases) == 6
    assert {c.duration for c in cases if c.onset == 1.49} == {round(1.49 + 0.2 + 1.5, 3)}
    assert cases[-1].phase == pytest.approx((1.49 - 0.69) / 0.98, abs=1e-3) and cases[-1].support == "SSP"
    with pytest.raises(ConfigError):
        push_sweep.gait_cycle(_events_log([(0.31, "liftoff"), (0.69, "impact")]), "fixed")


def _record(mode, magnitude, onset, fell, error=None):
    return {"mode": mode, "magnitude": magnitude, "onset": onset, "phase_label": f"p{onset}", "fell": fell, "error": error}


def test_max_survivable_is_the_envelope_of_consecutive_survivors():
    records = [_record("adaptive", t, 1.0, fell) for t, fell in
               ((-300, True), (-200, False), (-100, False), (100, False), (200, True), (300, False))]
    records += [_record("fixed", 100, 1.0, None, error="boom"), _record("fixed", -100, 1.0, True)]
    table = push_sweep.max_survivable(records)
    assert table["adaptive"]["p1.0"] == {"positive": 100, "negative": -200}  # 300 survived past a fall: not counted
    assert table["fixed"]["p1.0"] == {"positive": 0.0, "negative": 0.0}


def test_sweep_markdown_compares_modes_by_onset_slot():
    cases = [{**_record(mode, t, onset, fell), "phase": phase, "support": support, "slot": slot,
              "phase_label": f"{phase:.2f} {support}"}
             for mode, onset, phase, support, slot in (("adaptive", 0.8, 0.2, "DSP", "DSP 1/1"), ("adaptive", 1.4, 0.85, "SSP", "SSP 1/1"),
                                                       ("fixed", 0.9, 0.3, "DSP", "DSP 1/1"), ("fixed", 1.5, 0.8, "SSP", "SSP 1/1"))
             for t, fell in ((-200.0, False), (200.0, mode == "fixed"))]
    report = push_sweep.sweep_report(cases, {}, len(cases))
    lines = push_sweep.sweep_markdown(report).splitlines()
    assert lines[2] == "| DSP 1/1 | 0.20 (DSP), 0.800 | -200 / +200 | 0.30 (DSP), 0.900 | -200 / +0 |"
    assert lines[3].startswith("| SSP 1/1 | 0.85 (SSP), 1.400 |")
    assert "| fixed | 2 | 2 | 0 |" in lines


def test_failing_case_is_recorded_and_the_rest_still_runs():
    bad = PushCase("no-such-mode", 100.0, 0.05, 0.1)
    record = push_sweep.run_case(bad)
    assert record["error"].startswith("ConfigError") and record["fell"] is None

    def flaky(x):
        if x == 2:
            raise RuntimeError("worker died")
        return {"x": x}

    out = executor.run_parallel(flaky, [1, 2, 3], None, progress=False)
    assert [r.get("x") for r in out] == [1, None, 3] and "worker died" in out[1]["error"]


def test_partial_results_are_written_as_cases_finish(tmp_path, monkeypatch):
    cases = [PushCase("adaptive", t, 0.05, 0.1) for t in (100.0, 200.0, 300.0)]
    calls = []
    interrupt = [True]

    def fake(case):
        calls.append(case)
        if len(calls) == 2 and interrupt and interrupt.pop():
            raise KeyboardInterrupt
        return {**push_sweep.case_record(case), "fell": False}

    monkeypatch.setattr(push_sweep, "run_case", fake)
    with pytest.raises(KeyboardInterrupt):
        push_sweep.run_sweep(cases, None, tmp_path / "s.json", tmp_path / "s.csv", tmp_path / "s.png", progress=False)
    report = json.loads((tmp_path / "s.json").read_text())
    assert report["n_done"] == 1 and not report["complete"] and report["cases"][0]["magnitude"] == 100.0
    assert (tmp_path / "s.png").is_file()
    # --resume keeps the finished case and runs the others only
    calls.clear()
    report = push_sweep.run_sweep(cases, None, tmp_path / "s.json", progress=False, done=report["cases"])
    assert [c.magnitude for c in calls] == [200.0, 300.0] and report["complete"]


def test_perturbed_biped_changes_only_what_it_says():
    nominal = mismatch.perturbed_biped()
    heavy = mismatch.perturbed_biped(torso_mass_scale=1.1)
    soft = mismatch.perturbed_biped(inertia_scale=0.8)
    torso = nominal.model.getJointId("stance_hip")
    assert nominal.model.names[torso] == "stance_hip" and torso == 3
    assert heavy.model.inertias[torso].mass == pytest.approx(1.1 * nominal.model.inertias[torso].mass)
    assert heavy.total_mass - nominal.total_mass == pytest.approx(0.1 * nominal.model.inertias[torso].mass)
    for j in range(1, 6):
        a, b, c = nominal.model.inertias[j], heavy.model.inertias[j], soft.model.inertias[j]
        np.testing.assert_allclose(b.lever, a.lever)
        np.testing.assert_allclose(b.inertia, a.inertia)
        np.testing.assert_allclose(c.inertia, 0.8 * a.inertia)
        assert c.mass == a.mass


@pytest.mark.slow
def test_nominal_models_reproduce_run_walk_and_a_mismatch_changes_the_plant():
    config = WalkConfig(duration=0.15)
    direct = run_walk(config).log
    same = mismatch.run_with_models(config).log
    np.testing.assert_array_equal(direct.q, same.q)
    heavy = mismatch.run_with_models(config, plant_biped=mismatch.perturbed_biped(torso_mass_scale=1.1)).log
    assert np.abs(heavy.q - direct.q).max() > 1e-6


# In the physical plant any push in the first DSP, where the front foot carries little load,
# lifts it at once, small pushes too, so the recovering case runs on the ideal plant.
TINY = [PushCase("adaptive", 600.0, 0.05, 0.3, phase=0.0, support="DSP"),
        PushCase("fixed", 100.0, 0.05, 0.3, phase=0.0, support="DSP", contact="ideal")]


@pytest.fixture(scope="module")
def direct_fell():
    return [run_walk(c.walk_config()).summary["fell"] for c in TINY]


def _check_outputs(tmp_path, report, direct_fell):
    assert report["complete"] and report["n_done"] == 2
    saved = json.loads((tmp_path / "s.json").read_text())
    by_mode = {c["mode"]: c for c in saved["cases"]}
    for case, fell in zip(TINY, direct_fell):
        record = by_mode[case.mode]
        assert record["error"] is None
        assert {k: record[k] for k in ("magnitude", "onset", "phase")} == {"magnitude": case.magnitude, "onset": case.onset,
                                                                           "phase": 0.0}
        assert record["fell"] is fell  # the same case gives the same outcome in a worker and here
    assert set(saved["max_survivable"]) == {"adaptive", "fixed"}
    rows = list(csv.DictReader((tmp_path / "s.csv").open()))
    assert len(rows) == 2 and {r["mode"] for r in rows} == {"adaptive", "fixed"}
    assert (tmp_path / "s.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.slow
def test_tiny_sweep_on_processes_matches_direct_runs(tmp_path, direct_fell):
    assert direct_fell == [True, False]  # one fall, one recovery: the comparison means something
    with executor.make_executor(None, max_workers=2) as pool:
        report = push_sweep.run_sweep(TINY, pool, tmp_path / "s.json", tmp_path / "s.csv", tmp_path / "s.png",
                                 progress=False)
    _check_outputs(tmp_path, report, direct_fell)


@pytest.mark.slow
def test_tiny_sweep_on_dask_matches_direct_runs(tmp_path, direct_fell):
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        report = push_sweep.run_sweep(TINY, executor.dask_executor(client), tmp_path / "s.json", tmp_path / "s.csv",
                                 tmp_path / "s.png", progress=False)
    _check_outputs(tmp_path, report, direct_fell)


@pytest.mark.slow
def test_long_walk_cli_writes_its_statistics(tmp_path, capsys):
    path = tmp_path / "long.json"
    assert main(["long-walk", "--duration", "0.8", "--json", str(path), "--quiet"]) == 0
    report = json.loads(path.read_text())
    assert report["fell"] is False and report["n_steps"] >= 1
    assert set(report["step_length"]) == {"n", "mean", "std", "min", "max"}
    assert report["step_length"]["n"] == report["n_steps"] and report["step_period"]["n"] == report["n_steps"] - 1
    assert "did not fall" in capsys.readouterr().out


def test_mismatch_markdown_table():
    records = [{"name": "inertias +20 %", "mode": "fixed", "walks": False, "n_steps": 2, "step_length_mean": 0.3,
                "step_lengths": [0.25, 0.35],
                "step_period_mean": None, "mean_speed": 0.2, "fall_time": 2.5, "error": None},
               {"name": "nominal", "mode": "adaptive", "walks": True, "n_steps": 6, "step_length_mean": 0.31,
                "step_period_mean": 0.93, "mean_speed": 0.3, "fall_time": None, "error": None}]
    lines = mismatch.mismatch_markdown(records).splitlines()
    assert lines[2].startswith("| nominal | adaptive | yes | 6 | 0.310 | - | 0.930 |")
    assert lines[3].startswith("| inertias +20 % | fixed | no | 2 | 0.300 | 0.250 - 0.350 | - |")
    assert lines[3].endswith("2.500 |")


@pytest.mark.slow
def test_dask_local_executor_runs_a_map():
    pytest.importorskip("distributed")
    with executor.make_executor("local", max_workers=1) as pool:
        out = executor.run_parallel(dict, [[("x", 1)], [("x", 2)]], pool, progress=False)
    assert sorted(r["x"] for r in out) == [1, 2]


# ------------------------------------------------------------------ --config in studies
SETTINGS = "[nmpc]\npush_margin = 150.0\nn_p = 8\n[plant]\ncontact = \"ideal\"\n"


def test_a_study_config_reaches_every_run_and_the_study_sets_the_rest(tmp_path):
    """The sweep's and the mismatch's runs start from --config's settings, with the case's
    mode, contact, duration and push over them, and walk as the same config walks alone."""
    from biped5.config_io import load_config
    from biped5.scenario import study_config

    (tmp_path / "s.toml").write_text(SETTINGS)
    base = load_config(tmp_path / "s.toml")
    case = PushCase("fixed", -50.0, 0.05, 0.1, contact="physical", base=base)
    config = case.walk_config()
    assert (config.nmpc.push_margin, config.nmpc.n_p, config.nmpc.mode) == (150.0, 8, "fixed")
    assert (config.plant.contact, config.duration, config.push_torque, config.push_start) == ("physical", 0.1, -50.0, 0.05)
    assert study_config(base, "adaptive").plant.contact == "ideal"  # no contact given: the file's
    ran = push_sweep.run_case(case)
    direct = run_walk(config).summary
    default = run_walk(PushCase("fixed", -50.0, 0.05, 0.1).walk_config()).summary
    assert ran["error"] is None and ran["mean_speed"] == direct["mean_speed"]
    assert default["mean_speed"] != direct["mean_speed"]  # the settings changed the run
    record = mismatch.run_mismatch_case(mismatch.MismatchCase("nominal", "fixed", 1.0, 1.0, 0.1, "physical", base))
    unpushed = run_walk(study_config(base, "fixed", "physical", duration=0.1)).summary
    assert record["error"] is None and record["mean_speed"] == unpushed["mean_speed"]  # nominal plant: the same run


def test_study_config_errors_are_named_and_resume_keeps_one_config(tmp_path, capsys):
    assert main(["push-limit", "--config", str(tmp_path / "nope.toml")]) == 2
    assert "config file not found" in capsys.readouterr().err
    (tmp_path / "bad.toml").write_text("[nmpc]\npush_margin = -1.0\n")
    assert main(["long-walk", "--config", str(tmp_path / "bad.toml"), "--quiet"]) == 2
    assert "push_margin must be in [0, 1000] N m" in capsys.readouterr().err
    (tmp_path / "s.toml").write_text(SETTINGS)
    (tmp_path / "s.json").write_text(json.dumps({"meta": {"contact": "physical", "config": None}, "cases": []}))
    assert main(["sweep", "--resume", "--json", str(tmp_path / "s.json"), "--out", str(tmp_path),
                 "--config", str(tmp_path / "s.toml"), "--contact", "physical", "--quiet"]) == 2
    assert "swept with other settings (--config)" in capsys.readouterr().err


def test_a_force_sweep_pushes_the_torso_and_reports_impulses():
    """--push force: each case is a body push of its magnitude [N] at the torso's CoM; the
    report gives the largest survivable push in impulse too (force x duration [N s])."""
    case = PushCase("adaptive", 150.0, 0.5, 1.0, kind="force")
    config = case.walk_config()
    assert (config.push_force, config.push_torque, config.push_point) == (150.0, 0.0, "torso")
    assert case.impulse == pytest.approx(150.0 * push_sweep.PUSH_DURATION)
    assert PushCase("adaptive", 150.0, 0.5, 1.0).impulse is None
    records = [_record("adaptive", m, 0.5, fell) for m, fell in ((100.0, False), (200.0, False), (300.0, True),
                                                               (-100.0, False))]
    report = push_sweep.sweep_report(records, {"kind": "force", "push_duration": 0.2}, 4)
    assert report["max_survivable"]["adaptive"]["p0.5"] == {"positive": 200.0, "negative": -100.0}
    assert report["max_survivable_impulse"]["adaptive"]["p0.5"] == pytest.approx({"positive": 40.0, "negative": -20.0})
    assert "max_survivable_impulse" not in push_sweep.sweep_report(records, {"kind": "torque"}, 4)


def test_draws_start_a_spacing_apart_in_the_hip_and_nowhere_else():
    assert draws.draw_offsets(5, 1e-4) == pytest.approx([0.0, 1e-4, -1e-4, 2e-4, -2e-4])
    base = WalkConfig(duration=2.0)
    runs = draws.draw_configs(base, 3, 5e-4)
    assert runs[0].config is base and [d.index for d in runs] == [0, 1, 2]
    for d in runs[1:]:
        assert d.config.hip_x - base.hip_x == pytest.approx(d.offset) and d.offset != 0
        assert dataclasses.replace(d.config, hip_x=base.hip_x) == base
    for n, spacing, message in ((0, 1e-4, "draws must be an integer in [1, 200], got 0"),
                                (2.5, 1e-4, "draws must be an integer"), (3, 0.0, "spacing must be in (0, 0.01] m"),
                                (3, float("nan"), "spacing must be in (0, 0.01] m")):
        with pytest.raises(ConfigError, match=re.escape(message)):
            draws.draw_offsets(n, spacing)


def test_a_draw_is_its_walk_and_the_tally_counts_what_the_draws_did():
    config = WalkConfig(duration=0.3)
    record = draws.run_draw(draws.draw_configs(config, 1)[0])
    summary = run_walk(config).summary
    assert record["error"] is None and record["step_lengths"] == summary["step_lengths"]
    assert record["violated_solves"] == summary["violated_solves"] and record["fell"] == summary["fell"]
    fall = {**record, "index": 1, "fell": True, "fall_time": 1.5, "fall_reason": "stalled", "step_lengths": [0.2, 0.3, 0.1],
            "spec_limits_held": False, "violated_solves": 9}
    unheld = {**record, "index": 2, "fell": False, "step_lengths": [0.2, 0.25, 0.27], "spec_limits_held": False,
              "violated_solves": 5}
    error = {"index": 3, "hip_x_offset": 2e-4, "error": "RuntimeError: x"}
    t = draws.tally([record, fall, unheld, error])
    assert (t["draws"], t["errors"], t["walked"], t["held"], t["falls"]) == (4, 1, 2, 1, ["stalled"])
    assert t["steps_after_first"] == [0.1, 0.3] and t["violated_solves_median"] == 5
    table = draws.draws_markdown([record, fall, unheld, error], t)
    assert "| 3 | +0.2 | error: RuntimeError: x |" in table and "2 of 4 walked, 1 with every SPEC bound held" in table


def test_biped5_draws_writes_every_draw_and_the_tally(tmp_path, capsys):
    path = tmp_path / "d.json"
    assert main(["draws", "--quiet", "--draws", "2", "--spacing", "0.0005", "--duration", "0.2", "--workers", "1",
                 "--json", str(path)]) == 0
    report = json.loads(path.read_text())
    assert report["kind"] == "biped5 draws" and report["n_done"] == 2 and report["tally"]["walked"] == 2
    assert [d["hip_x_offset"] for d in report["draws"]] == [0.0, 0.0005]
    assert "2 of 2 walked" in capsys.readouterr().out


def test_a_study_worker_solves_on_the_optional_qp_backend_its_settings_name(tmp_path):
    """A study's worker process gets its SqpSettings unpickled, so the import that registers
    an optional backend never ran there: the SQP registers it when it first needs it."""
    pytest.importorskip("daqp")
    config, path = tmp_path / "daqp.toml", tmp_path / "d.json"
    config.write_text('[sqp]\nqp_backend = "daqp"\n')
    assert main(["draws", "--quiet", "--draws", "1", "--duration", "0.1", "--workers", "1", "--config", str(config),
                 "--json", str(path)]) == 0
    record = json.loads(path.read_text())["draws"][0]
    assert record["error"] is None and record["fell"] is False
