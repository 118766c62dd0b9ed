"""Part poses refined against the network's reconstruction: a slightly wrong pose is mended, an
exact one is kept, and parts too small to register keep their pose."""

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.inference import refine_part_poses
from opalign.nn.model import PartLevelEstimate


def box(gen, n, size):
    """n points on the surface of a box of half-extents ``size``."""
    pts = gen.uniform(-1, 1, (n, 3)) * size
    face = gen.integers(0, 3, n)
    pts[np.arange(n), face] = np.sign(gen.uniform(-1, 1, n)) * np.asarray(size)[face]
    return pts


def scene(seed):
    """Y of two box parts, the input made of each part posed by a known pose."""
    gen = np.random.default_rng(seed)
    parts = [box(gen, 400, (0.4, 0.1, 0.3)), box(gen, 300, (0.4, 0.25, 0.05)) + [0.0, 0.3, -0.3]]
    recon = np.concatenate(parts)
    recon_labels = np.repeat([0, 1], [400, 300])
    R = Rotation.random(2, random_state=gen).as_matrix()
    t = gen.normal(0, 0.2, (2, 3))
    # The input sees a subset of each part (a single view), posed by the truth.
    seen = [gen.choice(len(p), len(p) // 2, replace=False) for p in parts]
    points = np.concatenate([parts[p][seen[p]] @ R[p].T + t[p] for p in range(2)])
    labels = np.repeat([0, 1], [len(s) for s in seen])
    return recon, recon_labels, points, labels, R, t


def estimate(recon, recon_labels, labels, R, t):
    P = len(R)
    return PartLevelEstimate(np.eye(3), np.zeros(3), R, t, np.zeros(1, np.int64), np.ones(1, np.int64),
                             np.zeros((1, 3)), np.tile([1.0, 0, 0], (1, 1)), np.zeros(1), labels,
                             np.zeros((len(labels), P), np.float32), recon.astype(np.float32), 0,
                             np.array([[0, 1]]), recon_labels)


def angle_deg(A, B):
    return np.degrees(np.arccos(np.clip((np.trace(A.T @ B) - 1) / 2, -1, 1)))


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_a_slightly_wrong_pose_is_mended(seed):
    recon, recon_labels, points, labels, R, t = scene(seed)
    gen = np.random.default_rng(seed + 1)
    wrong_R = np.stack([Rotation.from_rotvec(gen.normal(0, 1, 3) / np.sqrt(3) * np.radians(4)).as_matrix() @ r
                        for r in R])
    wrong_t = t + gen.normal(0, 0.01, t.shape)
    got = refine_part_poses(estimate(recon, recon_labels, labels, wrong_R, wrong_t), points)
    for p in range(2):
        assert angle_deg(got.R_cam_part[p], R[p]) < min(1.0, angle_deg(wrong_R[p], R[p]))
        assert np.linalg.norm(got.t_cam_part[p] - t[p]) < 0.01


def test_an_exact_pose_is_kept_and_small_parts_are_left_alone():
    recon, recon_labels, points, labels, R, t = scene(0)
    got = refine_part_poses(estimate(recon, recon_labels, labels, R, t), points)
    np.testing.assert_allclose(got.R_cam_part, R, atol=1e-6)
    np.testing.assert_allclose(got.t_cam_part, t, atol=1e-6)
    few = labels.copy()
    few[few == 1] = 0
    few[:10] = 1  # part 1 now has 10 input points
    moved = R.copy()
    moved[1] = Rotation.from_rotvec([0.0, 0.05, 0.0]).as_matrix() @ R[1]
    got = refine_part_poses(estimate(recon, recon_labels, few, moved, t), points)
    np.testing.assert_array_equal(got.R_cam_part[1], moved[1])
    bare = dataclasses.replace(estimate(recon, recon_labels, labels, moved, t), recon_labels=None)
    assert refine_part_poses(bare, points) is bare
