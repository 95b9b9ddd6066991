"""Tests of biped5.viz on a synthetic walk log built from SPEC section 1's kinematics."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
import time

import meshcat
import numpy as np
import pytest
import umsgpack

from biped5 import live, viz
from biped5.log import POINT_NAMES, LogRecorder
from biped5.state import Phase

LENGTHS = (0.41, 0.41, 0.50, 0.41, 0.41)  # l_i [m], SPEC section 1
MASSES = (5.93, 10.9, 48.0, 10.9, 5.93)  # m_i [kg]
COM_OFFSETS = (0.258, 0.258, 0.391, 0.258, 0.258)  # d_i [m] from each link's lower joint
STEP_TIME = 0.6  # [s]
THETA_START = np.array([-0.25, -0.15, 0.0, 0.15, 0.25])  # [rad] right after an impact
PUSH = (0.3, 0.5, 400.0)  # start [s], end [s], torque on joint 1 [N m]


def _e(theta):
    return np.array([np.sin(theta), np.cos(theta)])


def _chain(theta, x_b):
    """SPEC section 1: world points (POINT_NAMES order) and CoM of the chain."""
    ankle1 = np.array([x_b, 0.0])
    knee1 = ankle1 + LENGTHS[0] * _e(theta[0])
    hip = knee1 + LENGTHS[1] * _e(theta[1])
    top = hip + LENGTHS[2] * _e(theta[2])
    knee2 = hip - LENGTHS[3] * _e(theta[3])
    tip = knee2 - LENGTHS[4] * _e(theta[4])
    lower = (ankle1, knee1, hip, knee2, tip)  # each link's lower joint
    link_coms = [p + d * _e(th) for p, d, th in zip(lower, COM_OFFSETS, theta, strict=True)]
    com = np.average(link_coms, axis=0, weights=MASSES)
    return np.array([ankle1, knee1, hip, top, knee2, tip]), com


def make_log(duration: float, dt: float):
    """A periodic two-leg walk: each step sweeps THETA_START to its relabelled mirror image,
    the swing knee bends mid-step, the torso sways, and at each step's end the swing tip is on
    the ground, where the legs are relabelled (theta' = reversed theta, x_b' = x_e)."""
    rec = LogRecorder()
    x_b, step = 0.0, 0
    for t in np.arange(round(duration / dt)) * dt:
        while t >= (step + 1) * STEP_TIME - 1e-9:  # impact: relabel
            x_b = _chain(-THETA_START, x_b)[0][5, 0]
            step += 1
            rec.event(step * STEP_TIME, "impact")
        s = t / STEP_TIME - step
        theta = THETA_START * (1 - 2 * s)
        theta[2] = 0.03 * np.sin(2 * np.pi * t)
        theta[4] += 0.6 * np.sin(np.pi * s)
        points, com = _chain(theta, x_b)
        phase = Phase.DSP if s < 0.1 else Phase.SSP
        support_min = points[5, 0] if phase == Phase.DSP else x_b
        pushed = PUSH[0] <= t < PUSH[1]
        rec.sample(
            t=t,
            phase=phase,
            stance_leg=step % 2,
            q=np.concatenate([theta[:1], np.diff(theta)]),
            v=np.zeros(5),
            torque=np.zeros(5),
            disturbance=np.array([PUSH[2] if pushed else 0.0, 0, 0, 0, 0]),
            stance_ankle_x=x_b,
            points=points,
            com=com,
            com_velocity=np.zeros(2),
            stance_force=np.array([0.0, 9.81 * sum(MASSES)]),
            stance_cop_x=x_b,
            rear_force=np.zeros(2),
            support_min=support_min,
            support_max=x_b + viz.FOOT_LENGTH,
            support_margin=min(com[0] - support_min, x_b + viz.FOOT_LENGTH - com[0]),
            constraint_error=0.0,
        )
    rec.event(PUSH[0], "push_start")
    rec.event(PUSH[1], "push_end")
    return rec.finish({"source": "tests/test_viz.py synthetic walk"})


@pytest.fixture(scope="module")
def walk_log():
    """Two steps (1.2 s at 100 Hz), relabelled at 0.6 s, pushed from 0.3 s to 0.5 s."""
    return make_log(2 * STEP_TIME, 0.01)


class FakeWindow:
    """Meshcat viewer window that packs and keeps commands instead of sending them."""

    web_url = "http://127.0.0.1:7000/static/"

    def __init__(self):
        self.commands = []

    def send(self, command):
        self.commands.append(umsgpack.unpackb(umsgpack.packb(command.lower())))


def _row(name):
    return POINT_NAMES.index(name)


def _embedded_commands(text):
    """Decode the msgpack commands embedded in a recorded HTML page."""
    match = re.search(
        r'<script id="meshcat-commands" type="application/json">(.*?)</script>', text, re.S
    )
    return [umsgpack.unpackb(base64.b64decode(c)) for c in json.loads(match.group(1))]


def test_link_transforms_put_link_ends_on_log_points(walk_log):
    objects = viz.scene_objects(walk_log)
    for k in range(walk_log.n_samples):
        ends = viz.link_endpoints(walk_log.points[k], walk_log.stance_leg[k])
        for name, pose in viz.link_transforms(walk_log.points[k], walk_log.stance_leg[k]).items():
            a, b = ends[name]
            half = objects[name][0].height / 2  # cylinder along its local y
            y = viz.LEG_Y.get(name.split("/")[0], 0.0)
            np.testing.assert_allclose(pose @ [0, -half, 0, 1], [a[0], y, a[1], 1], atol=1e-9)
            np.testing.assert_allclose(pose @ [0, half, 0, 1], [b[0], y, b[1], 1], atol=1e-9)
            np.testing.assert_allclose(pose[:3, :3] @ pose[:3, :3].T, np.eye(3), atol=1e-12)
            assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)


def test_every_link_uses_log_points_once(walk_log):
    ends = viz.link_endpoints(walk_log.points[0], 0)
    p = walk_log.points[0]
    np.testing.assert_array_equal(ends["torso"][0], p[_row("hip")])
    np.testing.assert_array_equal(ends["torso"][1], p[_row("torso_top")])
    for leg in viz.LEGS:
        np.testing.assert_array_equal(ends[f"{leg}/thigh"][1], p[_row("hip")])
        np.testing.assert_array_equal(ends[f"{leg}/shank"][1], ends[f"{leg}/thigh"][0])


def test_feet_support_and_com_markers(walk_log):
    for k in (0, 40, 59, 60, 119):
        poses, _ = viz.sample_state(walk_log, k, x_view=0.0)
        for leg, (ankle, _) in viz.leg_points(walk_log.points[k], walk_log.stance_leg[k]).items():
            heel = poses[f"{leg}/foot"] @ [-viz.FOOT_LENGTH / 2, 0, 0, 1]
            assert heel[0] == pytest.approx(ankle[0], abs=1e-12)
        support = poses["support"]
        assert (support @ [-0.5, 0, 0, 1])[0] == pytest.approx(walk_log.support_min[k], abs=1e-12)
        assert (support @ [0.5, 0, 0, 1])[0] == pytest.approx(walk_log.support_max[k], abs=1e-12)
        np.testing.assert_allclose(
            poses["com_ground"][[0, 2], 3], [walk_log.com[k, 0], 0.0], atol=1e-12
        )
        np.testing.assert_allclose(poses["com"][[0, 2], 3], walk_log.com[k], atol=1e-12)


def test_leg_identity_follows_stance_leg(walk_log):
    stance = walk_log.stance_leg
    assert set(stance.tolist()) == {0, 1}
    for k in range(walk_log.n_samples):
        p, s = walk_log.points[k], stance[k]
        legs = viz.leg_points(p, s)
        stance_pts = (p[_row("stance_ankle")], p[_row("stance_knee")])
        swing_pts = (p[_row("swing_ankle")], p[_row("swing_knee")])
        np.testing.assert_array_equal(legs["leg_a"], stance_pts if s == 0 else swing_pts)
        np.testing.assert_array_equal(legs["leg_b"], swing_pts if s == 0 else stance_pts)
    # Across the relabelling the physical legs move continuously, the labels jump.
    k = int(np.flatnonzero(np.diff(stance))[0])
    ankle_a = [viz.leg_points(walk_log.points[i], stance[i])["leg_a"][0] for i in (k, k + 1)]
    assert np.linalg.norm(ankle_a[1] - ankle_a[0]) < 0.05
    stance_ankle = walk_log.points[[k, k + 1], _row("stance_ankle")]
    assert np.linalg.norm(stance_ankle[1] - stance_ankle[0]) > 0.2
    # Each physical leg has one colour, leg A orange-ish and leg B blue-ish.
    objects = viz.scene_objects(walk_log)
    for leg in viz.LEGS:
        colors = {objects[f"{leg}/{part}"][1].color for part in ("shank", "thigh", "foot")}
        assert colors == {viz.LEG_COLORS[leg]}
    r, g, b = (
        (viz.LEG_COLORS["leg_a"] >> 16) & 255,
        (viz.LEG_COLORS["leg_a"] >> 8) & 255,
        viz.LEG_COLORS["leg_a"] & 255,
    )
    assert r > g > b
    r, g, b = (
        (viz.LEG_COLORS["leg_b"] >> 16) & 255,
        (viz.LEG_COLORS["leg_b"] >> 8) & 255,
        viz.LEG_COLORS["leg_b"] & 255,
    )
    assert b > g > r


def test_push_drawn_only_while_disturbed(walk_log):
    visible = np.array([viz.sample_state(walk_log, k, 0.0)[1] for k in range(walk_log.n_samples)])
    np.testing.assert_array_equal(visible, np.any(walk_log.disturbance != 0, axis=1))
    assert visible.any() and not visible.all()


def test_record_html_is_self_contained_and_animated(walk_log, tmp_path):
    fps = 50
    path = viz.record_html(walk_log, tmp_path / "sub" / "walk.html", fps=fps)
    text = path.read_text(encoding="utf-8")
    assert not re.search(r"<script[^>]*\bsrc\s*=", text, re.I)
    assert not re.search(r"<link[^>]*\bhref\s*=", text, re.I)
    assert "MeshCat.Viewer" in text
    commands = _embedded_commands(text)
    assert commands[0]["type"] == "set_property" and commands[-1]["type"] == "set_animation"
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {f"/meshcat/{viz.ROOT}/{name}" for name in viz.scene_objects(walk_log)} == objects
    clips = {a["path"]: a["clip"] for a in commands[-1]["animations"]}
    shank = clips[f"/meshcat/{viz.ROOT}/leg_a/shank"]
    assert shank["fps"] == fps
    positions = next(tr for tr in shank["tracks"] if tr["name"] == ".position")["keys"]
    # Frame n plays at n / fps [s] = simulated time; the frame shows the latest sample.
    t = walk_log.t
    assert positions[0]["time"] == 0 and positions[-1]["time"] == int(np.floor(t[-1] * fps + 1e-9))
    for key in positions:
        k = np.searchsorted(t, key["time"] / fps + 1e-9, side="right") - 1
        expected = viz.link_transforms(walk_log.points[k], walk_log.stance_leg[k])["leg_a/shank"][
            :3, 3
        ]
        np.testing.assert_allclose(key["value"], expected, atol=1e-6)  # single-precision floats
    quaternions = next(tr for tr in shank["tracks"] if tr["name"] == ".quaternion")["keys"]
    for key in quaternions[::7]:
        k = np.searchsorted(t, key["time"] / fps + 1e-9, side="right") - 1
        expected = viz.link_transforms(walk_log.points[k], walk_log.stance_leg[k])["leg_a/shank"][
            :3, :3
        ]
        x, y, z, w = key["value"]  # three.js order
        np.testing.assert_allclose(
            meshcat.transformations.quaternion_matrix([w, x, y, z])[:3, :3], expected, atol=1e-6
        )
    push = clips[f"/meshcat/{viz.ROOT}/push"]
    shown = next(tr for tr in push["tracks"] if tr["name"] == ".visible")
    assert shown["type"] == "boolean"
    switches = [(key["time"] / fps, key["value"]) for key in shown["keys"]]
    on = [time for time, value in switches if value]
    assert min(on) == pytest.approx(PUSH[0]) and max(on) < PUSH[1]
    assert switches[0] == (0.0, False) and switches[-1][1] is False


def test_record_html_long_walk_is_fast_and_small(tmp_path):
    log = make_log(60.0, 0.005)  # 12000 samples
    start = time.perf_counter()
    path = viz.record_html(log, tmp_path / "long.html", fps=50)
    elapsed = time.perf_counter() - start
    size_mb = path.stat().st_size / 1e6
    print(f"60 s walk: record_html {elapsed:.1f} s, {size_mb:.1f} MB")
    assert elapsed < 30
    assert size_mb < 15
    clips = _embedded_commands(path.read_text(encoding="utf-8"))[-1]["animations"]
    assert (
        max(key["time"] for clip in clips for tr in clip["clip"]["tracks"] for key in tr["keys"])
        == 3000 - 1
    )


def test_play_sets_transforms_in_real_time(walk_log):
    window = FakeWindow()
    viewer = meshcat.Visualizer(window=window)
    start = time.perf_counter()
    assert viz.play(walk_log, viewer, speed=4.0) is viewer
    duration = walk_log.t[-1] / 4.0
    assert duration <= time.perf_counter() - start < duration + 1.0
    shank = [
        c
        for c in window.commands
        if c["type"] == "set_transform" and c["path"].endswith("leg_a/shank")
    ]
    assert len(shank) > 10
    last = viz.link_transforms(walk_log.points[-1], walk_log.stance_leg[-1])["leg_a/shank"]
    np.testing.assert_allclose(np.reshape(shank[-1]["matrix"], (4, 4)).T, last, atol=1e-12)
    camera = [c for c in window.commands if c["path"] == "/Cameras/default/rotated/<object>"]
    assert {c["property"] for c in camera} == {"position", "fov"}
    with pytest.raises(ValueError):
        viz.play(walk_log, viewer, speed=0.0)


def test_show_in_notebook(walk_log):
    cell = viz.show_in_notebook(walk_log, height=300)
    assert "<iframe srcdoc=" in cell.data and "height: 300px" in cell.data
    window = FakeWindow()
    cell = viz.show_in_notebook(walk_log, meshcat.Visualizer(window=window))
    assert window.web_url in cell.data
    assert window.commands[-1]["type"] == "set_animation"


def test_play_in_a_meshcat_server(walk_log):
    with live.start_server() as server:  # in this process, on 127.0.0.1 only
        viewer = server.viewer
        assert viewer.url().startswith("http://127.0.0.1:")
        viz.play(walk_log, viewer, speed=20.0)
        scene = viewer.static_html()
        assert "MeshCat.Viewer" in scene and scene.count("fetch(") > 20


def test_animate_loops_at_the_asked_speed(walk_log):
    window = FakeWindow()
    viz.animate(meshcat.Visualizer(window=window), walk_log, fps=50, speed=2.0,
                repetitions=float("inf"))
    command = window.commands[-1]
    assert command["type"] == "set_animation"
    assert command["options"] == {"play": True, "repetitions": float("inf")}
    assert {a["clip"]["fps"] for a in command["animations"]} == {100.0}
    with pytest.raises(ValueError):
        viz.animate(meshcat.Visualizer(window=window), walk_log, speed=-1.0)


CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # software WebGL (SwiftShader) without a GPU
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=800,600",
    "--virtual-time-budget=5000",
]


def _find_chromium():
    for name in ("/usr/bin/chromium", "chromium", "chromium-browser", "google-chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


@pytest.mark.browser
def test_html_renders_robot_in_headless_chromium(walk_log, tmp_path):
    chromium = _find_chromium()
    if chromium is None:
        print("no chromium found (apt-get install chromium)")
        pytest.skip("no chromium found (apt-get install chromium)")
    page = viz.record_html(walk_log, tmp_path / "walk.html")
    png = tmp_path / "shot.png"
    args = [
        chromium,
        *CHROMIUM_FLAGS,
        f"--user-data-dir={tmp_path / 'profile'}",
        f"--screenshot={png}",
        page.as_uri(),
    ]
    subprocess.run(args, check=True, capture_output=True, timeout=120)
    from PIL import Image

    rgb = np.asarray(Image.open(png).convert("RGB"), dtype=int)
    assert rgb.shape == (600, 800, 3)
    middle = rgb[100:550, 250:550]  # the followed robot stands in the middle
    r, g, b = middle[..., 0], middle[..., 1], middle[..., 2]
    orange = (r - b > 80) & (r > g) & (g > b)
    blue = (b - r > 80) & (b > g)
    print(f"leg A (orange) pixels: {orange.sum()}, leg B (blue) pixels: {blue.sum()}")
    assert orange.sum() > 500
    assert blue.sum() > 500


# ----------------------------------------------------------------------------- terrain

STAIRS = "stairs:0.05,0.3,3@0.2"  # treads at 0, 0.05, 0.10, 0.15 m; edges at x = 0.2, 0.5, 0.8


def _on_terrain(spec, points=()):
    """The synthetic walk (its points still at height 0) recorded as walked on a terrain."""
    log = make_log(2 * STEP_TIME, 0.01)
    log.meta["config"] = {"plant": {"terrain": {"spec": spec, "points": [list(p) for p in points]}}}
    return log


def _ground(log):
    """name -> (box size, pose) of the ground pieces of the drawing."""
    objects, poses = viz.scene_objects(log), viz._fixed_poses(log)
    return {name: (np.array(objects[name][0].lengths), poses[name]) for name in objects
            if name == "ground" or name.startswith("ground/")}


def _lowered(geometry):
    """A geometry as sent to the viewer, without its random uuid."""
    return {key: value for key, value in geometry.lower({}).items() if key != "uuid"}


def test_flat_ground_is_the_one_box_it_always_was(walk_log):
    x_lo, x_hi = viz._walk_extent(walk_log, margin=3.0)
    flat = make_log(2 * STEP_TIME, 0.01)
    flat.meta["config"] = {"plant": {"terrain": {"spec": "flat", "points": []}}}
    for log in (walk_log, flat):
        assert log.terrain.is_flat
        ground = _ground(log)
        assert list(ground) == ["ground"]
        size, pose = ground["ground"]
        np.testing.assert_array_equal(size, [x_hi - x_lo, 1.0, 0.02])
        np.testing.assert_array_equal(pose, meshcat.transformations.translation_matrix([(x_lo + x_hi) / 2, 0, -0.01]))
        ticks = np.asarray(viz.scene_objects(log)["ticks"][0].geometry.position)
        assert np.all(ticks[2] == np.float32(0.001))
        for k in (0, 59, 60, 119):
            poses, _ = viz.sample_state(log, k, x_view=0.3)
            np.testing.assert_array_equal(poses[""][:3, 3], [-0.3, 0.0, -viz.VIEW_HEIGHT])
            assert poses["com_ground"][2, 3] == 0.0
            assert poses["support"][2, 3] == 0.002
    # the same objects with or without a recorded flat terrain
    a, b = viz.scene_objects(walk_log), viz.scene_objects(flat)
    assert list(a) == list(b)
    for name in a:
        if a[name][1] is not None:
            assert _lowered(a[name][0]) == _lowered(b[name][0])
    np.testing.assert_array_equal(a["ticks"][0].geometry.position, b["ticks"][0].geometry.position)


def test_stairs_are_drawn_with_their_treads_and_risers():
    log = _on_terrain(STAIRS)
    terrain = log.terrain
    ground = _ground(log)
    assert "ground" not in ground and len(ground) == 7  # 4 treads and 3 risers
    treads, risers = [], []
    for size, pose in ground.values():
        np.testing.assert_array_equal(pose[:3, :3], np.eye(3))  # stairs: nothing tilted
        x0, x1 = pose[0, 3] - size[0] / 2, pose[0, 3] + size[0] / 2
        bottom, top = pose[2, 3] - size[2] / 2, pose[2, 3] + size[2] / 2
        (risers if size[0] == viz._GROUND_THICKNESS else treads).append((x0, x1, bottom, top))
    treads.sort()
    # tread tops are the tread heights, and the treads cover the ground without gaps
    np.testing.assert_allclose([top for *_, top in treads], [0.0, 0.05, 0.10, 0.15], atol=1e-12)
    np.testing.assert_allclose([x1 for _, x1, *_ in treads[:-1]], [0.2, 0.5, 0.8], atol=1e-12)
    np.testing.assert_allclose([x0 for x0, *_ in treads[1:]], [0.2, 0.5, 0.8], atol=1e-12)
    for x0, x1, _, top in treads:
        assert terrain.height((x0 + x1) / 2) == pytest.approx(top, abs=1e-12)
    # each edge has an upright box from below the lower tread up to the upper one, face on the edge
    risers.sort()
    for (x0, _, bottom, top), (x, before, after) in zip(risers, terrain.edges, strict=True):
        assert x0 == pytest.approx(x, abs=1e-12)
        assert bottom <= before - viz._GROUND_THICKNESS + 1e-12 and top == pytest.approx(after, abs=1e-12)
    # ticks and markers on the ground under them, the view risen with the ground
    ticks = np.asarray(viz.scene_objects(log)["ticks"][0].geometry.position, dtype=float)
    np.testing.assert_allclose(ticks[2], terrain.height(ticks[0]) + 0.001, atol=1e-6)
    assert ticks[2].max() > 0.15
    for k in range(0, log.n_samples, 7):
        poses, _ = viz.sample_state(log, k, x_view=log.com[k, 0])
        assert poses["com_ground"][2, 3] == pytest.approx(terrain.height(log.com[k, 0]), abs=1e-12)
        lo, hi = log.support_min[k], log.support_max[k]
        under = terrain.height(np.linspace(lo, hi, 50))
        assert poses["support"][2, 3] - viz._SUPPORT_HEIGHT / 2 == pytest.approx(under.max(), abs=1e-12)
        root_z = -viz.VIEW_HEIGHT - terrain.mean_height(log.com[k, 0], viz.VIEW_WINDOW)[0]
        assert poses[""][2, 3] == pytest.approx(root_z, abs=1e-12)
    assert any(viz.sample_state(log, k, log.com[k, 0])[0]["com_ground"][2, 3] > 0 for k in range(log.n_samples))


@pytest.mark.parametrize("spec", [STAIRS, "slope:10@0.3", "slope:-8@-0.5", "step:-0.1@0.4",
                                  "points:0,0;1,0.1;1,0.2;2,0"])
def test_every_ground_box_has_its_top_face_on_the_terrain(spec):
    log = _on_terrain(spec)
    terrain = log.terrain
    ground = _ground(log)
    x_lo, x_hi = viz._walk_extent(log, margin=3.0)
    covered, upright = 0.0, []
    for size, pose in ground.values():
        assert np.linalg.det(pose[:3, :3]) == pytest.approx(1.0)
        if size[0] == viz._GROUND_THICKNESS:  # an edge's upright box
            upright.append(pose @ np.array([[-size[0] / 2, 0, -size[2] / 2, 1], [size[0] / 2, 0, size[2] / 2, 1]]).T)
            continue
        for s in (-0.45, 0.0, 0.45):  # across the top face (a plane: then all of it)
            x, _, z, _ = pose @ [s * size[0], 0.0, size[2] / 2, 1.0]
            assert z == pytest.approx(terrain.height(x), abs=1e-9), (spec, x)
        covered += abs(pose[0, 0]) * size[0]  # its x extent
    assert covered == pytest.approx(x_hi - x_lo, abs=1e-9)
    # an upright box per edge, its face on the edge, from below the lower level to the upper one
    assert len(upright) == len(terrain.edges)
    for (x, before, after), corners in zip(terrain.edges, sorted(upright, key=lambda c: c[0, 0]), strict=True):
        (x0, x1), (bottom, top) = corners[0], corners[2]
        assert (x0 if after > before else x1) == pytest.approx(x, abs=1e-12)
        assert bottom == pytest.approx(min(before, after) - viz._GROUND_THICKNESS, abs=1e-12)
        assert top == pytest.approx(max(before, after), abs=1e-12)


def test_record_html_of_stairs_sends_every_ground_box(tmp_path):
    log = _on_terrain(STAIRS)
    commands = _embedded_commands(viz.record_html(log, tmp_path / "stairs.html").read_text(encoding="utf-8"))
    objects = {c["path"] for c in commands if c["type"] == "set_object"}
    assert {f"/meshcat/{viz.ROOT}/ground/{i}" for i in range(7)} <= objects
    assert f"/meshcat/{viz.ROOT}/ground" not in objects
    placed = {c["path"]: np.reshape(c["matrix"], (4, 4)).T for c in commands if c["type"] == "set_transform"}
    for name, (_, pose) in _ground(log).items():
        np.testing.assert_allclose(placed[f"/meshcat/{viz.ROOT}/{name}"], pose, atol=1e-6)
