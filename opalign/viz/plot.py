"""A prediction drawn as one picture: three views of the scan, coloured by part, with joints.

Camera frame (x right, y down, z forward), metres, orthographic views, each with the camera
frame's own coordinates on its axes and the same scale in all three:

- camera view: x to the right, y down: the scan as the camera saw it (without perspective);
- side view, from +x: depth z to the right (the camera is on the left), y down;
- top view, from -y: x to the right, depth z up (the camera is at the bottom).

Points are coloured by predicted part (:mod:`opalign.viz.palette`), nearer points drawn over
farther ones. Each joint axis is a thick arrow along its direction (the way a positive state
opens the part), the segment of :func:`opalign.viz.scene.axis_segment`, with a ring on the axis
point nearest the moving part for revolute joints (a prismatic joint's pivot means nothing);
where the axis points along the line of sight it is a circled dot (towards the viewer) or
cross (away). Each part's predicted frame is a small triad (x red, y green, z blue) at the
part's translation, on a dot of the part's colour. Drawn on matplotlib's Agg canvas directly:
no pyplot, no global state, no display needed.
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..errors import BadInputError
from ..prediction import JointEstimate, Prediction
from .palette import FRAME_COLORS, joint_color, label_colors, part_color
from ..files import atomic_output, check_writable
from .scene import AxisSegment, axis_segment, checked_scene, object_diagonal

MAX_DRAWN_POINTS = 20_000  # more are subsampled (seeded: the same picture every time)
FIGSIZE = (15.0, 6.4)  # inches
DPI = 100  # so a PNG is 1500 x 640 pixels
FRAME_LENGTH = 0.12  # part-frame triad arm, a fraction of the object's bounding-box diagonal
MARGIN = 0.3  # panels reach this many object diagonals beyond the points, at most
MIN_SPAN = 0.01  # metres shown at least, so that a cloud of one point still has a scale
END_ON = 0.2  # an axis whose drawn length shrinks below this fraction is seen end-on
FORMATS = ("png", "pdf", "svg")

# (panel title, horizontal coordinate, vertical coordinate, vertical axis drawn downwards,
#  coordinate that grows towards the viewer times this sign): indices into camera-frame xyz
_VIEWS = (
    ("camera view (x right, y down)", 0, 1, True, 2, -1.0),
    ("side view from +x (camera on the left)", 2, 1, True, 0, 1.0),
    ("top view from -y (camera at the bottom)", 0, 2, False, 1, -1.0),
)
# figure fractions (left, bottom, width, height) of the three panels, left to right
PANEL_RECTS = ((0.05, 0.2, 0.27, 0.68), (0.375, 0.2, 0.27, 0.68), (0.70, 0.2, 0.27, 0.68))
_AXIS_NAMES = "xyz"


def plot_prediction(
    path: str | os.PathLike, points, prediction: Prediction, title: str | None = None
) -> None:
    """Draw ``prediction`` on ``points`` in three views and save the picture to ``path``.

    points      (N, 3) real: the points the prediction was made on, input order, metres
    prediction  its segmentation colours the points; its joints and part frames are drawn
    title       the figure's title; default: category, method and scan

    The format follows the suffix: ``.png`` (1500 x 640 pixels), ``.pdf`` or ``.svg``. At most
    ``MAX_DRAWN_POINTS`` points are drawn (a seeded subsample). Written atomically (temporary
    file beside ``path``, then renamed). Raises BadInputError on a path that cannot be written
    or inputs that do not fit together.
    """
    target = check_writable(path)
    fmt = target.suffix.lower().lstrip(".")
    if fmt not in FORMATS:
        raise BadInputError(
            f"cannot tell the picture format from the suffix {target.suffix!r}: use "
            + ", ".join(f".{f}" for f in FORMATS),
            str(path),
        )
    points, labels = checked_scene(points, prediction)
    figure = _figure(points, labels, prediction, title)
    with atomic_output(target) as fh:
        figure.savefig(fh, format=fmt, dpi=DPI)


def _figure(points: np.ndarray, labels: np.ndarray, prediction: Prediction, title: str | None):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(figure)
    drawn = _subsample(points.shape[0])
    diagonal = object_diagonal(points)
    segments = [axis_segment(points, labels, joint) for joint in prediction.joints]
    # (label, origin (3,), arms (3, 3) whose columns are the frame's x, y, z scaled to draw)
    frames = [
        (int(p.label), np.asarray(p.translation, float), np.asarray(p.rotation, float) * FRAME_LENGTH * diagonal)
        for p in prediction.parts
    ]
    shown = np.concatenate(
        [points, *(np.stack([s.start, s.end]) for s in segments), *(np.vstack([t, t + arms.T]) for _, t, arms in frames)]
    )
    # a frame or axis far off the scan (a wrong prediction) is cut at the panel's edge rather
    # than shrinking the scan to a dot: the panels reach at most MARGIN diagonals beyond the points
    shown = np.clip(shown, points.min(0) - MARGIN * diagonal, points.max(0) + MARGIN * diagonal)
    # one scale for all three panels: the largest extent any of them needs
    span = max(1.08 * max(float(np.ptp(shown[:, [h, v]], axis=0).max()) for _, h, v, _, _, _ in _VIEWS), MIN_SPAN)
    marker_area = float(np.clip(10.0 * math.sqrt(3000.0 / drawn.size), 0.8, 10.0))

    for rect, (name, h, v, down, towards, sign) in zip(PANEL_RECTS, _VIEWS):
        ax = figure.add_axes(rect)
        order = drawn[np.argsort(sign * points[drawn, towards], kind="stable")]  # far ones first
        ax.scatter(
            points[order, h], points[order, v], s=marker_area, c=label_colors(labels[order]) / 255.0,
            linewidths=0, rasterized=True,
        )
        for label, t, arms in frames:
            _draw_frame(ax, label, t, arms, h, v)
        for j, (joint, segment) in enumerate(zip(prediction.joints, segments)):
            _draw_axis(ax, j, joint, segment, h, v, sign * segment.direction[towards])
        centre = 0.5 * (shown[:, [h, v]].min(0) + shown[:, [h, v]].max(0))
        ax.set_xlim(centre[0] - span / 2, centre[0] + span / 2)
        ax.set_ylim(centre[1] - span / 2, centre[1] + span / 2)
        if down:
            ax.invert_yaxis()
        ax.set_aspect("equal", adjustable="box")
        ax.set_title(name, fontsize=11)
        ax.set_xlabel(f"{_AXIS_NAMES[h]} (m)", fontsize=9)
        ax.set_ylabel(f"{_AXIS_NAMES[v]} (m" + (", down)" if down else ")"), fontsize=9)
        ax.tick_params(labelsize=8)
        ax.grid(True, linewidth=0.4, alpha=0.5)
        ax.set_axisbelow(True)

    figure.legend(handles=_legend_handles(prediction, labels), loc="lower center", ncol=4,
                  fontsize=10, frameon=False, handlelength=2.5)
    if title is None:
        title = f"{prediction.category}, method {prediction.method}"
        if prediction.scan:
            title += f": {prediction.scan}"
    figure.suptitle(title, fontsize=13)
    return figure


def _subsample(n: int) -> np.ndarray:
    """Indices of the points drawn: all of them, or MAX_DRAWN_POINTS of them, sorted."""
    if n <= MAX_DRAWN_POINTS:
        return np.arange(n)
    return np.sort(np.random.default_rng(0).choice(n, MAX_DRAWN_POINTS, replace=False))


def _halo(width: float):
    from matplotlib import patheffects

    return [patheffects.Stroke(linewidth=width, foreground="white"), patheffects.Normal()]


def _draw_axis(ax, j: int, joint: JointEstimate, segment: AxisSegment, h: int, v: int, towards: float):
    """One joint's arrow in one panel; ``towards`` is the direction's component to the viewer."""
    color = joint_color(j) / 255.0
    start, end = segment.start[[h, v]], segment.end[[h, v]]
    if np.linalg.norm(end - start) < END_ON * segment.length:
        # seen end-on: a circled dot if the axis points at the viewer, a circled cross if away
        ax.plot(*segment.centre[[h, v]], marker="o", markersize=16, markerfacecolor="white",
                markeredgecolor=color, markeredgewidth=3, zorder=6)
        ax.plot(*segment.centre[[h, v]], marker="." if towards > 0 else "x", markersize=9,
                color=color, markeredgewidth=2.5, zorder=7)
        tip = segment.centre[[h, v]]
    else:
        ax.annotate(
            "", xy=end, xytext=start, zorder=6,
            arrowprops=dict(arrowstyle="-|>,head_length=1.4,head_width=0.7", color=color, lw=3.5,
                            shrinkA=0, shrinkB=0, path_effects=_halo(7)),
        )
        if joint.type != "prismatic":
            ax.plot(*segment.centre[[h, v]], marker="o", markersize=9, markerfacecolor="white",
                    markeredgecolor=color, markeredgewidth=2.5, zorder=7)
        tip = end
    ax.annotate(f"J{j}", xy=tip, xytext=(6, 6), textcoords="offset points", fontsize=11,
                fontweight="bold", color=color, zorder=8, path_effects=_halo(3))


def _draw_frame(ax, label: int, origin: np.ndarray, arms: np.ndarray, h: int, v: int):
    """One part's triad in one panel: arms (3, 3) columns are its x, y, z, drawn to scale."""
    for k in range(3):
        tip = origin + arms[:, k]
        ax.plot([origin[h], tip[h]], [origin[v], tip[v]], color=FRAME_COLORS[k] / 255.0, lw=2.0,
                solid_capstyle="round", zorder=4, path_effects=_halo(3.5))
    ax.plot(origin[h], origin[v], marker="o", markersize=7, markerfacecolor=part_color(label) / 255.0,
            markeredgecolor="black", markeredgewidth=1.0, zorder=5)


def _legend_handles(prediction: Prediction, labels: np.ndarray) -> list:
    from matplotlib.lines import Line2D

    counts = np.bincount(labels, minlength=max(int(p.label) for p in prediction.parts) + 1)
    handles = [
        Line2D([], [], linestyle="", marker="o", markersize=9, markerfacecolor=part_color(p.label) / 255.0,
               markeredgewidth=0, label=f"part {p.label}: {p.name} ({counts[p.label]} points)")
        for p in prediction.parts
    ]
    for j, joint in enumerate(prediction.joints):
        state = (
            f"{joint.state:.3f} m" if joint.type == "prismatic"
            else f"{joint.state:.2f} rad ({math.degrees(joint.state):.0f} deg)"
        )
        handles.append(Line2D([], [], color=joint_color(j) / 255.0, lw=3.5,
                              label=f"J{j}: {joint.type}, part {joint.parent} -> {joint.child}, state {state}"))
    handles.append(Line2D([], [], color="none", label="part frames (dot: part colour):"))
    handles += [
        Line2D([], [], color=FRAME_COLORS[k] / 255.0, lw=2.0, label=f"{_AXIS_NAMES[k]} axis")
        for k in range(3)
    ]
    return handles
