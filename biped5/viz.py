"""Meshcat view of a walk log: played live in a viewer, or recorded as one offline HTML file.

Frames and units: the walking plane is Meshcat's x-z plane, x forward and z up, so a log
point ``(x, height)`` [m] is drawn at ``(x, y, height)``. The torso and the markers lie in
y = 0; each physical leg is drawn in its own plane ``y = LEG_Y[leg]`` (leg A nearer the
camera) so that the legs do not cut through each other. Everything hangs under the node
``/meshcat/biped5``.

The camera looks along +y from the -y side. Meshcat 0.3.2's orbit controls always aim at
the world origin, so the view follows the robot by translating the ``biped5`` node instead
of the camera: the node's transform is ``translation(-x_view, 0, -VIEW_HEIGHT)``, with
x_view the CoM x (``follow=True``) or the middle of the walk (``follow=False``); on terrain
(``WalkLog.terrain``) the aim also rises with the ground's mean height over ``VIEW_WINDOW``
around x_view, so the robot stays in view on stairs and slopes.

The ground is the log's terrain: flat ground is one thin box whose top face is z = 0; any
other profile (``Terrain.outline``) is one thin box per piece below ``ground/``: a level or
tilted slab per tread or slope, its top face on the ground, and an upright one per edge
(step, stair riser). The tick marks, the CoM's ground marker and the support slab sit on
the ground.

Links are drawn from the log's world points (never from joint angles), so planted feet stay
where they landed. Physical legs keep their colour across relabellings: leg A (orange) is
drawn on the stance points when ``stance_leg == 0`` and on the swing points otherwise.
"""

from __future__ import annotations

import base64
import html
import json
import math
import sys
import time
from pathlib import Path

import meshcat
import meshcat.geometry as mg
import meshcat.transformations as tf
import numpy as np
import umsgpack
from meshcat.animation import Animation, AnimationClip, AnimationTrack

from biped5.errors import EXIT_INTERRUPTED, Biped5Error
from biped5.live import LiveServer, start_server  # live serves what this module draws
from biped5.log import LEGS, POINT_NAMES, WalkLog
from biped5.model import FOOT_LENGTH

__all__ = [
    "leg_points",
    "link_endpoints",
    "link_transform",
    "link_transforms",
    "scene_objects",
    "sample_state",
    "static_html",
    "record_html",
    "animate",
    "play",
    "loop_walk",
    "view_log",
    "show_in_notebook",
]

LEG_COLORS = {"leg_a": 0xE8862A, "leg_b": 0x2A6FE8}  # orange, blue
LEG_Y = {"leg_a": -0.06, "leg_b": 0.06}  # [m] drawing plane of each leg (camera at -y)
LINKS = ("leg_a/shank", "leg_a/thigh", "leg_b/shank", "leg_b/thigh", "torso")
ROOT = "biped5"  # scene node holding the whole drawing

VIEW_HEIGHT = 0.6  # [m] robot height put at the camera's aim point (above the ground)
VIEW_WINDOW = 1.0  # [m] x window of the ground's mean height the aim point rises with
CAMERA_DISTANCE = 3.2  # [m] from the walking plane (follow mode)
CAMERA_ELEVATION = 0.4  # [m] camera height above the aim point
CAMERA_FOV = 35.0  # [deg] vertical field of view
ASPECT = 4.0 / 3.0  # assumed width / height when framing a whole walk

_LINK_RADIUS = {"shank": 0.025, "thigh": 0.03, "torso": 0.05}  # [m]
_SOLE_THICKNESS, _SOLE_WIDTH = 0.012, 0.06  # [m]
_SUPPORT_HEIGHT = 0.004  # [m] thickness of the support-area slab
_GROUND_THICKNESS = 0.02  # [m] of the flat ground's box and of a slope's slab
_MARKER_Y = -0.15  # [m] CoM markers sit in front of the links
_ARROW_LENGTH, _ARROW_HEAD, _ARROW_GAP = 0.3, 0.08, 0.06  # [m]; gap: tip to torso axis
_AXIS = {"x": (1, 0, 0), "y": (0, 1, 0), "z": (0, 0, 1)}
_VIEWER_JS = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"


def leg_points(points_row: np.ndarray, stance_leg: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """(ankle, knee) of each physical leg.

    Args:
        points_row: (6, 2) world points [m] in ``POINT_NAMES`` order.
        stance_leg: 0 when leg A is the stance leg, 1 when leg B is.

    Returns:
        ``{"leg_a": (ankle, knee), "leg_b": (ankle, knee)}``, each a (2,) world point [m].
    """
    p = np.asarray(points_row, dtype=float)
    stance = (p[POINT_NAMES.index("stance_ankle")], p[POINT_NAMES.index("stance_knee")])
    swing = (p[POINT_NAMES.index("swing_ankle")], p[POINT_NAMES.index("swing_knee")])
    return {LEGS[int(stance_leg)]: stance, LEGS[1 - int(stance_leg)]: swing}


def link_endpoints(
    points_row: np.ndarray, stance_leg: int
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Lower and upper world point [m] of every link in ``LINKS``.

    Args:
        points_row: (6, 2) world points [m] in ``POINT_NAMES`` order.
        stance_leg: 0 when leg A is the stance leg, 1 when leg B is.
    """
    p = np.asarray(points_row, dtype=float)
    hip, top = p[POINT_NAMES.index("hip")], p[POINT_NAMES.index("torso_top")]
    ends = {"torso": (hip, top)}
    for leg, (ankle, knee) in leg_points(p, stance_leg).items():
        ends[f"{leg}/shank"] = (ankle, knee)
        ends[f"{leg}/thigh"] = (knee, hip)
    return ends


def link_transform(a: np.ndarray, b: np.ndarray, y: float = 0.0) -> np.ndarray:
    """Pose of a Meshcat cylinder spanning the walking-plane points a -> b.

    Meshcat cylinders lie along their local y axis: a quarter turn about x lays it along
    z, then a turn by the link angle theta = atan2(dx, dz) about y (positive leans
    forward, SPEC section 1) points it from a to b. The origin is the midpoint.

    Args:
        a: (2,) lower point (x, height) [m].
        b: (2,) upper point (x, height) [m].
        y: drawing plane offset [m].

    Returns:
        (4, 4) homogeneous transform (rigid).
    """
    (ax, az), (bx, bz) = a, b
    theta = math.atan2(bx - ax, bz - az)
    pose = _rotation(theta, "y") @ _rotation(math.pi / 2, "x")
    pose[:3, 3] = ((ax + bx) / 2, y, (az + bz) / 2)
    return pose


def link_transforms(points_row: np.ndarray, stance_leg: int) -> dict[str, np.ndarray]:
    """(4, 4) transform of every link in ``LINKS`` (see ``link_transform``).

    Args:
        points_row: (6, 2) world points [m] in ``POINT_NAMES`` order.
        stance_leg: 0 when leg A is the stance leg, 1 when leg B is.
    """
    return {
        name: link_transform(a, b, LEG_Y.get(name.split("/")[0], 0.0))
        for name, (a, b) in link_endpoints(points_row, stance_leg).items()
    }


def _link_lengths(log: WalkLog) -> dict[str, float]:
    """Drawn length [m] of each link: its median endpoint distance over up to 200 samples."""
    picked = np.unique(np.linspace(0, log.n_samples - 1, min(log.n_samples, 200)).astype(int))
    rows = [link_endpoints(log.points[k], log.stance_leg[k]) for k in picked]
    return {
        name: float(np.median([np.linalg.norm(r[name][1] - r[name][0]) for r in rows]))
        for name in LINKS
    }


def scene_objects(log: WalkLog) -> dict[str, tuple[mg.Geometry | mg.Object, mg.Material | None]]:
    """Every drawn object, keyed by its path below ``ROOT``.

    Args:
        log: the walk, used for the link lengths and the ground's extent.

    Returns:
        path -> (geometry, material), or (meshcat Object, None) for line sets.
    """
    objects = {}
    for name, length in _link_lengths(log).items():
        leg = name.split("/")[0]
        color = LEG_COLORS.get(leg, 0x8C8C96)
        objects[name] = (
            mg.Cylinder(length, _LINK_RADIUS[name.split("/")[-1]]),
            mg.MeshLambertMaterial(color=color),
        )
    for leg in LEGS:
        objects[f"{leg}/foot"] = (
            mg.Box([FOOT_LENGTH, _SOLE_WIDTH, _SOLE_THICKNESS]),
            mg.MeshLambertMaterial(color=LEG_COLORS[leg]),
        )
    x_lo, x_hi = _walk_extent(log, margin=3.0)
    terrain = log.terrain
    if terrain.is_flat:
        objects["ground"] = (mg.Box([x_hi - x_lo, 1.0, _GROUND_THICKNESS]),
                             mg.MeshLambertMaterial(color=0xB8B0A0))
    else:
        for name, (size, _) in _ground_boxes(log).items():
            objects[name] = (mg.Box(size), mg.MeshLambertMaterial(color=0xB8B0A0))
    ticks = np.arange(math.floor(x_lo * 10), math.ceil(x_hi * 10) + 1) / 10
    tick_z = terrain.height(ticks) + 0.001  # on the ground (the upper level on an edge)
    ends = np.array([[[x, -0.5, z], [x, 0.5, z]] for x, z in zip(ticks, tick_z)]).reshape(-1, 3)
    objects["ticks"] = (
        mg.LineSegments(
            mg.PointsGeometry(ends.T.astype(np.float32)), mg.LineBasicMaterial(color=0x6E665A)
        ),
        None,
    )
    objects["support"] = (
        mg.Box([1.0, 0.4, _SUPPORT_HEIGHT]),
        mg.MeshLambertMaterial(color=0x3CB44B, opacity=0.7),
    )
    objects["com"] = (mg.Sphere(0.03), mg.MeshLambertMaterial(color=0xD62728))
    objects["com_ground"] = (mg.Sphere(0.02), mg.MeshLambertMaterial(color=0xD62728))
    objects["push/shaft"] = (
        mg.Cylinder(_ARROW_LENGTH - _ARROW_HEAD, 0.015),
        mg.MeshLambertMaterial(color=0xC2185B),
    )
    objects["push/head"] = (
        mg.Cylinder(_ARROW_HEAD, radiusTop=0.0, radiusBottom=0.04),
        mg.MeshLambertMaterial(color=0xC2185B),
    )
    return objects


def _fixed_poses(log: WalkLog) -> dict[str, np.ndarray]:
    """(4, 4) transforms of the objects of ``scene_objects`` that never move in their node."""
    x_lo, x_hi = _walk_extent(log, margin=3.0)
    # The arrow's node frame has its tip at the origin and points along +x.
    lay_along_x = _rotation(-math.pi / 2, "z")  # local y (cylinder axis) -> +x
    shaft_middle = -(_ARROW_LENGTH + _ARROW_HEAD) / 2
    if log.terrain.is_flat:
        ground = {"ground": tf.translation_matrix([(x_lo + x_hi) / 2, 0.0, -0.01])}  # top face at z = 0
    else:
        ground = {name: pose for name, (_, pose) in _ground_boxes(log).items()}
    return {
        **ground,
        "push/shaft": tf.translation_matrix([shaft_middle, 0, 0]) @ lay_along_x,
        "push/head": tf.translation_matrix([-_ARROW_HEAD / 2, 0, 0]) @ lay_along_x,
    }


def _ground_boxes(log: WalkLog) -> dict[str, tuple[list[float], np.ndarray]]:
    """Path below ``ROOT`` -> (box size [m], (4, 4) pose) of each piece of a non-flat
    ground over the walk's extent, in order along x: ``ground/0``, ``ground/1``, ...

    A level or sloped piece is a slab as thick as the flat ground, its top face on the
    ground; an edge is an upright slab on its upper side, its face on the edge, from the
    underside of the lower piece up to the upper level."""
    x_lo, x_hi = _walk_extent(log, margin=3.0)
    x, h = log.terrain.outline(x_lo, x_hi).T
    # one box per level: drop the points inside a run of equal height
    keep = np.ones(len(x), dtype=bool)
    keep[1:-1] = ~((h[:-2] == h[1:-1]) & (h[1:-1] == h[2:]) & (x[:-2] < x[1:-1]) & (x[1:-1] < x[2:]))
    x, h = x[keep], h[keep]
    thick = _GROUND_THICKNESS
    boxes = {}
    for (x0, x1), (h0, h1) in zip(np.column_stack((x[:-1], x[1:])), np.column_stack((h[:-1], h[1:]))):
        name = f"ground/{len(boxes)}"
        if x1 == x0:  # an edge
            low, high = min(h0, h1), max(h0, h1)
            side = 1.0 if h1 > h0 else -1.0  # towards the upper level
            boxes[name] = ([thick, 1.0, high - low + thick],
                           tf.translation_matrix([x0 + side * thick / 2, 0.0, (high + low - thick) / 2]))
            continue
        angle = math.atan2(h1 - h0, x1 - x0)
        middle = np.array([(x0 + x1) / 2, 0.0, (h0 + h1) / 2])
        normal = np.array([-math.sin(angle), 0.0, math.cos(angle)])
        boxes[name] = ([math.hypot(x1 - x0, h1 - h0), 1.0, thick],
                       tf.translation_matrix(middle - normal * thick / 2) @ _rotation(-angle, "y"))
    return boxes


def _ground_top(terrain, lo: float, hi: float) -> float:
    """Highest ground [m] over world x in [lo, hi] [m]."""
    if terrain.is_flat:
        return 0.0
    return float(terrain.outline(lo, hi)[:, 1].max()) if hi > lo else terrain.height(lo)


def _view_z(terrain, x_view: float) -> float:
    """World height [m] put at the camera's aim point: VIEW_HEIGHT above the ground's mean
    height over VIEW_WINDOW around x_view [m]."""
    if terrain.is_flat:
        return VIEW_HEIGHT
    return VIEW_HEIGHT + float(terrain.mean_height(x_view, VIEW_WINDOW)[0])


def sample_state(log: WalkLog, k: int, x_view: float) -> tuple[dict[str, np.ndarray], bool]:
    """Transforms of the moving nodes at sample k, and whether the push is drawn.

    Args:
        log: the walk.
        k: sample index.
        x_view: world x [m] put at the camera's aim point.

    Returns:
        (path below ``ROOT`` -> (4, 4) transform, push visible). The support slab's
        transform scales its unit length to the support width; all others are rigid.
        The key ``""`` is the ``ROOT`` node itself.
    """
    points, stance_leg = log.points[k], int(log.stance_leg[k])
    terrain = log.terrain
    poses = {"": tf.translation_matrix([-x_view, 0.0, -_view_z(terrain, x_view)])}
    poses.update(link_transforms(points, stance_leg))
    for leg, (ankle, _) in leg_points(points, stance_leg).items():
        poses[f"{leg}/foot"] = tf.translation_matrix(
            [ankle[0] + FOOT_LENGTH / 2, LEG_Y[leg], ankle[1] + _SOLE_THICKNESS / 2]
        )
    com_x, com_z = log.com[k]
    poses["com"] = tf.translation_matrix([com_x, _MARKER_Y, com_z])
    com_ground_z = 0.0 if terrain.is_flat or not np.isfinite(com_x) else terrain.height(com_x)
    poses["com_ground"] = tf.translation_matrix([com_x, _MARKER_Y, com_ground_z])
    lo, hi = log.support_min[k], log.support_max[k]
    support_z = _ground_top(terrain, lo, hi) if np.isfinite(lo) and np.isfinite(hi) else 0.0
    poses["support"] = tf.translation_matrix(
        [(lo + hi) / 2, 0.0, support_z + _SUPPORT_HEIGHT / 2]
    ) @ np.diag([max(hi - lo, 1e-6), 1, 1, 1])
    disturbance = log.disturbance[k]
    hip, top = points[POINT_NAMES.index("hip")], points[POINT_NAMES.index("torso_top")]
    direction = -1.0 if disturbance.sum() < 0 else 1.0  # positive T_ext pitches forward
    tip_x = (hip[0] + top[0]) / 2 - direction * _ARROW_GAP
    poses["push"] = tf.translation_matrix([tip_x, 0.0, (hip[1] + top[1]) / 2]) @ _rotation(
        0.0 if direction > 0 else math.pi, "z"
    )
    return poses, bool(np.any(disturbance != 0))


def _view_x(log: WalkLog, follow: bool = True) -> np.ndarray:
    """World x [m] put at the camera's aim point at each sample: the CoM x, or the walk's middle."""
    if follow:
        return np.asarray(log.com[:, 0], dtype=float)
    return np.full(log.n_samples, np.mean(_walk_extent(log)))


def _draw_scene(viewer: meshcat.Visualizer, log: WalkLog, follow: bool = True) -> None:
    """Create the drawing of ``log`` in ``viewer`` (objects, camera, background), posed at sample 0.

    Args:
        viewer: a Meshcat visualizer (its root path, normally ``/meshcat``).
        log: the walk.
        follow: the camera follows the CoM; otherwise it frames the whole walk.
    """
    viewer["/Grid"].set_property("visible", False)  # fixed to the world: would not scroll
    viewer["/Axes"].set_property("visible", False)
    viewer["/Background"].set_property("top_color", [0.97, 0.97, 0.97])
    viewer["/Background"].set_property("bottom_color", [0.82, 0.84, 0.88])
    distance = CAMERA_DISTANCE
    if not follow:
        x_lo, x_hi = _walk_extent(log, margin=0.5)
        distance = max(
            distance, (x_hi - x_lo) / 2 / (math.tan(math.radians(CAMERA_FOV) / 2) * ASPECT)
        )
    camera = viewer["/Cameras/default/rotated/<object>"]  # its frame has y up, z toward -y
    camera.set_property("position", [0.0, CAMERA_ELEVATION, distance])
    camera.set_property("fov", CAMERA_FOV)
    root = viewer[ROOT]
    for path, (geometry, material) in scene_objects(log).items():
        root[path].set_object(geometry, material)
    for path, pose in _fixed_poses(log).items():
        root[path].set_transform(pose)
    _show_sample(viewer, log, 0, _view_x(log, follow)[0])


def _show_sample(viewer: meshcat.Visualizer, log: WalkLog, k: int, x_view: float) -> None:
    """Pose the drawing (made by ``_draw_scene``) at sample k; x_view [m] as in ``sample_state``."""
    poses, pushed = sample_state(log, k, x_view)
    root = viewer[ROOT]
    for path, pose in poses.items():
        (root[path] if path else root).set_transform(pose)
    root["push"].set_property("visible", pushed)


def _animation(
    viewer: meshcat.Visualizer, log: WalkLog, fps: float = 50, follow: bool = True
) -> Animation:
    """Meshcat animation of the log whose clock is simulated time.

    Frames are the instants k / fps [s] of simulated time inside the log's time span; each
    shows the latest sample at or before its instant. Keyframe k is stored at frame number k
    with the clip's ``fps``, so the viewer plays it at time k / fps [s]. Runs of unchanged
    values are thinned to their end keys (exact under the viewer's interpolation).

    Args:
        viewer: the visualizer whose paths the animation targets.
        log: the walk.
        fps: animation frames per second of simulated time [1/s].
        follow: as in ``_draw_scene``.
    """
    t = np.asarray(log.t, dtype=float)
    frames = np.arange(math.ceil(t[0] * fps - 1e-9), math.floor(t[-1] * fps + 1e-9) + 1)
    samples = np.clip(np.searchsorted(t, frames / fps + 1e-9, side="right") - 1, 0, len(t) - 1)
    x_views = _view_x(log, follow)
    states = [sample_state(log, k, x_views[k]) for k in samples]
    clips = {}
    root = viewer[ROOT]
    for path in states[0][0]:
        matrices = np.array([poses[path] for poses, _ in states])
        scale = np.linalg.norm(matrices[:, :3, :3], axis=1)  # of each column
        rotations = np.tile(np.eye(4), (len(matrices), 1, 1))
        rotations[:, :3, :3] = matrices[:, :3, :3] / scale[:, None, :]
        quaternions = np.array([tf.quaternion_from_matrix(r) for r in rotations])[:, [1, 2, 3, 0]]
        tracks = {
            name: _track(name, jstype, frames, values)
            for name, jstype, values in (
                ("position", "vector3", matrices[:, :3, 3]),
                ("quaternion", "quaternion", quaternions),
                ("scale", "vector3", scale),
            )
        }
        if path == "push":
            visible = np.array([[pushed] for _, pushed in states])
            tracks["visible"] = _track("visible", "boolean", frames, visible)
        clips[(root[path] if path else root).path] = AnimationClip(tracks=tracks, fps=fps)
    return Animation(clips=clips, default_framerate=fps)


def animate(
    viewer: meshcat.Visualizer,
    log: WalkLog,
    fps: float = 50,
    follow: bool = True,
    speed: float = 1.0,
    repetitions: float = 1,
) -> None:
    """Draw the log in a viewer and load its animation, which the browser then plays.

    Args:
        viewer: a Meshcat visualizer.
        log: the walk.
        fps: animation frames per second of simulated time [1/s].
        follow: the camera follows the CoM; otherwise it frames the whole walk.
        speed: simulated seconds per wall-clock second.
        repetitions: how many times the walk plays (``float("inf")``: endlessly).
    """
    if speed <= 0:
        raise ValueError(f"speed must be positive, got {speed}")
    _draw_scene(viewer, log, follow)
    animation = _animation(viewer, log, fps, follow)
    if speed != 1:
        for clip in animation.clips.values():
            clip.fps = fps * speed  # keyframe k still shows simulated time k / fps
    viewer.set_animation(animation, play=True, repetitions=repetitions)


def play(
    log: WalkLog,
    viewer: meshcat.Visualizer | None = None,
    speed: float = 1.0,
    fps: float = 50,
    follow: bool = True,
):
    """Play the log in a Meshcat viewer in real time by setting transforms.

    Args:
        log: the walk.
        viewer: an open visualizer; if None, ``biped5.live.start_server()`` starts one
            in this process, listening on 127.0.0.1 only until the process exits; its URL
            is printed (or show ``viewer.jupyter_cell()`` in Jupyter) and playing waits
            until a browser has connected. (``meshcat.Visualizer()`` would instead start
            meshcat's own server, whose web page listens on all interfaces.)
        speed: simulated seconds per wall-clock second.
        fps: highest update rate [1/s] (wall clock); samples are skipped to keep time.
        follow: the camera follows the CoM; otherwise it frames the whole walk.

    Returns:
        The visualizer.
    """
    if speed <= 0:
        raise ValueError(f"speed must be positive, got {speed}")
    if viewer is None:
        server = start_server()
        print(f"viewer at {server.url}")
        viewer = server.viewer
        viewer.wait()
    _draw_scene(viewer, log, follow)
    t = np.asarray(log.t, dtype=float)
    x_views = _view_x(log, follow)
    start = time.perf_counter()
    while True:
        t_sim = t[0] + speed * (time.perf_counter() - start)
        k = min(int(np.searchsorted(t, t_sim, side="right")) - 1, len(t) - 1)
        _show_sample(viewer, log, k, x_views[k])
        if t_sim >= t[-1]:
            return viewer
        time.sleep(max(0.0, start + (t_sim - t[0]) / speed + 1.0 / fps - time.perf_counter()))


def loop_walk(server: LiveServer, log: WalkLog, speed: float = 1.0, fps: float = 50,
              follow: bool = True) -> None:
    """Play the walk in the server's viewer, over and over, until Ctrl-C.

    The scene and an endlessly repeating animation are sent once and the browser plays
    them (a browser that connects later gets them too); then this waits.

    Args:
        server: a running server.
        log: the walk.
        speed: simulated seconds per wall-clock second.
        fps: animation frames per second of simulated time [1/s].
        follow: the camera follows the CoM; otherwise it frames the whole walk.

    Raises:
        Biped5Error: the server stopped.
        KeyboardInterrupt: on Ctrl-C (the only way out).
    """
    animate(server.viewer, log, fps=fps, follow=follow, speed=speed, repetitions=float("inf"))
    while server.running:
        time.sleep(0.2)
    raise Biped5Error("the Meshcat server stopped")


def view_log(log: WalkLog, port: int = 0, speed: float = 1.0, follow: bool = True, fps: float = 50) -> int:
    """Serve the walk on 127.0.0.1 until Ctrl-C (``biped5 view``, ``biped5 walk --view``).

    Prints one line with the URL to stdout, loops the walk, and on Ctrl-C closes the server
    and prints one line to stderr.

    Args:
        log: the walk.
        port: HTTP port of the viewer; 0 picks a free one.
        speed: simulated seconds per wall-clock second.
        follow: the camera follows the CoM; otherwise it frames the whole walk.
        fps: animation frames per second of simulated time [1/s].

    Returns:
        130, the shell's exit code for a command stopped by Ctrl-C.

    Raises:
        Biped5Error: the port cannot be bound or the server stopped.
        ValueError: speed is not positive.
    """
    if speed <= 0:
        raise ValueError(f"speed must be positive, got {speed}")
    server = None
    try:
        server = start_server(port)
        print(f"viewer at {server.url} (Ctrl-C to stop)", flush=True)
        loop_walk(server, log, speed=speed, fps=fps, follow=follow)
    except KeyboardInterrupt:
        print("biped5: viewer stopped", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    finally:
        if server is not None:
            server.close()


def static_html(
    log: WalkLog, fps: float = 50, follow: bool = True, title: str = "biped5 walk"
) -> str:
    """Self-contained HTML page (viewer script inlined, no server) that plays the log.

    Same structure as Meshcat's own static export: the viewer's ``main.min.js`` inline and
    the scene commands msgpack-packed and base64-embedded, here decoded in order by a
    small script. Floats are packed in single precision to keep the file small.

    Args:
        log: the walk.
        fps: animation frames per second of simulated time [1/s].
        follow: the camera follows the CoM; otherwise it frames the whole walk.
        title: page title.
    """
    recorder = _CommandRecorder()
    viewer = meshcat.Visualizer(window=recorder)
    animate(viewer, log, fps, follow)
    packed = [
        base64.b64encode(umsgpack.packb(c, force_float_precision="single")).decode("ascii")
        for c in recorder.commands
    ]
    return "\n".join(
        [
            "<!DOCTYPE html>",
            '<html><head><meta charset="utf-8"><title>' + html.escape(title) + "</title>",
            "<style>body { margin: 0; }",
            "#meshcat-pane { width: 100vw; height: 100vh; overflow: hidden; }</style>",
            '</head><body><div id="meshcat-pane"></div>',
            "<script>" + _VIEWER_JS.read_text(encoding="utf-8") + "</script>",
            '<script id="meshcat-commands" type="application/json">'
            + json.dumps(packed)
            + "</script>",
            "<script>" + _LOADER_JS + "</script>",
            "</body></html>",
        ]
    )


def record_html(log: WalkLog, path: str | Path, fps: float = 50, follow: bool = True) -> Path:
    """Write the log as one self-contained HTML file that plays offline (see ``static_html``).

    Args:
        log: the walk.
        path: output file; parent folders are created.
        fps: animation frames per second of simulated time [1/s].
        follow: the camera follows the CoM; otherwise it frames the whole walk.

    Returns:
        The written path.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(static_html(log, fps, follow), encoding="utf-8")
    return path


def show_in_notebook(
    log: WalkLog,
    viewer: meshcat.Visualizer | None = None,
    fps: float = 50,
    height: int = 400,
    follow: bool = True,
):
    """Show the log's animation in a Jupyter cell (make it the cell's last expression).

    Args:
        log: the walk.
        viewer: a running visualizer to load the animation into; its cell is returned.
            If None, no server is used: the cell is an iframe holding ``static_html``.
        fps: animation frames per second of simulated time [1/s].
        height: cell height [px].
        follow: the camera follows the CoM; otherwise it frames the whole walk.

    Returns:
        An ``IPython.display.HTML`` object.
    """
    if viewer is not None:
        animate(viewer, log, fps, follow)
        return viewer.jupyter_cell(height=height)
    from IPython.display import HTML

    srcdoc = html.escape(static_html(log, fps, follow), quote=True)
    frame = 'style="width: 100%; height: 100%; border: none"'
    return HTML(
        f'<div style="height: {int(height)}px"><iframe srcdoc="{srcdoc}" {frame}></iframe></div>'
    )


_LOADER_JS = """
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
for (const b64 of JSON.parse(document.getElementById("meshcat-commands").textContent)) {
    const text = atob(b64);
    const bytes = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) bytes[i] = text.charCodeAt(i);
    viewer.handle_command_bytearray(bytes);
}
"""


class _CommandRecorder:
    """Stands in for Meshcat's viewer window: keeps the lowered commands instead of sending them."""

    def __init__(self) -> None:
        self.commands: list[dict] = []

    def send(self, command) -> None:
        self.commands.append(command.lower())


def _rotation(angle: float, axis: str) -> np.ndarray:
    """(4, 4) rotation by angle [rad] about a named axis."""
    return tf.rotation_matrix(angle, _AXIS[axis])


def _walk_extent(log: WalkLog, margin: float = 0.0) -> tuple[float, float]:
    """Smallest and largest x [m] the robot reaches (toe included), widened by margin [m]."""
    xs = log.points[..., 0]
    return float(xs.min()) - margin, float(xs.max()) + FOOT_LENGTH + margin


def _track(name: str, jstype: str, frames: np.ndarray, values: np.ndarray) -> AnimationTrack:
    """Animation track keeping only the keys that start or end a run of equal values."""
    keep = np.ones(len(values), dtype=bool)
    same = np.all(values[1:] == values[:-1], axis=1)  # key i+1 equals key i
    keep[1:-1] = ~(same[:-1] & same[1:])
    picked = values[keep]
    return AnimationTrack(
        name,
        jstype,
        frames[keep].tolist(),
        [v[0] for v in picked.tolist()] if jstype == "boolean" else picked.tolist(),
    )
