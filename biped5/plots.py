"""The paper's figures (section IV, Figs. 3-6) drawn from any walk log.

``plot_walk`` writes four PNGs for one ``WalkLog`` or overlays several (e.g. adaptive vs
fixed-step). It uses ``matplotlib.figure.Figure`` directly (Agg canvas, no pyplot global
state), so it runs headless and is safe to call from worker threads.

Time plots share one set-up (``_time_axis``): the first log's SSP intervals and push
intervals are shaded in the background, and every curve of a log that fell ends in an
``X`` at the fall time. Step lengths come from ``WalkLog.step_lengths``.

On terrain (``WalkLog.terrain`` not flat for some log) the positions figure gets a fourth
panel, a side view: the hip and ankle paths in (x, height) over each log's ground profile
(``Terrain.outline``, its edges drawn upright). Flat-ground figures are the paper's.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from biped5.log import POINT_NAMES, WalkLog
from biped5.nmpc import NmpcConfig
from biped5.plant import PlantConfig
from biped5.state import Phase

DPI = 120
FILE_NAMES = ("hip_swing_positions.png", "joint_torques.png", "com_support.png", "speed_steps.png")
JOINT_NAMES = ("stance ankle", "stance knee", "stance hip", "swing hip", "swing knee")
EVENT_STYLES = {  # event kind -> colour of its vertical line
    "liftoff": "tab:green",
    "impact": "tab:red",
    "push_start": "tab:purple",
    "push_end": "tab:pink",
    "fall": "black",
}
LOG_LINESTYLES = ("-", "-.", ":", "--")  # one per overlaid log
LEG_COLORS = {"leg_a": "#E8862A", "leg_b": "#2A6FE8"}  # as in the viewer (viz.LEG_COLORS)
GROUND_MARGIN = 0.2  # [m] ground drawn past the walk's x extent in the side view, and below it

_HIP = POINT_NAMES.index("hip")


@dataclasses.dataclass(frozen=True)
class Limits:
    """The bounds drawn as dashed reference lines, from one log's config.

    Attributes:
        hip_band: (hip_min, hip_max) hip height band [m] (NmpcConfig).
        swing_height_max: h_m [m] (NmpcConfig).
        torque_limit: |T_i| bound [N m] (NmpcConfig).
        desired_speed: xd_CoM^d [m/s] (NmpcConfig).
        fall_margin: support margin below which the run is a fall [m], negative
            (-PlantConfig.fall_margin).
    """

    hip_band: tuple[float, float]
    swing_height_max: float
    torque_limit: float
    desired_speed: float
    fall_margin: float


def log_limits(log: WalkLog) -> Limits:
    """The limits of the run that wrote ``log``: ``meta["config"]``'s nmpc and plant
    fields, the NmpcConfig / PlantConfig defaults (the paper's values) where a log (an
    old one, a hand-made one) does not record them."""
    defaults = {"nmpc": NmpcConfig(), "plant": PlantConfig()}

    def get(table: str, name: str) -> float:
        return float(log.setting(table, name, getattr(defaults[table], name)))

    return Limits((get("nmpc", "hip_min"), get("nmpc", "hip_max")), get("nmpc", "swing_height_max"),
                  get("nmpc", "torque_limit"), get("nmpc", "desired_speed"), -get("plant", "fall_margin"))


def _limit_lines(ax: Axes, logs, labels, value, text) -> None:
    """Dashed horizontal lines at ``value(limits)`` of each log: one per distinct value,
    labelled ``text(value)`` (with the runs' labels when the logs differ)."""
    by_value: dict[float, list[str]] = {}
    for log, label in zip(logs, labels):
        by_value.setdefault(value(log_limits(log)), []).append(label)
    for y, owners in by_value.items():
        suffix = "" if len(by_value) == 1 else f" ({', '.join(owners)})"
        ax.axhline(y, color="k", ls="--", lw=1, label=text(y) + suffix)


# ----------------------------------------------------------------------------- helpers


def _intervals(t: np.ndarray, mask: np.ndarray) -> list[tuple[float, float]]:
    """Time intervals [s] over which ``mask`` holds: from its first true sample to the
    first false sample after it (or the last sample)."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return [(t[a], t[min(b, len(t) - 1)]) for a, b in zip(starts, stops)]


def _shade(ax: Axes, spans: list[tuple[float, float]], color: str, label: str) -> None:
    for t0, t1 in spans:
        ax.axvspan(t0, t1, color=color, alpha=0.25, lw=0, label=label)


def _time_axis(ax: Axes, ref: WalkLog, ylabel: str) -> None:
    """Shared time-axis set-up: labels, grid, and the reference log's SSP / push shading."""
    _shade(ax, _intervals(ref.t, ref.phase == Phase.SSP), "0.8", "SSP (white: DSP)")
    _shade(ax, _intervals(ref.t, np.any(ref.disturbance != 0, axis=1)), "tab:orange", "push")
    ax.set_xlabel("time t [s]")
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3)


def _fall_time(log: WalkLog) -> float | None:
    """Fall time [s] of a log that fell (its last sample if the time is missing), else None."""
    if not log.meta.get("fell"):
        return None
    fall_time = log.meta.get("fall_time")
    return float(log.t[-1] if fall_time is None else fall_time)


def _curve(ax: Axes, log: WalkLog, y: np.ndarray, label: str, **style) -> None:
    """Plot ``y`` against the log's time; mark the fall, if any, with an X on the curve."""
    (line,) = ax.plot(log.t, y, label=label, **style)
    fall_time = _fall_time(log)
    if fall_time is None:
        return
    known = np.isfinite(y) & (log.t <= fall_time)  # a fall's last state may be non-finite
    if known.any():
        y_fall = np.interp(fall_time, log.t[known], y[known])
        ax.plot([fall_time], [y_fall], "X", color=line.get_color(), ms=10, mec="k")


def _finish(fig: Figure, title: str, legend_axes: list[Axes] | None = None) -> Figure:
    """Legends (one entry per label), title, x labels only under shared-x stacks."""
    for ax in fig.axes:
        shared = len(ax.get_shared_x_axes().get_siblings(ax)) > 1
        if shared and not ax.get_subplotspec().is_last_row():
            ax.set_xlabel("")
    for ax in fig.axes if legend_axes is None else legend_axes:
        handles: dict[str, object] = {}  # label -> its first artist
        for handle, label in zip(*ax.get_legend_handles_labels()):
            handles.setdefault(label, handle)
        ax.legend(handles.values(), handles.keys(), loc="best", fontsize="x-small",
                  framealpha=0.8, ncol=2 if len(handles) > 6 else 1)
    fig.suptitle(title)
    return fig


def _runs(logs: list[WalkLog], labels: list[str]):
    """(log, label, linestyle) of each overlaid run."""
    styles = [LOG_LINESTYLES[i % len(LOG_LINESTYLES)] for i in range(len(logs))]
    return list(zip(logs, labels, styles))


def _fall_note(logs: list[WalkLog]) -> str:
    return " — X: fall" if any(_fall_time(log) is not None for log in logs) else ""


# ----------------------------------------------------------------------------- figures


def _positions_figure(logs, labels) -> Figure:
    """Hip and ankle positions; the ankles per physical leg (``WalkLog.leg_points``), so
    no curve jumps when stance and swing swap at an impact. On terrain, also a side view
    (``_side_view``) below the time plots."""
    on_terrain = not all(log.terrain.is_flat for log in logs)
    if on_terrain:
        fig = Figure(figsize=(9, 12), layout="constrained")
        rows = fig.add_gridspec(2, 1, height_ratios=(3, 1.2))
        ax_x, ax_hip, ax_ankle = rows[0].subgridspec(3, 1).subplots(sharex=True)
        _side_view(fig.add_subplot(rows[1]), logs, labels)
    else:
        fig = Figure(figsize=(9, 9), layout="constrained")
        ax_x, ax_hip, ax_ankle = fig.subplots(3, 1, sharex=True)
    above = " above the ground" if on_terrain else ""
    for ax, ylabel in ((ax_x, "x [m]"), (ax_hip, f"hip height{above} [m]"), (ax_ankle, f"ankle height{above} [m]")):
        _time_axis(ax, logs[0], ylabel)
    for log, label, ls in _runs(logs, labels):
        hip = log.points[:, _HIP]
        _curve(ax_x, log, hip[:, 0], f"hip x ({label})", color="tab:green", ls=ls)
        # heights as the bounds measure them: the hip's above the ground's mean under it, an
        # ankle's above the ground under it (on flat ground the heights themselves)
        window = log.setting("nmpc", "hip_ground_window", NmpcConfig().hip_ground_window)
        _curve(ax_hip, log, hip[:, 1] - log.terrain.mean_height(hip[:, 0], window)[0], f"hip ({label})",
               color="tab:green", ls=ls)
        for leg, (ankle, _) in log.leg_points().items():
            _curve(ax_x, log, ankle[:, 0], f"{leg} ankle x ({label})", color=LEG_COLORS[leg], ls=ls)
            _curve(ax_ankle, log, ankle[:, 1] - log.terrain.height(ankle[:, 0]), f"{leg} ankle ({label})",
                   color=LEG_COLORS[leg], ls=ls)
    for k in range(2):
        _limit_lines(ax_hip, logs, labels, lambda lim: lim.hip_band[k], lambda y: "hip band")
    _limit_lines(ax_ankle, logs, labels, lambda lim: lim.swing_height_max, lambda y: "h_m (swing foot)")
    ax_x.set_title("horizontal positions (ankles per physical leg)", fontsize="medium")
    return _finish(fig, "Hip and ankle positions (Figs. 3/4)" + _fall_note(logs))


def _side_view(ax: Axes, logs, labels) -> None:
    """Hip and ankle paths in (x, height) over each log's ground (one line per distinct
    terrain, labelled with its runs when the logs' terrains differ)."""
    by_terrain: dict = {}  # terrain -> (labels, x extent [m], line style) of the logs walked on it
    for log, label, ls in _runs(logs, labels):
        hip = log.points[:, _HIP]
        ax.plot(hip[:, 0], hip[:, 1], color="tab:green", ls=ls, label=f"hip ({label})")
        for leg, (ankle, _) in log.leg_points().items():
            ax.plot(ankle[:, 0], ankle[:, 1], color=LEG_COLORS[leg], ls=ls, label=f"{leg} ankle ({label})")
        xs = log.points[..., 0][np.isfinite(log.points[..., 0])]
        owners, (lo, hi), style = by_terrain.get(log.terrain, ([], (np.inf, -np.inf), ls))
        if xs.size:
            lo, hi = min(lo, xs.min()), max(hi, xs.max())
        by_terrain[log.terrain] = owners + [label], (lo, hi), style
    by_terrain = {terrain: run for terrain, run in by_terrain.items() if run[1][0] <= run[1][1]}
    for terrain, (owners, (lo, hi), style) in by_terrain.items():
        suffix = "" if len(by_terrain) == 1 else f" ({', '.join(owners)})"
        x, h = terrain.outline(lo - GROUND_MARGIN, hi + GROUND_MARGIN).T
        ax.plot(x, h, color="0.3", lw=1.5, ls=style, label="ground" + suffix)
        ax.fill_between(x, h, h.min() - GROUND_MARGIN, color="0.85", lw=0)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("height [m]")
    ax.set_title("side view: hip and ankle paths over the ground", fontsize="medium")
    ax.grid(alpha=0.3)


def _torques_figure(logs, labels) -> Figure:
    fig = Figure(figsize=(9, 11), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    for j, (ax, name) in enumerate(zip(axes, JOINT_NAMES)):
        _time_axis(ax, logs[0], f"T{j + 1} [N m]")
        ax.set_title(f"joint {j + 1}: {name}", fontsize="small")
        for i, (log, label, ls) in enumerate(_runs(logs, labels)):
            _curve(ax, log, log.torque[:, j], label, color=f"C{i}", ls=ls)
        for sign in (1, -1):
            _limit_lines(ax, logs, labels, lambda lim: sign * lim.torque_limit, lambda y: f"±{abs(y):g} N m")
        ax.margins(y=0.15)
    return _finish(fig, "Joint torques (Fig. 5)" + _fall_note(logs), legend_axes=[axes[0]])


def _events(ax: Axes, log: WalkLog, ls: str) -> None:
    """Vertical lines at the log's events in the log's line style, labelled by kind."""
    for kind, color in EVENT_STYLES.items():
        for time in log.events(kind):
            ax.axvline(time, color=color, ls=ls, lw=1, label=kind)


def _com_figure(logs, labels) -> Figure:
    fig = Figure(figsize=(9, 8), layout="constrained")
    ax_com, ax_margin = fig.subplots(2, 1, sharex=True, height_ratios=(2, 1))
    _time_axis(ax_com, logs[0], "x [m]")
    _time_axis(ax_margin, logs[0], "support margin [m]")
    for i, (log, label, ls) in enumerate(_runs(logs, labels)):
        color = f"C{i}"
        ax_com.fill_between(log.t, log.support_min, log.support_max, color=color, alpha=0.2,
                            lw=0, label=f"support area ({label})")
        _curve(ax_com, log, log.com[:, 0], f"CoM x ({label})", color=color, ls=ls)
        _curve(ax_margin, log, log.support_margin, label, color=color, ls=ls)
        _events(ax_com, log, ls)
    ax_margin.axhline(0.0, color="k", lw=1)
    _limit_lines(ax_margin, logs, labels, lambda lim: lim.fall_margin, lambda y: "fall threshold")
    return _finish(fig, "CoM ground projection and support area (Fig. 6)" + _fall_note(logs))


def _speed_figure(logs, labels) -> Figure:
    fig = Figure(figsize=(9, 7), layout="constrained")
    ax_speed, ax_steps = fig.subplots(2, 1, height_ratios=(3, 2))
    _time_axis(ax_speed, logs[0], "CoM speed [m/s]")
    width = 0.8 / len(logs)
    for i, (log, label, ls) in enumerate(_runs(logs, labels)):
        _curve(ax_speed, log, log.com_velocity[:, 0], label, color=f"C{i}", ls=ls)
        lengths = log.step_lengths()
        bars = ax_steps.bar(np.arange(1, len(lengths) + 1) + (i - (len(logs) - 1) / 2) * width,
                            lengths, width, color=f"C{i}", label=label)
        ax_steps.bar_label(bars, fmt="%.3f", fontsize="small")
    _limit_lines(ax_speed, logs, labels, lambda lim: lim.desired_speed, lambda y: f"desired {y:g} m/s")
    ax_speed.set_title("CoM horizontal speed", fontsize="medium")
    ax_steps.set_title("step lengths L = x_b(after) - x_b(before)", fontsize="medium")
    ax_steps.set_xlabel("step number")
    ax_steps.set_ylabel("step length [m]")
    ax_steps.xaxis.get_major_locator().set_params(integer=True)
    ax_steps.margins(y=0.2)
    ax_steps.grid(alpha=0.3, axis="y")
    return _finish(fig, "Forward speed and step lengths" + _fall_note(logs))


# ----------------------------------------------------------------------------- API


def default_labels(logs: list[WalkLog]) -> list[str]:
    """Each log's ``meta['label']`` or ``meta['mode']`` (else "run i"), made unique by a
    count: two adaptive logs are "adaptive" and "adaptive (2)"."""
    labels, seen = [], {}
    for i, log in enumerate(logs):
        base = str(log.meta.get("label") or log.meta.get("mode") or f"run {i + 1}")
        seen[base] = seen.get(base, 0) + 1
        labels.append(base if seen[base] == 1 else f"{base} ({seen[base]})")
    return labels


def walk_figures(logs: WalkLog | list[WalkLog], labels: list[str] | None = None) -> list[Figure]:
    """The paper's figures for one walk or several overlaid, as matplotlib Figures (the
    order of ``FILE_NAMES``); ``plot_walk`` documents the arguments and writes them."""
    logs = [logs] if isinstance(logs, WalkLog) else list(logs)
    if not logs:
        raise ValueError("plot_walk needs at least one WalkLog")
    labels = default_labels(logs) if labels is None else list(labels)
    if len(labels) != len(logs):
        raise ValueError(f"{len(labels)} labels for {len(logs)} logs")
    return [draw(logs, labels) for draw in (_positions_figure, _torques_figure, _com_figure, _speed_figure)]


def plot_walk(logs: WalkLog | list[WalkLog], out_dir: str | Path,
              labels: list[str] | None = None) -> list[Path]:
    """Write the paper's figures for one walk, or several overlaid (e.g. adaptive vs fixed).

    The first log is the reference: its SSP (grey) and push (orange) intervals shade the
    background of the time plots. Each later log is drawn with its own line style. The
    dashed limits are each log's own (``log_limits``: its config, else the paper's values).

    Args:
        logs: One ``WalkLog`` or a list of them (typically two).
        out_dir: Directory for the PNGs (created if missing).
        labels: Legend label of each log. Default: ``default_labels`` (each log's
            ``meta['label']`` or ``meta['mode']``, numbered when repeated).

    Returns:
        Paths of ``hip_swing_positions.png``, ``joint_torques.png``, ``com_support.png``
        and ``speed_steps.png``, in that order.

    Raises:
        ValueError: If ``logs`` is empty or ``labels`` does not match it in length.
    """
    figures = walk_figures(logs, labels)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = [out_dir / name for name in FILE_NAMES]
    for fig, path in zip(figures, paths):
        fig.savefig(path, dpi=DPI)
    return paths
