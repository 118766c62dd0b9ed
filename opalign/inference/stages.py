"""Predict's named stages after the network: from its estimate to parts, joints and labels.

:func:`assemble` runs the stages of :data:`STAGES` in order; a calibration says which run
(:func:`active_stages`). Every stage reads the observation and what the calibration fixed, never
ground truth. Frames: scan frame, metres; column vectors, x = R q + t.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.spatial.transform import Rotation

from ..categories import PRISMATIC, Category
from ..prediction import JointEstimate, PartPose
from .calibration import FROM_PARTS, NetCalibration
from .face_snap import face_frames
from .observe import Observation
from .offsets import calibrated_parts
from .restarts import search_from_faces, search_from_shifts, search_from_stretches
from .search import PartTemplate, fit_articulation, part_labels, posed_sqdist
from .turn_features import turn_features


#: Predict's stages, in the order it runs them: (name, whether a calibration runs it). The first
#: four are :func:`opalign.inference.observe.observe`'s, the last is the consensus over samples
#: (:mod:`opalign.inference.predict`); :func:`assemble` runs the rest. The paper's calibration
#: runs "network", "part offsets" and "joint axes"; the default adds the stray filter, the
#: template frame and the consensus; every other stage is supervised.
STAGES = (
    ("stray filter", lambda c: c.drop_strays),
    ("network", lambda c: True),
    ("template frame", lambda c: c.template_frame),
    ("part ICP", lambda c: c.part_icp),
    ("frame mode", lambda c: c.second is not None),
    ("part offsets", lambda c: True),
    ("face snap", lambda c: c.box_frame),
    ("viewpoint prior", lambda c: c.view_prior is not None),
    ("articulation search", lambda c: c.template is not None and c.template.use_poses),
    ("stretch restart", lambda c: c.stretches and c.template is not None and c.template.use_poses),
    ("face-snap restart", lambda c: c.root_faces and c.template is not None and c.template.use_poses),
    ("shift restart", lambda c: c.root_shifts and c.template is not None and c.template.use_poses),
    ("search labels", lambda c: c.template is not None and c.template.use_labels),
    ("joint axes", lambda c: True),
    ("state lines", lambda c: c.state_correction is not None and c.state_correction.used),
    ("consensus", lambda c: c.consensus != "one"),
)


def active_stages(calibration: NetCalibration) -> list[str]:
    """The names of the :data:`STAGES` predict runs under ``calibration``, in order."""
    return [name for name, runs in STAGES if runs(calibration)]


def unit_vectors(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def twist(R_rel: np.ndarray, axis: np.ndarray) -> float:
    """Signed angle (radians, [-pi, pi)) of the rotation R_rel (3, 3) about the unit ``axis``."""
    x, y, z, w = Rotation.from_matrix(R_rel).as_quat()
    angle = 2.0 * np.arctan2(axis @ np.array([x, y, z]), w)
    return float((angle + np.pi) % (2.0 * np.pi) - np.pi)


def find_net_joint(estimate, parent_label: int, child_label: int) -> int | None:
    """The network joint whose two sides hold these network labels, or None."""
    pair = {parent_label, child_label}
    for j, (p, c) in enumerate(zip(estimate.joint_parent, estimate.joint_child)):
        if {int(p), int(c)} == pair:
            return j
    return None


def snapped_frames(mode: NetCalibration, obs: Observation, box_frame: bool, sides: int = 1
                    ) -> list[tuple[np.ndarray, np.ndarray]]:
    """[(R (P, 3, 3), t (P, 3))]: the one-mode calibration's part poses (scan frame, category
    order), the object frame snapped onto the visible faces where ``box_frame``, then, where
    ``sides`` is 2 and there is one, snapped to the next densest side direction
    (:func:`opalign.inference.face_snap.face_frames`); the snap moves every part with the root
    (their relative poses kept)."""
    R, t = calibrated_parts(mode.parts, mode.net_labels, obs)
    if not box_frame:
        return [(R, t)]
    return [((snapped @ R[0].T) @ R, t) for snapped in face_frames(R[0], *obs.normals, sides)]


def turn_costs(template: PartTemplate, category: Category, R: np.ndarray, t: np.ndarray, obs: Observation
                ) -> tuple[Callable, dict]:
    """(``costs(turns (T, 3, 3)) -> (T,)``: the template's fit cost with the root posed at each
    turn of R[0] (:meth:`opalign.inference.viewpoint.ViewPrior.turn`); the fits it made, by the turn's
    bytes, for the search from the chosen turn to reuse). The turns are weighed by the plain
    search's costs, whatever the template's search margin and state prior (the view prior was
    fitted on those)."""
    fits = {}
    template = template.plain(category)

    def costs(turns):
        for G in turns:
            if G.tobytes() not in fits:
                fits[G.tobytes()] = fit_articulation(template, category, R[0] @ G, t[0], obs.sample,
                                                      scan_scale=obs.norm.scale)
        return [fits[G.tobytes()].cost for G in turns]
    return costs, fits


def turn_features_of(R: np.ndarray, t: np.ndarray, obs: Observation):
    """``features(turns (T, 3, 3), scores (T,), costs (T,) or None) -> (T, TURN_FEATURES)``:
    :func:`opalign.inference.turn_features.turn_features` of the root posed at each turn of R[0], t[0]."""
    def features(turns, scores, costs):
        costs = np.zeros(len(turns)) if costs is None else costs
        return np.stack([turn_features(obs.sample, *obs.normals, R[0] @ G, t[0], s, c)
                         for G, s, c in zip(turns, scores, costs)])
    return features


def posed_parts(cal: NetCalibration, category: Category, obs: Observation
                ) -> tuple[NetCalibration, np.ndarray, np.ndarray, object]:
    """(the observation's one-mode calibration (:meth:`NetCalibration.for_observation`), R (P, 3, 3),
    t (P, 3), the template's fit from R[0], t[0] where the turn's choice made it at the
    template's own search margin (zero), else None):
    canonical -> scan frame part poses, category order, the object frame snapped onto the
    visible faces (:func:`snapped_frames`) and turned where the calibration says so, the
    turn chosen among both side directions' frames where its view prior says so; a turn of the
    canonical frame turns each part's."""
    mode = cal.for_observation(obs)
    prior = mode.view_prior
    frames = snapped_frames(mode, obs, mode.box_frame, 1 if prior is None else prior.sides)
    if prior is None:
        return mode, *frames[0], None
    costs, fits, features = [], [], []
    for R, t in frames:
        cost_of, fits_of = (None, {}) if mode.template is None else turn_costs(mode.template, category, R, t, obs)
        costs.append(cost_of)
        fits.append(fits_of)
        features.append(turn_features_of(R, t, obs))
    if len(frames) == 1:
        f, turn = 0, prior.turn(frames[0][0][0], costs[0], features[0])
    else:
        f, turn = prior.turn_among(np.stack([R[0] for R, _ in frames]), costs, features)
    R, t = frames[f]
    plain = mode.template is None or mode.template.plain(category) is mode.template
    return mode, R @ turn, t, fits[f].get(turn.tobytes()) if plain else None


def _network_joint(cal: NetCalibration, k: int, spec, obs: Observation, R: np.ndarray, t: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, float]:
    """(pivot (3,), direction (3,), state) of joint k from the calibrated source and parts
    (:func:`assemble`), the direction signed like the parent's calibrated nominal axis."""
    est = obs.estimate
    R_p = R[spec.parent]
    nominal = R_p @ cal.axes_canon[k]
    j = None
    if cal.joint_source[k] != FROM_PARTS:
        j = find_net_joint(est, cal.net_labels[spec.parent], cal.net_labels[spec.child])
    if j is None:
        direction = nominal
        pivot = R_p @ (obs.norm.scale * cal.pivots_canon[k]) + t[spec.parent]
    else:
        direction = unit_vectors(np.asarray(est.directions[j], dtype=np.float64))
        pivot = obs.norm.pivot_from_norm(est.pivots[j])
    if direction @ nominal < 0:
        direction = -direction
    axis_canon = R_p.T @ direction
    if spec.type == PRISMATIC:
        state = float(axis_canon @ (R_p.T @ (t[spec.child] - t[spec.parent])))
    else:
        state = twist(R_p.T @ R[spec.child], axis_canon)
    return pivot, direction, state


def assemble(cal: NetCalibration, category: Category, obs: Observation
             ) -> tuple[list[PartPose], list[JointEstimate], np.ndarray, float | None]:
    """Parts, joints and the sample's labels (n,) int64, category order, scan frame; and the
    articulation search's fit cost (:class:`opalign.inference.search.Articulation`), None where
    the calibration runs no search.

    A calibration with a second mode first picks the observation's
    (:meth:`NetCalibration.for_observation`), and one with a view prior turns its frame
    (:func:`posed_parts`). Joints: the axis from the calibrated source (module
    docstring), its direction signed like the parent's calibrated nominal axis; the state is read
    off the calibrated parts' relative pose (the twist about the axis, or the shift along it,
    metres). A calibration with a part template then runs the articulation search from the
    root part's calibrated pose (refining that pose where the calibration says so) and takes its
    part poses and joints where the calibration kept them, and the labels of its template posed
    at the parts output where it kept those. Where the category's states are never negative a
    negative state flips the direction with it (SPEC section 1: a positive state opens the part).
    A calibration with a state correction last moves each child part as its joint's line says.
    """
    assembled = assembled_parts(cal, category, obs)
    _, R, t, found, labels = assembled
    joints = assembled_joints(assembled, category, obs)
    if cal.state_correction is not None and cal.state_correction.used:
        R, t, joints = cal.state_correction.corrected(category, R, t, joints)
    names = [f"part{p}" for p in range(category.num_parts)] if cal.learned_frame else category.parts
    parts = [PartPose(p, name, R[p], t[p]) for p, name in enumerate(names)]
    return parts, joints, labels, None if found is None else found.cost


def assembled_parts(cal: NetCalibration, category: Category, obs: Observation) -> tuple:
    """The parts of :func:`assemble`, which its joints are read from and which do not depend on
    the joints' sources: (the observation's one-mode calibration, R (P, 3, 3), t (P, 3), the
    search's result or None, labels (n,))."""
    cal, R, t, fit = posed_parts(cal, category, obs)
    labels = np.argsort(cal.net_labels)[obs.estimate.labels]
    template = cal.template
    found = None
    if template is not None and template.use_poses:
        found = fit_articulation(template, category, R[0], t[0], obs.sample, template.use_root, fit,
                                 obs.norm.scale)
        if cal.stretches:
            found, template = search_from_stretches(template, category, found, R[0], t[0], obs.sample,
                                                    obs.norm.scale)
        if cal.root_faces:
            found = search_from_faces(template, category, found, obs.sample, *obs.normals, obs.norm.scale)
        if cal.root_shifts:
            found = search_from_shifts(template, category, found, obs.sample, obs.norm.scale)
        R, t = found.R, found.t
    if template is not None and template.use_labels:
        labels = found.labels if found is not None else part_labels(
            posed_sqdist(template, category, R, t, obs.sample, obs.norm.scale),
            template.search_setup(category)[1], template.label_bias)
    return cal, R, t, found, labels


def assembled_joints(assembled: tuple, category: Category, obs: Observation) -> list[JointEstimate]:
    """The joints of :func:`assemble` from its :func:`assembled_parts`: the search's, or each from
    its calibrated source."""
    cal, R, t, found, _ = assembled
    joints = []
    for k, spec in enumerate(category.joints):
        if found is not None:
            pivot, direction, state = found.pivots[k], found.directions[k], float(found.states[k])
        else:
            pivot, direction, state = _network_joint(cal, k, spec, obs, R, t)
        if spec.state_range[0] >= 0 and state < 0:
            direction, state = -direction, -state
        joints.append(JointEstimate(spec.parent, spec.child, spec.type, pivot, unit_vectors(direction), state))
    return joints
