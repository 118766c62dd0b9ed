"""PartOffsets: chordal mean against scipy, RANSAC recovery of planted common poses, composition."""

import warnings

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.errors import BadInputError, ShapeError
from opalign.inference.offsets import PartOffsets, apply_offsets
from opalign.kernels import chordal_mean
from opalign.calibrate.offsets import fit_part_offsets, instance_offsets, joint_rest_offset, joint_to_canonical
from opalign.eval.metrics import rotation_error_deg

SETTINGS = settings(max_examples=30, deadline=None)


def rot(axis, angle_rad):
    axis = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(angle_rad * axis / np.linalg.norm(axis)).as_matrix()


def random_rotations(shape, rng):
    n = int(np.prod(shape))
    return Rotation.random(n, random_state=rng.integers(2**31)).as_matrix().reshape(*shape, 3, 3)


def small_rotations(shape, sigma_deg, rng):
    vecs = np.radians(sigma_deg) * rng.normal(size=(*shape, 3))
    return Rotation.from_rotvec(vecs.reshape(-1, 3)).as_matrix().reshape(*shape, 3, 3)


# ---------------------------------------------------------------- chordal mean


@SETTINGS
@given(st.integers(1, 12), st.floats(1.0, 180.0), st.integers(0, 2**31 - 1))
def test_chordal_mean_matches_scipy(k, spread_deg, seed):
    rng = np.random.default_rng(seed)
    R = random_rotations((1,), rng)[0] @ small_rotations((k,), spread_deg, rng)
    weights = rng.uniform(0.1, 2.0, size=k)
    got = chordal_mean(R)
    assert np.linalg.det(got) == pytest.approx(1.0)
    np.testing.assert_allclose(got @ got.T, np.eye(3), atol=1e-12)
    expected = Rotation.from_matrix(R).mean().as_matrix()
    # The chordal mean is unique unless the quaternion scatter matrix has a double top
    # eigenvalue; random sets are far from that, so both solvers agree.
    assert rotation_error_deg(got, expected) < 1e-5
    expected_w = Rotation.from_matrix(R).mean(weights=weights).as_matrix()
    assert rotation_error_deg(chordal_mean(R, weights), expected_w) < 1e-5


def test_chordal_mean_when_the_mean_matrix_is_a_reflection():
    rng = np.random.default_rng(0)
    for _ in range(1000):
        R = random_rotations((3,), rng)
        if np.linalg.det(R.mean(axis=0)) < 0:
            break
    else:
        pytest.fail("no reflection-like mean found")
    got = chordal_mean(R)
    assert np.linalg.det(got) == pytest.approx(1.0)
    assert rotation_error_deg(got, Rotation.from_matrix(R).mean().as_matrix()) < 1e-5


@SETTINGS
@given(st.integers(0, 2**31 - 1))
def test_chordal_mean_is_bi_invariant(seed):
    rng = np.random.default_rng(seed)
    R = random_rotations((1,), rng)[0] @ small_rotations((6,), 40.0, rng)
    G, H = random_rotations((2,), rng)
    np.testing.assert_allclose(chordal_mean(G @ R @ H), G @ chordal_mean(R) @ H, atol=1e-9)


def test_chordal_mean_rejects_bad_input():
    with pytest.raises(ShapeError):
        chordal_mean(np.zeros((0, 3, 3)))
    with pytest.raises(BadInputError):
        chordal_mean(np.stack([np.eye(3)] * 2), weights=np.zeros(2))


# ---------------------------------------------------------------- planted problems


def planted(S, P, rng, outlier_frac=0.0, rot_noise_deg=0.0, t_noise=0.0, with_scale=True):
    """Instances following R_gt = R_pred R_c, t_gt = t_pred + s R_pred t_c, plus outliers.

    Returns (R_pred, t_pred, R_gt, t_gt, scale, R_c, t_c, outlier mask (S, P)).
    """
    R_pred = random_rotations((S, P), rng)
    t_pred = rng.normal(scale=2.0, size=(S, P, 3))
    scale = rng.uniform(0.05, 0.6, size=S) if with_scale else np.ones(S)
    R_c = random_rotations((P,), rng)
    # Offsets of length ~0.4 units: rotating them by the wrong frame moves them beyond 0.25.
    t_c = rng.normal(size=(P, 3))
    t_c = 0.4 * t_c / np.linalg.norm(t_c, axis=1, keepdims=True)
    R_off = np.broadcast_to(R_c, (S, P, 3, 3)) @ small_rotations((S, P), rot_noise_deg, rng)
    t_off = t_c + rng.normal(scale=t_noise, size=(S, P, 3))
    outlier = rng.random((S, P)) < outlier_frac
    # Outliers: more than 40 degrees off AND more than 0.5 units off the planted offset.
    n_out = int(outlier.sum())
    angles = np.radians(rng.uniform(40.0, 180.0, size=n_out))
    axes = rng.normal(size=(n_out, 3))
    far = Rotation.from_rotvec(angles[:, None] * axes / np.linalg.norm(axes, axis=1, keepdims=True))
    R_off[outlier] = np.broadcast_to(R_c, (S, P, 3, 3))[outlier] @ far.as_matrix()
    dirs = rng.normal(size=(n_out, 3))
    dirs *= rng.uniform(0.5, 2.0, (n_out, 1)) / np.linalg.norm(dirs, axis=1, keepdims=True)
    t_off[outlier] = np.broadcast_to(t_c, (S, P, 3))[outlier] + dirs
    R_gt = R_pred @ R_off
    t_gt = t_pred + scale[:, None, None] * np.einsum("spij,spj->spi", R_pred, t_off)
    return R_pred, t_pred, R_gt, t_gt, scale, R_c, t_c, outlier


def test_instance_offsets_match_a_loop():
    rng = np.random.default_rng(1)
    R_pred, t_pred, R_gt, t_gt, scale, *_ = planted(7, 2, rng, outlier_frac=0.3, t_noise=0.1)
    R_off, t_off = instance_offsets(R_pred, t_pred, R_gt, t_gt, scale)
    for s in range(7):
        for p in range(2):
            np.testing.assert_allclose(R_off[s, p], R_pred[s, p].T @ R_gt[s, p], atol=1e-12)
            expected = R_pred[s, p].T @ (t_gt[s, p] - t_pred[s, p]) / scale[s]
            np.testing.assert_allclose(t_off[s, p], expected, atol=1e-12)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_recovers_planted_pose_from_noisy_outlier_laden_instances(seed):
    rng = np.random.default_rng(seed)
    S, P = 80, 3
    R_pred, t_pred, R_gt, t_gt, scale, R_c, t_c, outlier = planted(
        S, P, rng, outlier_frac=0.3, rot_noise_deg=1.0, t_noise=0.01
    )
    cal = fit_part_offsets(R_pred, t_pred, R_gt, t_gt, scale, seed=seed)
    assert cal.num_parts == P and cal.num_instances == S
    # Outliers are far beyond the thresholds, inliers' noise well inside: the consensus set is
    # exactly the planted inliers.
    np.testing.assert_allclose(cal.inlier_fraction, 1.0 - outlier.mean(axis=0))
    # ... so the fit is the mean over exactly those instances (the best any estimator can do)...
    R_off, t_off = instance_offsets(R_pred, t_pred, R_gt, t_gt, scale)
    for p in range(P):
        inl = ~outlier[:, p]
        assert rotation_error_deg(cal.R_rec_canon[p], chordal_mean(R_off[inl, p])) < 1e-9
        np.testing.assert_allclose(cal.t_rec_canon[p], t_off[inl, p].mean(axis=0), atol=1e-12)
    # ... which, over ~56 instances with 1 degree / 1 cm noise per axis (standard errors about
    # 0.23 degree and 0.23 cm), is a fraction of a degree and well under a cm off the plant.
    assert np.all(rotation_error_deg(cal.R_rec_canon, R_c) < 0.75)
    assert np.all(np.linalg.norm(cal.t_rec_canon - t_c, axis=1) < 0.008)


def test_a_turned_frame_is_an_outlier_for_every_part():
    """Some scans' whole frame is turned 180 degrees (a box's symmetry). The base part's offsets
    agree tightly otherwise; the lid's spread over 50 degrees (opening states), except on the
    turned scans, where they happen to agree. Fitted alone, the lid takes the turned mode (40 % of
    the scans within 10 degrees, against about a quarter of the spread ones); linked to the base,
    it takes the base's mode, somewhere within the spread."""
    rng = np.random.default_rng(4)
    S = 60
    turned = np.arange(S) < 24
    R_c = random_rotations((2,), rng)
    flip = rot([0, 1, 0], np.pi)
    R_off = np.empty((S, 2, 3, 3))
    R_off[:, 0] = R_c[0] @ small_rotations((S,), 1.0, rng)
    R_off[:, 1] = R_c[1] @ Rotation.from_rotvec(
        np.outer(rng.uniform(-25, 25, S), [1.0, 0, 0]) * np.pi / 180).as_matrix()
    R_off[turned, 1] = R_c[1] @ small_rotations((int(turned.sum()),), 1.0, rng)
    R_off[turned] = R_off[turned] @ flip
    R_pred = random_rotations((S, 2), rng)
    t = np.zeros((S, 2, 3))
    R_gt = R_pred @ R_off
    alone = fit_part_offsets(R_pred[:, 1:], t[:, 1:], R_gt[:, 1:], t[:, 1:], seed=0)
    assert rotation_error_deg(alone.R_rec_canon[0], R_c[1] @ flip) < 3.0
    linked = fit_part_offsets(R_pred, t, R_gt, t, seed=0)
    assert rotation_error_deg(linked.R_rec_canon[0], R_c[0]) < 1.0
    assert rotation_error_deg(linked.R_rec_canon[1], R_c[1]) < 26.0
    assert linked.inlier_fraction[0] == pytest.approx(1 - turned.mean())


def test_noise_free_round_trip_is_exact():
    # Non-identity predicted rotations, non-zero offsets, per-instance scales: a composition
    # that forgets to rotate (or rescale) translations between frames fails both checks.
    rng = np.random.default_rng(3)
    R_pred, t_pred, R_gt, t_gt, scale, R_c, t_c, _ = planted(25, 2, rng)
    cal = fit_part_offsets(R_pred, t_pred, R_gt, t_gt, scale)
    np.testing.assert_array_equal(cal.inlier_fraction, 1.0)
    np.testing.assert_allclose(cal.R_rec_canon, R_c, atol=1e-10)
    np.testing.assert_allclose(cal.t_rec_canon, t_c, atol=1e-10)
    R, t = apply_offsets(cal, R_pred, t_pred, scale)
    np.testing.assert_allclose(R, R_gt, atol=1e-10)
    np.testing.assert_allclose(t, t_gt, atol=1e-10)
    # Points too: a canonical point q lands where the GT pose puts it.
    q = rng.normal(size=3)
    x_gt = R_gt[4, 1] @ q + t_gt[4, 1]
    np.testing.assert_allclose(R[4, 1] @ q + t[4, 1], x_gt, atol=1e-10)
    # ... which is the predicted pose applied to the reconstruction point R_c q / s + t_c.
    r = R_c[1] @ q / scale[4] + t_c[1]
    np.testing.assert_allclose(scale[4] * (R_pred[4, 1] @ r) + t_pred[4, 1] - x_gt, 0.0,
                               atol=1e-10)


def test_apply_calibration_broadcasts():
    rng = np.random.default_rng(4)
    R_pred, t_pred, R_gt, t_gt, scale, *_ = planted(10, 2, rng, with_scale=False)
    cal = fit_part_offsets(R_pred, t_pred, R_gt, t_gt)
    R, t = apply_offsets(cal, R_pred[3], t_pred[3])  # one scan, scale 1
    np.testing.assert_allclose(R, R_gt[3], atol=1e-10)
    np.testing.assert_allclose(t, t_gt[3], atol=1e-10)
    with pytest.raises(ShapeError):
        apply_offsets(cal, R_pred[:, :1], t_pred[:, :1])
    with pytest.raises(ShapeError):
        apply_offsets(cal, R_pred, t_pred, scale_pred=np.ones(3))


def test_distance_threshold_is_in_offset_units():
    rng = np.random.default_rng(5)
    R_pred, t_pred, R_gt, t_gt, scale, *_ = planted(40, 1, rng, t_noise=0.05)
    loose = fit_part_offsets(R_pred, t_pred, R_gt, t_gt, scale, dist_thresh=0.5)
    tight = fit_part_offsets(R_pred, t_pred, R_gt, t_gt, scale, dist_thresh=0.02)
    assert loose.inlier_fraction[0] == 1.0
    assert tight.inlier_fraction[0] < 0.5


def test_seed_makes_it_deterministic_and_dict_round_trip():
    rng = np.random.default_rng(6)
    args = planted(30, 2, rng, outlier_frac=0.4, rot_noise_deg=2.0, t_noise=0.02)[:5]
    a = fit_part_offsets(*args, seed=11)
    b = fit_part_offsets(*args, seed=11)
    np.testing.assert_array_equal(a.R_rec_canon, b.R_rec_canon)
    np.testing.assert_array_equal(a.t_rec_canon, b.t_rec_canon)
    back = PartOffsets.from_dict(a.to_dict())
    np.testing.assert_array_equal(back.R_rec_canon, a.R_rec_canon)
    np.testing.assert_array_equal(back.t_rec_canon, a.t_rec_canon)
    np.testing.assert_array_equal(back.inlier_fraction, a.inlier_fraction)
    assert back.num_instances == 30
    text = repr(a)
    assert text.startswith("PartOffsets(num_instances=30") and "part 1" in text and "%" in text


def test_from_dict_rejects_malformed():
    with pytest.raises(BadInputError):
        PartOffsets.from_dict({"R_rec_canon": []})
    good = PartOffsets(np.stack([np.eye(3)] * 2), np.zeros((2, 3)), np.ones(2), 5).to_dict()
    good["t_rec_canon"] = [[0.0, 0.0, 0.0]]
    with pytest.raises(BadInputError):
        PartOffsets.from_dict(good)


def test_fewer_instances_than_the_sample_size():
    rng = np.random.default_rng(7)
    R_pred, t_pred, R_gt, t_gt, scale, R_c, t_c, _ = planted(3, 1, rng)
    cal = fit_part_offsets(R_pred, t_pred, R_gt, t_gt, scale, sample_size=5)
    np.testing.assert_allclose(cal.R_rec_canon, R_c, atol=1e-10)


def test_no_consensus_warns_and_uses_every_instance():
    R_gt = np.stack([np.eye(3), rot([1, 0, 0], np.pi / 2), rot([0, 1, 0], np.pi / 2)])[:, None]
    R_pred = np.broadcast_to(np.eye(3), R_gt.shape)
    t = np.zeros((3, 1, 3))
    with pytest.warns(RuntimeWarning, match="no instance of part 0"):
        cal = fit_part_offsets(R_pred, t, R_gt, t, angle_thresh_deg=1.0, sample_size=3)
    assert cal.inlier_fraction[0] == 0.0
    assert rotation_error_deg(cal.R_rec_canon[0], chordal_mean(R_gt[:, 0])) < 1e-9


def test_calibrate_rejects_bad_input():
    rng = np.random.default_rng(8)
    R_pred, t_pred, R_gt, t_gt, scale, *_ = planted(5, 2, rng)
    with pytest.raises(ShapeError):
        fit_part_offsets(R_pred, t_pred[:, :1], R_gt, t_gt)
    with pytest.raises(ShapeError):
        fit_part_offsets(R_pred[0], t_pred, R_gt, t_gt)
    with pytest.raises(BadInputError):
        fit_part_offsets(R_pred, t_pred, R_gt, t_gt, -scale)
    with pytest.raises(BadInputError):
        fit_part_offsets(R_pred[:0], t_pred[:0], R_gt[:0], t_gt[:0])
    bad = t_gt.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(BadInputError):
        fit_part_offsets(R_pred, t_pred, R_gt, bad)
    with pytest.raises(BadInputError):
        fit_part_offsets(R_pred, t_pred, R_gt, t_gt, iterations=0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        fit_part_offsets(R_pred, t_pred, R_gt, t_gt, scale)


# ---------------------------------------------------------------- joints


def articulated_instances(joint_type, delta, S, rng):
    """A two-part object seen S times, predicted in a reconstruction frame whose rest state is
    the canonical state ``delta``.

    Canonical frame: joint direction d_can through pivot c_can. The reconstruction frame is
    r = A q / s + b. Each instance: object pose (R_o, t_o), scale s, GT state theta; the method
    predicts the state theta - delta (normalised units for prismatic) about its own axis.
    """
    A = random_rotations((1,), rng)[0]
    b = np.array([0.1, -0.3, 0.2])
    d_can = np.array([0.0, 0.6, 0.8])
    c_can = np.array([0.05, -0.1, 0.3])  # normalised units
    d_rec, c_rec = A @ d_can, A @ c_can + b
    R_pred = np.empty((S, 2, 3, 3))
    t_pred = np.empty((S, 2, 3))
    R_gt = np.empty((S, 2, 3, 3))
    t_gt = np.empty((S, 2, 3))
    scale = rng.uniform(0.1, 0.5, size=S)
    for i in range(S):
        R_o, t_o, s = random_rotations((1,), rng)[0], rng.normal(size=3), scale[i]
        theta_rec = rng.uniform(-1.0, 1.0)
        theta = theta_rec + delta  # canonical state, normalised units if prismatic
        R_m, t_m = R_o @ A.T, t_o - s * (R_o @ A.T @ b)  # reconstruction -> camera, base
        R_gt[i, 0], t_gt[i, 0] = R_o, t_o
        R_pred[i, 0], t_pred[i, 0] = R_m, t_m
        if joint_type == "revolute":
            M_can, M_rec = rot(d_can, theta), rot(d_rec, theta_rec)
            R_gt[i, 1] = R_o @ M_can
            t_gt[i, 1] = t_o + s * R_o @ (c_can - M_can @ c_can)
            R_pred[i, 1] = R_m @ M_rec
            t_pred[i, 1] = t_m + s * R_m @ (c_rec - M_rec @ c_rec)
        else:
            R_gt[i, 1], t_gt[i, 1] = R_o, t_o + s * theta * (R_o @ d_can)
            R_pred[i, 1], t_pred[i, 1] = R_m, t_m + s * theta_rec * (R_m @ d_rec)
    return (R_pred, t_pred, R_gt, t_gt, scale), A, b, d_can, c_can, d_rec, c_rec


@pytest.mark.parametrize("delta", [0.0, 0.7, -2.5])
def test_revolute_rest_offset_and_axis(delta):
    rng = np.random.default_rng(9)
    data, A, b, d_can, c_can, d_rec, c_rec = articulated_instances("revolute", delta, 20, rng)
    cal = fit_part_offsets(*data)
    np.testing.assert_array_equal(cal.inlier_fraction, 1.0)
    np.testing.assert_allclose(cal.R_rec_canon[0], A, atol=1e-10)
    np.testing.assert_allclose(cal.R_rec_canon[1], A @ rot(d_can, delta), atol=1e-10)
    assert joint_rest_offset(cal, 0, 1, "revolute", d_can) == pytest.approx(delta, abs=1e-9)
    # The opposite direction convention flips the state's sign.
    assert joint_rest_offset(cal, 0, 1, "revolute", -d_can) == pytest.approx(-delta, abs=1e-9)
    d, pivot = joint_to_canonical(cal, 0, "revolute", 3.0 * d_rec, c_rec)
    np.testing.assert_allclose(d, d_can, atol=1e-10)
    np.testing.assert_allclose(pivot, c_can, atol=1e-10)


@pytest.mark.parametrize("delta", [0.3, -0.2])
def test_prismatic_rest_offset_is_a_shift_not_an_angle(delta):
    rng = np.random.default_rng(10)
    data, A, b, d_can, c_can, d_rec, c_rec = articulated_instances("prismatic", delta, 20, rng)
    cal = fit_part_offsets(*data)
    np.testing.assert_array_equal(cal.inlier_fraction, 1.0)
    # The drawer does not turn: both parts share one rotation offset; the shift is along d.
    np.testing.assert_allclose(cal.R_rec_canon[1], cal.R_rec_canon[0], atol=1e-10)
    np.testing.assert_allclose(cal.t_rec_canon[1] - cal.t_rec_canon[0], delta * d_rec, atol=1e-10)
    assert joint_rest_offset(cal, 0, 1, "prismatic", d_can) == pytest.approx(delta, abs=1e-9)
    # Read as revolute, the same calibration has no rest angle at all.
    assert joint_rest_offset(cal, 0, 1, "revolute", d_can) == pytest.approx(0.0, abs=1e-9)
    d, pivot = joint_to_canonical(cal, 0, "prismatic", d_rec)
    np.testing.assert_allclose(d, d_can, atol=1e-10)
    assert pivot is None


def test_revolute_twist_ignores_a_tilted_axis():
    R_parent = rot([0.3, 0.1, 1.0], 1.1)
    d = np.array([1.0, 0.0, 0.0])
    tilt = rot([0.0, 0.4, 0.9], np.radians(3.0))  # about an axis perpendicular to d
    R_child = R_parent @ rot(d, 0.9) @ tilt
    cal = PartOffsets(np.stack([R_parent, R_child]), np.zeros((2, 3)), np.ones(2), 1)
    assert joint_rest_offset(cal, 0, 1, "revolute", d) == pytest.approx(0.9, abs=1e-12)


def test_joint_helpers_reject_bad_input():
    cal = PartOffsets(np.stack([np.eye(3)] * 2), np.zeros((2, 3)), np.ones(2), 1)
    with pytest.raises(BadInputError):
        joint_rest_offset(cal, 0, 1, "hinge", [1.0, 0, 0])
    with pytest.raises(BadInputError):
        joint_rest_offset(cal, 0, 1, "revolute", [0.0, 0, 0])
    with pytest.raises(BadInputError):
        joint_to_canonical(cal, 0, "revolute", [1.0, 0, 0])  # revolute needs a pivot
    with pytest.raises(BadInputError):
        joint_to_canonical(cal, 0, "prismatic", [0.0, 0, 0])
