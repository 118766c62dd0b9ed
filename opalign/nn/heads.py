"""The heads of the OP-Align network (sec. 3.2 and 3.3): pose per anchor, reconstruction, parts.

Frames: the backbone's anchor a hypothesises that the object is rotated by R_a (see
:mod:`opalign.nn.backbone`). :class:`PoseHead` turns anchor a's features into a candidate
camera-to-reconstruction motion ``q = R_canon_cam (x - mean) + t_canon`` with
``R_canon_cam = Delta_a R_a^T``: first undo the anchor, then a residual rotation Delta_a
(expressed in the reconstruction frame, so that it depends on features only and keeps the
equivariance) bounded by ``max_angle``. The bound must cover an anchor's cell: a rotation lies
up to about 44.5 degrees from the nearest of the 60 anchors, so the default 60 degrees reaches
every rotation from its nearest anchor with room to spare (the reference implementation's 18
degrees leaves 90 % of rotations out of reach of any anchor).

:class:`ReconHead` maps the rotation-invariant feature to the canonical reconstruction
``Y = Y_base + offset``; Y_base (``template``) is learnable and shared by all instances. With
``stretch`` > 0 it also gives each instance a bounded symmetric stretch of Y_base about its mean,
``Y = mu + (Y_base - mu) A^T + offset`` with A = expm(S), S symmetric: the instance's proportions
are then free, while L_regS (on ``offset`` only) still pins the rest of its shape.

:class:`PartNet` is one PointNet run with the same weights on the object-aligned input X_o and
on Y (both in the reconstruction frame): per-point segmentation, and per joint a pivot, a unit
direction and two bounded joint states (one per side of the joint: parent, then child).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch
from torch import nn

from ..categories import PRISMATIC, REVOLUTE
from ..errors import BadInputError
from ..ops import rotvec_to_rotmat

# Inside the norm of a raw rotation vector: keeps tanh(r) / r and its gradient finite at 0.
_NORM_EPS_SQ = 1e-12
_DIRECTION_EPS_SQ = 1e-12
# Entry (i, j) of a symmetric 3x3 matrix in its upper triangle (xx, yy, zz, xy, xz, yz).
_SYMMETRIC_INDEX = torch.tensor([[0, 3, 4], [3, 1, 5], [4, 5, 2]])


def bounded_rotvec(raw: torch.Tensor, max_angle: float) -> torch.Tensor:
    """(..., 3) rotation vectors of angle max_angle * tanh(|raw|) along raw (..., 3).

    Smooth everywhere (about max_angle * raw near zero), angle strictly below max_angle.
    """
    r = torch.sqrt((raw**2).sum(dim=-1, keepdim=True) + _NORM_EPS_SQ)
    return raw * (max_angle * torch.tanh(r) / r)


def _mlp(sizes: tuple[int, ...], zero_last: bool = False) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (c_in, c_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(c_in, c_out))
        if i < len(sizes) - 2:
            layers.append(nn.ReLU())
    if zero_last:
        # Heads start at their neutral output (no residual, no offset, state 0).
        nn.init.zeros_(layers[-1].weight)
        nn.init.zeros_(layers[-1].bias)
    return nn.Sequential(*layers)


class AnchorPoses(NamedTuple):
    """Candidate motions, one per anchor: q = R_canon_cam (x - mean) + t_canon.

    R_canon_cam (B, A, 3, 3) proper rotations; t_canon (B, A, 3); residual (B, A, 3, 3) the
    bounded rotation Delta_a with R_canon_cam = Delta_a R_a^T.
    """

    R_canon_cam: torch.Tensor
    t_canon: torch.Tensor
    residual: torch.Tensor


class PoseHead(nn.Module):
    """Per-anchor pose: bounded residual rotation composed with the anchor, plus a translation.

    in_dim: feature size D; hidden: hidden width; max_angle: residual bound in radians.
    """

    def __init__(self, in_dim: int, hidden: int = 64, max_angle: float = math.radians(60.0)):
        super().__init__()
        if not 0.0 < max_angle <= math.pi:
            raise BadInputError(f"PoseHead: max_angle must be in (0, pi], got {max_angle}")
        self.max_angle = float(max_angle)
        self.mlp = _mlp((in_dim, hidden, 6), zero_last=True)

    def forward(self, features: torch.Tensor, anchors: torch.Tensor) -> AnchorPoses:
        """features (B, A, D); anchors (A, 3, 3) the group rotations R_a."""
        out = self.mlp(features)
        residual = rotvec_to_rotmat(bounded_rotvec(out[..., :3], self.max_angle))
        return AnchorPoses(residual @ anchors.transpose(-1, -2), out[..., 3:], residual)


class ReconHead(nn.Module):
    """Y (B, M, 3) = [stretched] Y_base + offset(f_inv); Y_base (M, 3) learnable.

    The template starts as a Gaussian blob of standard deviation ``template_std`` (mean radius
    about 0.5 for the default, like a normalised input); :meth:`init_template_` sets it from a
    cloud instead, e.g. a training scan, so that the anchor search has an asymmetric target from
    the first step.

    stretch: bound of each entry of the symmetric log-stretch S (0: no stretch, the paper's
    form). Why: with L_regS strong enough to keep one object frame, Y cannot follow an
    instance's proportions, and the part level then spends its two motions on fitting them
    (two halves of the object turned about a central line) instead of on the joint; a generated
    suitcase set of one instance segments at IoU 0.8 where 24 instances stay at 0.4
    (docs/diagnostics). A stretch changes proportions but cannot move one part against another.
    """

    def __init__(self, in_dim: int, num_points: int = 1024, hidden: tuple[int, ...] = (256, 256),
                 template_std: float = 0.32, stretch: float = 0.0):
        super().__init__()
        if not stretch >= 0.0:
            raise BadInputError(f"ReconHead: stretch must be >= 0, got {stretch}")
        self.num_points = int(num_points)
        self.stretch = float(stretch)
        self.template = nn.Parameter(torch.randn(self.num_points, 3) * template_std)
        extra = 6 if self.stretch > 0 else 0
        self.mlp = _mlp((in_dim, *hidden, 3 * self.num_points + extra), zero_last=True)

    @torch.no_grad()
    def init_template_(self, points: torch.Tensor) -> None:
        """Set Y_base from points (K, 3): resampled (with a fixed stride) to M points."""
        if points.ndim != 2 or points.shape[-1] != 3 or points.shape[0] < 1:
            raise BadInputError(f"init_template_: points must be (K, 3), got {tuple(points.shape)}")
        idx = torch.arange(self.num_points) * points.shape[0] // self.num_points
        self.template.copy_(points[idx].to(self.template))

    def stretch_matrices(self, raw: torch.Tensor) -> torch.Tensor:
        """(B, 3, 3) symmetric positive definite A = expm(S) from raw (B, 6): S's upper triangle
        (xx, yy, zz, xy, xz, yz), each entry bounded to +-stretch by tanh."""
        S = (self.stretch * torch.tanh(raw))[:, _SYMMETRIC_INDEX]
        return torch.linalg.matrix_exp(S)

    def forward(self, invariant: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """invariant (B, D) -> (Y (B, M, 3), offset (B, M, 3): Y minus the stretched template)."""
        out = self.mlp(invariant)
        offset = out[:, :3 * self.num_points].view(-1, self.num_points, 3)
        if self.stretch == 0:
            return self.template + offset, offset
        A = self.stretch_matrices(out[:, 3 * self.num_points:])
        mean = self.template.mean(dim=0)
        base = (self.template - mean) @ A.transpose(-1, -2) + mean
        return base + offset, offset


class PartOutput(NamedTuple):
    """PartNet on one cloud of N points (reconstruction frame), P parts, J joints.

    seg_logits (B, N, P); seg (B, N, P) softmax over parts (the soft segmentation W);
    pivots (B, J, 3); directions (B, J, 3) unit; states (B, J, 2) bounded, side 0 = the
    parent side, side 1 = the child side (radians for revolute, length for prismatic joints).
    """

    seg_logits: torch.Tensor
    seg: torch.Tensor
    pivots: torch.Tensor
    directions: torch.Tensor
    states: torch.Tensor


class PartNet(nn.Module):
    """A PointNet for segmentation and joints, shared by X_o and Y.

    num_parts P >= 2; joint_types: one of "revolute"/"prismatic" per joint; widths: per-point
    layers (the last, pooled over points, is the global feature); state_bounds: per joint type,
    |state| < bound (radians for revolute, length for prismatic; the reference's 120-degree
    range is +-60 degrees).

    centre_logits: subtract each cloud's mean segmentation logit (over its points) per part.
    This removes one degree of freedom, a per-cloud bias that moves every point towards the same
    part, and keeps the shape of any split (a small part still gets points far above the mean).
    In training, that bias is what the segmentation learns first whenever one slot aligns
    slightly better everywhere, and it collapses every cloud into one part
    (docs/dev/diagnostics/README.md); centred, the segmentation can only learn where slots differ.
    Off by default: the paper has no such step.
    """

    def __init__(self, num_parts: int, joint_types: tuple[str, ...], widths: tuple[int, ...] = (64, 128),
                 hidden: int = 64, revolute_bound: float = math.radians(60.0),
                 prismatic_bound: float = 0.5, centre_logits: bool = False):
        super().__init__()
        if num_parts < 2 or len(joint_types) < 1 or any(t not in (REVOLUTE, PRISMATIC) for t in joint_types):
            raise BadInputError(f"PartNet: need >= 2 parts and joint types in {(REVOLUTE, PRISMATIC)}")
        self.num_parts = int(num_parts)
        self.joint_types = tuple(joint_types)
        self.centre_logits = bool(centre_logits)
        bounds = [revolute_bound if t == REVOLUTE else prismatic_bound for t in joint_types]
        self.register_buffer("state_bounds", torch.tensor(bounds, dtype=torch.float32), persistent=False)
        self.point_mlp = _mlp((3, *widths))
        glob = widths[-1]
        # Segmentation = per-point features + a per-cloud bias from the global feature: the
        # global part costs once per cloud instead of once per point.
        self.seg_local = nn.Linear(glob, hidden)
        self.seg_global = nn.Linear(glob, hidden)
        self.seg_out = nn.Linear(hidden, self.num_parts)
        self.joint_mlp = _mlp((glob, hidden, 8 * len(joint_types)))

    def forward(self, points: torch.Tensor) -> PartOutput:
        """points (B, N, 3) in the reconstruction frame."""
        h = self.point_mlp(points)  # (B, N, C)
        glob = h.amax(dim=1)
        local = torch.relu(h)
        seg_hidden = torch.relu(self.seg_local(local) + self.seg_global(glob)[:, None])
        logits = self.seg_out(seg_hidden)
        if self.centre_logits:
            logits = logits - logits.mean(dim=1, keepdim=True)
        joint = self.joint_mlp(glob).view(points.shape[0], len(self.joint_types), 8)
        raw_dir = joint[..., 3:6]
        directions = raw_dir / torch.sqrt((raw_dir**2).sum(-1, keepdim=True) + _DIRECTION_EPS_SQ)
        states = self.state_bounds[:, None] * torch.tanh(joint[..., 6:8])
        return PartOutput(logits, torch.softmax(logits, dim=-1), joint[..., :3], directions, states)


__all__ = ["AnchorPoses", "PartNet", "PartOutput", "PoseHead", "ReconHead", "bounded_rotvec"]
