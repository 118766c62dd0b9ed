"""The calibration step against a stand-in network whose frames and labels are known.

The stand-in answers each training cloud with the GT poses seen through a hidden per-part
offset (canonical -> its own reconstruction frame) and a hidden relabelling of the parts. The
calibration must find both, and ``assemble`` must then give back GT poses, joints and states in
the scan frame on scans it has not seen.
"""

import dataclasses
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from opalign.categories import get_category
from opalign.data.normalise import Normalisation
from opalign.data.strays import sample_without_strays
from opalign.eval.metrics import direction_error_deg, pivot_error, rotation_error_deg
from opalign.errors import BadInputError
from opalign.inference.model_file import migrate
from opalign.inference.calibration import FROM_PARTS, NetCalibration
from opalign.inference.calibration import mode_features, num_mode_features
from opalign.calibrate.supervised import fit_frames
from opalign.calibrate.config import CalibrationConfig
from opalign.calibrate.supervised import _fit_label_bias, _turn_classifier
from opalign.inference.stages import assemble
from opalign.calibrate import calibrate_net
from opalign.inference.observe import observe
from opalign.calibrate.modes import fit_classifier, grouped_folds
from opalign.inference.state_lines import StateCorrection
from opalign.inference.viewpoint import nearest_view_deg
from opalign.inference.turn_features import TURN_FEATURES
from opalign.train.config import TrainConfig
from opalign.train.data import reduce_scan

NUM_POINTS, SEED = 128, 0


class StandIn:
    """``predict(points_norm)`` of a network with hidden offsets ``R_rc``/``t_rc`` (P, ...) and
    relabelling ``perm`` (category part p is label perm[p]), keyed by the exact input."""

    def __init__(self, R_rc, t_rc, perm, part_noise_deg=0.0, direction_noise_deg=0.0, seed=0):
        self.R_rc, self.t_rc, self.perm = R_rc, t_rc, np.asarray(perm)
        self.part_noise, self.direction_noise = part_noise_deg, direction_noise_deg
        self.rng = np.random.default_rng(seed)
        self.answers = {}

    def learn(self, points, rows, gt, mode=None):
        """Register the answer to the cloud that ``observe`` will feed for these scan points;
        ``mode`` (R_rc, t_rc, perm) answers in another frame mode than the hidden one."""
        R_rc, t_rc, perm = (self.R_rc, self.t_rc, self.perm) if mode is None else mode
        perm = np.asarray(perm)
        sample = points[sample_without_strays(points, NUM_POINTS, SEED)]
        norm = Normalisation.from_points(sample)
        key = norm.to_norm(sample).astype(np.float32).tobytes()
        P = len(perm)
        R_net, t_net = np.empty((P, 3, 3)), np.empty((P, 3))
        for p in range(P):
            jitter = Rotation.from_rotvec(np.radians(self.part_noise) * _unit(self.rng.normal(size=3))).as_matrix()
            R_cam_rec = jitter @ gt.part_rotations[p] @ R_rc[p].T
            t_cam_rec = norm.to_norm(gt.part_translations[p]) - R_cam_rec @ t_rc[p]
            R_net[perm[p]], t_net[perm[p]] = R_cam_rec, t_cam_rec
        d = gt.joint_directions[0]
        tilt = Rotation.from_rotvec(np.radians(self.direction_noise) * _unit(np.cross(d, self.rng.normal(size=3))))
        labels_gt = gt.labels[rows][sample_without_strays(points, NUM_POINTS, SEED)]
        self.answers[key] = SimpleNamespace(
            R_cam_part=R_net, t_cam_part=t_net,
            joint_parent=np.array([perm[0]]), joint_child=np.array([perm[1]]),
            pivots=norm.to_norm(gt.joint_pivots[:1]), directions=-tilt.apply(d)[None],
            labels=perm[np.maximum(labels_gt, 0)])

    def predict(self, points_norm, cues=None):
        return self.answers[np.asarray(points_norm, dtype=np.float32).tobytes()]

    def predict_batch(self, points_norm, cues=None):
        return [self.predict(cloud) for cloud in points_norm]


def _unit(v):
    return v / np.linalg.norm(v)


def calibration_scans(scans):
    config = TrainConfig("laptop", num_points=NUM_POINTS, pool_points=512, calibration_scans=len(scans))
    return [reduce_scan(s, i, config)[1] for i, s in enumerate(scans)]


def taught_stand_in(scans, seed=3, perm=(0, 1), **noise):
    """(net, its calibration scans, R_rc, t_rc): a stand-in with hidden_offsets(seed) that has
    learnt the answers to ``scans``."""
    R_rc, t_rc = hidden_offsets(seed)
    net = StandIn(R_rc, t_rc, perm=list(perm), **noise)
    train = calibration_scans(scans)
    for scan in train:
        net.learn(scan.points, scan.rows, scan.gt)
    return net, train, R_rc, t_rc


def hidden_offsets(seed=3):
    R_rc = Rotation.random(2, random_state=seed).as_matrix()
    t_rc = np.random.default_rng(seed).normal(scale=0.1, size=(2, 3))
    return R_rc, t_rc


@pytest.mark.parametrize("part_noise, direction_noise, expected_source",
                         [(0.0, 8.0, FROM_PARTS), (2.0, 0.0, 0)])
def test_calibration_finds_the_hidden_frames_labels_and_the_better_axis(
        laptop_train, laptop_test, part_noise, direction_noise, expected_source):
    net, train, R_rc, t_rc = taught_stand_in(laptop_train, perm=[1, 0], part_noise_deg=part_noise,
                                             direction_noise_deg=direction_noise)
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED)
    np.testing.assert_array_equal(cal.net_labels, [1, 0])
    assert cal.second is None  # one frame mode
    tol = 1e-6 if part_noise == 0 else 2.0
    assert np.all(rotation_error_deg(cal.parts.R_rec_canon, R_rc) < tol)
    assert cal.joint_source.tolist() == [expected_source]

    # On unseen scans, assemble gives back the GT in the scan frame.
    test = calibration_scans(laptop_test)
    for scan in test:
        net.learn(scan.points, scan.rows, scan.gt)
        obs = observe(net, scan.points, NUM_POINTS, SEED)
        parts, joints, labels, _ = assemble(cal, get_category("laptop"), obs)
        gt = scan.gt
        rot_tol = 1e-5 if part_noise == 0 else 3 * part_noise
        assert np.all(rotation_error_deg(np.stack([p.rotation for p in parts]), gt.part_rotations) < rot_tol)
        if part_noise == 0:
            np.testing.assert_allclose([p.translation for p in parts], gt.part_translations, atol=1e-6)
            (joint,) = joints
            assert direction_error_deg(joint.direction, gt.joint_directions[0]) < 1e-4
            # A positive state opens the laptop: the sign of the direction follows GT's.
            assert joint.direction @ gt.joint_directions[0] > 0
            assert joint.state == pytest.approx(gt.joint_states[0], abs=1e-5)
        else:
            assert direction_error_deg(joints[0].direction, gt.joint_directions[0]) < 1e-4
            assert pivot_error(joints[0].pivot, gt.joint_pivots[0], gt.joint_directions[0]) < 1e-6
        keep = gt.labels[scan.rows][obs.rows] >= 0
        np.testing.assert_array_equal(labels[keep], gt.labels[scan.rows][obs.rows][keep])


def test_calibration_survives_scans_whose_frame_is_wrong(laptop_train):
    net, train, R_rc, t_rc = taught_stand_in(laptop_train, 5)
    # Two of eight answers in a frame turned by 90 degrees: RANSAC leaves them out.
    turn = Rotation.from_rotvec([0, np.pi / 2, 0]).as_matrix()
    for answer in list(net.answers.values())[:2]:
        answer.R_cam_part = answer.R_cam_part @ turn
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED)
    assert np.all(rotation_error_deg(cal.parts.R_rec_canon, R_rc) < 1e-6)
    np.testing.assert_allclose(cal.parts.inlier_fraction, 0.75)
    assert cal.second is None  # two scans are too few for a second mode


def _turned_mode(R_rc, t_rc):
    """A second mode like a laptop's half turn: the labels swapped, each label's frame turned
    by 180 degrees about a fixed axis of the reconstruction frame."""
    half = Rotation.from_rotvec(np.pi * _unit(np.array([0.0, 1.0, 1.0]))).as_matrix()
    return half @ R_rc[::-1], t_rc[::-1] @ half.T, np.array([1, 0])


@pytest.fixture(scope="module")
def laptop_train_30():
    from opalign.data.generate.dataset import generate_scans
    from opalign.data.io import scan_from_arrays

    return [scan_from_arrays(r) for r in generate_scans("laptop", 30, seed=1, split="train")]


def _two_mode_stand_in(scans):
    """(stand-in net, calibration scans, R_rc, the turned mode, in_second (S,) bool): a stand-in
    that answers 40 % of ``scans`` in :func:`_turned_mode`."""
    R_rc, t_rc = hidden_offsets(7)
    net = StandIn(R_rc, t_rc, perm=[0, 1])
    turned = _turned_mode(R_rc, t_rc)
    train = calibration_scans(scans)
    in_second = np.arange(len(train)) % 5 < 2
    for scan, second in zip(train, in_second):
        net.learn(scan.points, scan.rows, scan.gt, turned if second else None)
    return net, train, R_rc, turned, in_second


def test_calibration_learns_a_second_frame_mode_and_assemble_picks_it(laptop_train_30, laptop_test):
    net, train, R_rc, turned, in_second = _two_mode_stand_in(laptop_train_30)
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED)
    assert np.all(rotation_error_deg(cal.parts.R_rec_canon, R_rc) < 1e-6)
    # A stand-in whose part level is exact gains nothing from the search: predict takes nothing of it.
    assert cal.template is not None and not (cal.template.use_labels or cal.template.use_poses)
    assert cal.second is not None
    np.testing.assert_array_equal(cal.second.net_labels, [1, 0])
    np.testing.assert_allclose(rotation_error_deg(cal.second.parts.R_rec_canon, turned[0]),
                               0.0, atol=1e-5)
    assert cal.second.share == pytest.approx(0.4)
    assert cal.second.error_first_deg > 60 and cal.second.error_chosen_deg < 1e-3
    # The geometry tells the modes exactly: the views' second mode, tried too, cannot beat it.
    geometry, views = cal.template.cross_validated["second_mode_trials"]
    assert cal.second.views is None and views < geometry + 1.0
    # Without it, the paper's one-mode calibration.
    assert calibrate_net(net, train, "laptop", NUM_POINTS, SEED, second_mode=False).second is None

    # Unseen scans in either mode come back in the canonical frame, their labels in category order.
    back = NetCalibration.from_dict(cal.to_dict(), get_category("laptop"))
    assert back.to_dict() == cal.to_dict()
    for mode in (None, turned):
        for scan in calibration_scans(laptop_test):
            net.learn(scan.points, scan.rows, scan.gt, mode)
            obs = observe(net, scan.points, NUM_POINTS, SEED)
            parts, _, labels, _ = assemble(back, get_category("laptop"), obs)
            errors = rotation_error_deg(np.stack([p.rotation for p in parts]), scan.gt.part_rotations)
            assert np.all(errors < 1e-5)
            keep = scan.gt.labels[scan.rows][obs.rows] >= 0
            np.testing.assert_array_equal(labels[keep], scan.gt.labels[scan.rows][obs.rows][keep])


def test_the_frames_are_cross_validated_under_the_modes_the_calibration_gives(laptop_train_30):
    # The calibration scores its frame corrections and template on the training scans in the
    # mode the classifier chooses without their fold: a scan put in the wrong mode counts
    # against it, in the right one not.
    net, train, R_rc, turned, in_second = _two_mode_stand_in(laptop_train_30)
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED, template=False)
    assert cal.second is not None
    observations = [observe(net, scan.points, NUM_POINTS, SEED) for scan in train]
    labels_gt = [np.asarray(scan.gt.labels)[scan.rows[o.rows]] for scan, o in zip(train, observations)]
    R_gt = np.stack([scan.gt.part_rotations for scan in train])
    fold = grouped_folds(len(train), np.array([scan.instance for scan in train]), seed=SEED)
    figures = {}
    for name, modes in (("right", in_second), ("all first", np.zeros(len(train), dtype=bool))):
        trial = dataclasses.replace(cal)
        fit_frames(trial, get_category("laptop"), observations, labels_gt, R_gt, fold, None, False, modes)
        figures[name] = trial.frames_cross_validated["network"]
    assert figures["right"] < 1e-3
    # The turned 40 % are more than 60 degrees off under the first mode.
    assert figures["all first"] > 0.4 * 60


def test_calibration_round_trips_and_refuses_another_category(laptop_train):
    net, train, _, _ = taught_stand_in(laptop_train)
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED)
    back = NetCalibration.from_dict(cal.to_dict(), get_category("laptop"))
    assert back.to_dict() == cal.to_dict()
    # A model calibrated before frame modes has no "second_mode" key: it loads with one mode.
    # These eight scans show one laptop: nothing to cross-validate the part template on.
    assert cal.template is None
    # A calibration fits on samples without stray returns, and says so.
    assert cal.drop_strays
    # A model calibrated before frame modes, templates, the search's steps and the stray filter
    # has none of their keys: it loads without them, and samples plainly.
    older = {k: v for k, v in cal.to_dict().items()
             if k not in ("second_mode", "template", "root_faces", "root_faces_cross_validated", "drop_strays",
                          "root_shifts", "root_shifts_cross_validated", "stretches", "stretches_cross_validated",
                          "consensus")}
    back = NetCalibration.from_dict(migrate(older, 1), get_category("laptop"))  # model file schema 1
    assert back.second is None and back.template is None
    assert back.consensus == "one" == cal.consensus
    assert not (back.root_faces or back.root_shifts or back.stretches)
    assert back.root_faces_cross_validated is None and back.root_shifts_cross_validated is None
    assert back.stretches_cross_validated is None
    assert not back.drop_strays
    plain = {**cal.to_dict(), "drop_strays": False}
    assert NetCalibration.from_dict(plain, get_category("laptop")).to_dict() == plain
    from opalign.errors import BadInputError

    faced = {**cal.to_dict(), "root_faces": True, "root_faces_cross_validated": [9.0, 8.0],
             "root_shifts": True, "root_shifts_cross_validated": [8.0, 7.0],
             "stretches": True, "stretches_cross_validated": [7.0, 6.0]}
    assert NetCalibration.from_dict(faced, get_category("laptop")).to_dict() == faced
    for step in ("root_faces", "root_shifts", "stretches"):
        for figures in ([9.0], ["x", 1.0], 3.0):
            with pytest.raises(BadInputError, match=f"{step}|calibration"):
                NetCalibration.from_dict({**faced, f"{step}_cross_validated": figures}, get_category("laptop"))

    for rule in ("medoid", "cost"):
        voted = {**cal.to_dict(), "consensus": rule}
        assert NetCalibration.from_dict(voted, get_category("laptop")).to_dict() == voted
    for rule in ("mean", 3, None):
        with pytest.raises(BadInputError, match="consensus"):
            NetCalibration.from_dict({**cal.to_dict(), "consensus": rule}, get_category("laptop"))
    with pytest.raises(BadInputError, match="basket"):
        NetCalibration.from_dict(cal.to_dict(), get_category("basket"))
    with pytest.raises(BadInputError):
        NetCalibration.from_dict({"parts": {}}, get_category("laptop"))


def test_assemble_moves_the_lid_by_the_state_correction_it_uses(laptop_train, laptop_test):
    net, train, _, _ = taught_stand_in(laptop_train)
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED)
    cat = get_category("laptop")
    (scan,) = calibration_scans(laptop_test[:1])
    net.learn(scan.points, scan.rows, scan.gt)
    obs = observe(net, scan.points, NUM_POINTS, SEED)
    parts, (joint,), labels, _ = assemble(cal, cat, obs)
    line = StateCorrection(np.array([1.1]), np.array([0.05]), np.array([True]), [[3.0, 2.0]])
    for use in (True, False):
        corrected = dataclasses.replace(cal, state_correction=dataclasses.replace(line, use=np.array([use])))
        back = NetCalibration.from_dict(corrected.to_dict(), cat)
        assert back.to_dict() == corrected.to_dict()
        moved, (moved_joint,), moved_labels, _ = assemble(back, cat, obs)
        shift = 0.1 * joint.state + 0.05 if use else 0.0
        assert moved_joint.state == pytest.approx(joint.state + shift)
        np.testing.assert_array_equal(moved_labels, labels)
        np.testing.assert_allclose(moved[0].rotation, parts[0].rotation)
        lid = Rotation.from_rotvec(shift * joint.direction).as_matrix() @ parts[1].rotation
        np.testing.assert_allclose(moved[1].rotation, lid, atol=1e-9)


def test_a_second_mode_of_one_part_alone_is_found_too(laptop_train_30, laptop_test):
    # As a door hinged on the other side: the base agrees in every scan, the lid's frame differs.
    R_rc, t_rc = hidden_offsets(11)
    net = StandIn(R_rc, t_rc, perm=[0, 1])
    flip = Rotation.from_rotvec([0.0, 0.0, np.pi]).as_matrix()
    other = (np.stack([R_rc[0], flip @ R_rc[1]]), t_rc.copy(), [0, 1])
    train = calibration_scans(laptop_train_30)
    for i, scan in enumerate(train):
        net.learn(scan.points, scan.rows, scan.gt, other if i % 5 < 2 else None)
    # Without the part template: the classifier fitted without their fold puts one of these scans
    # in the wrong mode, which the search (tested on its own below) corrects in the
    # cross-validation and so is kept, and its fit is not exact.
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED, template=False)
    assert cal.second is not None
    assert rotation_error_deg(cal.second.parts.R_rec_canon[1], other[0][1]) < 1e-5
    assert rotation_error_deg(cal.second.parts.R_rec_canon[0], R_rc[0]) < 1e-5
    for mode in (None, other):
        for scan in calibration_scans(laptop_test):
            net.learn(scan.points, scan.rows, scan.gt, mode)
            parts, _, _, _ = assemble(cal, get_category("laptop"), observe(net, scan.points, NUM_POINTS, SEED))
            errors = rotation_error_deg(np.stack([p.rotation for p in parts]), scan.gt.part_rotations)
            assert np.all(errors < 1e-5)


def test_the_search_takes_over_where_the_part_level_sees_no_lid(laptop_train_30, laptop_test):
    # The stand-in's object frame is right, but its part level reports the lid shut on the base
    # and every point on the base: the part template's search must find the lid.
    R_rc, t_rc = hidden_offsets(13)
    net = StandIn(R_rc, t_rc, perm=[0, 1])
    cat = get_category("laptop")

    def learn(scan):
        net.learn(scan.points, scan.rows, scan.gt)
        answer = net.predict(observe_input(scan))
        # The lid's answer in the network frame is the base's (R_rc equal for both, below).
        answer.R_cam_part[1], answer.t_cam_part[1] = answer.R_cam_part[0], answer.t_cam_part[0]
        answer.labels = np.zeros_like(answer.labels)

    net.R_rc, net.t_rc = np.stack([R_rc[0]] * 2), np.stack([t_rc[0]] * 2)
    train = calibration_scans(laptop_train_30)
    for scan in train:
        learn(scan)
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED)
    assert cal.template is not None and cal.template.use_labels and cal.template.use_poses
    iou, rotation = cal.template.cross_validated["iou"], cal.template.cross_validated["rotation_deg"]
    assert iou[1] > iou[0] + 0.2 and rotation[1] < rotation[0] - 10
    settings = CalibrationConfig()
    assert cal.template.label_bias in settings.label_biases and len(iou) == 5 and len(rotation) == 4
    assert cal.template.search_bias in settings.search_biases and cal.template.state_prior in settings.state_priors
    assert len(cal.template.cross_validated["labels_rotation_deg"]) == 2
    assert calibrate_net(net, train, "laptop", NUM_POINTS, SEED, template=False).template is None
    back = NetCalibration.from_dict(cal.to_dict(), cat)
    # Unseen instances, 128 points, a template pooled from 30 scans of other laptops whose hinges
    # sit elsewhere: the lid comes within about 10 degrees (9 and 10 on two of these scans).
    for scan in calibration_scans(laptop_test):
        learn(scan)
        obs = observe(net, scan.points, NUM_POINTS, SEED)
        parts, (joint,), labels, _ = assemble(back, cat, obs)
        errors = rotation_error_deg(np.stack([p.rotation for p in parts]), scan.gt.part_rotations)
        assert errors[0] < 1e-5 and errors[1] < 12.0
        assert joint.state == pytest.approx(scan.gt.joint_states[0], abs=np.radians(12.0))
        assert direction_error_deg(joint.direction, scan.gt.joint_directions[0]) < 5.0
        gt_labels = scan.gt.labels[scan.rows][obs.rows]
        keep = gt_labels >= 0
        assert np.mean(labels[keep] == gt_labels[keep]) > 0.9


def observe_input(scan):
    """The normalised cloud that ``observe`` feeds the network for this scan."""
    sample = scan.points[sample_without_strays(scan.points, NUM_POINTS, SEED)]
    return Normalisation.from_points(sample).to_norm(sample).astype(np.float32)


def test_the_view_prior_turns_back_frames_no_camera_could_have_seen(laptop_train_30, laptop_test):
    # The stand-in's object frame is off by a cube turn on two scans of five, each a turn that
    # puts the laptop where these views never show one (upside down, on its back, on its side).
    R_rc, t_rc = hidden_offsets(17)
    net = StandIn(R_rc, t_rc, perm=[0, 1])
    turns = [Rotation.from_rotvec(v).as_matrix() for v in ([0, 0, np.pi], [np.pi / 2, 0, 0], [0, 0, np.pi / 2])]

    def learn(scan, i):
        # Calibrated poses come out as GT R @ H: the stand-in answers with R_rc turned by H^T.
        H = turns[i % 3] if i % 5 < 2 else np.eye(3)
        net.learn(scan.points, scan.rows, scan.gt, (np.einsum("pij,jk->pik", R_rc, H.T), t_rc, [0, 1]))

    train = calibration_scans(laptop_train_30)
    for i, scan in enumerate(train):
        learn(scan, i)
    # The turned scans are of every kind: no second mode, which isolates the prior.
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED, second_mode=False)
    assert cal.view_prior is not None and len(cal.view_prior.views) == len(train)
    figures = cal.frames_cross_validated
    # The nearest view alone confuses quarter turns about the vertical (18 degrees here); the
    # template's fit among the plausible turns tells them.
    assert figures["network"] > 40 and figures["views"] > 10 and cal.view_prior.template_weight > 0
    assert figures[f"views, template {cal.view_prior.template_weight:g}"] < 1e-3
    # The turn classifiers are tried too, with and without the faces; being the most elaborate
    # ways, they are not kept where a simpler one is as good.
    assert {"views, classifier", "faces, views, classifier", "views, hidden classifier",
            "faces, views, hidden classifier", "faces, views, classifier, two sides",
            "faces, views, hidden classifier, two sides"} <= set(figures) and cal.view_prior.classifier is None
    assert cal.view_prior.sides == 1
    # Exact frames lose by being snapped onto faces from 128 points' normals.
    assert not cal.box_frame and figures["faces, views"] > 1e-3
    assert calibrate_net(net, train, "laptop", NUM_POINTS, SEED, second_mode=False, frames=False,
                         template=False).view_prior is None
    back = NetCalibration.from_dict(cal.to_dict(), get_category("laptop"))
    for i, scan in enumerate(calibration_scans(laptop_test) * 2):
        learn(scan, i + 1)
        parts, (joint,), _, _ = assemble(back, get_category("laptop"), observe(net, scan.points, NUM_POINTS, SEED))
        errors = rotation_error_deg(np.stack([p.rotation for p in parts]), scan.gt.part_rotations)
        assert np.all(errors < 1e-5)
        assert direction_error_deg(joint.direction, scan.gt.joint_directions[0]) < 1e-4


def test_an_exact_frame_keeps_no_view_prior(laptop_train_30):
    net, train, _, _ = taught_stand_in(laptop_train_30, 19)
    assert calibrate_net(net, train, "laptop", NUM_POINTS, SEED, template=False).view_prior is None


@pytest.mark.parametrize("kind, num_scans", [("linear", 40), ("hidden", 300)])
def test_the_turn_classifier_learns_the_right_candidates_of_the_scans_it_is_given(kind, num_scans):
    rng = np.random.default_rng(3)

    def scan(right, count):
        # The right candidate's first feature is high; the others' are noise around zero.
        features = rng.normal(0.0, 0.3, (count, TURN_FEATURES))
        features[right, 0] += 2.0
        return features, right

    candidates = [scan(int(rng.integers(0, 3)), 3) for _ in range(num_scans)]
    candidates[5] = None  # one candidate only: nothing to learn from
    candidates[6] = (candidates[6][0], -1)  # no candidate near its GT: left out
    classifier = _turn_classifier(candidates, np.arange(num_scans), kind)
    assert (classifier.hidden is None) == (kind == "linear")
    held_out = [scan(int(rng.integers(0, 3)), 3) for _ in range(30)]
    picked = [int(np.argmax(classifier.probability(f))) == right for f, right in held_out]
    assert np.mean(picked) >= 0.9
    # Scans whose candidates are all right (or all left out) teach nothing.
    assert _turn_classifier(candidates, np.array([5, 6]), kind) is None
    assert _turn_classifier([(np.zeros((1, TURN_FEATURES)), 0)], np.array([0]), kind) is None


def test_the_label_margin_is_the_one_the_scans_were_labelled_by():
    # Each scan's points belong to the moving part where they are nearer it by 0.05 tau^2, as
    # in a template whose moving part is blurred over the root: that margin must come back, with
    # a perfect held-out IoU; a scan labelled by another margin in one fold costs only its fold.
    rng = np.random.default_rng(5)
    taus = rng.uniform(0.01, 0.1, 30)
    sqdists, labels_gt = [], []
    for tau in taus:
        sqdist = (rng.uniform(0.0, 0.3, (3, 200)) * tau ** 2).astype(np.float32)
        scaled = sqdist / tau ** 2
        scaled[1:] += 0.05
        sqdists.append(sqdist)
        labels_gt.append(np.argmin(scaled, axis=0))
    fold = np.arange(30) % 5
    biases = CalibrationConfig().label_biases
    bias, held_out = _fit_label_bias(sqdists, taus, labels_gt, fold, 3, biases)
    assert bias == 0.05 and held_out == pytest.approx(1.0)
    labels_gt[0] = np.argmin(sqdists[0] / taus[0] ** 2, axis=0)  # margin 0 on one scan
    bias, held_out = _fit_label_bias(sqdists, taus, labels_gt, fold, 3, biases)
    assert bias == 0.05 and 0.95 < held_out < 1.0


def test_mode_features_end_with_each_modes_distance_to_the_nearest_view(laptop_train, laptop_test):
    net, train, R_rc, t_rc = taught_stand_in(laptop_train)
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED, frames=False, template=False)
    scan = calibration_scans(laptop_test)[0]
    net.learn(scan.points, scan.rows, scan.gt)
    obs = observe(net, scan.points, NUM_POINTS, SEED)
    half = Rotation.from_rotvec([0.0, 0.0, np.pi]).as_matrix()
    other = dataclasses.replace(cal.parts, R_rec_canon=cal.parts.R_rec_canon @ half)
    views = np.stack([s.gt.part_rotations[0] for s in train])
    plain = mode_features(cal.parts, cal.net_labels, other, cal.net_labels, obs, None)
    got = mode_features(cal.parts, cal.net_labels, other, cal.net_labels, obs, views)
    assert plain.shape == (num_mode_features(2, None),) and got.shape == (num_mode_features(2, views),)
    np.testing.assert_array_equal(got[:-2], plain)
    # The first mode is the scan's GT frame: its distance is to the nearest training view;
    # the second mode's frame is turned by a half turn about the root's z axis.
    R_gt = scan.gt.part_rotations[0]
    np.testing.assert_allclose(got[-2:], nearest_view_deg(np.stack([R_gt, R_gt @ half]), views), atol=1e-4)


def test_a_second_mode_told_by_the_views_round_trips_and_picks_each_scans_mode(laptop_train_30, laptop_test):
    net, train, R_rc, turned, in_second = _two_mode_stand_in(laptop_train_30)
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED, frames=False, template=False)
    first, second, older = cal, cal.second, cal.to_dict()
    # The same mode, its classifier reading the views too.
    views = np.stack([scan.gt.part_rotations[0] for scan in train])
    features = np.stack([mode_features(first.parts, first.net_labels, second.parts, second.net_labels,
                                        observe(net, scan.points, NUM_POINTS, SEED), views) for scan in train])
    cal.second = dataclasses.replace(second, classifier=fit_classifier(features, in_second), views=views)
    record = cal.to_dict()
    back = NetCalibration.from_dict(record, get_category("laptop"))
    np.testing.assert_allclose(back.second.views, views, atol=1e-6)
    for mode in (None, turned):
        for scan in calibration_scans(laptop_test):
            net.learn(scan.points, scan.rows, scan.gt, mode)
            parts, _, _, _ = assemble(back, get_category("laptop"), observe(net, scan.points, NUM_POINTS, SEED))
            assert np.all(rotation_error_deg(np.stack([p.rotation for p in parts]), scan.gt.part_rotations) < 1e-5)
    # A classifier of view features without the views is refused; one calibrated before views
    # (geometry alone, no "views" key) loads.
    record["second_mode"]["views"] = None
    with pytest.raises(BadInputError, match="mode classifier"):
        NetCalibration.from_dict(record, get_category("laptop"))
    del older["second_mode"]["views"]
    assert NetCalibration.from_dict(migrate(older, 1), get_category("laptop")).second.views is None


@pytest.mark.parametrize("errors, kept", [
    ({0.003: 9.7, 0.01: 9.2, 0.03: 9.0}, 0.03),  # each beats the one before: the last
    ({0.003: 9.2, 0.01: 9.4, 0.03: 9.1}, 0.03),  # beats the best so far, not the one before
    ({0.003: 9.2, 0.01: 9.3, 0.03: 9.5}, 0.003),
    ({0.003: 9.6, 0.01: 9.8, 0.03: 10.5}, 0.0),  # none by the gain (0.5) over the templates' own
])
def test_a_search_setting_is_kept_where_it_lowers_the_rotation_error_by_the_gain(monkeypatch, errors, kept):
    from opalign.calibrate import supervised as calibrate

    # Each search reports the setting it ran at, and the scans' error is that setting's.
    monkeypatch.setattr(calibrate, "_searches", lambda template, *args: [SimpleNamespace(
        labels=None, R=template.state_prior)] * 3)
    monkeypatch.setattr(calibrate, "mean_rotation", lambda labels, R, *args: errors[R[0]])
    template = dataclasses.make_dataclass("Template", [("state_prior", float)])(0.0)
    chosen = [((np.eye(3)[None], np.zeros((1, 3))), None)] * 4
    value, tried, error = calibrate._fit_search_setting(
        get_category("laptop"), [None] * 4, None, None, np.zeros(4, dtype=int), {0: template}, chosen, 10.0,
        "state_prior", CalibrationConfig().state_priors, 0.5)
    assert value == kept
    assert error == (10.0 if kept == 0.0 else errors[kept])
    assert tried is chosen if kept == 0.0 else all(found[0].R == kept for _, found in tried)


@pytest.mark.parametrize("step", ["root_faces", "root_shifts", "stretches"])
@pytest.mark.parametrize("errors, kept", [((9.0, 8.4), True), ((9.0, 8.6), False), ((9.0, 9.5), False)])
def test_the_searchs_steps_are_kept_where_they_lower_the_rotation_error_by_the_gain(monkeypatch, step, errors, kept):
    from opalign.calibrate import supervised as calibrate

    # The held-out searches report whether they took the step, and the error is theirs.
    monkeypatch.setattr(calibrate, "_held_out_parts", lambda cal, *args: [(None, getattr(cal, step), None, None, None)])
    monkeypatch.setattr(calibrate, "mean_rotation", lambda labels, R, *args: errors[int(R[0])])
    cal = dataclasses.make_dataclass("PartOffsets", [("template", object), ("root_faces", bool), ("root_shifts", bool),
                                                     ("stretches", bool)])(SimpleNamespace(use_poses=True), False, False,
                                                                           False)
    args = get_category("laptop"), [None], [None], [None], np.eye(3)[None, None], np.zeros(1, dtype=int), 0
    gain = CalibrationConfig().search_steps[step]
    assert gain == 0.5
    assert calibrate._fit_search_step(step, gain, cal, *args) == (kept, list(errors))
    # A gain of the setting's own moves the line.
    assert calibrate._fit_search_step(step, 0.3, cal, *args) == (errors[1] <= errors[0] - 0.3, list(errors))
    # Where predict takes no search's poses there is nothing to search again.
    assert calibrate._fit_search_step(step, gain, SimpleNamespace(template=None), *args) == (False, None)
    assert calibrate._fit_search_step(step, gain, SimpleNamespace(template=SimpleNamespace(use_poses=False)),
                                      *args) == (False, None)


@pytest.mark.parametrize("budget, builds", [(None, 8), (35.0, 3), (0.0, 1)])
def test_the_template_builds_stop_where_the_longest_so_far_would_pass_the_deadline(
        laptop_train_30, monkeypatch, budget, builds):
    from opalign.calibrate import stages as calibrate

    # Each build's cross-validation takes 10 s of a clock that moves only there, and scores
    # each build alike, so that the first of those tried is kept.
    clock = [100.0]

    def fit_frames(trial, *args):
        clock[0] += 10.0
        trial.template.cross_validated = {"chosen": [0.5, 10.0]}

    monkeypatch.setattr(calibrate, "fit_frames", fit_frames)
    monkeypatch.setattr(calibrate, "time", SimpleNamespace(monotonic=lambda: clock[0], perf_counter=lambda: 0.0))
    net, train, _, _ = taught_stand_in(laptop_train_30)
    deadline = None if budget is None else clock[0] + budget
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED, second_mode=False, deadline=deadline)
    assert len(cal.template.cross_validated["trials"]) == builds
    assert (cal.template.units, cal.template.cell_share) == ("metres", CalibrationConfig().cell_shares[0])
    cut = [str(w.message) for w in caught if "time budget" in str(w.message)]
    assert cut == ([] if builds == 8 else [f"calibration: the time budget left room for {builds} of the part "
                                           f"template's 8 builds; a longer time limit tries them all"])


def test_the_settings_choose_the_template_builds_and_the_default_consensus(laptop_train_30, monkeypatch):
    from opalign.calibrate import calibrate_stages
    from opalign.calibrate import stages as calibrate

    # Each build scores alike, so that the first is kept; its cell share is the settings' first.
    def fit_frames(trial, *args):
        trial.template.cross_validated = {"chosen": [0.5, 10.0]}

    monkeypatch.setattr(calibrate, "fit_frames", fit_frames)
    net, train, _, _ = taught_stand_in(laptop_train_30)
    settings = CalibrationConfig(cell_shares=(0.2, 0.35))
    cal = calibrate_net(net, train, "laptop", NUM_POINTS, SEED, second_mode=False, config=settings)
    assert len(cal.template.cross_validated["trials"]) == 4  # two units times two shares
    assert cal.template.cell_share == 0.2
    # The default stages keep the settings' consensus rule, whatever the fit.
    from opalign.inference.calibration import learned_frame

    monkeypatch.setattr(calibrate, "calibrate_net", lambda *args, **kwargs: learned_frame(get_category("laptop")))
    for rule in ("one", "cost"):
        chosen = calibrate_stages(net, train[:4], "laptop", NUM_POINTS, "default", SEED,
                                  config=CalibrationConfig(consensus=rule))
        assert chosen.consensus == rule and chosen.labelled_scans == 4
