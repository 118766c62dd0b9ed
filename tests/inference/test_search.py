"""The part template, the articulation search and its restarts on objects whose states and hinges are known.

Synthetic parts (a washer's body and door hinged on either side, a cabinet and its drawer, a
basket's body and two handles) are posed by a root pose and joint states; the search, given the
root pose, must find the states, the hinge and the segmentation back.
"""

import dataclasses

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from opalign.categories import get_category
from opalign.errors import BadInputError
from opalign.inference.model_file import migrate
from opalign.inference.face_snap import normal_rows, surface_normals
from opalign.inference.restarts import (MIN_FACE_NORMALS, SHIFT_FRACTION, STRETCHES_HORIZONTAL, STRETCHES_VERTICAL, search_from_faces, search_from_shifts, search_from_stretches)
from opalign.inference.search import COARSE_STATES, PartTemplate, fit_articulation, part_labels, posed_sqdist
from opalign.calibrate.template import build_template


def schema_1(template: dict) -> dict:
    """A part template of model file schema 1 (fields added since absent), as the loader migrates it."""
    return migrate({"template": template}, 1)["template"]


def _box_surface(lo, hi, n, rng):
    """n points on the surface of the box [lo, hi] (3,), spread by face area."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    size = hi - lo
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]] * 2)
    face = rng.choice(6, n, p=areas / areas.sum())
    pts = lo + rng.uniform(size=(n, 3)) * size
    axis = face % 3
    pts[np.arange(n), axis] = np.where(face < 3, lo[axis], hi[axis])
    return pts


def _rotate(points, axis, pivot, state):
    R = Rotation.from_rotvec(np.asarray(axis) * state).as_matrix()
    return (points - pivot) @ R.T + pivot


# A front loader: the door a slab on the front face, hinged on its left or right edge about +y.
WASHER_BODY = _box_surface([-0.3, -0.4, -0.3], [0.3, 0.4, 0.3], 6000, np.random.default_rng(0))
WASHER_DOOR = _box_surface([-0.18, -0.18, 0.3], [0.18, 0.18, 0.34], 2000, np.random.default_rng(1))
HINGES = {"left": np.array([-0.18, 0.0, 0.32]), "right": np.array([0.18, 0.0, 0.32])}
Y = np.array([0.0, 1.0, 0.0])


def _washer_template(sides=("left", "right")):
    rng = np.random.default_rng(2)
    side = rng.choice(sides, 40)
    # A door hinged on the left opens with a negative turn about +y, on the right a positive one.
    states = np.where(side == "left", -1.0, 1.0) * rng.uniform(0.2, 1.9, 40)
    pivots = np.stack([HINGES[s] + [0.0, rng.normal(0.0, 0.05), 0.0] for s in side])
    axes = np.tile(Y, (40, 1))
    template = build_template(get_category("washer"), [[WASHER_BODY], [WASHER_DOOR]], axes[:, None],
                              pivots[:, None], states[:, None])
    return template, states


def _observe(parts, R, t, rng, noise=0.002):
    labels = np.concatenate([np.full(len(p), i) for i, p in enumerate(parts)])
    x = np.concatenate(parts) @ R.T + t + rng.normal(scale=noise, size=(len(labels), 3))
    keep = rng.choice(len(labels), 1024, replace=False)
    return x[keep], labels[keep]


def test_template_finds_the_hinges_and_the_state_range():
    template, states = _washer_template()
    assert len(template.axes[0]) == 2  # left and right
    np.testing.assert_allclose(sorted(template.pivots[0][:, 0]), [-0.18, 0.18], atol=0.02)
    np.testing.assert_allclose(template.axes[0], np.tile(Y, (2, 1)), atol=1e-9)
    # Each hinge searches the states its own doors open by: the left one's negative, the right one's
    # positive, each covering its scans' with a margin.
    for h in range(2):
        left = template.pivots[0][h, 0] < 0
        lo, hi = template.states[0][h]
        mine = states[states < 0] if left else states[states > 0]
        assert lo < mine.min() and hi > mine.max()
        assert (hi < 0.0) if left else (lo > 0.0)
    assert all(len(p) <= 4096 for p in template.parts)
    one_side, _ = _washer_template(("left",))
    assert len(one_side.axes[0]) == 1


WASHER, _ = _washer_template()
#: The washer template's coarse state step, the search's resolution before its fine grid.
WASHER_STATE_STEP = max(np.ptp(span) for span in WASHER.states[0]) / (COARSE_STATES - 1)


@settings(max_examples=12, deadline=None)
@given(side=st.sampled_from(["left", "right"]), opening=st.floats(0.3, 1.8),
       rotvec=st.tuples(*[st.floats(-3, 3)] * 3), seed=st.integers(0, 1000))
def test_search_finds_the_state_the_hinge_and_the_segmentation(side, opening, rotvec, seed):
    rng = np.random.default_rng(seed)
    state = -opening if side == "left" else opening
    door = _rotate(WASHER_DOOR, Y, HINGES[side], state)
    R, t = Rotation.from_rotvec(rotvec).as_matrix(), rng.normal(size=3)
    x, labels = _observe([WASHER_BODY, door], R, t, rng)
    found = fit_articulation(WASHER, get_category("washer"), R, t, x)
    step = max(np.ptp(span) for span in WASHER.states[0]) / (COARSE_STATES - 1)
    assert found.states[0] == pytest.approx(state, abs=step)
    assert np.linalg.norm(found.pivots[0] - (R @ HINGES[side] + t) - found.directions[0] * (
        found.directions[0] @ (found.pivots[0] - (R @ HINGES[side] + t)))) < 0.03
    np.testing.assert_allclose(found.directions[0], R @ Y, atol=1e-9)
    assert np.mean(found.labels == labels) > 0.97
    np.testing.assert_allclose(found.R[0], R, atol=1e-12)
    door_R = R @ Rotation.from_rotvec(Y * state).as_matrix()
    assert np.degrees(Rotation.from_matrix(found.R[1] @ door_R.T).magnitude()) < np.degrees(step)
    moved = WASHER_DOOR @ found.R[1].T + found.t[1]
    assert np.abs(moved - (door @ R.T + t)).max() < 0.05


def test_search_slides_a_drawer():
    rng = np.random.default_rng(3)
    cabinet = _box_surface([-0.25, -0.3, -0.25], [0.25, 0.3, 0.25], 5000, rng)
    drawer = _box_surface([-0.2, 0.05, -0.22], [0.2, 0.25, 0.26], 3000, rng)
    z = np.array([0.0, 0.0, 1.0])
    states = rng.uniform(0.0, 0.35, 30)
    template = build_template(get_category("drawer"), [[cabinet], [drawer + [0, 0, 0.0]]],
                              np.tile(z, (30, 1, 1)), np.zeros((30, 1, 3)), states[:, None])
    R, t = Rotation.random(random_state=4).as_matrix(), np.array([0.1, -0.2, 1.5])
    x, labels = _observe([cabinet, drawer + 0.2 * z], R, t, rng)
    found = fit_articulation(template, get_category("drawer"), R, t, x)
    assert found.states[0] == pytest.approx(0.2, abs=0.01)
    np.testing.assert_allclose(found.R[1], R, atol=1e-12)
    np.testing.assert_allclose(found.t[1], t + 0.2 * R @ z, atol=0.01)
    assert np.mean(found.labels == labels) > 0.95


def _two_handles(rng):
    body = _box_surface([-0.2, -0.15, -0.15], [0.2, 0.15, 0.15], 5000, rng)
    x_axis = np.array([1.0, 0.0, 0.0])
    pivots = [np.array([0.0, 0.15, -0.12]), np.array([0.0, 0.15, 0.12])]
    handles = [_box_surface([-0.15, 0.15, z - 0.01], [0.15, 0.35, z + 0.01], 1500, rng) for z in (-0.12, 0.12)]
    S = 30
    template = build_template(get_category("basket"), [[body], [handles[0]], [handles[1]]],
                              np.tile(x_axis, (S, 2, 1)), np.tile(np.stack(pivots), (S, 1, 1)),
                              rng.uniform(-1.4, 1.4, (S, 2)))
    return template, body, handles, pivots, x_axis


def test_search_settles_two_moving_parts_together():
    rng = np.random.default_rng(5)
    template, body, handles, pivots, x_axis = _two_handles(rng)
    truth = (-0.9, 0.7)  # each handle leans outwards
    posed = [body] + [_rotate(h, x_axis, c, s) for h, c, s in zip(handles, pivots, truth)]
    R, t = Rotation.random(random_state=6).as_matrix(), np.zeros(3)
    x, labels = _observe(posed, R, t, rng)
    found = fit_articulation(template, get_category("basket"), R, t, x)
    step = max(np.ptp(span) for spans in template.states for span in spans) / (COARSE_STATES - 1)
    np.testing.assert_allclose(found.states, truth, atol=step)
    assert np.mean(found.labels == labels) > 0.95


@pytest.mark.parametrize("seed", [0, 1])
def test_the_state_prior_holds_a_part_that_shows_no_points_at_the_middle_of_its_range(seed):
    rng = np.random.default_rng(seed)
    template, body, handles, pivots, x_axis = _two_handles(rng)
    cat = get_category("basket")
    # Handle B is hidden: the search has nothing of it to go on but the prior.
    truth_a = -0.9
    x, _ = _observe([body, _rotate(handles[0], x_axis, pivots[0], truth_a)], np.eye(3), np.zeros(3), rng)
    middle = [float(np.mean(span)) for span in template.states[1]]
    step = max(np.ptp(span) for spans in template.states for span in spans) / (COARSE_STATES - 1)
    plain = fit_articulation(template, cat, np.eye(3), np.zeros(3), x)
    held = fit_articulation(dataclasses.replace(template, state_prior=0.01), cat, np.eye(3), np.zeros(3), x)
    assert abs(plain.states[1] - middle[0]) > 2 * step  # the plain search leaves it anywhere
    assert held.states[1] == pytest.approx(middle[0], abs=step)
    # A part that shows its points is found where they are, prior or not.
    assert plain.states[0] == pytest.approx(truth_a, abs=step)
    assert held.states[0] == pytest.approx(truth_a, abs=step)


def test_the_state_prior_round_trips_and_older_records_have_none():
    cat = get_category("washer")
    back = PartTemplate.from_dict(dataclasses.replace(WASHER, state_prior=0.01).to_dict(), cat)
    assert back.state_prior == 0.01
    old = WASHER.to_dict()
    del old["state_prior"]
    assert PartTemplate.from_dict(schema_1(old), cat).state_prior == 0.0
    for bad in (-0.01, float("nan")):
        with pytest.raises(BadInputError, match="does not fit"):
            PartTemplate.from_dict({**WASHER.to_dict(), "state_prior": bad}, cat)


def test_template_round_trip_and_refusals():
    cat = get_category("washer")
    template = PartTemplate(WASHER.parts, WASHER.axes, WASHER.pivots, WASHER.states, True, False, True,
                            {"iou": [0.4, 0.7, 0.72, 0.6], "rotation_deg": [40.0, 41.0, 39.0],
                             "labels_rotation_deg": [39.0, 38.0]}, 0.05)
    back = PartTemplate.from_dict(template.to_dict(), cat)
    assert (back.use_labels, back.use_poses, back.use_root, back.cross_validated, back.label_bias) == (
        True, False, True, template.cross_validated, 0.05)
    # A template saved before the root refinement (the label margin) existed has no "use_root"
    # ("label_bias"): it is off (zero).
    older = {k: v for k, v in template.to_dict().items() if k not in ("use_root", "label_bias")}
    assert PartTemplate.from_dict(schema_1(older), cat).use_root is False
    assert PartTemplate.from_dict(schema_1(older), cat).label_bias == 0.0
    for a, b in zip(back.parts + back.axes + back.pivots, WASHER.parts + WASHER.axes + WASHER.pivots):
        np.testing.assert_allclose(a, b, atol=1e-5)
    for a, b in zip(back.states, WASHER.states):
        np.testing.assert_array_equal(a, b)
    # A template saved before the state ranges were per hinge has one range per joint, for each
    # of its hinges.
    per_joint = PartTemplate.from_dict(schema_1({**template.to_dict(), "states": [[-2.0, 2.0]]}), cat)
    np.testing.assert_array_equal(per_joint.states[0], [[-2.0, 2.0], [-2.0, 2.0]])
    rng = np.random.default_rng(7)
    x, _ = _observe([WASHER_BODY, _rotate(WASHER_DOOR, Y, HINGES["left"], -1.0)], np.eye(3), np.zeros(3), rng)
    assert fit_articulation(back, cat, np.eye(3), np.zeros(3), x).states[0] == pytest.approx(
        fit_articulation(WASHER, cat, np.eye(3), np.zeros(3), x).states[0], abs=1e-6)

    good = WASHER.to_dict()
    with pytest.raises(BadInputError, match="does not fit category 'basket'"):
        PartTemplate.from_dict(good, get_category("basket"))
    for broken in ({**good, "axes": [[[0.0, 2.0, 0.0], [0.0, 1.0, 0.0]]]},
                   {**good, "states": [[0.0, float("nan")]]}, {**good, "states": [[[0.0, 1.0]] * 3]},
                   {**good, "label_bias": float("inf")},
                   {**good, "parts": [good["parts"][0], []]}):
        with pytest.raises(BadInputError, match="does not fit"):
            PartTemplate.from_dict(broken, cat)
    with pytest.raises(BadInputError, match="not a part template"):
        PartTemplate.from_dict({"parts": []}, cat)
    with pytest.raises(BadInputError, match="every part"):
        build_template(cat, [[WASHER_BODY], []], np.tile(Y, (1, 1, 1)), np.zeros((1, 1, 3)), np.zeros((1, 1)))


@pytest.mark.parametrize("turn_deg", [6.0, 12.0])
def test_root_refinement_brings_a_turned_root_back(turn_deg):
    rng = np.random.default_rng(11)
    cat = get_category("washer")
    state = 0.9
    door = _rotate(WASHER_DOOR, Y, HINGES["right"], state)
    R, t = Rotation.random(random_state=12).as_matrix(), np.array([0.2, 0.1, 2.0])
    x, labels = _observe([WASHER_BODY, door], R, t, rng)
    off = Rotation.from_rotvec(np.radians(turn_deg) * np.array([0.6, 0.0, 0.8])).as_matrix()
    R_off, t_off = R @ off, t + 0.02 * rng.normal(size=3)

    def root_error(found):
        return np.degrees(Rotation.from_matrix(found.R[0] @ R.T).magnitude())

    plain = fit_articulation(WASHER, cat, R_off, t_off, x)
    refined = fit_articulation(WASHER, cat, R_off, t_off, x, refine_root=True)
    assert root_error(plain) == pytest.approx(turn_deg, abs=1e-6)  # the search alone keeps the root
    assert root_error(refined) < 0.5 * turn_deg  # five ICP steps: most of the way back
    assert np.linalg.norm(refined.t[0] - t) < np.linalg.norm(t_off - t)
    assert refined.states[0] == pytest.approx(state, abs=np.radians(3.0))
    assert np.mean(refined.labels == labels) > np.mean(plain.labels == labels) - 1e-9
    # The plain search's result, handed back, is the refinement's start: the same refined fit.
    again = fit_articulation(WASHER, cat, R_off, t_off, x, refine_root=True, searched=plain)
    for a, b in ((again.R, refined.R), (again.t, refined.t), (again.states, refined.states)):
        np.testing.assert_allclose(a, b, atol=1e-9)
    assert np.array_equal(again.labels, refined.labels) and again.cost == pytest.approx(refined.cost)
    assert fit_articulation(WASHER, cat, R_off, t_off, x, searched=plain) is plain


@settings(max_examples=10, deadline=None)
@given(shift=st.tuples(*[st.floats(-0.03, 0.03)] * 3), seed=st.integers(0, 1000))
def test_a_shift_only_refinement_brings_a_shifted_root_back_and_keeps_its_rotation(shift, seed):
    rng = np.random.default_rng(seed)
    cat = get_category("washer")
    door = _rotate(WASHER_DOOR, Y, HINGES["left"], -0.8)
    R, t = Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3)
    x, _ = _observe([WASHER_BODY, door], R, t, rng)
    shifting = dataclasses.replace(WASHER, root_turns=False)
    t_off = t + np.asarray(shift)
    found = fit_articulation(shifting, cat, R, t_off, x, refine_root=True)
    np.testing.assert_allclose(found.R[0], R, atol=1e-12)
    # The body's surface pulls the root onto it: within the points' noise and the template's
    # sampling of a millimetre or two, whatever the shift was.
    assert np.linalg.norm(found.t[0] - t) < max(0.005, 0.5 * np.linalg.norm(shift))
    back = PartTemplate.from_dict(shifting.to_dict(), cat)
    assert back.root_turns is False
    assert PartTemplate.from_dict(schema_1({k: v for k, v in shifting.to_dict().items() if k != "root_turns"}), cat).root_turns


def _labels_by_loop(sqdist, tau, bias):
    """The obvious reference of part_labels: per point, the first part of least biased cost."""
    labels = []
    for i in range(sqdist.shape[1]):
        costs = [sqdist[p, i] / tau ** 2 + (bias if p > 0 else 0.0) for p in range(sqdist.shape[0])]
        labels.append(min(range(len(costs)), key=lambda p: (costs[p], p)))
    return np.array(labels)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 3), st.floats(-0.5, 0.5), st.booleans())
def test_part_labels_match_a_loop_over_the_points(seed, P, bias, tied):
    rng = np.random.default_rng(seed)
    tau = rng.uniform(0.01, 0.2)
    sqdist = (rng.uniform(0.0, 2.0, size=(P, 50)) * tau ** 2).astype(np.float32)
    if tied:  # adversarial: distances on a coarse lattice, so that many points tie
        sqdist = (np.round(sqdist / tau ** 2 * 4) / 4 * tau ** 2).astype(np.float32)
    labels = part_labels(sqdist, tau, bias)
    assert labels.dtype == np.int64
    np.testing.assert_array_equal(labels, _labels_by_loop(sqdist.astype(np.float64), tau, bias))


def test_the_label_margin_moves_points_between_the_root_and_the_moving_parts():
    cat = get_category("washer")
    rng = np.random.default_rng(21)
    x, _ = _observe([WASHER_BODY, _rotate(WASHER_DOOR, Y, HINGES["left"], -0.6)], np.eye(3), np.zeros(3), rng)
    plain = fit_articulation(WASHER, cat, np.eye(3), np.zeros(3), x)
    tau = WASHER.search_setup(cat)[1]
    np.testing.assert_array_equal(plain.labels, part_labels(plain.sqdist, tau, 0.0))
    assert plain.sqdist.shape == (2, len(x))
    # The parts posed where the search put them give its distances back; each within the grid's
    # bound of the exact nearest template point's (kernels/grid.py).
    posed = posed_sqdist(WASHER, cat, plain.R, plain.t, x)
    np.testing.assert_allclose(posed, plain.sqdist, rtol=1e-4, atol=1e-9)
    for p, part in enumerate(WASHER.parts):
        exact = cKDTree((part @ plain.R[p].T + plain.t[p]).astype(np.float64)).query(x)[0]
        cell = WASHER.search_setup(cat)[0][p].cell
        assert np.all(np.sqrt(posed[p]) >= exact - 1e-5) and np.all(np.sqrt(posed[p]) <= exact + 2 * np.sqrt(3) * cell + 1e-5)
    counts = []
    for bias in (-1e6, -0.1, 0.0, 0.1, 1e6):
        found = fit_articulation(dataclasses.replace(WASHER, label_bias=bias), cat, np.eye(3), np.zeros(3), x)
        np.testing.assert_array_equal(found.states, plain.states)  # the margin moves labels only
        counts.append(int((found.labels == 1).sum()))
    assert counts == sorted(counts, reverse=True) and counts[0] == len(x) and counts[-1] == 0
    assert 0 < counts[3] and counts[1] < len(x)  # small margins move only the points near both parts


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1), st.floats(0.0, 1.0))
def test_the_search_margin_is_the_plain_cost_with_a_lowered_floor(seed, bias):
    # What the search's comment claims: with the floor lowered by b tau^2 (clipped at zero), the
    # kernel's plain cost is the margin's cost, sum 1 - exp(-min(floor, d^2 + b tau^2) / tau^2),
    # up to a positive factor and a constant, so both rank the candidate motions alike.
    rng = np.random.default_rng(seed)
    grid = WASHER.search_setup(get_category("washer"))[0][1]
    tau = 0.05
    queries = rng.uniform(-0.4, 0.4, (200, 3)).astype(np.float32)
    floor = (rng.uniform(0.0, 3.0, 200) * tau ** 2).astype(np.float32)
    R = Rotation.random(8, random_state=seed).as_matrix()
    t = rng.normal(scale=0.05, size=(8, 3))
    d2 = np.stack([grid.query((queries @ Rk.T + tk).astype(np.float32))[1] for Rk, tk in zip(R, t)])
    margin = (1 - np.exp(-np.minimum(floor, d2 + bias * tau ** 2) / tau ** 2)).sum(axis=1)
    lowered = np.maximum(floor - np.float32(bias * tau ** 2), np.float32(0.0))
    plain = grid.motion_costs(queries, lowered, R, t, tau)
    constant = margin - np.exp(-bias) * plain
    np.testing.assert_allclose(constant, constant[0], atol=1e-3)


def test_a_search_margin_still_finds_the_door_and_round_trips():
    cat = get_category("washer")
    rng = np.random.default_rng(23)
    x, _ = _observe([WASHER_BODY, _rotate(WASHER_DOOR, Y, HINGES["right"], 1.2)], np.eye(3), np.zeros(3), rng)
    found = fit_articulation(dataclasses.replace(WASHER, search_bias=0.1), cat, np.eye(3), np.zeros(3), x)
    assert found.states[0] == pytest.approx(1.2, abs=np.radians(3.0))
    back = PartTemplate.from_dict(dataclasses.replace(WASHER, search_bias=0.1).to_dict(), cat)
    assert back.search_bias == 0.1
    with pytest.raises(BadInputError, match="does not fit"):
        PartTemplate.from_dict({**WASHER.to_dict(), "search_bias": -0.1}, cat)


@settings(max_examples=10, deadline=None)
@given(size=st.floats(0.3, 3.0), unit=st.floats(0.2, 2.0), seed=st.integers(0, 1000))
@example(size=1.0, unit=0.4401695887236665, seed=562)  # one point of 2048 in another grid cell
def test_a_template_in_scan_units_fits_an_object_of_any_size_as_a_metric_one_fits_it_at_its_own(size, unit, seed):
    # A drawer's template pooled in units of `unit` metres fits the object grown by `size`, given
    # the scan's scale `size * unit`, as the metric template fits the object itself: the same
    # labels, slide and pivot, in metres grown by `size`, and distances in template units.
    cat, rng = get_category("drawer"), np.random.default_rng(seed)
    cabinet = _box_surface([-0.25, -0.3, -0.25], [0.25, 0.3, 0.25], 5000, np.random.default_rng(3))
    drawer = _box_surface([-0.2, 0.05, -0.22], [0.2, 0.25, 0.26], 3000, np.random.default_rng(4))
    z, states = np.array([0.0, 0.0, 1.0]), np.linspace(0.0, 0.35, 30)[:, None]
    metric = build_template(cat, [[cabinet], [drawer]], np.tile(z, (30, 1, 1)), np.zeros((30, 1, 3)), states)
    scaled = build_template(cat, [[cabinet / unit], [drawer / unit]], np.tile(z, (30, 1, 1)), np.zeros((30, 1, 3)),
                            states / unit, units="scan")
    R, t = Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3)
    x, _ = _observe([cabinet, drawer + 0.2 * z], R, t, rng)
    plain = fit_articulation(metric, cat, R, t, x)
    grown = fit_articulation(scaled, cat, R, size * t, size * x, scan_scale=size * unit)
    assert scaled.unit(size * unit) == pytest.approx(size * unit) and metric.unit(size * unit) == 1.0
    assert np.mean(grown.labels == plain.labels) > 0.99
    assert grown.states[0] == pytest.approx(size * plain.states[0], rel=1e-3, abs=1e-6)
    np.testing.assert_allclose(grown.t, size * plain.t, rtol=1e-6, atol=1e-6 * size)
    np.testing.assert_allclose(grown.R, plain.R, atol=1e-9)
    # The nearest-point grid answers per cell: a point on a cell's border may fall in the next
    # cell once scaled, and read another template point there.
    close = np.isclose(grown.sqdist, plain.sqdist / unit ** 2, rtol=1e-3, atol=1e-7 / unit ** 2)
    assert close.mean() > 0.995
    posed = posed_sqdist(scaled, cat, grown.R, grown.t, size * x, size * unit)
    np.testing.assert_allclose(posed, grown.sqdist, rtol=1e-4, atol=1e-8 / unit ** 2)
    back = PartTemplate.from_dict(scaled.to_dict(), cat)
    assert back.units == "scan" and PartTemplate.from_dict(metric.to_dict(), cat).units == "metres"
    older = {k: v for k, v in scaled.to_dict().items() if k != "units"}
    assert PartTemplate.from_dict(schema_1(older), cat).units == "metres"  # saved before units existed
    for broken in ({"units": "inches"}, {"cell_share": 1.5}):
        with pytest.raises(BadInputError, match="does not fit"):
            PartTemplate.from_dict({**scaled.to_dict(), **broken}, cat)
    shared = build_template(cat, [[cabinet], [drawer]], np.tile(z, (30, 1, 1)), np.zeros((30, 1, 3)), states,
                            cell_share=0.35)
    assert PartTemplate.from_dict(shared.to_dict(), cat).cell_share == 0.35


@settings(max_examples=25, deadline=None)
@given(scans=st.integers(1, 12), share=st.sampled_from([0.0, 0.05, 0.2, 0.35, 1.0]), seed=st.integers(0, 10_000))
def test_template_cells_are_those_enough_scans_share(scans, share, seed):
    # Against a loop over the cells: a cell stays where at least `share` of the scans put points
    # in it (or as many as in the most shared cell, where none reaches that); flying pixels seen
    # by one scan go at any share that asks for more.
    from opalign.calibrate.template import _thin

    rng = np.random.default_rng(seed)
    cell = 0.1
    surface = rng.uniform(-0.5, 0.5, (40, 3))
    chunks = [np.concatenate([surface[rng.random(40) < 0.7] + rng.uniform(-0.01, 0.01, (1, 3)),
                              rng.uniform(-3.0, 3.0, (rng.integers(0, 4), 3))]) for _ in range(scans)]
    chunks = [c for c in chunks if len(c)]
    owners = {}
    for i, chunk in enumerate(chunks):
        for key in map(tuple, np.floor(chunk / cell).astype(np.int64)):
            owners.setdefault(key, set()).add(i)
    most = max(len(v) for v in owners.values())
    expected = {key for key, v in owners.items() if len(v) >= min(share * len(chunks), most)}
    kept = _thin(chunks, cell, 10**6, rng, share)
    got = [tuple(k) for k in np.floor(kept.astype(np.float64) / cell).astype(np.int64)]
    assert len(got) == len(set(got)) and set(got) == expected


def _washer_scan(side, opening, seed):
    """(the door's state, the washer's pose R (3, 3), t (3,), its observed points and their labels):
    the door hinged on ``side`` open by ``opening``, the washer posed at random."""
    rng = np.random.default_rng(seed)
    state = -opening if side == "left" else opening
    door = _rotate(WASHER_DOOR, Y, HINGES[side], state)
    R, t = Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3)
    return state, R, t, *_observe([WASHER_BODY, door], R, t, rng)


@settings(max_examples=8, deadline=None)
@given(side=st.sampled_from(["left", "right"]), opening=st.floats(0.4, 1.6), turn_deg=st.floats(10.0, 40.0),
       sign=st.sampled_from([-1.0, 1.0]), seed=st.integers(0, 1000))
def test_the_search_from_the_roots_faces_brings_a_root_turned_about_the_vertical_back(side, opening, turn_deg, sign,
                                                                                       seed):
    cat = get_category("washer")
    state, R, t, x, labels = _washer_scan(side, opening, seed)
    # The root turned about its up axis, as a network reading the door's face for the front turns it.
    R_off = R @ Rotation.from_rotvec(sign * np.radians(turn_deg) * Y).as_matrix()
    found = fit_articulation(WASHER, cat, R_off, t, x)
    normals = surface_normals(x)
    again = search_from_faces(WASHER, cat, found, x, *normals)
    assert np.degrees(Rotation.from_matrix(again.R[0] @ R.T).magnitude()) < 2.0
    assert again.states[0] == pytest.approx(state, abs=WASHER_STATE_STEP)
    assert np.mean(again.labels == labels) > 0.95
    # Without the root's points to read faces off, the search stays as it was.
    unlabelled = dataclasses.replace(found, labels=np.ones_like(found.labels))
    assert search_from_faces(WASHER, cat, unlabelled, x, *normals) is unlabelled
    few = np.ones_like(found.labels)
    few[normal_rows(len(x))[:MIN_FACE_NORMALS - 1]] = 0
    assert search_from_faces(WASHER, cat, dataclasses.replace(found, labels=few), x, *normals).R is found.R


@settings(max_examples=8, deadline=None)
@given(side=st.sampled_from(["left", "right"]), opening=st.floats(0.4, 1.6), a=st.sampled_from([-1, 0, 1]),
       b=st.sampled_from([-1, 0, 1]), slack=st.floats(-0.1, 0.1), seed=st.integers(0, 1000))
@example(side="right", opening=1.0, a=-1, b=-1, slack=0.09375, seed=0)
def test_the_search_from_the_roots_shifts_brings_a_shifted_root_back(side, opening, a, b, slack, seed):
    cat = get_category("washer")
    state, R, t, x, labels = _washer_scan(side, opening, seed)
    # The root a grid step (give or take a tenth) off across its horizontal axes, or in place.
    step = SHIFT_FRACTION * WASHER.extent
    t_off = t - R @ (np.array([a, 0.0, b]) * step * (1.0 + slack))
    found = fit_articulation(WASHER, cat, R, t_off, x)
    again = search_from_shifts(WASHER, cat, found, x)
    assert np.linalg.norm(again.t[0] - t) < 0.35 * step
    np.testing.assert_allclose(again.R[0], R, atol=1e-9)
    # The root may stay a fraction of a step off (0.13 of one on the draws below), and the door's
    # best state about the hinge it places moves with it: on 61 draws, 2 states lay 1.03 and 1.19
    # coarse steps off (side right, opening 1.0, a = b = -1, slack 0.094, seed 0 is one).
    assert again.states[0] == pytest.approx(state, abs=1.5 * WASHER_STATE_STEP)
    assert np.mean(again.labels == labels) > 0.95
    assert again.cost <= found.cost


def test_a_stretched_template_scales_its_parts_and_hinges_and_is_built_once():
    stretch = (1.15, 0.8, 1.15)
    stretched = WASHER.stretched(stretch)
    for part, original in zip(stretched.parts, WASHER.parts):
        np.testing.assert_allclose(part, original * np.array(stretch, dtype=np.float32), rtol=1e-6)
    np.testing.assert_allclose(stretched.pivots[0], WASHER.pivots[0] * stretch)
    # A vertical axis stays vertical, and a slanted one turns as the frame stretches.
    np.testing.assert_allclose(stretched.axes[0], WASHER.axes[0], atol=1e-9)
    slanted = dataclasses.replace(WASHER, axes=[np.tile(np.array([1.0, 1.0, 0.0]) / np.sqrt(2), (2, 1))])
    np.testing.assert_allclose(slanted.stretched(stretch).axes[0][0], np.array([1.15, 0.8, 0.0]) / np.hypot(1.15, 0.8))
    np.testing.assert_array_equal(stretched.states[0], WASHER.states[0])
    assert WASHER.stretched(stretch) is stretched
    # A copy with other biases builds its own.
    assert dataclasses.replace(WASHER, search_bias=0.3).stretched(stretch).search_bias == 0.3


@settings(max_examples=8, deadline=None)
@given(side=st.sampled_from(["left", "right"]), opening=st.floats(0.4, 1.6),
       vertical=st.sampled_from(STRETCHES_VERTICAL), horizontal=st.sampled_from(STRETCHES_HORIZONTAL),
       seed=st.integers(0, 1000))
def test_the_search_with_the_template_stretched_finds_a_washer_of_other_proportions(side, opening, vertical, horizontal,
                                                                                      seed):
    cat = get_category("washer")
    rng = np.random.default_rng(seed)
    stretch = np.array([horizontal, vertical, horizontal])
    state = -opening if side == "left" else opening
    # The washer, its door and its hinge all scaled by one of the grid's stretches.
    door = _rotate(WASHER_DOOR * stretch, Y, HINGES[side] * stretch, state)
    R, t = Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3)
    x, labels = _observe([WASHER_BODY * stretch, door], R, t, rng)
    found = fit_articulation(WASHER, cat, R, t, x)
    again, template = search_from_stretches(WASHER, cat, found, R, t, x)
    if (vertical, horizontal) == (1.0, 1.0):
        assert again is found and template is WASHER
    else:
        assert template is WASHER.stretched(tuple(stretch)) and again.cost < found.cost
    assert again.states[0] == pytest.approx(state, abs=WASHER_STATE_STEP)
    assert np.mean(again.labels == labels) > 0.95
    np.testing.assert_allclose(again.R[0], R, atol=1e-9)
