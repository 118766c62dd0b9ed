"""SPEC section 4 metrics against hand-computed cases and naive references."""

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.categories import get_category
from opalign.data.scan import GroundTruth
from opalign.errors import BadInputError, ShapeError
from opalign.eval.metrics import (
    best_permutation,
    direction_error_deg,
    iou_matrix,
    matched_part_ious,
    part_ious,
    pivot_error,
    rotation_error_deg,
    score_scan,
    summarise,
    translation_error,
)
from opalign.prediction import JointEstimate, PartPose, Prediction

SETTINGS = settings(max_examples=40, deadline=None)


def rot(axis, deg):
    axis = np.asarray(axis, dtype=float)
    return Rotation.from_rotvec(np.radians(deg) * axis / np.linalg.norm(axis)).as_matrix()


def random_rotations(n, seed):
    return Rotation.random(n, random_state=seed).as_matrix()


# ---------------------------------------------------------------- rotation / translation


def test_rotation_error_of_identity_is_zero():
    R = random_rotations(50, 0)
    np.testing.assert_allclose(rotation_error_deg(R, R), 0.0, atol=1e-10)
    assert rotation_error_deg(np.eye(3), np.eye(3)) == 0.0


@pytest.mark.parametrize("deg", [1e-4, 0.5, 5.0, 30.0, 90.0, 135.0, 179.0, 179.9999])
def test_rotation_error_of_known_rotation(deg):
    rng = np.random.default_rng(1)
    R_gt = random_rotations(20, 2)
    axes = rng.normal(size=(20, 3))
    delta = np.stack([rot(a, deg) for a in axes])
    # The geodesic angle is the same whichever side the perturbation is applied on.
    np.testing.assert_allclose(rotation_error_deg(R_gt @ delta, R_gt), deg, atol=1e-9)
    np.testing.assert_allclose(rotation_error_deg(delta @ R_gt, R_gt), deg, atol=1e-9)
    np.testing.assert_allclose(rotation_error_deg(R_gt, R_gt @ delta), deg, atol=1e-9)


def test_rotation_error_half_turn_is_180():
    assert rotation_error_deg(rot([0, 0, 1], 180), np.eye(3)) == pytest.approx(180.0, abs=1e-6)


@SETTINGS
@given(st.integers(0, 2**31 - 1))
def test_rotation_error_matches_scipy(seed):
    R_pred, R_gt = random_rotations(2, seed)
    expected = np.degrees(Rotation.from_matrix(R_gt.T @ R_pred).magnitude())
    assert rotation_error_deg(R_pred, R_gt) == pytest.approx(expected, abs=1e-9)
    # ... and the SPEC formula, as written.
    spec = np.degrees(np.arccos(np.clip((np.trace(R_gt.T @ R_pred) - 1) / 2, -1, 1)))
    assert rotation_error_deg(R_pred, R_gt) == pytest.approx(spec, abs=1e-5)


def test_rotation_error_broadcasts_and_stays_finite_off_orthogonal():
    R = random_rotations(4, 3).reshape(2, 2, 3, 3)
    assert rotation_error_deg(R, np.eye(3)).shape == (2, 2)
    # A cosine a rounding above 1 must not turn into NaN.
    assert rotation_error_deg(np.eye(3) * (1 + 1e-9), np.eye(3)) == 0.0
    noisy = rot([1, 2, 3], 20.0) + 1e-9
    assert rotation_error_deg(noisy, np.eye(3)) == pytest.approx(20.0, abs=1e-6)


def test_rotation_error_rejects_wrong_shape():
    with pytest.raises(ShapeError):
        rotation_error_deg(np.eye(4), np.eye(4))


def test_translation_error_hand_case():
    assert translation_error([1.0, 2.0, 3.0], [4.0, 6.0, 3.0]) == pytest.approx(5.0)
    np.testing.assert_allclose(translation_error(np.zeros((2, 3)), [[0, 0, 0.1], [0.3, 0, 0.4]]),
                               [0.1, 0.5])


# ---------------------------------------------------------------- joints


def test_direction_error_is_sign_free_and_normalises():
    d = np.array([0.3, -0.2, 0.9])
    assert direction_error_deg(d, d) == pytest.approx(0.0, abs=1e-5)
    assert direction_error_deg(-7 * d, d) == pytest.approx(0.0, abs=1e-5)
    assert direction_error_deg([1, 0, 0], [0, 0, 2]) == pytest.approx(90.0)
    assert direction_error_deg([1, 1, 0], [5, 0, 0]) == pytest.approx(45.0)
    # 135 degrees apart is 45 degrees off the axis when the sign is ignored.
    assert direction_error_deg([-1, 1, 0], [1, 0, 0]) == pytest.approx(45.0)


@SETTINGS
@given(st.integers(0, 2**31 - 1))
def test_direction_error_matches_reference(seed):
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(2, 3))
    cos = abs(a @ b) / (np.linalg.norm(a) * np.linalg.norm(b))
    assert direction_error_deg(a, b) == pytest.approx(math.degrees(math.acos(min(cos, 1.0))),
                                                      abs=1e-6)


def test_direction_error_rejects_zero_direction():
    with pytest.raises(BadInputError):
        direction_error_deg([0, 0, 0], [1, 0, 0])


def test_pivot_error_is_point_to_line():
    p_gt = np.array([0.1, 0.2, 0.3])
    d_gt = np.array([0.0, 0.0, 2.0])  # not unit: normalised inside
    # Anywhere on the axis is a perfect pivot.
    assert pivot_error(p_gt + [0, 0, 5.0], p_gt, d_gt) == pytest.approx(0.0)
    assert pivot_error(p_gt + [0.03, 0.04, -1.0], p_gt, d_gt) == pytest.approx(0.05)


@SETTINGS
@given(st.integers(0, 2**31 - 1))
def test_pivot_error_matches_projection_reference(seed):
    rng = np.random.default_rng(seed)
    p_pred, p_gt, d = rng.normal(size=(3, 3))
    u = d / np.linalg.norm(d)
    v = p_pred - p_gt
    expected = np.linalg.norm(v - (v @ u) * u)
    assert pivot_error(p_pred, p_gt, d) == pytest.approx(expected, abs=1e-9)


# ---------------------------------------------------------------- segmentation


def naive_iou(pred, gt, i, j):
    inter = union = 0
    for a, b in zip(pred, gt):
        if b < 0:
            continue
        inter += a == i and b == j
        union += a == i or b == j
    return 1.0 if union == 0 else inter / union


def test_part_ious_hand_case_excludes_background():
    gt = np.array([0, 0, 1, 1, -1, -1])
    pred = np.array([0, 1, 1, 1, 0, 0])
    # part 0: {0} & {0, 1} -> 1/2 (counting the background points would give 1/4);
    # part 1: {1, 2, 3} & {2, 3} -> 2/3.
    np.testing.assert_allclose(part_ious(pred, gt, 2), [0.5, 2 / 3])


def test_part_ious_empty_part_and_unassigned_points():
    gt = np.array([0, 0, 0, -1])
    pred = np.array([0, -1, 0, 1])
    # Part 1 is in neither set (pred's 1 is on a background point): IoU 1. Pred -1 is no part.
    np.testing.assert_allclose(part_ious(pred, gt, 2), [2 / 3, 1.0])


@SETTINGS
@given(st.integers(1, 4), st.integers(0, 60), st.integers(0, 2**31 - 1))
def test_iou_matrix_matches_naive(num_parts, n, seed):
    rng = np.random.default_rng(seed)
    gt = rng.integers(-1, num_parts, size=n)
    pred = rng.integers(-1, num_parts, size=n)
    got = iou_matrix(pred, gt, num_parts)
    for i in range(num_parts):
        for j in range(num_parts):
            assert got[i, j] == pytest.approx(naive_iou(pred, gt, i, j))


def test_labels_are_checked():
    with pytest.raises(BadInputError):
        part_ious(np.array([0, 2]), np.array([0, 1]), 2)
    with pytest.raises(BadInputError):
        part_ious(np.array([0, 1]), np.array([-2, 1]), 2)
    with pytest.raises(ShapeError):
        part_ious(np.array([0, 1, 1]), np.array([0, 1]), 2)
    with pytest.raises(BadInputError):
        part_ious(np.array([0.0, 1.0]), np.array([0, 1]), 2)


def test_best_permutation_of_swapped_parts():
    gt = np.array([0, 0, 0, 1, 1, -1])
    assert best_permutation(gt, gt, 2) == (0, 1)
    assert best_permutation(1 - np.clip(gt, 0, 1), gt, 2) == (1, 0)


def test_best_permutation_maps_gt_part_to_predicted_label():
    rng = np.random.default_rng(4)
    gt = rng.integers(0, 3, size=200)
    sigma = np.array([2, 0, 1])  # GT part i is predicted as label sigma[i]
    assert best_permutation(sigma[gt], gt, 3) == (2, 0, 1)


def test_best_permutation_ties_keep_the_identity():
    gt = np.array([0, 1, 2, 0])
    assert best_permutation(np.full(4, -1), gt, 3) == (0, 1, 2)  # every permutation scores 0
    assert best_permutation(np.array([0, 1]), np.array([-1, -1]), 2) == (0, 1)
    # Two parts predicted as one: the swap scores as well as the identity.
    assert best_permutation(np.array([0, 0, 0, 0]), np.array([0, 0, 1, 1]), 2) == (0, 1)


@SETTINGS
@given(st.integers(1, 4), st.integers(0, 40), st.integers(0, 2**31 - 1))
def test_best_permutation_maximises_mean_iou(num_parts, n, seed):
    rng = np.random.default_rng(seed)
    gt = rng.integers(-1, num_parts, size=n)
    pred = rng.integers(-1, num_parts, size=n)
    scores = {
        perm: np.mean([naive_iou(pred, gt, perm[i], i) for i in range(num_parts)])
        for perm in itertools.permutations(range(num_parts))
    }
    best = max(scores.values())
    first_best = next(p for p in itertools.permutations(range(num_parts))
                      if scores[p] >= best - 1e-9)
    assert best_permutation(pred, gt, num_parts) == first_best
    perm, ious = matched_part_ious(pred, gt, num_parts)
    assert perm == first_best
    np.testing.assert_allclose(ious, [naive_iou(pred, gt, perm[i], i) for i in range(num_parts)])


# ---------------------------------------------------------------- one scan


def make_gt(category, n=300, seed=0):
    rng = np.random.default_rng(seed)
    cat = get_category(category)
    P, J = cat.num_parts, cat.num_joints
    directions = rng.normal(size=(J, 3))
    return GroundTruth(
        labels=rng.integers(-1, P, size=n),
        part_rotations=random_rotations(P, seed + 1),
        part_translations=rng.normal(size=(P, 3)),
        part_scales=np.ones((P, 3)),
        joint_pivots=rng.normal(size=(J, 3)),
        joint_directions=directions / np.linalg.norm(directions, axis=1, keepdims=True),
        joint_types=cat.joint_types,
    )


def perfect_prediction(category, gt, sigma=None):
    """A prediction equal to the GT, with GT part i labelled sigma[i] by the method.

    Its joints keep the category's (parent, child) structure: the joint of the GT joint matched
    under sigma (module docstring rule) carries that GT joint's axis.
    """
    cat = get_category(category)
    P = cat.num_parts
    sigma = np.arange(P) if sigma is None else np.asarray(sigma)
    labels = np.where(gt.labels >= 0, sigma[np.maximum(gt.labels, 0)], 0)
    inverse = np.argsort(sigma)
    parts = [
        PartPose(lab, cat.parts[lab], gt.part_rotations[inverse[lab]],
                 gt.part_translations[inverse[lab]])
        for lab in range(P)
    ]
    joints = [JointEstimate(j.parent, j.child, j.type, np.zeros(3), np.array([1.0, 0, 0]), 0.0)
              for j in cat.joints]
    for k, spec in enumerate(cat.joints):
        pair = {int(sigma[spec.parent]), int(sigma[spec.child])}
        m = next((i for i, j in enumerate(joints) if {j.parent, j.child} == pair), None)
        if m is None:
            m = next(i for i, j in enumerate(joints) if j.child == sigma[spec.child])
        joints[m].pivot = gt.joint_pivots[k].copy()
        joints[m].direction = -gt.joint_directions[k]  # the sign must not matter
    return Prediction(category, "test", parts, joints, labels)


@pytest.mark.parametrize("category", ["laptop", "drawer", "basket", "eyeglasses"])
def test_score_of_perfect_prediction(category):
    gt = make_gt(category, seed=5)
    s = score_scan(perfect_prediction(category, gt), gt)
    P, J = gt.num_parts, gt.num_joints
    assert s["permutation"] == list(range(P))
    assert s["miou"] == 1.0 and s["part_iou"] == [1.0] * P
    np.testing.assert_allclose(s["rot_err_deg"], 0.0, atol=1e-5)
    np.testing.assert_allclose(s["trans_err_m"], 0.0, atol=1e-12)
    np.testing.assert_allclose(s["dir_err_deg"], 0.0, atol=1e-5)
    assert len(s["pivot_err_m"]) == J
    for kind, p in zip(s["joint_types"], s["pivot_err_m"]):
        assert math.isnan(p) if kind == "prismatic" else p == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize(
    "category, sigma",
    [("laptop", [1, 0]), ("basket", [0, 2, 1]), ("basket", [1, 0, 2]), ("basket", [2, 0, 1]),
     ("basket", [1, 2, 0]), ("eyeglasses", [2, 1, 0])],
)
def test_score_applies_the_permutation_to_every_metric(category, sigma):
    gt = make_gt(category, seed=6)
    pred = perfect_prediction(category, gt, sigma)
    s = score_scan(pred, gt)
    assert s["permutation"] == sigma
    assert s["miou"] == 1.0
    np.testing.assert_allclose(s["rot_err_deg"], 0.0, atol=1e-5)
    np.testing.assert_allclose(s["trans_err_m"], 0.0, atol=1e-12)
    np.testing.assert_allclose(s["dir_err_deg"], 0.0, atol=1e-5)
    np.testing.assert_allclose(s["pivot_err_m"], 0.0, atol=1e-12)
    # Compared without the permutation the same prediction is far off.
    unpermuted = rotation_error_deg(np.stack([p.rotation for p in pred.parts]), gt.part_rotations)
    assert unpermuted.max() > 1.0


def test_score_of_known_errors():
    gt = make_gt("laptop", n=100, seed=7)
    pred = perfect_prediction("laptop", gt)
    axis = np.array([0.2, 0.5, -0.3])
    pred.parts[1].rotation = pred.parts[1].rotation @ rot(axis, 12.0)
    pred.parts[0].translation = pred.parts[0].translation + [0.0, 0.03, 0.04]
    d = gt.joint_directions[0]
    normal = np.cross(d, [1.0, 0.0, 0.0])
    normal /= np.linalg.norm(normal)
    # 2 cm off the axis and 1 m along it: the pivot error is 2 cm.
    pred.joints[0].pivot = gt.joint_pivots[0] + 0.02 * normal + 1.0 * d
    pred.joints[0].direction = rot(normal, 7.0) @ d
    s = score_scan(pred, gt)
    np.testing.assert_allclose(s["rot_err_deg"], [0.0, 12.0], atol=1e-5)
    np.testing.assert_allclose(s["trans_err_m"], [0.05, 0.0], atol=1e-12)
    np.testing.assert_allclose(s["dir_err_deg"], [7.0], atol=1e-6)
    np.testing.assert_allclose(s["pivot_err_m"], [0.02], atol=1e-12)


def test_prismatic_joint_has_no_pivot_error():
    gt = make_gt("drawer", seed=8)
    pred = perfect_prediction("drawer", gt)
    pred.joints[0].pivot = gt.joint_pivots[0] + 10.0  # meaningless for a prismatic joint
    d = gt.joint_directions[0]
    pred.joints[0].direction = rot(np.cross(d, [1.0, 2.0, 3.0]), 4.0) @ d
    s = score_scan(pred, gt)
    assert math.isnan(s["pivot_err_m"][0])
    assert s["dir_err_deg"][0] == pytest.approx(4.0, abs=1e-6)
    summary = summarise([s])
    assert summary["joint_rate_5"] == 1.0  # judged by the direction alone
    assert summary["pivot_err_m"] is None
    assert summary["dir_err_deg"] == pytest.approx(4.0, abs=1e-6)


def test_segmentation_errors_reach_the_iou():
    gt = make_gt("laptop", n=10, seed=9)
    gt.labels = np.array([0, 0, 0, 0, 1, 1, 1, 1, -1, -1])
    pred = perfect_prediction("laptop", gt)
    pred.segmentation = np.array([0, 0, 0, 1, 1, 1, 1, 1, 0, 1])
    s = score_scan(pred, gt)
    np.testing.assert_allclose(s["part_iou"], [3 / 4, 4 / 5])
    assert s["miou"] == pytest.approx((3 / 4 + 4 / 5) / 2)


def test_unmatched_joint_scores_nan_and_fails_rates():
    gt = make_gt("laptop", seed=10)
    pred = perfect_prediction("laptop", gt)
    pred.joints = []
    s = score_scan(pred, gt)
    assert math.isnan(s["dir_err_deg"][0]) and math.isnan(s["pivot_err_m"][0])
    summary = summarise([s])
    assert summary["joint_rate_15"] == 0.0 and summary["dir_err_deg"] is None
    assert summary["part_rate_5"] == 1.0


def test_score_rejects_mismatched_inputs():
    gt = make_gt("laptop", seed=11)
    pred = perfect_prediction("laptop", gt)
    pred.segmentation = pred.segmentation[:-1]
    with pytest.raises(ShapeError):
        score_scan(pred, gt)
    pred = perfect_prediction("laptop", gt)
    pred.parts = pred.parts[:1]
    with pytest.raises(BadInputError):
        score_scan(pred, gt)
    with pytest.raises(BadInputError):
        score_scan(perfect_prediction("laptop", gt), gt, category="basket")


@SETTINGS
@given(st.integers(0, 2**31 - 1), st.permutations([0, 1, 2]))
def test_relabelling_the_prediction_changes_no_score(seed, sigma):
    gt = make_gt("basket", n=120, seed=seed % 1000)
    rng = np.random.default_rng(seed)
    base = perfect_prediction("basket", gt)
    flip = rng.random(gt.labels.shape) < 0.15
    base.segmentation = np.where(flip, rng.integers(0, 3, gt.labels.shape), base.segmentation)
    for p in base.parts:
        p.rotation = p.rotation @ rot(rng.normal(size=3), rng.uniform(0, 20))
        p.translation = p.translation + rng.normal(scale=0.05, size=3)
    relabelled = perfect_prediction("basket", gt, sigma)
    relabelled.segmentation = np.asarray(sigma)[base.segmentation]
    for lab in range(3):
        relabelled.parts[sigma[lab]].rotation = base.parts[lab].rotation
        relabelled.parts[sigma[lab]].translation = base.parts[lab].translation
    a, b = score_scan(base, gt), score_scan(relabelled, gt)
    if a["permutation"] == [0, 1, 2]:  # unique best (noise is mild) -> the same correspondence
        assert b["permutation"] == list(sigma)
        for key in ("part_iou", "rot_err_deg", "trans_err_m"):
            np.testing.assert_allclose(a[key], b[key], atol=1e-9)
    assert a["miou"] == pytest.approx(b["miou"])


# ---------------------------------------------------------------- summary


def scan_result(rot, trans, iou, dirs=(), pivots=(), types=None):
    return {
        "permutation": list(range(len(rot))),
        "part_iou": list(iou),
        "miou": float(np.mean(iou)),
        "rot_err_deg": list(rot),
        "trans_err_m": list(trans),
        "joint_types": list(types or ["revolute"] * len(dirs)),
        "dir_err_deg": list(dirs),
        "pivot_err_m": list(pivots),
    }


def test_summary_hand_case():
    a = scan_result([3.0, 7.0], [0.01, 0.02], [0.8, 0.7], dirs=[2.0], pivots=[0.12])
    b = scan_result([1.0, 1.0], [0.12, 0.0], [0.5, 0.4], dirs=[11.0], pivots=[0.01])
    c = scan_result([5.0, 0.0], [0.05, 0.0], [1.0, 0.5], dirs=[5.0], pivots=[0.05])  # boundary
    s = summarise([a, b, c])
    assert s["num_scans"] == 3
    assert s["miou_pct"] == pytest.approx(100 * np.mean([0.8, 0.7, 0.5, 0.4, 1.0, 0.5]))
    assert s["rot_err_deg"] == pytest.approx(17.0 / 6)
    assert s["rot_err_deg_median"] == pytest.approx(2.0)
    assert s["trans_err_m"] == pytest.approx(0.2 / 6)
    assert s["dir_err_deg"] == pytest.approx(6.0)
    assert s["pivot_err_m"] == pytest.approx(0.06)
    # Every part within: a only at 10, b only at 15, c (exactly 5 deg, 5 cm) from 5 on.
    assert (s["part_rate_5"], s["part_rate_10"], s["part_rate_15"]) == pytest.approx(
        (1 / 3, 2 / 3, 1.0))
    # Joints: a fails by pivot (12 cm) until 15, b by direction (11 deg) until 15, c from 5 on.
    assert (s["joint_rate_5"], s["joint_rate_10"], s["joint_rate_15"]) == pytest.approx(
        (1 / 3, 1 / 3, 1.0))
    # Mean IoUs 0.75 (boundary), 0.45, 0.75.
    assert s["iou_rate_75"] == pytest.approx(2 / 3)
    assert s["iou_rate_50"] == pytest.approx(2 / 3)


def test_summary_pools_part_instances():
    a = scan_result([10.0], [0.0], [1.0])
    b = scan_result([0.0, 0.0, 0.0], [0.0] * 3, [1.0] * 3)
    # Pooled over the four parts (2.5), not the mean of per-scan means (5.0).
    assert summarise([a, b])["rot_err_deg"] == pytest.approx(2.5)


def test_summary_of_nothing_is_none_not_nan():
    s = summarise([])
    assert s["num_scans"] == 0
    assert all(v is None for k, v in s.items() if k != "num_scans")
    only_prismatic = summarise([scan_result([1.0], [0.0], [1.0], dirs=[1.0],
                                            pivots=[float("nan")], types=["prismatic"])])
    assert only_prismatic["pivot_err_m"] is None and only_prismatic["pivot_err_m_median"] is None
    assert only_prismatic["joint_rate_5"] == 1.0


def test_summary_of_scored_scans():
    scans = []
    for seed in range(4):
        gt = make_gt("laptop", seed=20 + seed)
        pred = perfect_prediction("laptop", gt)
        pred.parts[0].rotation = pred.parts[0].rotation @ rot([0, 1, 0], 4.0 * (seed + 1))
        scans.append(score_scan(pred, gt))
    s = summarise(scans)
    assert s["rot_err_deg"] == pytest.approx(np.mean([4, 0, 8, 0, 12, 0, 16, 0]), abs=1e-5)
    assert (s["part_rate_5"], s["part_rate_10"], s["part_rate_15"]) == (0.25, 0.5, 0.75)
    assert s["miou_pct"] == 100.0 and s["iou_rate_75"] == 1.0


def test_eval_imports_neither_torch_nor_open3d():
    import subprocess
    import sys

    code = "import sys, opalign.eval; print(sorted({'torch', 'open3d'} & set(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
