"""Rotation-lifted local point network over the 60 icosahedral anchors (OP-Align sec. 3.2).

Frames: input points are rows in any frame (the scan's, normalised); features are indexed by
the anchors A = 60 of :func:`opalign.kernels.group.icosahedral_rotations`. Anchor a looks at
the centred cloud through the hypothesis "the object is rotated by R_a": it sees the points
``R_a^T (x - mean)``, i.e. the rows ``(X - mean) @ R_a``. Every anchor runs the SAME network.

Exact equivariance, the property the tests check for all 60 group elements h: with
``T = cayley_table()`` (R[T[h, i]] = R[h] @ R[i]) and any translation t,

    F(X @ R_h.T + t)[:, T[h, i]] == F(X)[:, i]      for every anchor i,

i.e. rotating the input by R_h moves what anchor i saw to anchor pi_h(i) = T[h, i]
(``anchor_permutation(h)``, the left-regular permutation). It holds because anchor T[h, i]
of the rotated cloud sees ``(R_h R_i)^T R_h x = R_i^T x``, and because nothing else depends on
the frame: the centre subset (farthest-point sampling) and the neighbourhood graph (k nearest
neighbours) depend only on distances, so they are computed once per cloud, and the
normalisation layers pool their statistics over batch, points AND anchors alike.

Local geometry without per-anchor neighbour gathers: around each of M centres the K nearest
points give, at a few neighbourhood sizes, the mean offset (a vector) and the second moment of
the offsets (a 3x3 tensor), both in the input frame. An anchor sees them as ``R_a^T v`` and
``R_a^T C R_a``; since the first layer is linear in them, its per-anchor weights fold into one
(D_in, A * C) matrix: ``(R_a^T v) . w = v . (R_a w)`` and ``vec(R_a^T C R_a) . w =
vec(C) . ((R_a kron R_a) w)``. One GEMM lifts every centre to all 60 anchors; the rest is a
per-point MLP, a max over points, and a group convolution over the anchors (weights per
neighbour R_i R_k, k among the identity and the 12 rotations by 72 degrees, which commutes with
the left action).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import torch
from torch import nn

from ..errors import BadInputError, ShapeError
from ..kernels.group import GROUP_ORDER, cayley_table, icosahedral_rotations
from ..kernels.nn import farthest_point_sample

# Neighbours of the identity in the group convolution: rotations by at most this angle.
_GROUP_CONV_ANGLE = math.radians(73.0)
# Keeps the local radius of a neighbourhood of duplicated points away from zero.
_RADIUS_EPS = 1e-6


class LiftedFeatures(NamedTuple):
    """What the backbone gives the heads.

    equivariant (B, A, D) float32: one feature column per anchor (module docstring property).
    invariant (B, D) float32: max over anchors, unchanged by any rotation and translation.
    centroid (B, 3) float32: the mean of the input points (the lifted frame's origin).
    centre_idx (B, M) int64: the points the network looked at (farthest-point samples).
    """

    equivariant: torch.Tensor
    invariant: torch.Tensor
    centroid: torch.Tensor
    centre_idx: torch.Tensor


def farthest_centres(points: torch.Tensor, count: int) -> torch.Tensor:
    """(B, M) int64 farthest-point samples of each cloud of points (B, N, 3), M = min(count, N).

    Deterministic (the first point starts every cloud) and rotation invariant: it reads only
    distances.
    """
    pts = points.detach().cpu().numpy()
    m = min(int(count), pts.shape[1])
    idx = np.stack([farthest_point_sample(cloud, m, 0) for cloud in pts])
    return torch.from_numpy(idx).to(points.device)


def neighbour_index(points: torch.Tensor, centre_idx: torch.Tensor, k: int) -> torch.Tensor:
    """(B, M, K) int64: the k nearest other points of each centre, nearest first (no grad).

    points (B, N, 3); centre_idx (B, M) int64 into them; K = min(k, N - 1). Only the M centres
    query (M x N distances, not the N x N of a full k-NN graph); distances are computed
    directly, not through the |a|^2 + |b|^2 - 2 a.b expansion whose cancellation would let the
    neighbour order change under a rotation.
    """
    k = min(int(k), points.shape[1] - 1)
    with torch.no_grad():
        centres = torch.gather(points, 1, centre_idx[..., None].expand(-1, -1, 3))
        dist = torch.cdist(centres, points, compute_mode="donot_use_mm_for_euclid_dist")
        dist.scatter_(2, centre_idx[..., None], float("inf"))  # a centre is not its own neighbour
        if dist.device.type != "cpu":
            return dist.topk(k, dim=-1, largest=False, sorted=True).indices
        # On a CPU, a partial selection and a sort of the k selected take half topk's time
        # (0.7 against 1.4 ms for 128 centres of 1024 points, one thread).
        d = dist.numpy()
        selected = np.argpartition(d, k - 1, axis=-1)[..., :k]
        order = np.argsort(np.take_along_axis(d, selected, axis=-1), axis=-1, kind="stable")
        return torch.from_numpy(np.take_along_axis(selected, order, axis=-1))


def local_descriptors(points_c: torch.Tensor, centre_idx: torch.Tensor, neighbour_idx: torch.Tensor,
                      scales: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Rotation-covariant descriptors of each centre's neighbourhood, in the input frame.

    points_c (B, N, 3) centred points; centre_idx (B, M) int64; neighbour_idx (B, M, K) int64
    nearest first; scales: neighbourhood sizes 1 <= k_s <= K, increasing.
    Returns, with S = len(scales):

    - vectors (B, M, 1 + S, 3): the centre's position, then per scale the mean offset of its
      k_s nearest neighbours divided by the local radius rho_s;
    - tensors (B, M, S, 3, 3): per scale the second moment mean(e e^T) of the offsets e,
      divided by rho_s^2 (so its trace is 1);
    - scalars (B, M, 1 + S): |position|, then each rho_s = sqrt(trace of the raw moment).

    Under x -> R x the vectors become R v, the tensors R C R^T, the scalars stay.
    """
    batch, m = centre_idx.shape
    k_max = neighbour_idx.shape[-1]
    centres = torch.gather(points_c, 1, centre_idx[..., None].expand(-1, -1, 3))  # (B, M, 3)
    flat = neighbour_idx.reshape(batch, m * k_max, 1).expand(-1, -1, 3)
    offsets = torch.gather(points_c, 1, flat).reshape(batch, m, k_max, 3) - centres[:, :, None]
    first = torch.cumsum(offsets, dim=2)  # (B, M, K, 3)
    second = torch.cumsum(offsets[..., :, None] * offsets[..., None, :], dim=2)  # (B, M, K, 3, 3)
    vectors, tensors, scalars = [centres], [], [centres.norm(dim=-1)]
    for k in scales:
        mean = first[:, :, k - 1] / k
        moment = second[:, :, k - 1] / k
        radius_sq = torch.diagonal(moment, dim1=-2, dim2=-1).sum(-1) + _RADIUS_EPS**2
        radius = radius_sq.sqrt()
        vectors.append(mean / radius[..., None])
        tensors.append(moment / radius_sq[..., None, None])
        scalars.append(radius)
    return torch.stack(vectors, 2), torch.stack(tensors, 2), torch.stack(scalars, 2)


class LiftedLinear(nn.Module):
    """The first layer: one linear map of vector, tensor and scalar inputs, seen from each anchor.

    Weights per input kind are shared by all anchors; the anchor's rotation is folded into them
    (module docstring), so the layer costs one (B * M, D_in) x (D_in, A * C) product.
    """

    def __init__(self, num_vectors: int, num_tensors: int, num_scalars: int, out_channels: int):
        super().__init__()
        fan_in = 3 * num_vectors + 9 * num_tensors + num_scalars
        bound = 1.0 / math.sqrt(fan_in)
        self.w_vector = nn.Parameter(torch.empty(num_vectors, 3, out_channels).uniform_(-bound, bound))
        self.w_tensor = nn.Parameter(torch.empty(num_tensors, 9, out_channels).uniform_(-bound, bound))
        self.w_scalar = nn.Parameter(torch.empty(num_scalars, out_channels).uniform_(-bound, bound))
        self.bias = nn.Parameter(torch.zeros(out_channels))

    def folded_weight(self, rotations: torch.Tensor, rotations_kron: torch.Tensor) -> torch.Tensor:
        """(D_in, A, C): the per-anchor weights, rotations (A, 3, 3), their kron squares (A, 9, 9)."""
        count = rotations.shape[0]
        w_vec = torch.einsum("aij,vjc->viac", rotations, self.w_vector).flatten(0, 1)
        w_ten = torch.einsum("apq,sqc->spac", rotations_kron, self.w_tensor).flatten(0, 1)
        w_sca = self.w_scalar[:, None, :].expand(-1, count, -1)
        return torch.cat([w_vec, w_ten, w_sca], dim=0)

    def forward(self, vectors, tensors, scalars, rotations, rotations_kron) -> torch.Tensor:
        """vectors (B, M, V, 3), tensors (B, M, S, 3, 3), scalars (B, M, Q) -> (B, M, A, C)."""
        batch, m = vectors.shape[:2]
        inputs = torch.cat([vectors.flatten(2), tensors.flatten(2), scalars], dim=-1)
        weight = self.folded_weight(rotations, rotations_kron)
        out = inputs @ weight.flatten(1)  # (B, M, A * C)
        return out.view(batch, m, weight.shape[1], weight.shape[2]) + self.bias


class SharedNorm(nn.Module):
    """BatchNorm over the last axis whose statistics pool every other axis (batch, points and
    anchors alike), so that permuting anchors permutes the output exactly."""

    def __init__(self, channels: int):
        super().__init__()
        self.norm = nn.BatchNorm1d(channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.norm(x.reshape(-1, x.shape[-1])).view(x.shape)


class AnchorGroupConv(nn.Module):
    """Group convolution over anchors: out[a] = sum_k W_k f[T[a, n_k]], n_k the identity's
    neighbours. Indexing by right products R_a R_{n_k} commutes with the left action."""

    def __init__(self, channels: int, out_channels: int, neighbour_table: torch.Tensor):
        super().__init__()
        self.register_buffer("index", neighbour_table, persistent=False)  # (A, K_g)
        self.linear = nn.Linear(neighbour_table.shape[1] * channels, out_channels)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        """f (B, A, C) -> (B, A, C_out)."""
        return self.linear(f[:, self.index].flatten(2))


def group_conv_neighbours() -> np.ndarray:
    """(A, K_g) int64: T[a, n] for the group elements n within 72 degrees of the identity."""
    rot = icosahedral_rotations()
    angle = np.arccos(np.clip((np.trace(rot, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0))
    near = np.flatnonzero(angle <= _GROUP_CONV_ANGLE)
    return cayley_table()[:, near]


class LiftedLocalNet(nn.Module):
    """The equivariant backbone: local descriptors -> lifted MLP -> max over points -> group conv.

    num_centres: points the network looks at (farthest-point samples of the input);
    scales: neighbourhood sizes of the local descriptors (nearest points of the WHOLE input);
    widths: channels of the per-point layers (the last is the feature size D);
    group_conv: add a residual group convolution over anchor neighbourhoods.
    """

    def __init__(self, num_centres: int = 128, scales: tuple[int, ...] = (8, 24),
                 widths: tuple[int, ...] = (64, 128), group_conv: bool = True):
        super().__init__()
        if not widths or not scales or list(scales) != sorted(set(scales)) or min(scales) < 1:
            raise BadInputError("LiftedLocalNet: widths must be non-empty and scales increasing >= 1")
        self.num_centres = int(num_centres)
        self.scales = tuple(int(s) for s in scales)
        rot = torch.from_numpy(icosahedral_rotations()).float()
        self.register_buffer("rotations", rot, persistent=False)
        kron = torch.stack([torch.kron(r, r) for r in rot])
        self.register_buffer("rotations_kron", kron, persistent=False)
        s = len(self.scales)
        self.lift = LiftedLinear(1 + s, s, 1 + s, widths[0])
        self.norms = nn.ModuleList([SharedNorm(widths[0])])
        self.layers = nn.ModuleList()
        for c_in, c_out in zip(widths[:-1], widths[1:]):
            self.layers.append(nn.Linear(c_in, c_out))
            self.norms.append(SharedNorm(c_out))
        self.feature_dim = widths[-1]
        table = torch.from_numpy(group_conv_neighbours())
        self.group_conv = AnchorGroupConv(widths[-1], widths[-1], table) if group_conv else None

    def forward(self, points: torch.Tensor, centre_idx: torch.Tensor | None = None) -> LiftedFeatures:
        """points (B, N, 3) float32, N >= 2; centre_idx (B, M) int64 or None (farthest points).

        Pass centre_idx to choose the looked-at points yourself (e.g. random subsets while
        training); equivariance then holds for any choice that does not depend on the frame.
        """
        if points.ndim != 3 or points.shape[-1] != 3 or points.shape[1] < 2:
            raise ShapeError("points", "(B, N, 3) with N >= 2", tuple(points.shape))
        centroid = points.mean(dim=1)
        points_c = points - centroid[:, None]
        if centre_idx is None:
            centre_idx = farthest_centres(points_c, self.num_centres)
        neighbours = neighbour_index(points_c, centre_idx, self.scales[-1])
        scales = tuple(min(k, neighbours.shape[-1]) for k in self.scales)
        vectors, tensors, scalars = local_descriptors(points_c, centre_idx, neighbours, scales)
        h = self.lift(vectors, tensors, scalars, self.rotations, self.rotations_kron)  # (B, M, A, C)
        for layer, norm in zip(self.layers, self.norms[:-1]):
            h = layer(torch.relu(norm(h)))
        # relu and a positive-scale norm commute with the max over points; pooling first keeps
        # the norm and relu off the largest tensor (the step is memory-bound on a CPU). amax,
        # not max: max also finds the indices, which made it 5x slower here (1.6 ms vs 0.3).
        f = torch.relu(self.norms[-1](h.amax(dim=1)))  # (B, A, D)
        if self.group_conv is not None:
            f = f + torch.relu(self.group_conv(f))
        return LiftedFeatures(f, f.amax(dim=1), centroid, centre_idx)


__all__ = [
    "GROUP_ORDER",
    "AnchorGroupConv",
    "LiftedFeatures",
    "LiftedLinear",
    "LiftedLocalNet",
    "SharedNorm",
    "farthest_centres",
    "group_conv_neighbours",
    "local_descriptors",
    "neighbour_index",
]
