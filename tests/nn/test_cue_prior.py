"""The sensor-cue prior of the anchor selection: its admissible set against a plain loop, the
selection's exact equivariance when points and cues turn together, the cone axes' running mean,
and old models without cue axes."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from opalign.kernels import cayley_table, icosahedral_rotations
from opalign.nn import NetConfig, OPAlignNet
from opalign.nn.model import admissible_candidates

ROT = icosahedral_rotations()
TABLE = cayley_table()
TINY = dict(num_centres=32, scales=(4, 8), backbone_widths=(8, 16), pose_hidden=8, recon_points=64,
            recon_hidden=(16,), part_widths=(8, 16), part_hidden=8)
CUES = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


def tiny(**kw):
    torch.manual_seed(0)
    return OPAlignNet(NetConfig.for_category("laptop", **{**TINY, **kw}))


def cloud(n=96, seed=0):
    gen = np.random.default_rng(seed)
    return (gen.normal(size=(n, 3)) * [0.6, 0.35, 0.2] + [0.2, 0.0, -0.1]).astype(np.float32)


def admissible_loop(R, cues, axes, cones):
    """The prior read off one candidate at a time."""
    B, A = R.shape[:2]
    ok = np.ones((B, A), bool)
    for b in range(B):
        for a in range(A):
            for row, cone in enumerate(cones):
                if cone is None or not np.any(cues[b, row]):
                    continue
                image = R[b, a] @ cues[b, row]
                ok[b, a] &= image @ axes[row] >= math.cos(math.radians(cone))
        if not ok[b].any():
            ok[b] = True
    return ok


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), up=st.sampled_from([None, 30.0, 60.0, 120.0]),
       view=st.sampled_from([None, 45.0, 90.0]), zero_view=st.booleans())
def test_admissible_set_matches_a_loop(seed, up, view, zero_view):
    gen = np.random.default_rng(seed)
    R = Rotation.random(2 * 60, random_state=gen).as_matrix().reshape(2, 60, 3, 3)
    cues = Rotation.random(2, random_state=gen).as_matrix() @ CUES.T
    cues = np.swapaxes(cues, 1, 2).copy()
    if zero_view:
        cues[1, 1] = 0.0
    axes = Rotation.random(1, random_state=gen).as_matrix()[0][:2]
    got = admissible_candidates(torch.from_numpy(R), torch.from_numpy(cues), torch.from_numpy(axes), (up, view))
    if up is None and view is None:
        assert got is None
        return
    np.testing.assert_array_equal(got.numpy(), admissible_loop(R, cues, axes, (up, view)))


def test_no_cues_admit_everything():
    R = torch.eye(3).expand(1, 60, 3, 3)
    assert admissible_candidates(R, None, torch.eye(3)[1:], (60.0, 90.0)) is None


# Off the anchors' own angles (an untrained network's candidates are the anchors, whose cue
# images sit exactly on cones of 60 or 90 degrees, where rounding decides).
@pytest.mark.parametrize("cones", [(63.0, 97.0), (None, 63.0)])
def test_selection_is_equivariant_when_points_and_cues_turn_together(cones):
    """Turning the cloud and its cues by a group element moves the chosen anchor along the
    left-regular permutation and keeps every label: the prior keeps the network equivariant."""
    net = tiny(up_cone_deg=cones[0], view_cone_deg=cones[1])
    x = cloud(seed=1)
    ref = net.predict(x, cues=CUES)
    for h in range(60):
        r = ROT[h]
        est = net.predict(x @ r.T.astype(np.float32), cues=CUES @ r.T)
        assert est.anchor == TABLE[h, ref.anchor], f"group element {h}"
        assert (est.labels == ref.labels).all()


def test_the_prior_restricts_the_chosen_anchor():
    """With cones, every chosen motion brings the cues into them; without, some do not."""
    net, free = tiny(up_cone_deg=60.0, view_cone_deg=90.0), tiny()
    outside = 0
    for h in range(60):
        cues = CUES @ ROT[h].T
        x = torch.from_numpy(cloud(seed=h) @ ROT[h].T.astype(np.float32))[None]
        R = net(x, cues=torch.from_numpy(cues).float()[None]).R_canon_cam[0].detach().numpy()
        assert (R @ cues[0]) @ [0, 1, 0] >= 0.5 - 1e-5 and (R @ cues[1]) @ [0, 0, 1] >= -1e-5
        R_free = free(x).R_canon_cam[0].detach().numpy()
        outside += (R_free @ cues[0])[1] < 0.5 or (R_free @ cues[1])[2] < 0
    assert outside > 0


def test_cone_axes_follow_the_mean_image_in_training_only():
    net = tiny(up_cone_deg=60.0, view_cone_deg=90.0, cue_momentum=0.5)
    x = torch.from_numpy(np.stack([cloud(seed=s) for s in range(4)]))
    cues = torch.from_numpy(np.stack([CUES] * 4)).float()
    net.eval()
    out = net(x, cues=cues)
    torch.testing.assert_close(net.cue_axes, torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))
    net.train()
    out = net(x, cues=cues)
    images = torch.nn.functional.normalize(torch.einsum("bij,cj->bci", out.R_canon_cam.detach(), cues[0]), dim=-1)
    expected = torch.nn.functional.normalize(0.5 * torch.eye(3)[1:] + 0.5 * images.mean(0), dim=-1)
    torch.testing.assert_close(net.cue_axes, expected)


def test_a_model_saved_without_cue_axes_loads():
    net = tiny()
    state = {k: v for k, v in net.state_dict().items() if k != "cue_axes"}
    other = tiny()
    other.load_state_dict(state)
    torch.testing.assert_close(other.cue_axes, net.cue_axes)
