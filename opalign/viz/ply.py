"""A prediction as one PLY file that Open3D and MeshLab both open: points by part, joint axes.

Binary little-endian PLY (written here with numpy, so that the file holds exactly the elements
below), camera frame, metres:

- ``element vertex``: x, y, z (float32), red, green, blue (uchar). Vertices 0..N-1 are the input
  points in input order, coloured by predicted part (:mod:`opalign.viz.palette`). Then, joint
  by joint, the joint's arrow sampled densely (``AXIS_SAMPLES`` points along the shaft,
  ``BARB_SAMPLES`` along each barb) in the joint's colour, so that a viewer that shows only
  points (``open3d.io.read_point_cloud``, MeshLab's point rendering) still shows the axis.
- ``element edge``: vertex1, vertex2 (int), red, green, blue (uchar). Five per joint: the shaft,
  from the segment's start to its end (the end lies on the side ``direction`` points to, the one
  a positive state opens towards), then four barbs from the end, a small arrowhead visible from
  any side. ``open3d.io.read_line_set`` reads them (with every vertex as a line-set point);
  MeshLab shows them as edges.

The segment drawn for a joint is :func:`opalign.viz.scene.axis_segment`. ``comment`` lines in
the header say which vertices and edges belong to which part and joint.
"""

from __future__ import annotations

import os

import numpy as np

from ..prediction import Prediction
from .palette import joint_color, label_colors, part_color
from ..files import atomic_output, check_writable
from .scene import AxisSegment, axis_segment, checked_length, checked_scene

AXIS_SAMPLES = 200  # points along each shaft
BARB_SAMPLES = 20  # points along each arrowhead barb
BARB_LENGTH = 0.08  # barb length, a fraction of the shaft
BARB_ANGLE = np.radians(25.0)  # between a barb and the shaft
EDGES_PER_JOINT = 5

_VERTEX = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])
_EDGE = np.dtype([("vertex1", "<i4"), ("vertex2", "<i4"), ("red", "u1"), ("green", "u1"), ("blue", "u1")])


def save_prediction_ply(
    path: str | os.PathLike, points, prediction: Prediction, axis_length: float | None = None
) -> None:
    """Write ``points`` coloured by ``prediction``'s parts and its joint axes to ``path``.

    points       (N, 3) real: the points the prediction was made on, in input order, metres
    prediction   its segmentation labels the points; each joint becomes an arrow
    axis_length  length of every drawn axis in metres; None: sized to the object (see
                 :func:`opalign.viz.scene.axis_segment`)

    Written atomically (temporary file beside ``path``, then renamed). Raises BadInputError on a
    path that cannot be written or inputs that do not fit together.
    """
    target = check_writable(path)
    points, labels = checked_scene(points, prediction)
    length = checked_length(axis_length, prediction.scan)
    vertices = [_vertices(points, label_colors(labels))]
    edges, comments = [], _part_comments(prediction, labels)
    first = points.shape[0]
    for j, joint in enumerate(prediction.joints):
        segment = axis_segment(points, labels, joint, length)
        polylines = _arrow_polylines(segment)
        color = joint_color(j)
        ends = []
        for start, stop, samples in polylines:
            ends.append((first, first + samples - 1))
            t = np.linspace(0.0, 1.0, samples)[:, None]
            vertices.append(_vertices(start + t * (stop - start), np.broadcast_to(color, (samples, 3))))
            first += samples
        edge = np.zeros(len(ends), _EDGE)
        edge["vertex1"], edge["vertex2"] = np.array(ends).T
        edge["red"], edge["green"], edge["blue"] = color
        comments.append(
            f"joint {j} ({joint.type}, part {joint.child} on part {joint.parent}) colour "
            f"{' '.join(map(str, color))}: vertices {ends[0][0]}..{first - 1}, edges "
            f"{EDGES_PER_JOINT * j}..{EDGES_PER_JOINT * j + EDGES_PER_JOINT - 1} "
            "(shaft start -> end along the direction, then 4 arrowhead barbs)"
        )
        edges.append(edge)
    vertex = np.concatenate(vertices)
    edge = np.concatenate(edges) if edges else np.zeros(0, _EDGE)
    header = _header(prediction, comments, vertex.shape[0], edge.shape[0])

    with atomic_output(target) as fh:
        fh.write(header.encode("ascii"))
        fh.write(vertex.tobytes())
        fh.write(edge.tobytes())


def _vertices(xyz: np.ndarray, rgb: np.ndarray) -> np.ndarray:
    out = np.empty(xyz.shape[0], _VERTEX)
    out["x"], out["y"], out["z"] = xyz.T
    out["red"], out["green"], out["blue"] = np.asarray(rgb).T
    return out


def _arrow_polylines(segment: AxisSegment) -> list[tuple[np.ndarray, np.ndarray, int]]:
    """(start, stop, samples) of the shaft and the four barbs, which fan out from its end."""
    d = segment.direction
    helper = np.eye(3)[int(np.argmin(np.abs(d)))]  # the basis vector least parallel to d
    u = np.cross(d, helper)
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    barb = BARB_LENGTH * segment.length
    back = -np.cos(BARB_ANGLE) * d
    side = np.sin(BARB_ANGLE)
    lines = [(segment.start, segment.end, AXIS_SAMPLES)]
    for w in (u, v, -u, -v):
        lines.append((segment.end, segment.end + barb * (back + side * w), BARB_SAMPLES))
    return lines


def _part_comments(prediction: Prediction, labels: np.ndarray) -> list[str]:
    counts = np.bincount(labels, minlength=max(int(p.label) for p in prediction.parts) + 1)
    return [
        f"part {p.label} {p.name}: colour {' '.join(map(str, part_color(p.label)))}, "
        f"{counts[p.label]} points"
        for p in prediction.parts
    ]


def _header(prediction: Prediction, comments: list[str], num_vertices: int, num_edges: int) -> str:
    comments = [
        f"opalign prediction: category {prediction.category}, method {prediction.method}",
        "camera frame (x right, y down, z forward), metres",
        f"vertices 0..{prediction.num_input_points - 1}: the input points in input order, coloured by part",
        *comments,
    ]
    lines = [
        "ply",
        "format binary_little_endian 1.0",
        *("comment " + " ".join(str(c).split()) for c in comments),  # one line, whatever a name holds
        f"element vertex {num_vertices}",
        "property float x",
        "property float y",
        "property float z",
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        f"element edge {num_edges}",
        "property int vertex1",
        "property int vertex2",
        "property uchar red",
        "property uchar green",
        "property uchar blue",
        "end_header",
    ]
    # PLY headers are ASCII: a name that is not becomes '?' rather than breaking the file
    return ("\n".join(lines) + "\n").encode("ascii", "replace").decode("ascii")
