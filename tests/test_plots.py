"""Tests of biped5.plots on synthetic walk logs with known steps."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from biped5.log import LogRecorder, WalkLog
from biped5.plots import FILE_NAMES, default_labels, plot_walk, walk_figures
from biped5.state import Phase

DT = 0.005  # sample period [s]
FOOT = 0.15  # F_L [m]
DSP_TIME = 0.15  # DSP duration after each impact [s]
# Dyadic lengths are exact in binary, so x_b(after) - x_b(before) reproduces them exactly.
LENGTHS = (0.4375, 0.3125)  # [m]
IMPACTS = (0.8025, 1.6025)  # between sample instants, like a located impact [s]
PUSH = (1.46, 1.66)  # [s]


def synthetic_log(t_end: float = 2.2, fall: bool = False, with_events: bool = True) -> WalkLog:
    """A point-mass-like walker: parabolic swing, stance_ankle_x jumping by LENGTHS at
    IMPACTS, DSP at the start and for DSP_TIME after each impact, and a piecewise-linear
    CoM inside the support area that reaches x_b + 0.02 m at each liftoff."""
    feet = np.cumsum((-0.3, 0.3) + LENGTHS)  # rear, stance, then each landing [m]
    liftoffs = (0.3,) + tuple(t + DSP_TIME for t in IMPACTS)
    knots_t = (0.0, liftoffs[0], IMPACTS[0], liftoffs[1], IMPACTS[1], liftoffs[2], 2.2)
    knots_x = (-0.15, 0.02, 0.14, feet[2] + 0.02, feet[2] + 0.14, feet[3] + 0.02, feet[3] + 0.14)
    rec = LogRecorder()
    for t in np.arange(0.0, t_end + DT / 2, DT):
        n = int(np.searchsorted(IMPACTS, t, side="right"))  # impacts so far
        rear, stance = feet[n], feet[n + 1]
        ssp = t >= liftoffs[n]
        com_x = np.interp(t, knots_t, knots_x)
        segment = min(int(np.searchsorted(knots_t, t, side="right")), len(knots_t) - 1)
        com_speed = np.diff(knots_x)[segment - 1] / np.diff(knots_t)[segment - 1]
        if ssp:
            s = (t - liftoffs[n]) / (IMPACTS[n] - liftoffs[n]) if n < len(IMPACTS) else 0.0
            swing = (rear + s * (feet[min(n + 2, len(feet) - 1)] - rear), 0.36 * s * (1 - s))
            lo = stance
        else:
            swing, lo = (rear, 0.0), rear
        hi = stance + FOOT
        hip = (com_x, 0.70 + 0.01 * np.cos(4 * np.pi * t))
        ankle = (stance, 0.0)
        knee = ((ankle[0] + hip[0]) / 2, hip[1] / 2)
        pushed = PUSH[0] <= t < PUSH[1]
        bad = fall and t >= t_end - DT / 2  # last sample of a fall is non-finite
        rec.sample(
            t=t,
            phase=Phase.SSP if ssp else Phase.DSP,
            stance_leg=n % 2,
            q=np.zeros(5),
            v=np.zeros(5),
            torque=250 * np.sin(2 * np.pi * t * np.arange(1, 6) / 3),
            disturbance=[400.0 if pushed else 0.0, 0, 0, 0, 0],
            stance_ankle_x=stance,
            points=[ankle, knee, hip, (hip[0], hip[1] + 0.5), knee, swing],
            com=(np.nan, np.nan) if bad else (com_x, 0.9),
            com_velocity=(com_speed, 0.0),
            stance_force=(0.0, 801.0),
            stance_cop_x=stance + 0.05,
            rear_force=(0.0, 0.0),
            support_min=lo,
            support_max=hi,
            support_margin=np.nan if bad else min(com_x - lo, hi - com_x),
            constraint_error=0.0,
        )
    if with_events:
        for kind, when in (("impact", IMPACTS), ("liftoff", liftoffs), ("push_start", PUSH[:1]),
                           ("push_end", PUSH[1:])):
            for time in when:
                if time <= t_end:
                    rec.event(time, kind)
    meta = {"mode": "adaptive"}
    if fall:
        rec.event(t_end, "fall")
        meta.update(fell=True, fall_time=t_end, fall_reason="support")
    return rec.finish(meta)


@pytest.fixture
def walk() -> WalkLog:
    return synthetic_log()


def assert_pngs(paths, out_dir) -> None:
    """The four files exist and each is a real, non-blank image."""
    assert [p.name for p in paths] == list(FILE_NAMES)
    for path in paths:
        assert path.parent == out_dir and path.is_file()
        image = imread(path)
        assert image.shape[0] > 400 and image.shape[1] > 400
        rgb = image[..., :3].reshape(-1, 3)
        assert np.ptp(rgb, axis=0).max() > 0.5  # not a single colour
        assert np.mean(rgb.min(axis=1) < 0.9) > 0.01  # more than a blank page's worth of ink


def test_step_lengths_exact(walk):
    assert np.array_equal(walk.step_lengths(), np.array(LENGTHS))


def test_step_times_are_the_impact_events(walk):
    assert np.array_equal(walk.step_times(), np.array(IMPACTS))


def test_step_times_without_events_use_the_first_sample_after_the_jump():
    log = synthetic_log(with_events=False)
    expected = [log.t[np.flatnonzero(log.t > t)[0]] for t in IMPACTS]
    assert np.array_equal(log.step_times(), expected)
    assert np.array_equal(log.step_lengths(), np.array(LENGTHS))


def test_no_step_before_the_first_impact():
    log = synthetic_log(t_end=0.5)
    assert log.step_lengths().shape == (0,) and log.step_times().shape == (0,)


def test_paper_like_lengths_to_rounding():
    log = synthetic_log()
    log.arrays["stance_ankle_x"] = np.where(log.t < IMPACTS[0], 0.0,
                                            np.where(log.t < IMPACTS[1], 0.43, 0.75))
    assert np.allclose(log.step_lengths(), [0.43, 0.32], rtol=0, atol=1e-12)


def test_plot_one_log(walk, tmp_path):
    out = tmp_path / "one"
    assert_pngs(plot_walk(walk, out), out)


def test_plot_two_logs_after_save_and_load(walk, tmp_path):
    fixed = WalkLog.load(synthetic_log(t_end=1.8, fall=True).save(tmp_path / "fixed.npz"))
    out = tmp_path / "two"
    assert_pngs(plot_walk([walk, fixed], out, labels=["adaptive", "fixed"]), out)


def test_plot_fallen_log(tmp_path):
    log = synthetic_log(t_end=1.7, fall=True)
    assert_pngs(plot_walk([log], tmp_path), tmp_path)


def test_fall_without_time_uses_last_sample(tmp_path):
    log = synthetic_log(t_end=1.7, fall=True)
    log.meta["fall_time"] = None
    assert_pngs(plot_walk(log, tmp_path), tmp_path)


def test_bad_arguments(walk, tmp_path):
    with pytest.raises(ValueError):
        plot_walk([], tmp_path)
    with pytest.raises(ValueError):
        plot_walk([walk, walk], tmp_path, labels=["only one"])


# ----------------------------------------------------------------------------- labels, limits, legs


def _lines(ax, label_part: str):
    return [line for line in ax.get_lines() if label_part in line.get_label()]


def _dashed_levels(ax) -> set[float]:
    """y of every horizontal dashed reference line of an axis."""
    levels = set()
    for line in ax.get_lines():
        y = np.asarray(line.get_ydata(), float)
        if line.get_linestyle() == "--" and y.size == 2 and y[0] == y[1]:
            levels.add(round(float(y[0]), 9))
    return levels


def test_limits_are_each_logs_config(walk):
    strict = synthetic_log()
    strict.meta["config"] = {"nmpc": {"torque_limit": 200.0, "desired_speed": 0.45, "hip_min": 0.66},
                             "plant": {"fall_margin": 0.02}}
    default_only = _dashed_levels(walk_figures(walk)[1].axes[0])
    assert default_only == {270.0, -270.0}  # an old log without config: the paper's values
    positions, torques, com, speed = walk_figures(strict)
    assert _dashed_levels(torques.axes[0]) == {200.0, -200.0}
    assert _dashed_levels(speed.axes[0]) == {0.45}
    assert _dashed_levels(positions.axes[1]) == {0.66, 0.72}  # hip_max not in the config: default
    assert _dashed_levels(com.axes[1]) == {-0.02}
    both = walk_figures([walk, strict], labels=["paper", "strict"])[1].axes[0]
    assert _dashed_levels(both) == {270.0, -270.0, 200.0, -200.0}
    assert {"±270 N m (paper)", "±200 N m (strict)"} <= {line.get_label() for line in both.get_lines()}


def test_default_labels_tell_two_logs_of_one_mode_apart(walk):
    assert default_labels([walk, synthetic_log(), walk]) == ["adaptive", "adaptive (2)", "adaptive (3)"]
    torques = walk_figures([walk, synthetic_log()])[1].axes[0]
    assert {"adaptive", "adaptive (2)"} <= {line.get_label() for line in torques.get_lines()}


def test_ankle_positions_follow_the_physical_legs_without_relabelling_jumps():
    log = synthetic_log()
    impacts = np.flatnonzero(np.diff(log.stance_leg) != 0) + 1  # first sample after each impact
    assert impacts.size == len(IMPACTS)
    # as in the plant, the landing ankle is where the swing ankle touched down: no motion
    # between the two samples around the impact except the relabelling
    log.arrays["points"][impacts - 1, 5] = log.points[impacts, 0]
    log.arrays["points"][impacts, 5] = log.points[impacts - 1, 0]
    swing_x = log.points[:, 5, 0]
    assert np.all(np.abs(swing_x[impacts] - swing_x[impacts - 1]) > 0.3)  # the old "swing foot x" jumps
    ax_x, _, ax_height = walk_figures(log)[0].axes[:3]
    for leg in ("leg_a", "leg_b"):
        (x_line,) = _lines(ax_x, f"{leg} ankle x")
        (z_line,) = _lines(ax_height, f"{leg} ankle (")
        x, z = np.asarray(x_line.get_ydata()), np.asarray(z_line.get_ydata())
        assert np.all(np.abs(x[impacts] - x[impacts - 1]) < 1e-9)
        assert np.all(np.abs(z[impacts] - z[impacts - 1]) < 1e-9)
    # leg A starts as the stance leg, then lands second: its ankle x is the stance_ankle_x it holds
    a_x = log.leg_points()["leg_a"][0][:, 0]
    stance_a = log.stance_leg == 0
    assert np.array_equal(a_x[stance_a], log.points[stance_a, 0, 0])
    assert np.array_equal(a_x[~stance_a], log.points[~stance_a, 5, 0])


def test_cli_plot_labels_each_log_and_refuses_a_wrong_count(tmp_path, capsys):
    from biped5.cli import main

    a = synthetic_log().save(tmp_path / "a.npz")
    b = synthetic_log(t_end=1.8, fall=True).save(tmp_path / "b.npz")
    assert main(["plot", str(a), str(b), "--labels", "adaptive", "fixed", "--out", str(tmp_path / "figs")]) == 0
    assert len(capsys.readouterr().out.split()) == len(FILE_NAMES)
    assert main(["plot", str(a), str(b), "--labels", "adaptive", "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err.strip()
    assert "--labels" in err and "1 labels for 2 logs" in err and "\n" not in err
    assert not (tmp_path / "no").exists()


# ----------------------------------------------------------------------------- terrain

STAIRS = "stairs:0.05,0.3,3@0.2"


def _on(spec: str, log: WalkLog | None = None) -> WalkLog:
    log = synthetic_log() if log is None else log
    log.meta["config"] = {"plant": {"terrain": {"spec": spec, "points": []}}}
    return log


def test_flat_ground_keeps_the_three_position_panels(walk):
    for log in (walk, _on("flat")):
        positions = walk_figures(log)[0]
        assert len(positions.axes) == 3
        assert not any("ground" in line.get_label() for ax in positions.axes for line in ax.get_lines())
        assert positions.axes[2].get_xlabel() == "time t [s]"


def test_side_view_draws_the_terrain_under_the_paths(tmp_path):
    log = _on(STAIRS)
    terrain = log.terrain
    positions = walk_figures(log)[0]
    assert len(positions.axes) == 4
    ax_side = positions.axes[3]
    assert ax_side.get_xlabel() == "x [m]" and positions.axes[2].get_xlabel() == "time t [s]"
    (ground,) = _lines(ax_side, "ground")
    x, h = np.asarray(ground.get_xdata(), float), np.asarray(ground.get_ydata(), float)
    # it spans the walk and is the terrain's height at its x ...
    assert x[0] < log.points[..., 0].min() and x[-1] > log.points[..., 0].max()
    single = np.ones(len(x), dtype=bool)
    pairs = np.flatnonzero(np.diff(x) == 0)
    single[pairs] = single[pairs + 1] = False
    np.testing.assert_allclose(h[single], terrain.height(x[single]), atol=1e-12)
    # ... with every edge drawn upright: (before, after) at the edge's x
    np.testing.assert_allclose(np.column_stack((x[pairs], h[pairs], h[pairs + 1])), terrain.edges, atol=1e-12)
    np.testing.assert_allclose(terrain.edges[:, 2], [0.05, 0.10, 0.15])
    # between its points the line is the terrain too (piecewise linear)
    for (x0, h0), (x1, h1) in zip(np.column_stack((x, h))[:-1], np.column_stack((x, h))[1:]):
        if x1 > x0:
            mid = (x0 + x1) / 2
            assert terrain.height(mid) == pytest.approx((h0 + h1) / 2, abs=1e-12)
    # the paths drawn over it are the log's
    (hip,) = _lines(ax_side, "hip (")
    np.testing.assert_array_equal(hip.get_xdata(), log.points[:, 2, 0])
    np.testing.assert_array_equal(hip.get_ydata(), log.points[:, 2, 1])
    assert len(_lines(ax_side, "ankle (")) == 2
    assert_pngs(plot_walk(log, tmp_path), tmp_path)


def test_side_view_labels_each_runs_ground_when_they_differ(tmp_path):
    stairs, slope = _on(STAIRS), _on("slope:5@0.1", synthetic_log(t_end=1.8, fall=True))
    positions = walk_figures([stairs, slope], labels=["stairs", "slope"])[0]
    ax_side = positions.axes[3]
    (a,) = _lines(ax_side, "ground (stairs)")
    (b,) = _lines(ax_side, "ground (slope)")
    np.testing.assert_allclose(b.get_ydata(), slope.terrain.height(np.asarray(b.get_xdata())), atol=1e-12)
    assert a.get_linestyle() != b.get_linestyle()
    one = walk_figures([stairs, _on(STAIRS)], labels=["a", "b"])[0].axes[3]
    assert [line.get_label() for line in _lines(one, "ground")] == ["ground"]
    assert_pngs(plot_walk([stairs, slope], tmp_path), tmp_path)


def test_on_terrain_the_time_plots_show_heights_above_the_ground():
    """The hip's height above the ground's mean under it and each ankle's above the ground
    under it, as the SPEC bounds drawn beside them measure them."""
    from biped5.nmpc import NmpcConfig

    log = _on(STAIRS)
    terrain, positions = log.terrain, walk_figures(log)[0]
    ax_hip, ax_ankle = positions.axes[1], positions.axes[2]
    (hip,) = _lines(ax_hip, "hip (")
    expected = log.points[:, 2, 1] - terrain.mean_height(log.points[:, 2, 0], NmpcConfig().hip_ground_window)[0]
    np.testing.assert_allclose(np.asarray(hip.get_ydata(), float), expected[:len(hip.get_ydata())], atol=1e-12)
    assert "above the ground" in ax_hip.get_ylabel() and "above the ground" in ax_ankle.get_ylabel()
    for leg, (ankle, _) in log.leg_points().items():
        (line,) = _lines(ax_ankle, f"{leg} ankle (")
        y = np.asarray(line.get_ydata(), float)
        np.testing.assert_allclose(y, (ankle[:, 1] - terrain.height(ankle[:, 0]))[:len(y)], atol=1e-12)
    assert np.ptp(terrain.height(log.points[:, 2, 0])) > 0  # (the synthetic walk crosses an edge)
