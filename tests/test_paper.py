"""The paper's scenario (SPEC section 4) in closed loop: slow, marked, run by CI."""

import math

import numpy as np
import pytest

from biped5 import NmpcConfig, WalkConfig, run_walk
from biped5.model import THETA_FROM_Q

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def long_walk():
    """Undisturbed adaptive walk long enough for ten steps."""
    return run_walk(WalkConfig(duration=10.0))


@pytest.fixture(scope="module")
def pushed():
    """The paper's push, 400 N m on joint 1 at 1.46 s for 0.2 s, in both modes."""
    return {mode: run_walk(WalkConfig(duration=3.5, push_torque=400.0, nmpc=NmpcConfig(mode=mode)))
            for mode in ("adaptive", "fixed")}


def test_ten_steps_undisturbed_within_every_limit(long_walk):
    s, log = long_walk.summary, long_walk.log
    assert not s["fell"], s["fall_reason"]
    steps = np.array(s["step_lengths"])
    assert steps.size >= 10
    assert np.all((steps > 0.25) & (steps < 0.42 + 0.01))  # below the DSP-reach limit
    assert steps[1:].std() < 0.02  # a regular gait, not alternating long and short steps
    assert 0.27 < s["mean_speed"] < 0.36
    assert s["max_abs_torque"] <= 270.0 + 1e-9
    assert 0.68 - 2e-3 <= s["hip_height_min"] and s["hip_height_max"] <= 0.72 + 2e-3
    assert max(-s["torso_angle_min"], s["torso_angle_max"]) <= math.radians(3.0) + 2e-3
    assert s["swing_height_max"] <= 0.1
    assert s["com_support_margin_min"] >= 0.0  # CoM inside the support area at every sample
    assert s["dsp_constraint_error_max"] < 1e-6
    assert s["qp_failures"] == 0


def test_swing_foot_path_rises_then_falls_in_every_step(long_walk):
    log = long_walk.log
    height = log.points[:, 5, 1]
    ssp = log.phase == 1
    starts = np.flatnonzero(np.diff(ssp.astype(int)) == 1) + 1
    ends = np.flatnonzero(np.diff(ssp.astype(int)) == -1) + 1
    for a, b in zip(starts, ends):
        swing = height[a:b]
        peak = int(np.argmax(swing))
        assert 0 < peak < len(swing) - 1  # a single hump: up, then down
        assert swing[peak] > 0.05


def test_push_adaptive_shortens_the_step_and_survives(pushed, long_walk):
    adaptive = pushed["adaptive"].summary
    assert not adaptive["fell"], adaptive["fall_reason"]
    undisturbed = long_walk.summary["step_lengths"]
    # the push acts in the second single support: that step lands sooner and shorter
    assert adaptive["step_lengths"][1] < undisturbed[1] - 0.01


def test_push_fixed_step_falls(pushed):
    fixed = pushed["fixed"].summary
    assert fixed["fell"]
    assert "support area" in fixed["fall_reason"]
    assert 1.46 < fixed["fall_time"] < 2.5
