"""Part poses moved to the template's frame: exact where Y is the template moved part by part,
Kabsch against a brute-force check, and parts too small left alone."""

import dataclasses

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.inference import rigid_fit, to_template_frame
from tests.inference.test_part_icp import estimate


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_rigid_fit_recovers_a_rigid_motion(seed):
    gen = np.random.default_rng(seed)
    source = gen.normal(size=(40, 3))
    R = Rotation.random(random_state=gen).as_matrix()
    tau = gen.normal(size=3)
    got_R, got_tau = rigid_fit(source, source @ R.T + tau)
    np.testing.assert_allclose(got_R, R, atol=1e-9)
    np.testing.assert_allclose(got_tau, tau, atol=1e-9)
    assert np.linalg.det(rigid_fit(source, -source)[0]) > 0  # a reflection is never returned


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_template_points_land_where_y_puts_them(seed):
    """Y = the template with each part moved rigidly: the new poses send template points where
    the old poses sent Y's."""
    gen = np.random.default_rng(seed)
    template = gen.normal(size=(120, 3))
    labels = np.repeat([0, 1], 60)
    moves = Rotation.random(2, random_state=gen).as_matrix()
    shifts = gen.normal(size=(2, 3))
    recon = np.concatenate([template[labels == p] @ moves[p].T + shifts[p] for p in range(2)])
    R, t = Rotation.random(2, random_state=gen).as_matrix(), gen.normal(size=(2, 3))
    est = estimate(recon, labels, np.zeros(10, np.int64), R, t)
    got = to_template_frame(est, template)
    for p in range(2):
        q = template[labels == p]
        np.testing.assert_allclose(q @ got.R_cam_part[p].T + got.t_cam_part[p],
                                   recon[labels == p] @ R[p].T + t[p], atol=1e-7)


def test_small_parts_and_unlabelled_reconstructions_keep_their_poses():
    gen = np.random.default_rng(0)
    template = gen.normal(size=(70, 3))
    labels = np.array([0] * 60 + [1] * 10)
    recon = template + 0.1
    R, t = np.stack([np.eye(3)] * 2), np.zeros((2, 3))
    got = to_template_frame(estimate(recon, labels, np.zeros(4, np.int64), R, t), template)
    np.testing.assert_allclose(got.t_cam_part[0], [0.1] * 3, atol=1e-12)
    np.testing.assert_array_equal(got.t_cam_part[1], 0.0)
    bare = dataclasses.replace(estimate(recon, labels, np.zeros(4, np.int64), R, t), recon_labels=None)
    assert to_template_frame(bare, template) is bare
