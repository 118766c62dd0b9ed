"""save_prediction_ply: one binary PLY that Open3D reads as a point cloud and as a line set."""

import os

import numpy as np
import open3d as o3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.errors import BadInputError
from opalign.prediction import JointEstimate, PartPose, Prediction
from opalign.viz import JOINT_COLORS, PART_COLORS, save_prediction_ply
from opalign import files as files_module

BARB_COS = np.cos(np.radians(25.0))


def make_scene(seed: int, n: int = 500, num_parts: int = 2, num_joints: int = 1, names=None):
    """Random points in a box, random labels (each part present), random joints and frames."""
    rng = np.random.default_rng(seed)
    points = rng.uniform(-1, 1, (n, 3)) * rng.uniform(0.05, 0.5, 3) + rng.uniform(-0.5, 0.5, 3) + [0, 0, 1.5]
    labels = rng.permutation(np.arange(n) % num_parts)
    names = names or [f"part{p}" for p in range(num_parts)]
    rotations = Rotation.random(num_parts, random_state=seed).as_matrix().reshape(num_parts, 3, 3)
    parts = [PartPose(p, names[p], rotations[p], points.mean(0) + rng.normal(0, 0.05, 3)) for p in range(num_parts)]
    joints = []
    for j in range(num_joints):
        d = rng.normal(size=3)
        kind = "prismatic" if j % 2 else "revolute"
        joints.append(JointEstimate(0, 1 + j % (num_parts - 1), kind, rng.normal(0, 1, 3), d / np.linalg.norm(d), 0.4))
    return points, Prediction("laptop", "test", parts, joints, labels, scan="scan.npz")


def read_ply(path):
    """A plain reader of exactly this layout: header lines, vertex and edge records."""
    data = open(path, "rb").read()
    end = data.index(b"end_header\n") + len(b"end_header\n")
    header = data[:end].decode("ascii").splitlines()
    counts = {line.split()[1]: int(line.split()[2]) for line in header if line.startswith("element")}
    v_dtype = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("r", "u1"), ("g", "u1"), ("b", "u1")])
    e_dtype = np.dtype([("a", "<i4"), ("b", "<i4"), ("r", "u1"), ("g", "u1"), ("bl", "u1")])
    assert len(data) == end + counts["vertex"] * v_dtype.itemsize + counts["edge"] * e_dtype.itemsize
    vertex = np.frombuffer(data, v_dtype, counts["vertex"], end)
    edge = np.frombuffer(data, e_dtype, counts["edge"], end + counts["vertex"] * v_dtype.itemsize)
    return header, vertex, edge


def expected_shaft(points, labels, joint, length=None):
    """The segment the module documents, computed plainly: centred on the child centroid's foot."""
    d = joint.direction / np.linalg.norm(joint.direction)
    child = points[labels == joint.child]
    c = (child if len(child) else points).mean(0)
    foot = joint.pivot + d * np.dot(c - joint.pivot, d)
    if length is None:
        along = points @ d
        diag = np.linalg.norm(points.max(0) - points.min(0))
        length = max(1.3 * (along.max() - along.min()), 0.5 * diag)
    return foot - 0.5 * length * d, foot + 0.5 * length * d


def test_open3d_reads_the_input_points_coloured_by_part(tmp_path):
    points, pred = make_scene(0, num_parts=3, num_joints=2)
    path = tmp_path / "p.ply"
    save_prediction_ply(path, points, pred)
    cloud = o3d.io.read_point_cloud(str(path))
    xyz, rgb = np.asarray(cloud.points), np.asarray(cloud.colors)
    n = points.shape[0]
    assert xyz.shape[0] > n  # the axes' samples follow the input points
    np.testing.assert_array_equal(xyz[:n], points.astype(np.float32).astype(np.float64))
    np.testing.assert_allclose(rgb[:n], PART_COLORS[pred.segmentation] / 255.0, atol=1e-6)
    per_part = {tuple(np.round(rgb[:n][pred.segmentation == p][0], 6)) for p in range(3)}
    assert len(per_part) == 3
    axis_colors = {tuple(c) for c in np.round(rgb[n:] * 255).astype(int)}
    assert axis_colors == {tuple(int(x) for x in JOINT_COLORS[j]) for j in range(2)}
    assert not axis_colors & {tuple(int(x) for x in c) for c in PART_COLORS[:3]}


def test_open3d_reads_each_axis_as_an_arrow_of_edges(tmp_path):
    points, pred = make_scene(1, num_parts=3, num_joints=2)
    path = tmp_path / "p.ply"
    save_prediction_ply(path, points, pred)
    lines = o3d.io.read_line_set(str(path))
    xyz, edges, colors = np.asarray(lines.points), np.asarray(lines.lines), np.asarray(lines.colors)
    assert edges.shape == (10, 2)
    for j, joint in enumerate(pred.joints):
        mine = edges[5 * j : 5 * j + 5]
        start, end = xyz[mine[0, 0]], xyz[mine[0, 1]]
        want_start, want_end = expected_shaft(points, pred.segmentation, joint)
        np.testing.assert_allclose(start, want_start, atol=1e-5)
        np.testing.assert_allclose(end, want_end, atol=1e-5)
        length = np.linalg.norm(end - start)
        for a, b in mine[1:]:  # barbs leave the tip backwards, at 25 degrees from the shaft
            np.testing.assert_allclose(xyz[a], end, atol=1e-6)
            barb = xyz[b] - xyz[a]
            assert np.linalg.norm(barb) == pytest.approx(0.08 * length, rel=1e-4)
            assert -barb @ joint.direction / np.linalg.norm(barb) == pytest.approx(BARB_COS, abs=1e-4)
        np.testing.assert_allclose(colors[5 * j : 5 * j + 5], np.tile(JOINT_COLORS[j] / 255.0, (5, 1)), atol=1e-6)


def test_every_axis_sample_lies_on_its_arrow(tmp_path):
    points, pred = make_scene(2, num_parts=2, num_joints=1)
    path = tmp_path / "p.ply"
    save_prediction_ply(path, points, pred)
    _, vertex, edge = read_ply(path)
    xyz = np.stack([vertex["x"], vertex["y"], vertex["z"]], 1).astype(np.float64)
    samples = xyz[points.shape[0] :]
    assert samples.shape[0] >= 200
    distances = []
    for a, b in zip(edge["a"], edge["b"]):
        p, q = xyz[a], xyz[b]
        t = np.clip((samples - p) @ (q - p) / ((q - p) @ (q - p)), 0, 1)
        distances.append(np.linalg.norm(samples - (p + t[:, None] * (q - p)), axis=1))
    assert np.min(distances, axis=0).max() < 1e-5
    # the shaft is densely sampled: no gap longer than a hundredth of it
    p, q = xyz[edge["a"][0]], xyz[edge["b"][0]]
    on_shaft = np.sort((samples - p) @ (q - p) / np.linalg.norm(q - p))
    assert np.diff(on_shaft[on_shaft <= np.linalg.norm(q - p) + 1e-6]).max() < 0.01 * np.linalg.norm(q - p)


def test_header_declares_the_layout_and_names_the_parts(tmp_path):
    points, pred = make_scene(3, num_parts=2, num_joints=1, names=["base", "lid"])
    path = tmp_path / "p.ply"
    save_prediction_ply(path, points, pred)
    header, vertex, edge = read_ply(path)
    assert header[:2] == ["ply", "format binary_little_endian 1.0"]
    body = [line for line in header if not line.startswith("comment")]
    assert body == [
        "ply", "format binary_little_endian 1.0",
        f"element vertex {vertex.shape[0]}",
        "property float x", "property float y", "property float z",
        "property uchar red", "property uchar green", "property uchar blue",
        "element edge 5",
        "property int vertex1", "property int vertex2",
        "property uchar red", "property uchar green", "property uchar blue",
        "end_header",
    ]  # fmt: skip
    comments = "\n".join(line for line in header if line.startswith("comment"))
    counts = np.bincount(pred.segmentation)
    assert f"part 0 base: colour {' '.join(map(str, PART_COLORS[0]))}, {counts[0]} points" in comments
    assert f"part 1 lid: colour {' '.join(map(str, PART_COLORS[1]))}, {counts[1]} points" in comments
    assert "joint 0 (revolute" in comments


def test_axis_length_sets_every_shaft(tmp_path):
    points, pred = make_scene(4, num_parts=3, num_joints=2)
    path = tmp_path / "p.ply"
    save_prediction_ply(path, points, pred, axis_length=0.37)
    _, vertex, edge = read_ply(path)
    xyz = np.stack([vertex["x"], vertex["y"], vertex["z"]], 1).astype(np.float64)
    for j, joint in enumerate(pred.joints):
        a, b = edge["a"][5 * j], edge["b"][5 * j]
        want_start, want_end = expected_shaft(points, pred.segmentation, joint, 0.37)
        np.testing.assert_allclose(xyz[a], want_start, atol=1e-5)
        np.testing.assert_allclose(xyz[b], want_end, atol=1e-5)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), n=st.integers(2, 400), num_parts=st.integers(2, 7), num_joints=st.integers(0, 3))
def test_random_predictions_round_trip(tmp_path_factory, seed, n, num_parts, num_joints):
    n = max(n, num_parts)
    points, pred = make_scene(seed, n, num_parts, num_joints)
    before = points.copy(), pred.segmentation.copy()
    path = tmp_path_factory.mktemp("ply") / "p.ply"
    save_prediction_ply(path, points, pred)
    np.testing.assert_array_equal(points, before[0])
    np.testing.assert_array_equal(pred.segmentation, before[1])
    _, vertex, edge = read_ply(path)
    assert vertex.shape[0] == n + num_joints * (200 + 4 * 20)
    assert edge.shape[0] == 5 * num_joints
    np.testing.assert_array_equal(vertex["x"][:n], points[:, 0].astype(np.float32))
    rgb = np.stack([vertex["r"], vertex["g"], vertex["b"]], 1)
    np.testing.assert_array_equal(rgb[:n], PART_COLORS[pred.segmentation % len(PART_COLORS)])
    ends = np.concatenate([edge["a"], edge["b"]])
    assert np.all((ends >= n) & (ends < vertex.shape[0]))  # edges join axis samples only
    cloud = o3d.io.read_point_cloud(str(path))
    assert np.asarray(cloud.points).shape[0] == vertex.shape[0]


def test_a_prediction_without_joints_is_just_the_points(tmp_path):
    points, pred = make_scene(5, num_parts=2, num_joints=0)
    path = tmp_path / "p.ply"
    save_prediction_ply(path, points, pred)
    _, vertex, edge = read_ply(path)
    assert vertex.shape[0] == points.shape[0] and edge.shape[0] == 0
    assert np.asarray(o3d.io.read_point_cloud(str(path)).points).shape == points.shape


def test_names_that_are_not_ascii_or_span_lines_keep_the_header_valid(tmp_path):
    points, pred = make_scene(6, names=["Körper\nend_header", "lid"])
    path = tmp_path / "p.ply"
    save_prediction_ply(path, points, pred)
    header, vertex, _ = read_ply(path)
    assert sum(line == "end_header" for line in header) == 1
    assert np.asarray(o3d.io.read_point_cloud(str(path)).points).shape[0] == vertex.shape[0]


def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch):
    points, pred = make_scene(7)
    path = tmp_path / "p.ply"
    path.write_bytes(b"old")

    def refuse(*args):
        raise OSError("disk full")

    monkeypatch.setattr(files_module.os, "replace", refuse)
    with pytest.raises(OSError, match="disk full"):
        save_prediction_ply(path, points, pred)
    assert path.read_bytes() == b"old"
    assert os.listdir(tmp_path) == ["p.ply"]


def test_a_successful_write_leaves_only_the_file(tmp_path):
    points, pred = make_scene(8)
    save_prediction_ply(tmp_path / "p.ply", points, pred)
    assert os.listdir(tmp_path) == ["p.ply"]


def test_unwritable_paths_are_bad_input_naming_them(tmp_path):
    points, pred = make_scene(9)
    with pytest.raises(BadInputError, match="does not exist") as err:
        save_prediction_ply(tmp_path / "missing" / "p.ply", points, pred)
    assert err.value.path == str(tmp_path / "missing" / "p.ply")
    with pytest.raises(BadInputError, match="is a directory"):
        save_prediction_ply(tmp_path, points, pred)


@pytest.mark.parametrize(
    "spoil, message",
    [
        (lambda pts, pred: (pts[:-1], pred), "one integer label per point"),
        (lambda pts, pred: (pts[:, :2], pred), r"shape \(N, 3\)"),
        (lambda pts, pred: (np.where(np.arange(pts.size).reshape(pts.shape) == 4, np.nan, pts), pred), "NaN"),
        (lambda pts, pred: (pts[:0], pred), "no points"),
        (lambda pts, pred: (pts, _with(pred, segmentation=np.where(pred.segmentation == 1, 5, 0))), r"labels \[5\]"),
        (lambda pts, pred: (pts, _with(pred, segmentation=pred.segmentation.astype(float))), "integer label"),
        (lambda pts, pred: (pts, _with_joint(pred, direction=np.zeros(3))), "zero vector"),
        (lambda pts, pred: (pts, _with_joint(pred, pivot=np.array([0, np.inf, 0]))), "not finite"),
        (lambda pts, pred: (pts, _with(pred, parts=[])), "at least one part"),
    ],
)
def test_inconsistent_inputs_are_bad_input(tmp_path, spoil, message):
    points, pred = spoil(*make_scene(10))
    with pytest.raises(BadInputError, match=message):
        save_prediction_ply(tmp_path / "p.ply", points, pred)
    assert not os.listdir(tmp_path)


@pytest.mark.parametrize("length", [0.0, -1.0, float("nan"), float("inf")])
def test_axis_length_must_be_positive(tmp_path, length):
    points, pred = make_scene(11)
    with pytest.raises(BadInputError, match="axis_length"):
        save_prediction_ply(tmp_path / "p.ply", points, pred, axis_length=length)


def _with(pred, **changes):
    fields = dict(vars(pred))
    fields.update(changes)
    return Prediction(**fields)


def _with_joint(pred, **changes):
    joint = dict(vars(pred.joints[0]))
    joint.update(changes)
    return _with(pred, joints=[JointEstimate(**joint)])

