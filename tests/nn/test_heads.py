"""PoseHead (bounded, proper, covering an anchor cell), ReconHead and PartNet."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from torch import nn
from scipy.spatial.transform import Rotation

from opalign.categories import PRISMATIC, REVOLUTE
from opalign.errors import BadInputError
from opalign.kernels import icosahedral_rotations
from opalign.nn.heads import PartNet, PoseHead, ReconHead, bounded_rotvec

ROT = torch.from_numpy(icosahedral_rotations()).float()


def geodesic_deg(a, b):
    """Angle (degrees) between rotations a, b (..., 3, 3), float64."""
    rel = a.double().transpose(-1, -2) @ b.double()
    cos = ((torch.diagonal(rel, dim1=-2, dim2=-1).sum(-1) - 1) / 2).clamp(-1, 1)
    return torch.rad2deg(torch.arccos(cos))


def test_bounded_rotvec_angle_below_bound_and_linear_near_zero():
    raw = torch.cat([torch.randn(500, 3) * s for s in (1e-4, 1.0, 10.0, 1e4)])
    v = bounded_rotvec(raw, 1.0)
    angle = v.norm(dim=-1)
    assert (angle < 1.0 + 1e-6).all()
    unit = raw / raw.norm(dim=-1, keepdim=True)
    torch.testing.assert_close(v / angle[:, None], unit)  # along raw
    # Near zero the map is max_angle * raw, and the angle follows tanh.
    torch.testing.assert_close(bounded_rotvec(torch.tensor([[1e-5, 0, 0]]), 0.7),
                               torch.tensor([[0.7e-5, 0, 0]]))
    torch.testing.assert_close(bounded_rotvec(torch.tensor([[0.0, 2.0, 0]]), 0.7)[0, 1],
                               0.7 * torch.tanh(torch.tensor(2.0)))


def test_bounded_rotvec_gradcheck_including_zero():
    for raw in (torch.zeros(1, 3, dtype=torch.float64), torch.randn(4, 3, dtype=torch.float64)):
        raw.requires_grad_(True)
        assert torch.autograd.gradcheck(lambda r: bounded_rotvec(r, 1.2), (raw,))


def test_anchor_cells_are_covered_by_the_default_bound():
    """Every rotation is within 45 degrees of an anchor, and the default bound (60) exceeds it."""
    samples = torch.from_numpy(Rotation.random(3000, random_state=0).as_matrix()).float()
    nearest = geodesic_deg(samples[:, None], ROT[None]).min(dim=1).values
    assert nearest.max() < 45.0
    assert nearest.max() > 40.0  # the cells are large: an 18-degree bound would not do
    assert PoseHead(8).max_angle >= math.radians(45.0)


def test_pose_head_proper_and_bounded_for_extreme_features():
    torch.manual_seed(0)
    head = PoseHead(8, hidden=16, max_angle=math.radians(50.0))
    torch.nn.init.normal_(head.mlp[-1].weight, std=3.0)
    feats = torch.cat([torch.randn(2, 60, 8), 1e3 * torch.randn(2, 60, 8)])
    poses = head(feats, ROT)
    r = poses.R_canon_cam.double()
    eye = torch.eye(3, dtype=torch.float64).expand_as(r)
    torch.testing.assert_close(r @ r.transpose(-1, -2), eye, atol=1e-5, rtol=0)
    assert torch.allclose(torch.linalg.det(r), torch.ones(4, 60, dtype=torch.float64), atol=1e-5)
    # R_canon_cam = Delta R_a^T with Delta within the bound of the identity.
    angle = geodesic_deg(poses.R_canon_cam, ROT.transpose(-1, -2).expand_as(poses.R_canon_cam))
    assert (angle <= 50.0 + 1e-3).all()
    assert angle.max() > 45.0  # extreme features do push to the bound
    torch.testing.assert_close(poses.residual @ ROT.transpose(-1, -2), poses.R_canon_cam)


def test_pose_head_starts_at_the_anchors_and_can_reach_a_whole_cell():
    head = PoseHead(8, hidden=16)
    poses = head(torch.randn(1, 60, 8), ROT)
    torch.testing.assert_close(poses.R_canon_cam[0], ROT.transpose(-1, -2))
    torch.testing.assert_close(poses.t_canon, torch.zeros(1, 60, 3))
    # A residual of 44 degrees about z, set through the last layer's bias.
    target = math.radians(44.0)
    with torch.no_grad():
        head.mlp[-1].bias[2] = math.atanh(target / head.max_angle)
        head.mlp[-1].bias[3:] = torch.tensor([0.1, -0.2, 0.3])
    poses = head(torch.randn(1, 60, 8), ROT)
    expected = torch.from_numpy(Rotation.from_rotvec([0, 0, target]).as_matrix()).float()
    torch.testing.assert_close(poses.residual[0, 5], expected, atol=1e-5, rtol=0)
    torch.testing.assert_close(poses.t_canon[0, 9], torch.tensor([0.1, -0.2, 0.3]))


def test_pose_head_rejects_bad_bound():
    with pytest.raises(BadInputError):
        PoseHead(8, max_angle=0.0)


def test_recon_head_template_and_offsets():
    torch.manual_seed(1)
    head = ReconHead(8, num_points=50, hidden=(16,))
    y, offset = head(torch.randn(3, 8))
    assert y.shape == (3, 50, 3)
    torch.testing.assert_close(offset, torch.zeros(3, 50, 3))  # starts at the template
    torch.testing.assert_close(y, head.template.expand(3, -1, -1))
    pts = torch.arange(300, dtype=torch.float32).view(100, 3)
    head.init_template_(pts)
    torch.testing.assert_close(head.template.data, pts[::2])
    with pytest.raises(BadInputError):
        head.init_template_(torch.zeros(4, 2))


def test_recon_head_gradients_reach_template_and_mlp():
    head = ReconHead(8, num_points=20, hidden=(16,))
    y, _ = head(torch.randn(2, 8))
    (y**2).sum().backward()
    assert head.template.grad.abs().sum() > 0
    assert head.mlp[-1].weight.grad.abs().sum() > 0


@given(st.integers(0, 10_000), st.floats(0.01, 0.5))
@settings(max_examples=25, deadline=None)
def test_recon_head_stretch_is_a_bounded_spd_map_of_the_template_about_its_mean(seed, bound):
    torch.manual_seed(seed)
    head = ReconHead(8, num_points=40, hidden=(16,), stretch=bound)
    nn.init.normal_(head.mlp[-1].weight, std=3.0)
    feats = torch.randn(3, 8)
    y, offset = head(feats)
    raw = head.mlp(feats)[:, 3 * 40:].detach().double()
    # Reference: S from its upper triangle, A = expm(S) by eigendecomposition (numpy).
    v = bound * np.tanh(raw.numpy())
    template = head.template.detach().double().numpy()
    mean = template.mean(axis=0)
    for b in range(3):
        S = np.array([[v[b, 0], v[b, 3], v[b, 4]], [v[b, 3], v[b, 1], v[b, 5]], [v[b, 4], v[b, 5], v[b, 2]]])
        w, U = np.linalg.eigh(S)
        assert np.abs(w).max() <= 3 * bound + 1e-9  # Gershgorin: every |S_ij| <= bound
        A = U @ np.diag(np.exp(w)) @ U.T
        expected = (template - mean) @ A.T + mean + offset[b].detach().double().numpy()
        np.testing.assert_allclose(y[b].detach().double().numpy(), expected, atol=1e-4)


def test_recon_head_stretch_starts_at_identity_and_learns():
    torch.manual_seed(3)
    head = ReconHead(8, num_points=20, hidden=(16,), stretch=0.2)
    y, offset = head(torch.randn(2, 8))
    torch.testing.assert_close(y, head.template.expand(2, -1, -1))
    (y**2).sum().backward()
    assert head.mlp[-1].weight.grad[3 * 20:].abs().sum() > 0  # the stretch rows get gradients
    with pytest.raises(BadInputError):
        ReconHead(8, stretch=-0.1)


def make_partnet(types=(REVOLUTE, PRISMATIC)):
    torch.manual_seed(2)
    return PartNet(3, types, widths=(8, 16), hidden=8, revolute_bound=math.radians(60.0), prismatic_bound=0.5)


def test_partnet_shapes_unit_directions_and_bounded_states():
    net = make_partnet()
    for scale in (1.0, 1e3):
        out = net(scale * torch.randn(4, 30, 3))
        assert out.seg_logits.shape == (4, 30, 3) and out.seg.shape == (4, 30, 3)
        torch.testing.assert_close(out.seg.sum(-1), torch.ones(4, 30))
        assert out.pivots.shape == (4, 2, 3) and out.states.shape == (4, 2, 2)
        torch.testing.assert_close(out.directions.norm(dim=-1), torch.ones(4, 2))
        assert (out.states[:, 0].abs() < math.radians(60.0) + 1e-6).all()
        assert (out.states[:, 1].abs() <= 0.5 + 1e-6).all()
    # Large inputs saturate the states right at their bounds.
    assert out.states[:, 0].abs().max() > math.radians(59.0)


def test_partnet_gradcheck_float64():
    net = make_partnet((REVOLUTE, REVOLUTE)).double()
    pts = torch.randn(1, 6, 3, dtype=torch.float64, requires_grad=True)

    def outputs(p):
        out = net(p)
        return out.seg, out.pivots, out.directions, out.states

    assert torch.autograd.gradcheck(outputs, (pts,))


def test_partnet_rejects_bad_layout():
    with pytest.raises(BadInputError):
        PartNet(1, (REVOLUTE,))
    with pytest.raises(BadInputError):
        PartNet(2, ("hinge",))
    assert np.isfinite(make_partnet()(torch.zeros(1, 5, 3)).directions.detach().numpy()).all()


def test_partnet_centred_logits_remove_only_the_per_cloud_bias():
    plain = make_partnet()
    torch.manual_seed(2)
    centred = PartNet(3, (REVOLUTE, PRISMATIC), widths=(8, 16), hidden=8, revolute_bound=math.radians(60.0),
                      prismatic_bound=0.5, centre_logits=True)
    centred.load_state_dict(plain.state_dict())
    pts = torch.randn(4, 30, 3)
    a, b = plain(pts), centred(pts)
    # Zero mean over each cloud's points, per part; the same logits up to that per-cloud shift.
    torch.testing.assert_close(b.seg_logits.mean(dim=1), torch.zeros(4, 3), atol=1e-6, rtol=0)
    torch.testing.assert_close(b.seg_logits, a.seg_logits - a.seg_logits.mean(dim=1, keepdim=True))
    # A bias on the output layer (a shift of every point towards one part) changes nothing.
    with torch.no_grad():
        centred.seg_out.bias += torch.tensor([5.0, -2.0, 0.0])
    torch.testing.assert_close(centred(pts).seg, b.seg)
    # Joints are untouched.
    for field in ("pivots", "directions", "states"):
        torch.testing.assert_close(getattr(b, field), getattr(a, field))
