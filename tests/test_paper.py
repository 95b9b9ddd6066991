"""The paper's scenario (SPEC section 4) in closed loop, on the physical contact model:
slow, marked, run by CI. The figures asserted are biped5's (docs/results.md), not the
paper's where they differ (docs/results.md says how, docs/model_choices.md why)."""

import math

import numpy as np
import pytest

from biped5 import NmpcConfig, PlantConfig, WalkConfig, run_walk
from biped5.model import FOOT_LENGTH, load_model
from biped5.state import Phase
from log_physics import ground_force

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def long_walk():
    """Undisturbed adaptive walk long enough for ten steps."""
    return run_walk(WalkConfig(duration=10.0))


@pytest.fixture(scope="module")
def pushed():
    """The paper's push, 400 N m on joint 1 at 1.46 s for 0.2 s, in both modes and both
    contact models."""
    return {(mode, contact): run_walk(WalkConfig(duration=3.5, push_torque=400.0, nmpc=NmpcConfig(mode=mode),
                                                 plant=PlantConfig(contact=contact)))
            for mode in ("adaptive", "fixed") for contact in ("physical", "ideal")}


def test_ten_steps_undisturbed_within_every_limit(long_walk):
    s, log = long_walk.summary, long_walk.log
    assert not s["fell"], s["fall_reason"]
    steps = np.array(s["step_lengths"])
    assert steps.size >= 10
    assert np.all((steps > 0.2) & (steps < 0.42 + 0.01))
    # a regular gait, not alternating long and short steps (of 0.2 and 0.4 m): over the 8
    # draws of the default 10 s walk (`biped5 draws`) the std is 15-21 mm
    assert steps[1:].std() < 0.025
    assert 0.27 < s["mean_speed"] < 0.33  # the command is 0.3 m/s
    assert s["max_abs_torque"] <= 270.0 + 1e-9
    assert 0.68 - 2e-3 <= s["hip_height_min"] and s["hip_height_max"] <= 0.72 + 2e-3
    assert max(-s["torso_angle_min"], s["torso_angle_max"]) <= math.radians(3.0) + 2e-3
    assert s["swing_height_max"] <= 0.1
    assert s["com_support_margin_min"] >= 0.0  # CoM inside the support area at every sample
    assert s["dsp_constraint_error_max"] < 1e-6
    assert s["qp_failures"] == 0
    # the ground reaction recomputed from the CoM's motion is the logged one; in single
    # support it lies in the stance foot's cone with its CoP on the sole; gentle landings
    force = ground_force(log, load_model().total_mass)
    assert force.residual.max() < 0.05  # [N]
    ssp = force.phase == Phase.SSP
    fx, fn = force.from_com[ssp].T
    assert fn.min() > 0 and np.all(np.abs(fx) <= 0.7 * fn)
    cop = -force.ankle_torque[ssp] / fn
    assert np.all((cop >= 0) & (cop <= FOOT_LENGTH))
    assert s["landing_speed_max"] <= 0.6 and s["impact_friction_ratio_max"] <= 0.7
    assert s["impacts_to_ssp"] == 0  # every landing keeps both feet down: a DSP follows


def test_fixed_baseline_walks_undisturbed_at_its_step_length():
    """SPEC: the baseline must walk undisturbed. Fixed mode lands at L_fix and keeps the CoM
    inside the support area (C16: w22 is eq. 8's at the toe, the urgency eq. 8 has at the
    edge of the support; at w22 = h e the CoM runs past the toe)."""
    config = NmpcConfig(mode="fixed")
    s = run_walk(WalkConfig(duration=5.0, nmpc=config)).summary
    assert not s["fell"], s["fall_reason"]
    steps = np.array(s["step_lengths"])
    assert steps.size >= 5 and np.all(np.abs(steps - config.fixed_step) < 0.01)
    assert s["com_support_margin_min"] >= 0.0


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
        assert swing[peak] > 0.03  # clear of the ground


def test_paper_push_is_beyond_the_contact_cone(pushed):
    """400 N m on the stance ankle pitches the robot harder than a 0.15 m foot can resist:
    in the physical model both modes lose the foot's contact at the push's onset."""
    for mode in ("adaptive", "fixed"):
        s = pushed[(mode, "physical")].summary
        assert s["fell"] and "foot" in s["fall_reason"], s["fall_reason"]
        assert 1.46 <= s["fall_time"] < 1.5


def test_paper_push_on_the_ideal_plant_reports_the_cone_it_needs(pushed):
    """On the ideal (pinned-ankle) plant the run goes on past the onset, and what the push
    takes from the feet is reported: reactions outside the cone (a pulling stance foot, a
    CoP off the sole or a friction ratio over mu), which the physical plant would not allow."""
    for mode in ("adaptive", "fixed"):
        s = pushed[(mode, "ideal")].summary
        assert s["contact"] == "ideal"
        assert not s["fell"] or s["fall_time"] > 1.5  # no contact fall at the onset
        needs = min(s["normal_force_min"]["stance"], s["cop_margin_min"]) < 0 or s["friction_ratio_max"] > 0.7
        assert needs  # outside the cone somewhere: the physical plant is right to end the run
