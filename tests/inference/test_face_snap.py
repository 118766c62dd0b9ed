"""The box frame: normals against a scipy reference, and the frame a box's faces fix."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from opalign.errors import ShapeError
from opalign.eval.metrics import rotation_error_deg
from opalign.inference.face_snap import (FLATNESS_MAX, SIDE_SEPARATION_DEG, TURNS, align_to_faces, face_frames, surface_normals)


def _reference_normals(points, k):
    _, idx = cKDTree(points).query(points, k + 1)
    normals, flatness = [], []
    for row in idx:
        hood = points[row] - points[row].mean(axis=0)
        values, vectors = np.linalg.eigh(hood.T @ hood)
        normals.append(vectors[:, 0])
        flatness.append(values[0] / values.sum())
    return np.array(normals), np.array(flatness)


def _box_faces(n, seed, size=(0.6, 0.4, 0.5), faces=(0, 1, 2)):
    """(n, 3) points on the +x, +y, +z faces (those in ``faces``) of a box centred at 0."""
    rng = np.random.default_rng(seed)
    half = np.asarray(size) / 2
    points = []
    for i in range(n):
        axis = faces[i % len(faces)]
        p = rng.uniform(-half, half)
        p[axis] = half[axis]
        points.append(p)
    return np.array(points)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([4, 8, 16]))
def test_normals_match_a_scipy_reference(seed, k):
    points = np.random.default_rng(seed).normal(size=(200, 3))
    normals, flatness = surface_normals(points, k, num=200)
    ref_normals, ref_flatness = _reference_normals(points, k)
    np.testing.assert_allclose(flatness, ref_flatness, atol=1e-6)
    # Unsigned, and only defined where the smallest eigenvalue is well apart from the next.
    np.testing.assert_allclose(np.abs(np.sum(normals * ref_normals, axis=1)), 1.0, atol=1e-3)
    # An even subset's normals are those of the same points among all of them.
    rows = np.unique(np.linspace(0, 199, 37).astype(int))
    sub_normals, sub_flatness = surface_normals(points, k, num=37)
    np.testing.assert_allclose(sub_flatness, flatness[rows], atol=1e-12)
    np.testing.assert_allclose(np.abs(np.sum(sub_normals * normals[rows], axis=1)), 1.0, atol=1e-9)


def test_a_plane_is_flat_and_its_normal_is_the_planes():
    rng = np.random.default_rng(0)
    points = np.c_[rng.uniform(-1, 1, (300, 2)), np.zeros(300)] @ Rotation.random(random_state=1).as_matrix().T
    normals, flatness = surface_normals(points)
    assert flatness.max() < 1e-9
    expected = Rotation.random(random_state=1).as_matrix()[:, 2]
    np.testing.assert_allclose(np.abs(normals @ expected), 1.0, atol=1e-9)


def test_normals_refuse_too_few_points():
    with pytest.raises(ShapeError):
        surface_normals(np.zeros((10, 3)), k=16)
    with pytest.raises(ShapeError):
        surface_normals(np.zeros((100, 2)))


def _door(n, seed, size=(0.6, 0.4, 0.5), swing_deg=30.0):
    """(n, 3) points on the outside of a door as wide and tall as the box's front (+z) face,
    hinged at its left front edge and swung open by swing_deg about the vertical (+y)."""
    rng = np.random.default_rng(seed)
    half = np.asarray(size) / 2
    local = np.c_[rng.uniform(0, size[0], n), rng.uniform(-half[1], half[1], n), np.zeros(n)]
    swing = Rotation.from_rotvec([0.0, -np.radians(swing_deg), 0.0]).as_matrix()
    return local @ swing.T + np.array([-half[0], 0.0, half[2]])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 35.0))
def test_a_frame_off_by_up_to_35_degrees_lands_on_the_box(seed, off_deg):
    R_true = Rotation.random(random_state=seed).as_matrix()
    points = _box_faces(1024, seed) @ R_true.T + np.array([0.1, -0.2, 1.5])
    axis = np.random.default_rng(seed).normal(size=3)
    start = R_true @ Rotation.from_rotvec(np.radians(off_deg) * axis / np.linalg.norm(axis)).as_matrix()
    found = align_to_faces(start, *surface_normals(points))
    # The faces' edges blur the normals near them; the turn about the up axis is read off a
    # grid of a quarter degree.
    assert rotation_error_deg(found, R_true) < 1.5


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(15.0, 75.0))
def test_a_door_swung_open_does_not_pull_the_frame(seed, swing_deg):
    # The box's top and side, and its door swung open in front, showing half the side's area:
    # the side faces' direction about the vertical is densest on the box's. (Pairing each normal with the frame axis
    # within 30 degrees, the earlier way, went half way to a door swung 15-25 degrees.)
    R_true = Rotation.random(random_state=seed).as_matrix()
    points = np.r_[_box_faces(800, seed, faces=(0, 1)), _door(200, seed, swing_deg=swing_deg)] @ R_true.T
    tilt = Rotation.from_rotvec(np.radians(10.0) * np.array([1.0, 0.0, 1.0]) / np.sqrt(2)).as_matrix()
    found = align_to_faces(R_true @ tilt, *surface_normals(points))
    assert rotation_error_deg(found, R_true) < 1.5


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(25.0, 65.0))
def test_a_door_seen_larger_than_the_box_gives_the_second_frame(seed, swing_deg):
    # The box's top and one side, and a door swung open showing more than the side: the door's
    # direction is the densest, the box's the next; both frames come back, the box's among them.
    # (A door swung to within 20 degrees of a side direction pulls the box's peak: over 40 seeds,
    # up to 1.8 degrees at swings of 20 and 70, where one found no second peak; over 60, at most
    # 1.0 at 22 and 68 and 0.84 from 25 to 65.)
    R_true = Rotation.random(random_state=seed).as_matrix()
    points = np.r_[_box_faces(300, seed, faces=(0, 1)), _door(700, seed, swing_deg=swing_deg)] @ R_true.T
    start = R_true @ Rotation.from_rotvec([0.0, np.radians(5.0), 0.0]).as_matrix()
    normals, flatness = surface_normals(points)
    first, *rest = face_frames(start, normals, flatness, count=2)
    np.testing.assert_array_equal(first, align_to_faces(start, normals, flatness))
    assert len(face_frames(start, normals, flatness)) == 1
    assert len(rest) == 1
    # Each frame is one of the box's turns about the up axis, off by the door's swing or not.
    errors = [min(rotation_error_deg(frame @ turn, R_true) for turn in TURNS) for frame in (first, rest[0])]
    door = min(abs(swing_deg - 90.0 * k) for k in range(2))
    assert errors[1] < 1.5 and abs(errors[0] - door) < 1.5
    for frame in (first, rest[0]):
        np.testing.assert_allclose(frame[:, 1] @ R_true[:, 1], 1.0, atol=1e-3)


def test_one_side_direction_gives_one_frame():
    # A box alone: its four sides fall on one direction, and no other lies SIDE_SEPARATION_DEG away.
    R_true = Rotation.random(random_state=8).as_matrix()
    points = _box_faces(1024, 8) @ R_true.T
    start = R_true @ Rotation.from_rotvec([0.1, 0.2, 0.0]).as_matrix()
    frames = face_frames(start, *surface_normals(points), count=2)
    assert all(min(rotation_error_deg(frame @ turn, R_true) for turn in TURNS) < 1.5 for frame in frames)
    if len(frames) == 2:
        assert rotation_error_deg(frames[0], frames[1]) >= SIDE_SEPARATION_DEG - 0.5


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_the_frame_turns_with_the_points(seed):
    rng = np.random.default_rng(seed)
    R_true = Rotation.random(random_state=seed).as_matrix()
    points = _box_faces(600, seed) @ R_true.T
    start = R_true @ Rotation.from_rotvec(rng.uniform(-0.4, 0.4, 3)).as_matrix()
    normals, flatness = surface_normals(points)
    Q = Rotation.random(random_state=seed + 1).as_matrix()
    found = align_to_faces(start, normals, flatness)
    np.testing.assert_allclose(align_to_faces(Q @ start, normals @ Q.T, flatness), Q @ found, atol=1e-9)
    np.testing.assert_allclose(found.T @ found, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(found), 1.0)
    # A turned start lands on the same frame turned alike; another of the box's axes is then the
    # start's up, so the normals blurred at the faces' edges weigh a little otherwise.
    for turn in TURNS[1:]:
        assert rotation_error_deg(align_to_faces(start @ turn, normals, flatness), found @ turn) < 1.5


def test_one_face_leaves_the_turn_about_its_normal_where_it_was():
    R_true = Rotation.random(random_state=3).as_matrix()
    points = _box_faces(600, 3, faces=(2,)) @ R_true.T
    turn = Rotation.from_rotvec([0.0, 0.0, np.radians(20.0)]).as_matrix()  # about the face's normal
    tilt = Rotation.from_rotvec([np.radians(10.0), 0.0, 0.0]).as_matrix()
    start = R_true @ turn @ tilt
    snapped = align_to_faces(start, *surface_normals(points))
    # The tilt is taken out, the turn about the normal stays.
    np.testing.assert_allclose(snapped[:, 2], R_true[:, 2], atol=6e-3)  # 0.3 degrees: the start pulls
    assert rotation_error_deg(snapped, R_true @ turn) < 0.5


def test_no_flat_point_or_no_face_near_an_axis_leaves_the_frame():
    R = Rotation.random(random_state=5).as_matrix()
    rng = np.random.default_rng(5)
    normals = rng.normal(size=(50, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    np.testing.assert_array_equal(align_to_faces(R, normals, np.full(50, FLATNESS_MAX * 2)), R)
    # Every normal 45 degrees from all axes of R: none pairs.
    diagonal = R @ (np.array([1.0, 1.0, 0.0]) / np.sqrt(2))
    np.testing.assert_array_equal(align_to_faces(R, np.tile(diagonal, (20, 1)), np.zeros(20)), R)
