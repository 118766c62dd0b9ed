"""The losses of OP-Align (sec. 3.2 - 3.3), one function each, and their weighted total.

Every loss returns one value per cloud, shape (B,); :func:`total_loss` averages over the batch
and weights them. Names follow the paper: L_o, L_regS, L_regD (object level), L_p, L_regW,
L_regP, L_regA, L_regJ (part level); default weights are the paper's (10, 10, 100, 10, 10, 10,
10, 10). Points are in the reconstruction frame, normalised units (mean radius about 0.5).

Where the paper's text leaves a form open, the choice and its reason are in each docstring.
One deviation is measured (DESIGN.md, "The CPU budget"): DCD puts alpha on the SQUARED nearest
distance, 1 - exp(-alpha d^2), as the authors' code does; with alpha on the distance itself the
loss saturates at this scale (1 - e^(-30 * 0.05) = 0.78) and fell 5 % in 500 steps instead of
24 %. The part-level DCD sharpness lives in :class:`opalign.nn.NetConfig` (``part_alpha_x``,
``part_alpha_y``) because the assignment search of the forward pass uses the same cost.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import torch

from ..errors import BadInputError, check_fields
from ..nn.alignment import shared_slot_pairs
from ..nn.model import OPAlignOutput
from ..ops import dcd_one_way, density_regulariser, safe_sqrt

# Term names, in the paper's order; LossConfig has a weight w_<name> for each.
TERMS = ("o", "regS", "regD", "p", "regW", "regP", "regA", "regJ")


@dataclass(frozen=True)
class LossConfig:
    """Weights, switches and constants of the losses.

    w_<term>: the weight of L_<term> (paper defaults). off: names of terms left out (not even
    computed), e.g. ``("regS", "regD", "regW", "regJ")`` for the paper's Table 4 ablation.
    alpha_x / alpha_y: DCD sharpness of L_o from X_o to Y and from Y to X_o (the paper's
    alpha_L = 30, alpha_R = 120: the reverse direction starts from the complete Y, whose
    unobserved side has no input nearby, and the sharper alpha makes those points saturate
    instead of pulling). reverse_weight: factor of the Y -> X_o direction (1 in the paper; the
    authors' code uses alpha_x / alpha_y = 1/4). density_k: the k range of L_regD. beta: the
    least mean probability of a part in L_regW. pivot_k: neighbours of a pivot in L_regP.
    """

    w_o: float = 10.0
    w_regS: float = 10.0
    w_regD: float = 100.0
    w_p: float = 10.0
    w_regW: float = 10.0
    w_regP: float = 10.0
    w_regA: float = 10.0
    w_regJ: float = 10.0
    off: tuple[str, ...] = ()
    alpha_x: float = 30.0
    alpha_y: float = 120.0
    reverse_weight: float = 1.0
    density_k: tuple[int, int] = (2, 64)
    beta: float = 0.05
    pivot_k: int = 8

    def __post_init__(self):
        unknown = set(self.off) - set(TERMS)
        if unknown:
            raise BadInputError(f"LossConfig.off: unknown terms {sorted(unknown)}; known: {list(TERMS)}")

    def weight(self, term: str) -> float:
        """The weight of a term, 0 when it is switched off."""
        return 0.0 if term in self.off else float(getattr(self, f"w_{term}"))

    @classmethod
    def from_dict(cls, data: dict) -> "LossConfig":
        """From a training config's mapping (lists become tuples); unknown keys are an error."""
        check_fields(cls, data, "LossConfig")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


def object_alignment_loss(points_obj: torch.Tensor, recon: torch.Tensor, alpha_x: float = 30.0,
                          alpha_y: float = 120.0, reverse_weight: float = 1.0) -> torch.Tensor:
    """L_o (B,): DCD(X_o -> Y) + reverse_weight * DCD(Y -> X_o) (sec. 3.2).

    points_obj (B, N, 3) the object-aligned input; recon (B, M, 3) Y. Each direction is the mean
    over its points of 1 - exp(-alpha d^2), d the distance to the nearest point of the other.
    """
    forward = dcd_one_way(points_obj, recon, alpha_x)
    return forward + reverse_weight * dcd_one_way(recon, points_obj, alpha_y)


def shape_variance_loss(recon_offset: torch.Tensor) -> torch.Tensor:
    """L_regS (B,): mean over Y's points of |Y - Y_base| (Euclidean), recon_offset (B, M, 3).

    The plain distance (not squared): small instance-specific deviations stay cheap relative to
    a squared penalty's, large ones are not forgiven as by the saturating form of the authors'
    code. Its gradient is 0 (not NaN) where a point sits exactly on the template.
    """
    return safe_sqrt((recon_offset**2).sum(dim=-1)).mean(dim=-1)


def density_loss(recon: torch.Tensor, k_min: int = 2, k_max: int = 64) -> torch.Tensor:
    """L_regD (B,): variance over Y's points of the k-th neighbour distance, mean over k.

    recon (B, M, 3), M >= k_max; k counts a point as its own first neighbour
    (:func:`opalign.ops.density_regulariser`).
    """
    return density_regulariser(recon, k_min, k_max)


def part_alignment_loss(assignment_cost: torch.Tensor, assignment: torch.Tensor) -> torch.Tensor:
    """L_p (B,): the part-alignment cost of the chosen assignment (sec. 3.3).

    assignment_cost (B, S) from the forward pass (:func:`opalign.nn.assignment_costs`: per slot,
    the segmentation-weighted DCD of Z -> Y and Y -> Z, divided by the part's sharing count);
    assignment (B,) int64 the argmin per cloud (no gradient through the choice).
    """
    return assignment_cost.gather(1, assignment[:, None].to(assignment_cost.device))[:, 0]


def segmentation_loss(seg_x: torch.Tensor, seg_y: torch.Tensor, beta: float = 0.05) -> torch.Tensor:
    """L_regW (B,): no part may vanish. seg_x (B, N, P), seg_y (B, M, P) soft segmentations.

    Per cloud, sum over parts of max(0, beta - mean probability of the part); the value is the
    mean of the X_o and Y clouds' sums. Zero as soon as every part holds a beta share.
    """
    def deficit(seg: torch.Tensor) -> torch.Tensor:
        return torch.relu(beta - seg.mean(dim=1)).sum(dim=-1)

    return 0.5 * (deficit(seg_x) + deficit(seg_y))


def _pivot_distance(pivots: torch.Tensor, cloud: torch.Tensor, k: int) -> torch.Tensor:
    """(B,) mean over joints of the mean distance from a pivot (B, J, 3) to its k nearest points
    of cloud (B, N, 3); the cloud is a constant (the pivot moves, not the shape)."""
    sqdist = ((pivots[:, :, None] - cloud.detach()[:, None]) ** 2).sum(dim=-1)  # (B, J, N)
    nearest = sqdist.topk(min(k, cloud.shape[1]), dim=-1, largest=False).values
    return safe_sqrt(nearest).mean(dim=(1, 2))


def pivot_loss(pivots_x: torch.Tensor, points_obj: torch.Tensor, pivots_y: torch.Tensor,
               recon: torch.Tensor, k: int = 8) -> torch.Tensor:
    """L_regP (B,): joint pivots stay on the object (a revolute axis passes through its hinge).

    pivots_x (B, J, 3) with points_obj (B, N, 3); pivots_y (B, J, 3) with recon (B, M, 3).
    The mean of both clouds' mean distance from each pivot to its k nearest points (k = 8 as
    the authors' code; a single nearest point would let a pivot sit on an outlier).
    """
    return 0.5 * (_pivot_distance(pivots_x, points_obj, k) + _pivot_distance(pivots_y, recon, k))


def shared_part_loss(aligned: torch.Tensor, assignments: torch.Tensor, assignment: torch.Tensor) -> torch.Tensor:
    """L_regA (B,): the copies of a shared part agree after alignment.

    aligned Z (B, J, 2, N, 3); assignments (S, J, 2); assignment (B,) the chosen sigma. For a
    part on several slots (the base of basket and eyeglasses), the mean over points of the
    squared distance between its two aligned copies, averaged over such slot pairs; zero for
    2-part categories. A base moved differently by its two joints would otherwise be averaged
    into a pose that neither joint supports.
    """
    pairs = torch.from_numpy(shared_slot_pairs(assignments.cpu().numpy())).to(aligned.device)
    if pairs.shape[1] == 0:
        return aligned.new_zeros(aligned.shape[0])
    chosen = pairs[assignment.to(aligned.device)]  # (B, Q, 2 slots, (j, s))
    rows = torch.arange(aligned.shape[0], device=aligned.device)[:, None]
    first = aligned[rows, chosen[:, :, 0, 0], chosen[:, :, 0, 1]]  # (B, Q, N, 3)
    second = aligned[rows, chosen[:, :, 1, 0], chosen[:, :, 1, 1]]
    return ((first - second) ** 2).sum(dim=-1).mean(dim=(1, 2))


def joint_loss(states_y: torch.Tensor, directions_y: torch.Tensor) -> torch.Tensor:
    """L_regJ (B,): the reconstruction has one canonical joint configuration.

    states_y (B, J, 2) Y's joint states (both sides) pushed to 0; directions_y (B, J, 3) Y's
    unit directions pulled to their batch mean (per cloud: mean over states of a^2 plus mean
    over joints of |d - mean_batch(d)|^2, so the batch mean is the squared states plus the
    batch variance of the directions). With one cloud the variance part is 0.
    """
    spread = ((directions_y - directions_y.mean(dim=0, keepdim=True)) ** 2).sum(dim=-1).mean(dim=-1)
    return (states_y**2).mean(dim=(1, 2)) + spread


def loss_terms(out: OPAlignOutput, config: LossConfig) -> dict[str, torch.Tensor]:
    """Every switched-on term's per-cloud value (B,), keyed by its name in TERMS."""
    on = [t for t in TERMS if t not in config.off]
    terms: dict[str, torch.Tensor] = {}
    if "o" in on:
        terms["o"] = object_alignment_loss(out.points_obj, out.recon, config.alpha_x, config.alpha_y,
                                           config.reverse_weight)
    if "regS" in on:
        terms["regS"] = shape_variance_loss(out.recon_offset)
    if "regD" in on:
        terms["regD"] = density_loss(out.recon, *config.density_k)
    if "p" in on:
        if out.assignment_cost is None:
            raise BadInputError("L_p needs the assignment costs: run the forward pass without a fixed assignment")
        terms["p"] = part_alignment_loss(out.assignment_cost, out.assignment)
    if "regW" in on:
        terms["regW"] = segmentation_loss(out.part_x.seg, out.part_y.seg, config.beta)
    if "regP" in on:
        terms["regP"] = pivot_loss(out.part_x.pivots, out.points_obj, out.part_y.pivots, out.recon,
                                   config.pivot_k)
    if "regA" in on:
        terms["regA"] = shared_part_loss(out.aligned, out.assignments, out.assignment)
    if "regJ" in on:
        terms["regJ"] = joint_loss(out.part_y.states, out.part_y.directions)
    return terms


def total_loss(out: OPAlignOutput, config: LossConfig = LossConfig()) -> tuple[torch.Tensor, dict[str, float]]:
    """(scalar, terms): sum over switched-on terms of weight * batch mean, and each term's
    unweighted batch mean as a float keyed "L_<name>" (for the progress bar), plus "total"."""
    terms = loss_terms(out, config)
    total = out.points_obj.new_zeros(())
    report: dict[str, float] = {}
    for name, value in terms.items():
        mean = value.mean()
        total = total + config.weight(name) * mean
        report[f"L_{name}"] = float(mean.detach())
    report["total"] = float(total.detach())
    return total, report


__all__ = [
    "TERMS",
    "LossConfig",
    "density_loss",
    "joint_loss",
    "loss_terms",
    "object_alignment_loss",
    "part_alignment_loss",
    "pivot_loss",
    "segmentation_loss",
    "shape_variance_loss",
    "shared_part_loss",
    "total_loss",
]
