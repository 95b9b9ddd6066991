"""The command line as a user meets it (issue #12): outputs refused before the run, each
output written on its own, errors in the user's words, configs that round-trip and
reruns that are bit for bit, versions recorded."""

from __future__ import annotations

import dataclasses
import importlib.metadata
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
from biped5 import (NmpcConfig, PlantConfig, SqpSettings, WalkConfig, WalkLog, config_from_log, config_to_toml,
                    load_config, run_walk)
from biped5 import cli, scenario
from biped5.cli import main
from biped5.dynamics import Baumgarte
from biped5.errors import ConfigError, ModelError
from biped5.outputs import OutputError, check_output

SHORT = "0.06"  # [s] three control steps: enough to compare logs sample by sample


def forbid_running(monkeypatch):
    """Any simulation now fails the test: the refusal must come before the run."""
    def run_walk(*args, **kwargs):
        raise AssertionError("the run started although an output was unwritable")

    monkeypatch.setattr(scenario, "run_walk", run_walk)


# ----------------------------------------------------------------- outputs checked first
@pytest.mark.parametrize("option, value, reason", [
    ("--log", "afile/w.npz", "afile is a file, not a folder"),
    ("--summary-json", "afile/deeper/s.json", "is a file, not a folder"),
    ("--record", "/proc/x.html", "cannot write in /proc"),
    ("--plots", "afile/figs", "afile is a file, not a folder"),
    ("--plots", "afile", "exists and is not a folder"),
    ("--log", ".", "is a folder, a file name is needed"),
])
def test_an_unwritable_output_is_refused_in_one_line_before_the_run(monkeypatch, tmp_path, capsys, option,
                                                                    value, reason):
    if value.startswith("/proc") and not Path("/proc").is_dir():
        pytest.skip("needs Linux /proc")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    forbid_running(monkeypatch)
    start = time.perf_counter()
    assert main(["walk", "--quiet", option, value]) == 2
    err = capsys.readouterr().err
    assert time.perf_counter() - start < 5.0
    assert err.startswith(f"biped5: error: {option} {value}: ") and reason in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_missing_output_folders_are_allowed_and_probing_leaves_nothing_behind(tmp_path):
    assert check_output(tmp_path / "new" / "deeper" / "w.npz", "--log") == tmp_path / "new" / "deeper" / "w.npz"
    assert check_output(tmp_path / "figs", "--plots", folder=True) == tmp_path / "figs"
    assert list(tmp_path.iterdir()) == []  # nothing created, no probe file left
    assert check_output(None, "--log") is None


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write a read-only file")
def test_a_read_only_existing_output_is_refused(tmp_path):
    path = tmp_path / "w.npz"
    path.write_text("old")
    path.chmod(0o444)
    with pytest.raises(OutputError, match="read-only"):
        check_output(path, "--log")


def test_one_failing_output_loses_no_other(monkeypatch, tmp_path, capsys):
    import biped5.viz

    def broken(log, path):
        raise OSError("disk full")

    monkeypatch.setattr(biped5.viz, "record_html", broken)
    log, summary = tmp_path / "w.npz", tmp_path / "s.json"
    code = main(["walk", "--quiet", "--duration", SHORT, "--record", str(tmp_path / "w.html"),
                 "--log", str(log), "--summary-json", str(summary)])
    err = capsys.readouterr().err
    assert code == 1 and "--record" in err and "disk full" in err
    assert WalkLog.load(log).n_samples == 60 and json.loads(summary.read_text())["nmpc_solves"] == 3


# ------------------------------------------------------------------ the user's words
def test_every_walk_option_shows_its_default_and_every_numeric_one_its_unit(capsys):
    with pytest.raises(SystemExit) as info:
        main(["walk", "--help"])
    assert info.value.code == 0
    text = " ".join(capsys.readouterr().out.split())
    for option in cli.WALK_OPTIONS:
        at = text.index(" ".join(option.help.split()), text.index(option.flag + " "))
        assert text[at + len(option.help):].startswith(" (default: "), option.flag
        if option.type in (int, float):
            assert "[" in option.help, f"{option.flag} states no unit"
    for flag in ("--log", "--record", "--plots", "--summary-json"):
        assert f"{flag} " in text
    assert text.count("(default: not written)") == 4


def test_version_and_python_dash_m():
    out = subprocess.run([sys.executable, "-m", "biped5", "--version"], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0
    assert out.stdout.startswith(f"biped5 {biped5.__version__} (pin ") and "proxsuite" in out.stdout
    from biped5.numerics import numeric_platform

    kernels = out.stdout.splitlines()[1]  # the kernels that process ran, as a walk's log records them
    assert kernels.startswith("numeric kernels: ") and f"OpenBLAS {numeric_platform()['blas_core']}" in kernels
    assert out.stdout.splitlines()[2] == "prediction kernel: compiled (biped5/_kernel)"  # the install built it
    bad = subprocess.run([sys.executable, "-m", "biped5", "walk", "--horizon", "0"], capture_output=True,
                         text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.strip() == "biped5: error: --horizon must be an integer in [1, 200], got 0"


@pytest.mark.parametrize("speed", ["0", "-0.1", "1.5", "nan"])
def test_a_speed_command_outside_its_range_is_refused_naming_the_range(capsys, speed):
    assert main(["walk", "--quiet", "--duration", SHORT, "--speed", speed]) == 2
    assert "--speed must be in (0, 1] m/s, got" in capsys.readouterr().err


def test_a_toml_error_keeps_the_toml_name(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text("[nmpc]\nn_p = 0\n")
    assert main(["walk", "--quiet", "--config", str(path)]) == 2
    assert "n_p must be an integer" in capsys.readouterr().err


# ------------------------------------------------------------------ configs and reruns
def test_config_to_toml_round_trips_every_field_exactly(tmp_path):
    config = WalkConfig(duration=2.5, push_torque=-137.25, push_start=0.1 + 0.2, hip_x=-0.0999999999999,
                        nmpc=NmpcConfig(desired_speed=1 / 3, n_p=7, n_c=2, mode="fixed", predict_touchdown=False),
                        sqp=SqpSettings(qp_eps_abs=3e-9, rti=True, max_iterations=1),
                        plant=PlantConfig(stall_time=math.inf, baumgarte=Baumgarte(7.5, 1e-300), contact="ideal"))
    path = tmp_path / "c.toml"
    path.write_text(config_to_toml(config))
    assert load_config(path) == config
    assert load_config(path) != dataclasses.replace(config, duration=2.5000000000000004)  # the test can fail


def test_config_refuses_a_none_toml_cannot_hold():
    with pytest.raises(ConfigError, match="working_rows = None has no TOML form"):
        config_to_toml(WalkConfig(sqp=SqpSettings(working_rows=None)))


def test_biped5_config_prints_the_effective_config(capsys):
    assert main(["config", "--speed", "0.25", "--horizon", "2", "--mu", "0.5"]) == 0
    tomllib = pytest.importorskip("tomllib")
    data = tomllib.loads(capsys.readouterr().out)
    assert data["nmpc"]["desired_speed"] == 0.25 and data["nmpc"]["n_p"] == 2 and data["nmpc"]["n_c"] == 2
    assert data["plant"]["friction_coefficient"] == 0.5 and "friction_coefficient" not in data["nmpc"]
    unset = {f.name for f in dataclasses.fields(NmpcConfig) if getattr(NmpcConfig(), f.name) is None}
    assert unset == {"weight_h", "substeps", "fixed_step_length", "reach_weight"}  # (comments: the modes' values)
    assert set(data["nmpc"]) == {f.name for f in dataclasses.fields(NmpcConfig)} - unset


def test_a_relative_urdf_in_a_toml_is_taken_from_the_toml_folder(tmp_path, monkeypatch):
    from biped5.model import default_urdf_path

    folder = tmp_path / "robots"
    folder.mkdir()
    (folder / "mine.urdf").write_text(default_urdf_path().read_text())
    (folder / "run.toml").write_text('urdf = "mine.urdf"\nduration = 0.5\n')
    monkeypatch.chdir(tmp_path)  # not the TOML's folder
    config = load_config(folder / "run.toml")
    assert Path(config.urdf) == (folder / "mine.urdf").resolve()
    assert biped5.load_model(config.urdf).total_mass == pytest.approx(biped5.load_model().total_mass)


def double_pendulum_urdf() -> Path:
    files = importlib.metadata.files("example-robot-data")
    return Path(next(f for f in files if str(f).endswith("double_pendulum_description/urdf/double_pendulum.urdf"))
                .locate())


def test_urdf_option_names_the_missing_joints(monkeypatch, capsys):
    forbid_running(monkeypatch)
    assert main(["walk", "--quiet", "--urdf", str(double_pendulum_urdf())]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1
    assert "missing: stance_ankle, stance_knee, stance_hip, swing_hip, swing_knee" in err
    assert "unexpected: joint1, joint2" in err


def test_a_urdf_without_the_frames_names_them(tmp_path):
    from biped5.model import default_urdf_path

    text = default_urdf_path().read_text().replace('"hip"', '"pelvis"')
    path = tmp_path / "no_hip.urdf"
    path.write_text(text)
    with pytest.raises(ModelError, match="missing: hip"):
        biped5.load_model(path)


def same_log(a: WalkLog, b: WalkLog) -> bool:
    """Bit for bit, every array but the wall-clock timings."""
    keys = set(a.arrays) | set(b.arrays)
    return all(key.endswith("_ms") or np.array_equal(a.arrays[key], b.arrays[key]) for key in keys)


@pytest.mark.slow
def test_config_and_config_from_rerun_a_walk_bit_for_bit(tmp_path, capsys):
    opts = ["--duration", "0.5", "--speed", "0.27", "--mode", "fixed", "--push-torque", "30", "--push-start", "0.1"]
    original, from_toml, from_log = (tmp_path / n for n in ("a.npz", "b.npz", "c.npz"))
    assert main(["walk", "--quiet", *opts, "--log", str(original)]) == 0
    capsys.readouterr()
    assert main(["config", *opts]) == 0
    toml = tmp_path / "a.toml"
    toml.write_text(capsys.readouterr().out)
    assert main(["walk", "--quiet", "--config", str(toml), "--log", str(from_toml)]) == 0
    assert main(["walk", "--quiet", "--config-from", str(original), "--log", str(from_log)]) == 0
    logs = [WalkLog.load(p) for p in (original, from_toml, from_log)]
    assert logs[0].n_samples > 200 and same_log(logs[0], logs[1]) and same_log(logs[0], logs[2])
    assert logs[0].meta["config"] == logs[2].meta["config"]
    # and the comparison can fail: another speed gives another walk
    assert main(["walk", "--quiet", "--config-from", str(original), "--speed", "0.3", "--log", str(from_log)]) == 0
    assert not same_log(logs[0], WalkLog.load(from_log))


def test_a_log_made_by_other_code_reruns_with_a_note(tmp_path, capsys):
    """A log records the source digest of the code that made it; --config-from a log made by
    other code (another digest, a key it lacks taking today's default) says the walk may differ."""
    from biped5.versions import source_digest

    log = run_walk(WalkConfig(duration=0.04)).log
    assert log.meta["versions"]["biped5_source"] == source_digest() and len(source_digest()) == 16
    del log.meta["config"]["nmpc"]["push_margin_price"]  # a key added since
    log.meta["versions"]["biped5_source"] = "0" * 16
    log.save(tmp_path / "old.npz")
    assert config_from_log(tmp_path / "old.npz").nmpc.push_margin_price == NmpcConfig().push_margin_price
    assert main(["walk", "--quiet", "--duration", "0.02", "--config-from", str(tmp_path / "old.npz")]) == 0
    assert "the walk may differ" in capsys.readouterr().err


def test_walk_config_from_a_pipe_works(tmp_path):
    """``biped5 walk --config <(biped5 config OPTS)`` reads a pipe, not a regular file."""
    read, write = os.pipe()
    os.write(write, config_to_toml(WalkConfig(duration=0.75)).encode())
    os.close(write)
    try:
        assert load_config(f"/dev/fd/{read}").duration == 0.75
    finally:
        os.close(read)


def test_log_and_summary_record_the_versions(tmp_path):
    log_path, summary_path = tmp_path / "w.npz", tmp_path / "s.json"
    assert main(["walk", "--quiet", "--duration", SHORT, "--log", str(log_path), "--summary-json",
                 str(summary_path)]) == 0
    expected = {name: importlib.metadata.version(name) for name in ("pin", "proxsuite", "numpy")}
    for versions in (WalkLog.load(log_path).meta["versions"], json.loads(summary_path.read_text())["versions"]):
        assert {k: versions[k] for k in expected} == expected and versions["biped5"] == biped5.__version__
    summary = json.loads(summary_path.read_text())
    assert summary["interrupted"] is False and summary["stop_time"] == pytest.approx(0.059)
    assert WalkLog.read_meta(log_path) == WalkLog.read(log_path).meta  # the meta alone, arrays not read


def test_config_from_a_file_that_is_not_a_log_is_one_line(tmp_path, capsys):
    bad = tmp_path / "x.npz"
    bad.write_text("not a zip")
    assert main(["walk", "--quiet", "--config-from", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "is not a readable biped5 log" in err and len(err.strip().splitlines()) == 1
    assert main(["walk", "--quiet", "--config-from", str(tmp_path / "none.npz")]) == 2
    assert "log file not found" in capsys.readouterr().err


@pytest.mark.slow
def test_a_real_ctrl_c_exits_130_with_readable_partial_outputs(tmp_path, terminal_sigint):
    """SIGINT to a running ``python -m biped5 walk``, as a terminal's Ctrl-C sends it."""
    import signal

    log_path, summary_path = tmp_path / "w.npz", tmp_path / "s.json"
    process = subprocess.Popen([sys.executable, "-m", "biped5", "walk", "--duration", "60", "--quiet",
                                "--log", str(log_path), "--summary-json", str(summary_path)],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               preexec_fn=terminal_sigint)
    try:
        time.sleep(6.0)  # imports, then a second or so of walking
        process.send_signal(signal.SIGINT)
        out, err = process.communicate(timeout=60)
    finally:
        process.kill()
    assert process.returncode == 130, err
    assert "Traceback" not in err and err.strip().startswith("biped5: interrupted at t = ")
    assert len(err.strip().splitlines()) == 1
    summary = json.loads(summary_path.read_text())
    log = WalkLog.load(log_path)
    assert summary["interrupted"] is True and 0 < summary["stop_time"] < 60
    assert log.n_samples > 0 and log.t[-1] == pytest.approx(summary["stop_time"]) and "KeyboardInterrupt" in log.meta["interrupted"]


def test_import_biped5_leaves_pinocchio_unloaded_until_a_name_is_used():
    """The package's names load on first use, so the command's start-up (``biped5.entry``)
    is inside its Ctrl-C handler; every public name still resolves."""
    code = ("import sys, biped5, biped5.entry; light = 'pinocchio' not in sys.modules; "
            "[getattr(biped5, name) for name in biped5.__all__]; "
            "print(light, 'pinocchio' in sys.modules, sorted(set(biped5.__all__) - set(dir(biped5))))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "True True []"
    assert set(biped5.__all__) == set(biped5._EXPORTS) | {"__version__"}
    code = "import biped5; print(biped5.log.POINT_NAMES[0], biped5.dynamics.__name__)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.split() == [biped5.log.POINT_NAMES[0], "biped5.dynamics"]  # submodules as before
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        biped5.no_such_name


def test_a_ctrl_c_while_the_command_starts_up_is_one_line_and_exit_130(monkeypatch, capsys):
    """A KeyboardInterrupt raised while ``biped5.entry`` imports the command line (what a
    Ctrl-C while Pinocchio loads does) is caught there, as ``cli.main`` catches one in a run."""
    import builtins

    import biped5.entry

    real_import = builtins.__import__

    def interrupted_import(name, globals=None, locals=None, fromlist=(), level=0):
        if name == "cli" and level == 1:
            raise KeyboardInterrupt
        return real_import(name, globals, locals, fromlist, level)

    monkeypatch.setattr(builtins, "__import__", interrupted_import)
    assert biped5.entry.main(["config"]) == 130
    err = capsys.readouterr().err
    assert err == "biped5: interrupted\n"
    monkeypatch.setattr(builtins, "__import__", real_import)
    assert biped5.entry.main(["config"]) == 0 and "[nmpc]" in capsys.readouterr().out


def test_a_reader_that_closes_stdout_early_ends_the_command_quietly_with_exit_141():
    """``biped5 config | head -1``: the writes after the reader left raise BrokenPipeError,
    which the entry point turns into exit 141 (128 + SIGPIPE) with nothing on stderr."""
    code = ("import os, sys; read, write = os.pipe(); os.close(read); os.dup2(write, 1); "
            "import biped5.entry; sys.exit(biped5.entry.main(['config']))")
    run = subprocess.run([sys.executable, "-u", "-c", code], capture_output=True, text=True)
    assert run.returncode == 141 and run.stderr == ""


def test_walk_view_serves_the_walk_it_just_ran(monkeypatch):
    import biped5.viz

    served = []
    monkeypatch.setattr(biped5.viz, "view_log", lambda log, **kw: served.append(log) or 130)
    assert main(["walk", "--quiet", "--duration", SHORT, "--view"]) == 130
    assert len(served) == 1 and served[0].n_samples == 60


def test_every_option_of_every_subcommand_shows_a_default():
    import argparse

    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert {"walk", "config", "view", "plot", "push-limit", "sweep", "long-walk", "mismatch", "draws", "bench"} <= set(sub.choices)
    for name, parser in sub.choices.items():
        text = " ".join(parser.format_help().split())
        for action in parser._actions:
            if not action.option_strings or action.nargs == 0:  # positionals, flags
                continue
            shown = action.default is not None or "default" in (action.help or "")
            assert action.help and shown, f"biped5 {name} {action.option_strings[0]}"
            if action.default is not None and "default" not in action.help:
                default = action.default
                shown_as = ",".join(map(str, default)) if isinstance(default, (list, tuple)) else str(default)
                assert f"(default: {shown_as})" in text, f"biped5 {name} {action.option_strings[0]}"
        assert "(default: True)" not in text and "(default: False)" not in text  # flags show none


@pytest.mark.parametrize("argv", [
    ["sweep", "--json", "afile/s.json"], ["sweep", "--out", "afile"], ["long-walk", "--log", "afile/w.npz"],
    ["mismatch", "--markdown", "afile/m.md"], ["bench", "--json", "afile/b.json"], ["push-limit", "--json", "afile/p.json"],
    ["plot", "x.npz", "--out", "afile/figs"],
])
def test_studies_refuse_an_unwritable_output_before_running(monkeypatch, tmp_path, capsys, argv):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "afile").write_text("x")
    start = time.perf_counter()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert time.perf_counter() - start < 5.0 and "afile is a file, not a folder" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("command", ["view", "plot", "config-from"])
@pytest.mark.parametrize("content", [b"", b"PK\x03\x04 cut short", b"plain text"])
def test_a_broken_log_is_one_line_for_every_command_that_reads_one(tmp_path, capsys, command, content):
    bad = tmp_path / "bad.npz"
    bad.write_bytes(content)
    argv = {"view": ["view", str(bad)], "plot": ["plot", str(bad), "--out", str(tmp_path / "f")],
            "config-from": ["config", "--config-from", str(bad)]}[command]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1 and "not a readable biped5 log" in err


def test_the_same_file_for_two_outputs_and_a_dangling_symlink_are_refused(monkeypatch, tmp_path, capsys):
    monkeypatch.chdir(tmp_path)
    forbid_running(monkeypatch)
    assert main(["walk", "--quiet", "--log", "same.npz", "--summary-json", "./same.npz"]) == 2
    assert "the same file as --log" in capsys.readouterr().err
    (tmp_path / "dangling.npz").symlink_to(tmp_path / "nodir" / "x.npz")
    assert main(["walk", "--quiet", "--log", "dangling.npz"]) == 2
    assert "which does not exist" in capsys.readouterr().err


def test_a_log_is_written_at_exactly_the_path_given(tmp_path):
    assert main(["walk", "--quiet", "--duration", SHORT, "--log", str(tmp_path / "run")]) == 0
    assert [p.name for p in tmp_path.iterdir()] == ["run"] and WalkLog.read(tmp_path / "run").n_samples == 60


def test_an_error_inside_a_toml_table_names_the_file_and_the_table(tmp_path, capsys):
    path = tmp_path / "t.toml"
    path.write_text("[nmpc]\nn_p = 0\n")
    assert main(["config", "--config", str(path)]) == 2
    assert f"[nmpc] of {path}: n_p must be an integer" in capsys.readouterr().err
    path.write_text("[plant.baumgarte]\nalfa = 1.0\n")
    assert main(["config", "--config", str(path)]) == 2
    assert f"unknown key 'alfa' in [plant.baumgarte] of {path} (did you mean 'alpha'?)" in capsys.readouterr().err


@pytest.mark.parametrize("argv, message", [
    (["push-limit", "--tolerance", "0"], "--tolerance: expected a finite number > 0"),
    (["push-limit", "--high", "nan"], "--high: expected a finite number > 0"),
    (["view", "x.npz", "--port", "99999"], "--port: expected a port in [0, 65535]"),
    (["view", "x.npz", "--speed", "inf"], "--speed: expected a finite number > 0"),
    (["long-walk", "--duration", "nan"], "--duration: expected a finite number > 0"),
    (["mismatch", "--duration", "0"], "--duration: expected a finite number > 0"),
])
def test_bad_values_of_the_other_commands_are_refused_by_the_parser(capsys, argv, message):
    with pytest.raises(SystemExit) as info:
        main(argv)
    assert info.value.code == 2 and message in capsys.readouterr().err


def test_push_limit_and_long_walk_errors_name_their_options(capsys):
    assert main(["push-limit", "--duration", "5000"]) == 2
    assert "--duration [s] must be" in capsys.readouterr().err
    assert main(["long-walk", "--duration", "5000"]) == 2
    assert "--duration [s] must be" in capsys.readouterr().err


def test_a_wrong_robot_is_told_everything_wrong_at_once(tmp_path):
    from biped5.model import default_urdf_path

    text = default_urdf_path().read_text().replace('"hip"', '"pelvis"').replace('"swing_knee"', '"knee_b"')
    path = tmp_path / "bad.urdf"
    path.write_text(text)
    with pytest.raises(ModelError) as info:
        biped5.load_model(path)
    assert "missing: swing_knee" in str(info.value) and "missing: hip" in str(info.value)


def test_an_empty_urdf_path_is_refused():
    with pytest.raises(ConfigError, match="non-empty path"):
        WalkConfig(urdf="")


def test_config_from_says_when_the_robot_file_changed_since_the_log(tmp_path, capsys):
    from biped5.model import default_urdf_path

    robot = tmp_path / "mine.urdf"
    robot.write_text(default_urdf_path().read_text())
    log = tmp_path / "a.npz"
    assert main(["walk", "--quiet", "--duration", SHORT, "--urdf", str(robot), "--log", str(log)]) == 0
    assert WalkLog.read(log).meta["urdf_sha256"] == __import__("hashlib").sha256(robot.read_bytes()).hexdigest()
    capsys.readouterr()
    assert main(["walk", "--quiet", "--duration", SHORT, "--config-from", str(log)]) == 0
    assert "changed since the log" not in capsys.readouterr().err
    robot.write_text(robot.read_text() + "<!-- edited -->\n")
    assert main(["walk", "--quiet", "--duration", SHORT, "--config-from", str(log)]) == 0
    assert f"the robot file {robot} changed since the log was made" in capsys.readouterr().err
