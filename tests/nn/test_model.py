"""OPAlignNet end to end: configs, shapes, exact SE(3) equivariance of the whole prediction, the
argmin without gradient, assignment counting, and predict's contract."""

import numpy as np
import pytest
import torch

from opalign.categories import CATEGORIES
from opalign.errors import BadInputError, ShapeError
from opalign.kernels import cayley_table, icosahedral_rotations, rodrigues
from opalign.nn import NetConfig, OPAlignNet

ROT = icosahedral_rotations()
TABLE = cayley_table()
TINY = dict(num_centres=32, scales=(4, 8), backbone_widths=(8, 16), pose_hidden=8, recon_points=64,
            recon_hidden=(16,), part_widths=(8, 16), part_hidden=8)


def tiny(category, **kw):
    torch.manual_seed(0)
    return OPAlignNet(NetConfig.for_category(category, **{**TINY, **kw}))


def cloud(n=96, batch=None, seed=0):
    gen = np.random.default_rng(seed)
    shape = (n, 3) if batch is None else (batch, n, 3)
    return (gen.normal(size=shape) * [0.6, 0.35, 0.2] + [0.2, 0.0, -0.1]).astype(np.float32)


def test_configs_for_every_category_round_trip():
    for cat in CATEGORIES.values():
        cfg = NetConfig.for_category(cat.name)
        assert cfg.num_parts == cat.num_parts and cfg.joint_types == cat.joint_types
        assert NetConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(BadInputError):
        NetConfig.for_category("laptop", widths=3)
    with pytest.raises(BadInputError):
        OPAlignNet(NetConfig.for_category("laptop", residual_max_deg=18.0))
    with pytest.raises(BadInputError):
        OPAlignNet(NetConfig(num_parts=3, joints=((0, 1),), joint_types=("revolute",)))


@pytest.mark.parametrize("category", ["laptop", "basket", "drawer"])
def test_forward_shapes(category):
    net = tiny(category)
    cfg = net.config
    out = net(torch.from_numpy(cloud(batch=3)))
    p, j = cfg.num_parts, len(cfg.joints)
    assert out.candidates.R_canon_cam.shape == (3, 60, 3, 3) and out.anchor_costs.shape == (3, 60)
    assert out.R_canon_cam.shape == (3, 3, 3) and out.points_obj.shape == (3, 96, 3)
    assert out.recon.shape == (3, 64, 3) and out.template.shape == (64, 3)
    assert out.part_x.seg.shape == (3, 96, p) and out.part_y.seg.shape == (3, 64, p)
    assert out.aligned.shape == (3, j, 2, 96, 3)
    assert out.slot_x.shape == (3, j, 2, 96) and out.slot_y.shape == (3, j, 2, 64)
    assert out.assignment_cost.shape == (3, out.assignments.shape[0]) and out.assignment.shape == (3,)
    assert (out.anchor == out.anchor_costs.argmin(1)).all()
    torch.testing.assert_close(out.assignment, out.assignment_cost.argmin(1))


def test_argmin_carries_no_gradient_but_the_chosen_candidate_does():
    net = tiny("laptop")
    out = net(torch.from_numpy(cloud(batch=2)))
    assert not out.anchor_costs.requires_grad and out.anchor.dtype == torch.int64
    rows = torch.arange(2)
    assert out.R_canon_cam.requires_grad
    torch.testing.assert_close(out.R_canon_cam, out.candidates.R_canon_cam[rows, out.anchor])
    (out.points_obj**2).sum().backward()
    assert net.pose_head.mlp[-1].weight.grad.abs().sum() > 0


@pytest.mark.parametrize("category", ["laptop", "basket"])
def test_prediction_is_exactly_se3_equivariant_for_every_group_element(category):
    """Rotating and shifting the input by (R_h, s) moves every pose, pivot and direction with it,
    keeps labels and states, and moves the chosen anchor along the left-regular permutation."""
    net = tiny(category)
    x = cloud(seed=1)
    ref = net.predict(x)
    shift = np.array([0.3, -0.5, 1.1])
    for h in range(60):
        r = ROT[h]
        est = net.predict(x @ r.T.astype(np.float32) + shift.astype(np.float32))
        assert est.anchor == TABLE[h, ref.anchor], f"group element {h}"
        assert (est.labels == ref.labels).all()
        assert (est.assignment == ref.assignment).all()
        assert np.allclose(est.R_cam_part, r @ ref.R_cam_part, atol=2e-5)
        assert np.allclose(est.t_cam_part, ref.t_cam_part @ r.T + shift, atol=2e-5)
        assert np.allclose(est.R_cam_canon, r @ ref.R_cam_canon, atol=2e-5)
        assert np.allclose(est.pivots, ref.pivots @ r.T + shift, atol=2e-5)
        assert np.allclose(est.directions, ref.directions @ r.T, atol=2e-5)
        assert np.allclose(est.states, ref.states, atol=2e-5)


def test_predict_contract():
    net = tiny("basket")
    net.train()
    x = cloud(seed=2)
    est = net.predict(x)
    assert net.training  # the flag is restored
    again = net.predict(x)
    assert np.array_equal(est.R_cam_part, again.R_cam_part) and np.array_equal(est.labels, again.labels)
    assert est.R_cam_part.shape == (3, 3, 3) and est.t_cam_part.shape == (3, 3)
    for r in est.R_cam_part:
        assert np.allclose(r @ r.T, np.eye(3), atol=1e-6) and np.isclose(np.linalg.det(r), 1.0)
    assert np.allclose(np.linalg.norm(est.directions, axis=1), 1.0, atol=1e-6)
    assert est.labels.shape == (96,) and est.labels.dtype == np.int64 and est.seg.shape == (96, 3)
    assert est.joint_parent.tolist() == [est.assignment[0, 0]] * 2
    with pytest.raises(ShapeError):
        net.predict(x[:, :2])
    bad = x.copy()
    bad[3, 1] = np.nan
    with pytest.raises(BadInputError):
        net.predict(bad)


def test_a_batch_predicts_each_cloud_as_alone():
    net = tiny("basket")
    clouds = np.stack([cloud(seed=s) for s in (3, 4, 5)])
    cues = np.array([[[0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]] * 3)
    batch = net.predict_batch(clouds, cues)
    assert len(batch) == 3
    for x, c, est in zip(clouds, cues, batch):
        alone = net.predict(x, cues=c)
        assert est.anchor == alone.anchor and (est.labels == alone.labels).all()
        np.testing.assert_allclose(est.R_cam_part, alone.R_cam_part, atol=1e-5)
        np.testing.assert_allclose(est.t_cam_part, alone.t_cam_part, atol=1e-5)
        np.testing.assert_allclose(est.states, alone.states, atol=1e-5)
    with pytest.raises(ShapeError):
        net.predict_batch(clouds[0])


def test_states_describe_the_relative_part_motion():
    """Revolute: child = rotation about the joint direction by the state, times parent.
    Prismatic: same rotation, child shifted by state * direction."""
    x = cloud(seed=3)
    est = tiny("laptop").predict(x)
    parent, child = est.joint_parent[0], est.joint_child[0]
    rel = est.R_cam_part[child] @ est.R_cam_part[parent].T
    assert np.allclose(rel, rodrigues(est.directions[0], est.states[0]), atol=1e-6)
    est = tiny("drawer").predict(x)
    parent, child = est.joint_parent[0], est.joint_child[0]
    assert np.allclose(est.R_cam_part[child], est.R_cam_part[parent], atol=1e-6)
    assert np.allclose(est.t_cam_part[child] - est.t_cam_part[parent], est.states[0] * est.directions[0], atol=1e-6)


def test_training_counts_assignments_and_predict_uses_the_most_chosen():
    net = tiny("basket")
    assert net.fixed_assignment() is None
    net.train()
    net(torch.from_numpy(cloud(batch=4, seed=4)))
    assert int(net.assignment_counts.sum()) == 4
    net.eval()
    net(torch.from_numpy(cloud(batch=4, seed=4)))
    assert int(net.assignment_counts.sum()) == 4  # eval passes do not count
    net.assignment_counts.zero_()
    net.assignment_counts[5] = 3
    assert net.fixed_assignment() == 5
    est = net.predict(cloud(seed=5))
    assert (est.assignment == net.assignments[5].numpy()).all()
    state = net.state_dict()
    assert "assignment_counts" in state and "assignments" not in state


def test_init_template():
    net = tiny("laptop")
    pts = torch.from_numpy(cloud(n=128, seed=6))
    net.init_template_(pts)
    torch.testing.assert_close(net.recon_head.template.data, pts[::2])
