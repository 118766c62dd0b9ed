"""The state correction: its line fit, the parts it moves, its record, and the calibration's
cross-validated choice of it on scans whose predicted states are shrunk copies of GT."""

from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.categories import PRISMATIC, REVOLUTE, Category, JointSpec, get_category
from opalign.errors import BadInputError
from opalign.eval.metrics import rotation_error_deg
from opalign.prediction import JointEstimate
from opalign.calibrate import supervised as calibrate
from opalign.calibrate.config import CalibrationConfig
from opalign.calibrate.states import fit_lines
from opalign.inference.state_lines import StateCorrection, moved_parts

X, Z = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
CHAIN = Category("chain", ("base", "arm", "hand"),
                 (JointSpec(0, 1, REVOLUTE, X, (0.0, 1.0)), JointSpec(1, 2, REVOLUTE, Z, (0.0, 1.0))))
SLIDE = Category("slide", ("body", "drawer"), (JointSpec(0, 1, PRISMATIC, Z, (0.0, 0.5)),))


def test_the_line_is_the_least_squares_one_of_the_scans_left_after_trimming():
    rng = np.random.default_rng(0)
    x = rng.uniform(0.2, 2.0, size=(200, 2))
    y = np.stack([1.2 * x[:, 0] - 0.1, 0.9 * x[:, 1] + 0.05], axis=1) + rng.normal(0, 0.01, size=x.shape)
    y[:12, 0] += 1.5  # frames a turn off: far outside the trim
    slope, offset = fit_lines(x, y, 3.0)
    # The outliers would drag a plain fit; the trimmed one is the plain fit of the clean scans.
    assert abs(np.polyfit(x[:, 0], y[:, 0], 1)[1] - (-0.1)) > 0.05
    np.testing.assert_allclose([slope[0], offset[0]], np.polyfit(x[12:, 0], y[12:, 0], 1), atol=0.005)
    np.testing.assert_allclose([slope[0], offset[0]], [1.2, -0.1], atol=0.01)
    np.testing.assert_allclose([slope[1], offset[1]], [0.9, 0.05], atol=0.01)


def test_states_that_do_not_vary_keep_slope_one_and_take_the_mean_shift():
    slope, offset = fit_lines(np.full((5, 1), 0.3), np.array([[0.4], [0.5], [0.4], [0.5], [0.45]]), 3.0)
    assert slope[0] == 1.0 and offset[0] == pytest.approx(0.15)
    with pytest.raises(Exception, match="predicted, target"):
        fit_lines(np.zeros((1, 1)), np.zeros((1, 1)), 3.0)


def _random_pose(rng):
    return Rotation.random(random_state=rng).as_matrix(), rng.normal(size=3)


def _chain(rng):
    """Random part poses of CHAIN and its joints, each joint's pivot and direction posed with its parent."""
    R = Rotation.random(3, random_state=rng).as_matrix()
    t = rng.normal(size=(3, 3))
    joints = []
    for spec in CHAIN.joints:
        pivot = R[spec.parent] @ rng.normal(size=3) + t[spec.parent]
        joints.append(JointEstimate(spec.parent, spec.child, spec.type, pivot, R[spec.parent] @ np.asarray(spec.axis),
                                    float(rng.uniform(0, 1))))
    return R, t, joints


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1), shift=st.floats(-2.0, 2.0))
def test_a_revolute_shift_turns_the_child_and_what_it_carries_about_the_axis_through_the_pivot(seed, shift):
    rng = np.random.default_rng(seed)
    R, t, joints = _chain(rng)
    R2, t2, moved = moved_parts(CHAIN, R, t, joints, np.array([shift, 0.0]))
    # The base stays; the arm turns about the first axis, through its pivot (a fixed point).
    np.testing.assert_allclose(R2[0], R[0]) and np.testing.assert_allclose(t2[0], t[0])
    G = Rotation.from_rotvec(shift * joints[0].direction).as_matrix()
    np.testing.assert_allclose(R2[1], G @ R[1], atol=1e-9)
    q = rng.normal(size=3)
    np.testing.assert_allclose(R2[1] @ q + t2[1], G @ (R[1] @ q + t[1] - joints[0].pivot) + joints[0].pivot, atol=1e-9)
    # The hand keeps its pose relative to the arm, and the second joint moves with the arm.
    np.testing.assert_allclose(R2[1].T @ R2[2], R[1].T @ R[2], atol=1e-9)
    np.testing.assert_allclose(R2[1].T @ (t2[2] - t2[1]), R[1].T @ (t[2] - t[1]), atol=1e-9)
    np.testing.assert_allclose(moved[1].pivot, G @ (joints[1].pivot - joints[0].pivot) + joints[0].pivot, atol=1e-9)
    np.testing.assert_allclose(moved[1].direction, G @ joints[1].direction, atol=1e-9)
    assert moved[0].state == pytest.approx(joints[0].state + shift) and moved[1].state == joints[1].state
    # Shifting back gives the poses back.
    R3, t3, back = moved_parts(CHAIN, R2, t2, moved, np.array([-shift, 0.0]))
    np.testing.assert_allclose(R3, R, atol=1e-9)
    np.testing.assert_allclose(t3, t, atol=1e-9)
    assert back[0].state == pytest.approx(joints[0].state)


def test_a_prismatic_shift_slides_the_child_along_the_direction():
    rng = np.random.default_rng(1)
    R, t = Rotation.random(2, random_state=rng).as_matrix(), rng.normal(size=(2, 3))
    direction = R[0] @ np.array(Z)
    joint = JointEstimate(0, 1, PRISMATIC, rng.normal(size=3), direction, 0.1)
    R2, t2, moved = moved_parts(SLIDE, R, t, [joint], np.array([0.05]))
    np.testing.assert_allclose(R2, R)
    np.testing.assert_allclose(t2[1], t[1] + 0.05 * direction)
    np.testing.assert_allclose(t2[0], t[0])
    assert moved[0].state == pytest.approx(0.15)


def test_the_correction_takes_each_state_through_its_line_and_round_trips():
    rng = np.random.default_rng(2)
    R, t, joints = _chain(rng)
    line = StateCorrection(np.array([1.25, 1.0]), np.array([-0.1, 0.2]), np.array([True, True]),
                           [[5.0, 4.0], [3.0, 2.5]])
    _, _, corrected = line.corrected(CHAIN, R, t, joints)
    np.testing.assert_allclose([j.state for j in corrected],
                               [1.25 * joints[0].state - 0.1, joints[1].state + 0.2])
    again = StateCorrection.from_dict(line.to_dict(), 2)
    assert again.to_dict() == line.to_dict() and again.used
    # A joint whose line is not used keeps its state and its child's pose.
    first = StateCorrection(line.slope, line.offset, np.array([True, False]))
    R2, t2, corrected = first.corrected(CHAIN, R, t, joints)
    assert corrected[1].state == joints[1].state
    np.testing.assert_allclose(R2[1].T @ R2[2], R[1].T @ R[2], atol=1e-12)
    assert not StateCorrection(line.slope, line.offset, np.array([False, False])).used
    with pytest.raises(BadInputError, match="does not fit 3 joints"):
        StateCorrection.from_dict(line.to_dict(), 3)
    with pytest.raises(BadInputError, match="not a state correction"):
        StateCorrection.from_dict({"slope": [1.0]}, 1)
    with pytest.raises(BadInputError, match="does not fit"):
        StateCorrection.from_dict({**line.to_dict(), "use": [1, 0]}, 2)
    with pytest.raises(BadInputError, match="does not fit"):
        StateCorrection.from_dict({**line.to_dict(), "offset": [float("nan"), 0.0]}, 2)


def _laptop_outputs(shrink: float, num_scans: int = 60, seed: int = 4):
    """Stand-in outputs of the calibration's last step on laptop scans: the base right, the lid
    predicted at ``shrink`` x GT + (1 - shrink) x the middle of the range; each scan's GT."""
    cat = get_category("laptop")
    rng = np.random.default_rng(seed)
    axis = np.asarray(cat.joints[0].axis)
    assembled, scans, labels_gt, R_gt = [], [], [], []
    labels = np.repeat([0, 1], 20)
    for i in range(num_scans):
        R0, t0 = _random_pose(rng)
        state = rng.uniform(0.4, 2.2)
        found = (1.0 - shrink) * 1.3 + shrink * state + rng.normal(0, 0.01)
        pivot, direction = t0 + R0 @ np.array([0.0, 0.0, -0.1]), R0 @ axis
        gt_R = np.stack([R0, R0 @ Rotation.from_rotvec(state * axis).as_matrix()])
        R = np.stack([R0, R0 @ Rotation.from_rotvec(found * axis).as_matrix()])
        search = SimpleNamespace(pivots=pivot[None], directions=direction[None], states=np.array([found]))
        assembled.append((None, R, np.stack([t0, t0]), search, labels))
        # Half the scans' GT directions point the other way, their states negated to match.
        sign = 1.0 if i % 2 else -1.0
        scans.append(SimpleNamespace(gt=SimpleNamespace(joint_directions=[sign * direction], joint_states=[sign * state],
                                                       part_translations=[t0, t0])))
        labels_gt.append(labels)
        R_gt.append(gt_R)
    return cat, assembled, scans, labels_gt, np.stack(R_gt), np.arange(num_scans) % 5


def _fitted(monkeypatch, shrink):
    """_fit_state_correction of :func:`_laptop_outputs`, standing in for the held-out searches."""
    cat, assembled, scans, labels_gt, R_gt, fold = _laptop_outputs(shrink)
    monkeypatch.setattr(calibrate, "_held_out_parts", lambda *args: assembled)
    return cat, assembled, R_gt, calibrate.fit_state_correction(None, cat, [None] * len(scans), scans, labels_gt,
                                                                 R_gt, fold, 0)


def test_the_calibration_keeps_a_correction_that_undoes_a_shrink_and_none_where_there_is_none(monkeypatch):
    cat, assembled, R_gt, kept = _fitted(monkeypatch, 0.8)
    assert kept.use.tolist() == [True]
    np.testing.assert_allclose([kept.slope[0], kept.offset[0]], [1.25, -0.25 * 1.3], atol=0.03)
    ((before, after),) = kept.cross_validated
    assert after < 1.0 < before - CalibrationConfig().min_state_correction_gain_deg
    # The held-out figure is what the line does: correcting the scans by it lowers their error.
    fixed = [kept.corrected(cat, posed[1], posed[2], [JointEstimate(0, 1, REVOLUTE, posed[3].pivots[0],
                                                                   posed[3].directions[0], posed[3].states[0])])[0]
             for posed in assembled]
    assert np.mean([rotation_error_deg(R, gt).mean() for R, gt in zip(fixed, R_gt)]) < 0.5

    _, _, _, exact = _fitted(monkeypatch, 1.0)
    assert exact.use.tolist() == [False]
    np.testing.assert_allclose([exact.slope[0], exact.offset[0]], [1.0, 0.0], atol=0.03)
