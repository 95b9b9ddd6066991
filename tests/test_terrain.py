"""The ground model (biped5.terrain): each spec's heights, slopes and edges, the refused
specs, and the derived grounds (the mean under the hip, the swing rows' ground) against
their definitions."""

from __future__ import annotations

import math

import numpy as np
import pytest

from biped5.errors import ConfigError
from biped5.terrain import FLAT, Terrain


def test_flat_ground_is_zero_everywhere():
    x = np.linspace(-3, 3, 61)
    assert FLAT.is_flat and not FLAT.edges.size
    assert np.array_equal(FLAT.height(x), np.zeros_like(x)) and FLAT.height(0.3) == 0.0
    assert np.array_equal(FLAT.slope(x), np.zeros_like(x))


def test_slope_rises_by_its_angle_after_its_start():
    terrain = Terrain("slope:5@0.6")
    rise = math.tan(math.radians(5))
    assert terrain.height(0.59) == 0 and terrain.slope(0.59) == 0
    assert terrain.height(1.6) == pytest.approx(rise, rel=1e-14) and terrain.slope(2.0) == pytest.approx(rise)
    assert Terrain("slope:-5@0.6").height(1.6) == pytest.approx(-rise, rel=1e-14)
    assert not terrain.edges.size and not terrain.is_flat


def test_step_is_one_edge_and_heights_are_right_continuous():
    terrain = Terrain("step:-0.05@1.0")
    assert terrain.height(0.999) == 0 and terrain.height(1.0) == -0.05 and terrain.height(3.0) == -0.05
    np.testing.assert_array_equal(terrain.edges, [[1.0, 0.0, -0.05]])
    assert terrain.slope(1.0) == 0 and terrain.slope(0.5) == 0


def test_stairs_have_one_edge_per_step_and_flat_treads():
    terrain = Terrain("stairs:0.05,0.30,5@1.0")
    x = 1.0 + 0.3 * np.arange(5)
    np.testing.assert_allclose(terrain.edges[:, 0], x)
    np.testing.assert_allclose(terrain.edges[:, 2] - terrain.edges[:, 1], 0.05)
    np.testing.assert_allclose(terrain.height(x + 0.15), 0.05 * np.arange(1, 6))  # mid-tread
    assert terrain.height(10.0) == pytest.approx(0.25) and terrain.height(0.9) == 0
    assert not np.any(terrain.slope(np.linspace(0, 4, 81)))


def test_points_spec_and_toml_points_are_one_profile():
    text = Terrain("points:0,0;1,0.1;1,0.2;2,0.2")
    table = Terrain(points=[[0, 0], [1, 0.1], [1, 0.2], [2, 0.2]])
    x = np.linspace(-1, 3, 41)
    np.testing.assert_array_equal(text.height(x), table.height(x))
    assert text.height(0.5) == pytest.approx(0.05) and text.slope(0.5) == pytest.approx(0.1)
    np.testing.assert_allclose(text.edges, [[1.0, 0.1, 0.2]])
    assert table.points == ((0.0, 0.0), (1.0, 0.1), (1.0, 0.2), (2.0, 0.2))


@pytest.mark.parametrize("spec, named", [
    ("hill:3@1", "kind"), ("slope:45@0", "DEG"), ("slope:5", "'@X'"), ("step:0@1", "H"),
    ("stairs:0.05,0.3@1", "RISE,RUN,N"), ("stairs:0.05,-0.3,5@1", "RUN"), ("stairs:0.05,0.3,2.5@1", "N"),
    ("step:abc@1", "step H"), ("slope:nan@1", "finite"), ("points:1,0;0,0", "non-decreasing"),
    ("points:0,0;0,1;0,2", "at most two"), ("flat:3", "no parameters"), (3.0, "string"),
])
def test_a_bad_spec_is_refused_naming_its_field(spec, named):
    with pytest.raises(ConfigError, match=named.replace("(", r"\(")):
        Terrain(spec)


def test_mean_height_is_the_window_average_of_the_profile():
    terrain = Terrain("points:0,0;0.4,0.08;0.4,0.12;0.9,0.0")
    window = 0.3
    for x in (-0.3, 0.1, 0.35, 0.4, 0.56, 1.2):  # (no window end on the edge)
        grid = np.linspace(x - window / 2, x + window / 2, 300001)
        value, slope = terrain.mean_height(x, window)
        assert value == pytest.approx(np.trapezoid(terrain.height(grid), grid) / window, abs=2e-6)
        numeric = (terrain.mean_height(x + 1e-6, window)[0] - terrain.mean_height(x - 1e-6, window)[0]) / 2e-6
        assert slope == pytest.approx(numeric, abs=1e-6)


def test_a_sole_across_an_edge_and_a_toe_below_its_top():
    terrain, foot = Terrain("stairs:0.05,0.30,2@1.0"), 0.15
    assert terrain.edge_under_sole(0.90, foot) == pytest.approx(1.0)
    assert terrain.edge_under_sole(0.80, foot) is None and terrain.edge_under_sole(1.0, foot) is None
    assert terrain.edge_under_sole(1.10, foot) is None and terrain.edge_under_sole(1.2, foot) == pytest.approx(1.3)
    assert terrain.toe_clearance(0.9, 0.03, foot) == pytest.approx(-0.02)  # the riser ahead is 5 cm
    assert terrain.toe_clearance(0.9, 0.06, foot) == pytest.approx(0.01)
    assert terrain.toe_clearance(0.5, 0.0, foot) == math.inf


@pytest.mark.parametrize("tilt", [0.0, 0.15])
def test_the_swing_ground_lifts_over_each_edge_and_has_its_derivatives(tilt):
    terrain, foot = Terrain("stairs:0.05,0.30,2@1.0"), 0.15
    margin, ramp, lift = 0.02, 0.04, 0.02
    x = np.linspace(0.5, 2.0, 1501)
    value, slope, curvature = terrain.swing_ground(x, foot, margin, ramp, lift, tilt)
    assert np.all(value >= terrain.height(x) - 1e-15)
    low, high = 1.0 - foot - margin, 1.0 + margin  # a heel here puts the sole across the first edge
    zone = (x > low) & (x < high)
    np.testing.assert_allclose(value[zone], 0.05 + lift + tilt * (high - x[zone]))  # falling forward
    far = (x < low - ramp) | ((x > high + ramp) & (x < 1.3 - foot - margin - ramp))
    np.testing.assert_array_equal(value[far], terrain.height(x[far]))
    eps = 1e-6

    def ground(x):
        return terrain.swing_ground(x, foot, margin, ramp, lift, tilt)

    edges = np.array([1.0, 1.3])
    lows, highs = edges - foot - margin, edges + margin
    kinks = np.concatenate((edges, lows, highs, lows - ramp, highs + ramp))
    smooth = np.abs(x[:, None] - kinks[None]).min(axis=1) > 1e-3  # not at a kink of the ground or a ramp's end
    np.testing.assert_allclose(slope[smooth], ((ground(x + eps)[0] - ground(x - eps)[0]) / (2 * eps))[smooth], atol=1e-5)
    np.testing.assert_allclose(curvature[smooth], ((ground(x + eps)[1] - ground(x - eps)[1]) / (2 * eps))[smooth],
                               atol=1e-3)
    flat_value, flat_slope, flat_curvature = FLAT.swing_ground(x, foot, margin, ramp, lift, tilt)
    assert not np.any(flat_value) and not np.any(flat_slope) and not np.any(flat_curvature)


def test_a_terrain_table_and_the_plants_own_read_the_same_and_round_trip(tmp_path):
    from biped5.config_io import config_to_toml, load_config

    path = tmp_path / "stairs.toml"
    path.write_text('duration = 1.0\n[terrain]\nspec = "stairs:0.05,0.30,5@1.0"\n')
    config = load_config(path)
    assert config.plant.terrain == Terrain("stairs:0.05,0.30,5@1.0")
    path.write_text(config_to_toml(config))
    assert load_config(path) == config
    path.write_text('[terrain]\npoints = [[0.5, 0], [1.5, 0.1]]\n')
    assert load_config(path).plant.terrain.height(1.0) == pytest.approx(0.05)
    path.write_text('[terrain]\nspec = "step:0.05@1"\n[plant.terrain]\nspec = "flat"\n')
    with pytest.raises(ConfigError, match="terrain once"):
        load_config(path)
    path.write_text('[terrain]\nspec = "stairs:0.05,0.30@1.0"\n')
    with pytest.raises(ConfigError, match="RISE,RUN,N"):
        load_config(path)


def test_the_walk_command_refuses_a_bad_terrain_naming_it(capsys):
    from biped5.cli import main

    with pytest.raises(SystemExit) as exit_:
        main(["walk", "--terrain", "step:0.05", "--duration", "0.1"])
    assert exit_.value.code == 2 and "'@X'" in capsys.readouterr().err


def test_the_reachable_step_ends_before_a_landing_zone_it_cannot_cross():
    terrain, foot, margin, ramp = Terrain("stairs:0.05,0.30,3@1.0"), 0.15, 0.02, 0.04
    # the first zone (heels that cross the edge at 1.0, with the margin and both ramps): [0.79, 1.06]
    assert terrain.reachable_step(0.40, 0.42, foot, margin, ramp) == pytest.approx(0.79 - 0.40)
    assert terrain.reachable_step(0.20, 0.42, foot, margin, ramp) == pytest.approx(0.42)  # reach 0.62: clear
    assert terrain.reachable_step(0.65, 0.42, foot, margin, ramp) == pytest.approx(0.42)  # reach 1.07: past it
    # reach 1.04: past the edge but in the exit ramp, where the swing rows' floor is above the
    # ground (no touchdown): as inside the zone
    assert terrain.swing_ground(1.04, foot, margin, ramp, 0.02)[0] > terrain.height(1.04) + 1e-3
    assert terrain.reachable_step(0.62, 0.42, foot, margin, ramp) == pytest.approx(0.79 - 0.62)
    # moving back out of the second zone ([1.09, 1.36]) may not land in the first
    assert terrain.reachable_step(0.85, 0.42, foot, margin, ramp) == pytest.approx(1.09 - 0.85)
    assert FLAT.reachable_step(0.3, 0.42, foot, margin, ramp) == 0.42


def test_a_walk_must_start_on_level_ground():
    from biped5.plant import PlantConfig
    from biped5.scenario import WalkConfig

    WalkConfig(plant=PlantConfig(terrain=Terrain("step:0.05@0.2")))  # ahead of the front toe: fine
    for spec in ("step:0.05@0.1", "slope:5@-0.1", "step:-0.05@-0.29"):
        with pytest.raises(ConfigError, match="level under the initial feet"):
            WalkConfig(plant=PlantConfig(terrain=Terrain(spec)))
