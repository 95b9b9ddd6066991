"""The paper's figures (section IV, Figs. 3-6) drawn from any walk log.

``plot_walk`` writes four PNGs for one ``WalkLog`` or overlays several (e.g. adaptive vs
fixed-step). It uses ``matplotlib.figure.Figure`` directly (Agg canvas, no pyplot global
state), so it runs headless and is safe to call from worker threads.

Time plots share one set-up (``_time_axis``): the first log's SSP intervals and push
intervals are shaded in the background, and every curve of a log that fell ends in an
``X`` at the fall time. Step lengths come from ``WalkLog.step_lengths``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure

from biped5.log import POINT_NAMES, Phase, WalkLog

#: Limits drawn as dashed reference lines (paper Table II, section IV).
HIP_BAND = (0.68, 0.72)  # hip height band [m]
SWING_HEIGHT_MAX = 0.1  # h_m [m]
TORQUE_LIMIT = 270.0  # |T_i| bound [N m]
DESIRED_SPEED = 0.3  # xd_CoM^d [m/s]
FALL_MARGIN = -0.01  # support margin below which a run counts as a fall [m]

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

_HIP = POINT_NAMES.index("hip")
_SWING = POINT_NAMES.index("swing_ankle")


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


def _finish(fig: Figure, title: str, path: Path, legend_axes: list[Axes] | None = None) -> Path:
    """Legends (one entry per label), title, x labels only under shared-x stacks; save."""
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
    fig.savefig(path, dpi=DPI)
    return path


def _runs(logs: list[WalkLog], labels: list[str]):
    """(log, label, linestyle) of each overlaid run."""
    styles = [LOG_LINESTYLES[i % len(LOG_LINESTYLES)] for i in range(len(logs))]
    return list(zip(logs, labels, styles))


def _fall_note(logs: list[WalkLog]) -> str:
    return " — X: fall" if any(_fall_time(log) is not None for log in logs) else ""


# ----------------------------------------------------------------------------- figures


def _positions_figure(logs, labels, path: Path) -> Path:
    fig = Figure(figsize=(9, 9), layout="constrained")
    ax_x, ax_hip, ax_swing = fig.subplots(3, 1, sharex=True)
    for ax, ylabel in ((ax_x, "x [m]"), (ax_hip, "hip height [m]"), (ax_swing, "swing foot height [m]")):
        _time_axis(ax, logs[0], ylabel)
    for log, label, ls in _runs(logs, labels):
        hip, swing = log.points[:, _HIP], log.points[:, _SWING]
        _curve(ax_x, log, hip[:, 0], f"hip x ({label})", color="tab:blue", ls=ls)
        _curve(ax_x, log, swing[:, 0], f"swing foot x ({label})", color="tab:red", ls=ls)
        _curve(ax_hip, log, hip[:, 1], f"hip ({label})", color="tab:blue", ls=ls)
        _curve(ax_swing, log, swing[:, 1], f"swing foot ({label})", color="tab:red", ls=ls)
    for h in HIP_BAND:
        ax_hip.axhline(h, color="k", ls="--", lw=1, label="hip band")
    ax_swing.axhline(SWING_HEIGHT_MAX, color="k", ls="--", lw=1, label="h_m")
    ax_x.set_title("horizontal positions", fontsize="medium")
    return _finish(fig, "Hip and swing-foot positions (Figs. 3/4)" + _fall_note(logs), path)


def _torques_figure(logs, labels, path: Path) -> Path:
    fig = Figure(figsize=(9, 11), layout="constrained")
    axes = fig.subplots(5, 1, sharex=True)
    for j, (ax, name) in enumerate(zip(axes, JOINT_NAMES)):
        _time_axis(ax, logs[0], f"T{j + 1} [N m]")
        ax.set_title(f"joint {j + 1}: {name}", fontsize="small")
        for i, (log, label, ls) in enumerate(_runs(logs, labels)):
            _curve(ax, log, log.torque[:, j], label, color=f"C{i}", ls=ls)
        for sign in (1, -1):
            ax.axhline(sign * TORQUE_LIMIT, color="k", ls="--", lw=1, label="±270 N m")
        ax.margins(y=0.15)
    return _finish(fig, "Joint torques (Fig. 5)" + _fall_note(logs), path, legend_axes=[axes[0]])


def _events(ax: Axes, log: WalkLog, ls: str) -> None:
    """Vertical lines at the log's events in the log's line style, labelled by kind."""
    for kind, color in EVENT_STYLES.items():
        for time in log.events(kind):
            ax.axvline(time, color=color, ls=ls, lw=1, label=kind)


def _com_figure(logs, labels, path: Path) -> Path:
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
    ax_margin.axhline(FALL_MARGIN, color="k", ls="--", lw=1, label="fall threshold")
    return _finish(fig, "CoM ground projection and support area (Fig. 6)" + _fall_note(logs), path)


def _speed_figure(logs, labels, path: Path) -> Path:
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
    ax_speed.axhline(DESIRED_SPEED, color="k", ls="--", lw=1, label="desired 0.3 m/s")
    ax_speed.set_title("CoM horizontal speed", fontsize="medium")
    ax_steps.set_title("step lengths L = x_b(after) - x_b(before)", fontsize="medium")
    ax_steps.set_xlabel("step number")
    ax_steps.set_ylabel("step length [m]")
    ax_steps.xaxis.get_major_locator().set_params(integer=True)
    ax_steps.margins(y=0.2)
    ax_steps.grid(alpha=0.3, axis="y")
    return _finish(fig, "Forward speed and step lengths" + _fall_note(logs), path)


# ----------------------------------------------------------------------------- API


def plot_walk(logs: WalkLog | list[WalkLog], out_dir: str | Path,
              labels: list[str] | None = None) -> list[Path]:
    """Write the paper's figures for one walk, or several overlaid (e.g. adaptive vs fixed).

    The first log is the reference: its SSP (grey) and push (orange) intervals shade the
    background of the time plots. Each later log is drawn with its own line style.

    Args:
        logs: One ``WalkLog`` or a list of them (typically two).
        out_dir: Directory for the PNGs (created if missing).
        labels: Legend label of each log. Default: ``meta['label']`` or ``meta['mode']``
            of each log, else "run 1", "run 2", ...

    Returns:
        Paths of ``hip_swing_positions.png``, ``joint_torques.png``, ``com_support.png``
        and ``speed_steps.png``, in that order.

    Raises:
        ValueError: If ``logs`` is empty or ``labels`` does not match it in length.
    """
    logs = [logs] if isinstance(logs, WalkLog) else list(logs)
    if not logs:
        raise ValueError("plot_walk needs at least one WalkLog")
    if labels is None:
        labels = [str(log.meta.get("label") or log.meta.get("mode") or f"run {i + 1}")
                  for i, log in enumerate(logs)]
    if len(labels) != len(logs):
        raise ValueError(f"{len(labels)} labels for {len(logs)} logs")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    figures = (_positions_figure, _torques_figure, _com_figure, _speed_figure)
    return [draw(logs, list(labels), out_dir / name) for draw, name in zip(figures, FILE_NAMES)]
