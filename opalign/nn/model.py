"""OPAlignNet: the whole OP-Align network, for training (``forward``) and for prediction (``predict``, ``predict_batch``).

Frames. Input points are rows in the normalised scan frame (the Method plugin centres and scales
the scan; this module never sees metres). The network's own canonical frame is the
reconstruction frame of Y: the object-level motion is ``q = R_canon_cam (x - centroid) +
t_canon`` and the object-aligned input is X_o = its image of X. Calibration (evaluation issue)
later maps the reconstruction frame's parts to the category's canonical frame; everything here
is uncalibrated.

Pipeline (sec. 3.2 - 3.3): backbone over the 60 anchors -> PoseHead candidates (one motion per
anchor) and ReconHead Y -> anchor selection, the argmin over the 60 candidates of the one-
directional chamfer distance from the moved centres (the backbone's farthest-point samples of
the input) to Y (Numba branch-and-bound kernel; an index, so no gradient flows through the
choice; gradients reach the chosen candidate's residual and translation) -> PartNet with shared
weights on X_o and Y -> eq. 5 slot motions and aligned clouds Z -> the part-alignment cost of
every valid assignment sigma, the argmin per sample (again no gradient through the choice).

While training, every forward adds its chosen assignments to ``assignment_counts`` (a buffer,
saved with the weights, like BatchNorm's running statistics); ``predict`` uses the most chosen
assignment once there is one, and searches otherwise.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from ..categories import Category, get_category
from ..errors import BadInputError, ShapeError, check_fields
from ..ops import select_anchor
from .alignment import (
    SlotMotions,
    aligned_clouds,
    assignment_costs,
    part_poses,
    slot_motions,
    slot_terms,
    slot_weights,
    valid_assignments,
)
from .backbone import LiftedLocalNet
from .heads import AnchorPoses, PartNet, PartOutput, PoseHead, ReconHead


@dataclass(frozen=True)
class NetConfig:
    """Sizes and bounds of the network. Angles in degrees, lengths in normalised units.

    joints: (parent, child) labels per joint; joint_types: "revolute"/"prismatic" per joint.
    num_centres, scales, backbone_widths, group_conv: see LiftedLocalNet.
    residual_max_deg: bound of the per-anchor residual rotation (>= 45 covers an anchor cell).
    recon_points: M, the points of Y. recon_stretch: ReconHead's bound of the per-instance
    log-stretch of Y_base (0: off, the paper's Y = Y_base + offset). part_*: PartNet sizes;
    part_centre_logits: PartNet's centre_logits (off in the paper).
    revolute_bound_deg / prismatic_bound: |state| bounds per side of a joint.
    part_alpha_x / part_alpha_y: DCD sharpness (squared distances) of the part-alignment cost,
    Z -> Y and Y -> Z, which both the assignment search and L_p use (the paper's 30 / 120);
    part_reverse_weight: factor of its Y -> Z direction (1 in the paper, 1/4 in the authors'
    code).
    up_cone_deg / view_cone_deg: the sensor-cue prior of the anchor selection (None: off, as in
    the paper). A candidate motion is admissible only where it brings the camera's up axis
    within ``up_cone_deg`` of the network's up axis, and the direction to the camera within
    ``view_cone_deg`` of its view axis (:mod:`opalign.data.cues`). The argmin runs over the
    admissible candidates, so the chamfer cost chooses among a shape's symmetric turns only
    those the camera could have seen. The two axes start at the reconstruction frame's +y and
    +z and follow the mean image of the cues over training (``cue_momentum``, a running
    statistic like BatchNorm's), so that the cones centre on the views training saw.
    """

    num_parts: int
    joints: tuple[tuple[int, int], ...]
    joint_types: tuple[str, ...]
    num_centres: int = 128
    scales: tuple[int, ...] = (8, 24)
    backbone_widths: tuple[int, ...] = (64, 128)
    group_conv: bool = True
    pose_hidden: int = 64
    residual_max_deg: float = 60.0
    recon_points: int = 1024
    recon_hidden: tuple[int, ...] = (256, 256)
    recon_stretch: float = 0.0
    part_widths: tuple[int, ...] = (64, 128)
    part_hidden: int = 64
    part_centre_logits: bool = False
    revolute_bound_deg: float = 60.0
    prismatic_bound: float = 0.5
    part_alpha_x: float = 30.0
    part_alpha_y: float = 120.0
    part_reverse_weight: float = 1.0
    up_cone_deg: float | None = None
    view_cone_deg: float | None = None
    cue_momentum: float = 0.98

    @classmethod
    def for_category(cls, category: Category | str, **overrides) -> "NetConfig":
        """The default network of a category (SPEC section 1 table), fields overridable."""
        cat = get_category(category) if isinstance(category, str) else category
        base = cls(
            num_parts=cat.num_parts,
            joints=tuple((j.parent, j.child) for j in cat.joints),
            joint_types=cat.joint_types,
        )
        return base.replace(**overrides)

    def replace(self, **overrides) -> "NetConfig":
        check_fields(type(self), overrides, "NetConfig")
        return dataclasses.replace(self, **overrides)

    def to_dict(self) -> dict:
        """Plain types (lists for tuples), for a checkpoint."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "NetConfig":
        """Inverse of to_dict (lists back to tuples)."""
        check_fields(cls, data, "NetConfig")
        fixed = {}
        for key, value in data.items():
            if key == "joints":
                value = tuple(tuple(int(v) for v in pair) for pair in value)
            elif isinstance(value, list):
                value = tuple(value)
            fixed[key] = value
        return cls(**fixed)


@dataclass
class OPAlignOutput:
    """Everything the losses need from one forward pass (B clouds of N points).

    points (B, N, 3): the input; centroid (B, 3); centre_idx (B, M_c) the backbone's points.
    candidates: per-anchor motions (B, A, ...), see heads.AnchorPoses.
    anchor_costs (B, A): one-way chamfer of each candidate's moved centres to Y (no grad;
    pruned candidates hold lower bounds above the best); anchor (B,) int64 the argmin.
    R_canon_cam (B, 3, 3), t_canon (B, 3): the chosen candidate (with grad).
    points_obj (B, N, 3): X_o = (points - centroid) @ R_canon_cam^T + t_canon.
    recon (B, M, 3): Y; recon_offset (B, M, 3) = Y minus the (stretched) template; template
    (M, 3) = Y_base.
    part_x / part_y: PartNet on X_o / on Y.
    motions: slot motions (B, J, 2, ...); aligned (B, J, 2, N, 3): Z of eq. 5.
    slot_x (B, J, 2, N), slot_y (B, J, 2, M): per-point DCD terms Z -> Y and Y -> Z, or None
    when the assignment was fixed (predict) and they were not needed.
    assignments (S, J, 2) int64: the valid sigma; assignment_cost (B, S) (with grad) or None;
    assignment (B,) int64: the chosen sigma per cloud (index into assignments).
    """

    points: torch.Tensor
    centroid: torch.Tensor
    centre_idx: torch.Tensor
    candidates: AnchorPoses
    anchor_costs: torch.Tensor
    anchor: torch.Tensor
    R_canon_cam: torch.Tensor
    t_canon: torch.Tensor
    points_obj: torch.Tensor
    recon: torch.Tensor
    recon_offset: torch.Tensor
    template: torch.Tensor
    part_x: PartOutput
    part_y: PartOutput
    motions: SlotMotions
    aligned: torch.Tensor
    assignments: torch.Tensor
    assignment: torch.Tensor
    slot_x: torch.Tensor | None = None
    slot_y: torch.Tensor | None = None
    assignment_cost: torch.Tensor | None = None


@dataclass
class PartLevelEstimate:
    """What ``predict`` found in one cloud, in the INPUT frame (uncalibrated: the parts' rest
    frame is the reconstruction's). x = R q + t throughout; float64 unless said otherwise.

    R_cam_canon (3, 3), t_cam_canon (3,): object pose, reconstruction frame -> input frame.
    R_cam_part (P, 3, 3), t_cam_part (P, 3): per part, reconstruction frame -> input frame.
    joint_parent / joint_child (J,) int64: the part labels on each joint's sides (sigma).
    pivots (J, 3), directions (J, 3) unit: joint axes in the input frame.
    states (J,): child relative to parent, about ``directions``, MINUS the same in Y (radians
    or normalised length); calibration adds Y's own state.
    labels (N,) int64 argmax segmentation; seg (N, P) float32 probabilities.
    recon (M, 3) float32: Y in the reconstruction frame; recon_labels (M,) int64 its argmax
    segmentation. anchor: chosen anchor; assignment (J, 2) int64: the sigma used.
    """

    R_cam_canon: np.ndarray
    t_cam_canon: np.ndarray
    R_cam_part: np.ndarray
    t_cam_part: np.ndarray
    joint_parent: np.ndarray
    joint_child: np.ndarray
    pivots: np.ndarray
    directions: np.ndarray
    states: np.ndarray
    labels: np.ndarray
    seg: np.ndarray
    recon: np.ndarray
    anchor: int
    assignment: np.ndarray
    recon_labels: np.ndarray | None = None


def admissible_candidates(R_canon_cam: torch.Tensor, cues: torch.Tensor | None, axes: torch.Tensor,
                          cones_deg: tuple[float | None, float | None]) -> torch.Tensor | None:
    """(B, A) bool: the candidates the sensor-cue prior admits (NetConfig.up_cone_deg), or None
    where it admits every candidate (no cues, or both cones off).

    R_canon_cam (B, A, 3, 3) the candidates' rotations; cues (B, 2, 3) the camera's up and the
    direction to the camera in the input frame (:func:`opalign.data.cues.sensor_cues`, rotated
    with the points); axes (2, 3) unit: the cones' axes in the reconstruction frame; cones_deg:
    the up and view cones' half-angles (None: that cone is off). A zero cue admits everything.
    A cloud none of whose candidates is admitted keeps them all (the anchors cover SO(3), so
    that only happens to a cue far from anything seen in training).
    """
    if cues is None or all(cone is None for cone in cones_deg):
        return None
    ok = torch.ones(R_canon_cam.shape[:2], dtype=torch.bool, device=R_canon_cam.device)
    for row, cone in enumerate(cones_deg):
        if cone is None:
            continue
        cue = cues[:, row].to(R_canon_cam.dtype)  # (B, 3)
        images = torch.einsum("baij,bj->bai", R_canon_cam, cue)  # (B, A, 3)
        given = (cue.abs().sum(dim=-1) > 0)[:, None]
        ok &= ~given | (images @ axes[row].to(images.dtype) >= math.cos(math.radians(cone)))
    return ok | ~ok.any(dim=1, keepdim=True)


def _choose_candidates(points_c: torch.Tensor, recon: torch.Tensor, candidates: AnchorPoses,
                       admissible: torch.Tensor | None = None):
    """(costs (B, A), best (B,)) of the per-cloud candidate motions against Y (no grad).

    Candidates differ per cloud (their residuals do), so the kernel, which shares rotations
    across a batch, runs once per cloud. admissible (B, A) bool or None: candidates left out
    get an infinite cost.
    """
    costs, best = [], []
    with torch.no_grad():
        for b in range(points_c.shape[0]):
            R_b, t_b = candidates.R_canon_cam[b].detach(), candidates.t_canon[b:b + 1].detach()
            keep = None if admissible is None else torch.nonzero(admissible[b]).flatten().cpu()
            if keep is not None and keep.numel() < R_b.shape[0]:
                choice = select_anchor(points_c[b:b + 1], recon[b:b + 1].detach(), R_b[keep], t_b[:, keep])
                full = torch.full((1, R_b.shape[0]), math.inf, dtype=choice.costs.dtype)
                full[:, keep] = choice.costs
                costs.append(full)
                best.append(keep[choice.best])
                continue
            choice = select_anchor(points_c[b:b + 1], recon[b:b + 1].detach(), R_b, t_b)
            costs.append(choice.costs)
            best.append(choice.best)
    return torch.cat(costs).to(points_c.device), torch.cat(best).to(points_c.device)


class OPAlignNet(nn.Module):
    """The OP-Align network for one category (see the module docstring)."""

    def __init__(self, config: NetConfig):
        super().__init__()
        if config.num_parts != len(config.joints) + 1 or len(config.joints) != len(config.joint_types):
            raise BadInputError("NetConfig: a kinematic tree needs num_parts = joints + 1, one type each")
        if config.residual_max_deg < 45.0:
            raise BadInputError(
                f"NetConfig: residual_max_deg = {config.residual_max_deg} cannot cover an anchor cell (>= 45)"
            )
        self.config = config
        self.backbone = LiftedLocalNet(config.num_centres, config.scales, config.backbone_widths,
                                       config.group_conv)
        dim = self.backbone.feature_dim
        self.pose_head = PoseHead(dim, config.pose_hidden, math.radians(config.residual_max_deg))
        self.recon_head = ReconHead(dim, config.recon_points, config.recon_hidden,
                                    stretch=config.recon_stretch)
        self.part_net = PartNet(config.num_parts, config.joint_types, config.part_widths,
                                config.part_hidden, math.radians(config.revolute_bound_deg),
                                config.prismatic_bound, config.part_centre_logits)
        sigma = torch.from_numpy(valid_assignments(config.joints, config.num_parts))
        self.register_buffer("assignments", sigma, persistent=False)
        self.register_buffer("slot_weights", slot_weights(sigma, config.num_parts), persistent=False)
        self.register_buffer("assignment_counts", torch.zeros(sigma.shape[0], dtype=torch.int64))
        self.register_buffer("cue_axes", torch.tensor([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]))

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        # A model saved before the sensor-cue prior has no cue axes: it keeps the starting ones,
        # which its config (no cones) never reads.
        if "cue_axes" not in state_dict:
            state_dict = {**state_dict, "cue_axes": self.cue_axes.detach().clone()}
        return super().load_state_dict(state_dict, strict=strict, assign=assign)

    def _prior_on(self) -> bool:
        return self.config.up_cone_deg is not None or self.config.view_cone_deg is not None

    @torch.no_grad()
    def _follow_cues(self, R_o: torch.Tensor, cues: torch.Tensor) -> None:
        """Move the cones' axes towards the mean image of the batch's cues (momentum)."""
        images = torch.einsum("bij,bcj->bci", R_o.detach(), cues.to(R_o.dtype))  # (B, 2, 3)
        for row in range(2):
            given = images[:, row].abs().sum(dim=-1) > 0
            if not bool(given.any()):
                continue
            mean = torch.nn.functional.normalize(images[given, row], dim=-1).mean(dim=0)
            m = self.config.cue_momentum
            self.cue_axes[row] = torch.nn.functional.normalize(m * self.cue_axes[row] + (1 - m) * mean, dim=0)

    @torch.no_grad()
    def init_template_(self, points: torch.Tensor) -> None:
        """Set Y_base from a cloud (K, 3) in the normalised frame (see ReconHead)."""
        self.recon_head.init_template_(torch.as_tensor(points, dtype=torch.float32))

    def fixed_assignment(self) -> int | None:
        """The assignment chosen most often while training, or None before any training."""
        if int(self.assignment_counts.sum()) == 0:
            return None
        return int(self.assignment_counts.argmax())

    def forward(self, points: torch.Tensor, centre_idx: torch.Tensor | None = None,
                assignment: int | None = None, cues: torch.Tensor | None = None) -> OPAlignOutput:
        """points (B, N, 3) float32 (normalised frame), N >= 2.

        cues (B, 2, 3) or None: each cloud's sensor cues in its frame (camera up, direction to
        the camera; :mod:`opalign.data.cues`), read by the anchor selection's prior where the
        config has one (NetConfig.up_cone_deg).

        centre_idx (B, M_c) int64: the backbone's points, or None for farthest-point samples.
        assignment: an index into ``assignments`` to use for every cloud (skips the search and
        its per-point terms), or None to search (training always searches and counts).
        """
        if not isinstance(points, torch.Tensor) or points.ndim != 3 or points.shape[-1] != 3:
            raise ShapeError("points", "(B, N, 3) torch.Tensor", tuple(getattr(points, "shape", ())))
        feats = self.backbone(points, centre_idx)
        candidates = self.pose_head(feats.equivariant, self.backbone.rotations)
        recon, offset = self.recon_head(feats.invariant)
        points_c = points - feats.centroid[:, None]
        # The selection reads the backbone's centres only: spread out by farthest-point sampling
        # they rank the candidates like the whole cloud does, at a fraction of the cost.
        centres_c = torch.gather(points_c, 1, feats.centre_idx[..., None].expand(-1, -1, 3))
        admissible = admissible_candidates(candidates.R_canon_cam, cues, self.cue_axes,
                                           (self.config.up_cone_deg, self.config.view_cone_deg))
        costs, best = _choose_candidates(centres_c, recon, candidates, admissible)
        rows = torch.arange(points.shape[0], device=points.device)
        R_o = candidates.R_canon_cam[rows, best]
        t_o = candidates.t_canon[rows, best]
        if self.training and cues is not None and self._prior_on():
            self._follow_cues(R_o, cues)
        points_obj = points_c @ R_o.transpose(-1, -2) + t_o[:, None]
        part_x, part_y = self.part_net(points_obj), self.part_net(recon)
        motions = slot_motions(part_x.pivots, part_x.directions, part_x.states,
                               part_y.pivots, part_y.directions, part_y.states, self.config.joint_types)
        aligned = aligned_clouds(points_obj, motions)
        slot_x = slot_y = cost = None
        if assignment is None or self.training:
            slot_x, slot_y = slot_terms(aligned, recon, self.config.part_alpha_x, self.config.part_alpha_y)
            cost = assignment_costs(slot_x, slot_y, part_x.seg, part_y.seg, self.assignments,
                                    self.config.part_reverse_weight, self.slot_weights)
            chosen = cost.detach().argmin(dim=1)
            if self.training:
                self.assignment_counts += torch.bincount(chosen, minlength=self.assignments.shape[0]).to(
                    self.assignment_counts.device)
        else:
            chosen = torch.full((points.shape[0],), int(assignment), dtype=torch.int64, device=points.device)
        return OPAlignOutput(
            points=points, centroid=feats.centroid, centre_idx=feats.centre_idx,
            candidates=candidates, anchor_costs=costs, anchor=best, R_canon_cam=R_o, t_canon=t_o,
            points_obj=points_obj, recon=recon, recon_offset=offset,
            template=self.recon_head.template, part_x=part_x, part_y=part_y, motions=motions,
            aligned=aligned, assignments=self.assignments, assignment=chosen, slot_x=slot_x,
            slot_y=slot_y, assignment_cost=cost,
        )

    def predict(self, points, cues=None) -> PartLevelEstimate:
        """One cloud: points (N, 3) in the normalised frame (array-like), N >= 2; cues (2, 3)
        its sensor cues (:func:`opalign.data.cues.sensor_cues`) or None. See :meth:`predict_batch`."""
        pts = np.asarray(points, dtype=np.float32)
        if pts.ndim != 2:
            raise ShapeError("points", "(N, 3) with N >= 2", pts.shape)
        return self.predict_batch(pts[None], None if cues is None else np.asarray(cues)[None])[0]

    @torch.no_grad()
    def predict_batch(self, points, cues=None) -> list[PartLevelEstimate]:
        """Clouds of one size in one forward pass: points (B, N, 3) in their normalised frames
        (array-like), N >= 2; cues (B, 2, 3) their sensor cues or None. One estimate per cloud,
        each as the cloud alone would get it: eval mode computes nothing across the batch.

        Deterministic: eval mode (running normalisation statistics), farthest-point centres,
        the most-trained assignment (or the search before any training). The module's
        training flag is restored afterwards.
        """
        pts = torch.as_tensor(np.asarray(points, dtype=np.float32))
        if pts.ndim != 3 or pts.shape[-1] != 3 or pts.shape[1] < 2:
            raise ShapeError("points", "(B, N, 3) with N >= 2", tuple(pts.shape))
        if not torch.isfinite(pts).all():
            raise BadInputError("points contain NaN or infinite values")
        was_training = self.training
        self.eval()
        try:
            cue = None if cues is None else torch.as_tensor(np.asarray(cues, dtype=np.float32))
            out = self(pts.to(self.assignments.device), assignment=self.fixed_assignment(),
                       cues=None if cue is None else cue.to(self.assignments.device))
        finally:
            self.train(was_training)
        return [_estimate(out, self.config, b) for b in range(pts.shape[0])]


def _estimate(out: OPAlignOutput, config: NetConfig, b: int) -> PartLevelEstimate:
    """The input-frame estimate of cloud ``b`` of a forward pass."""
    def np64(t: torch.Tensor) -> np.ndarray:
        return t[b].detach().cpu().double().numpy()

    sigma = out.assignments[out.assignment[b]].cpu().numpy()
    R_o, t_o, centroid = np64(out.R_canon_cam), np64(out.t_canon), np64(out.centroid)
    R_part, t_part = part_poses(R_o, t_o, centroid, np64(out.motions.R), np64(out.motions.t),
                                sigma, config.num_parts)
    px, py = out.part_x, out.part_y
    relative_x = np64(px.states)[:, 1] - np64(px.states)[:, 0]
    relative_y = np64(py.states)[:, 1] - np64(py.states)[:, 0]
    return PartLevelEstimate(
        R_cam_canon=R_o.T,
        t_cam_canon=centroid - R_o.T @ t_o,
        R_cam_part=R_part,
        t_cam_part=t_part,
        joint_parent=sigma[:, 0].copy(),
        joint_child=sigma[:, 1].copy(),
        pivots=(np64(px.pivots) - t_o) @ R_o + centroid,
        directions=np64(px.directions) @ R_o,
        states=relative_x - relative_y,
        labels=out.part_x.seg[b].argmax(dim=-1).cpu().numpy().astype(np.int64),
        seg=out.part_x.seg[b].detach().cpu().numpy(),
        recon=out.recon[b].detach().cpu().numpy(),
        anchor=int(out.anchor[b]),
        assignment=sigma,
        recon_labels=out.part_y.seg[b].argmax(dim=-1).cpu().numpy().astype(np.int64),
    )


__all__ = ["admissible_candidates", "NetConfig", "OPAlignNet", "OPAlignOutput", "PartLevelEstimate"]
