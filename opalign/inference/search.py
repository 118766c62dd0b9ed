"""The articulation search: a part template posed at each joint state, the best fit kept.

With the root part's pose fixed, each joint has one unknown left, its state (and which of a few
hinges it turns about). The search moves each child part of the template through a grid of
states and keeps the state whose template explains the observed points best (a truncated chamfer
cost, :mod:`opalign.kernels.grid`); a finer grid follows. Restarts run it again from other
starts (:mod:`opalign.inference.restarts`). Each point then takes the label of the part that
explains it best (:func:`part_labels`).

The template is fitted from labelled scans (:mod:`opalign.calibrate.template`): a supervised
stage. Units: scans and results are metric; a template is in its ``units``; canonical frame,
rest state. Column vectors, x = R q + t.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..categories import PRISMATIC, Category
from ..errors import BadInputError
from ..kernels.grid import NearestGrid, pair_costs
from ..kernels.joints import rodrigues


#: Grid cell, and the cost's length scale tau, as fractions of the template's largest extent.
#: Of tau = 0.02, 0.04 and 0.08, the last gave the best cross-validated IoU on 6 of the 8
#: shipped models tried (calibration figures, docs/results.md).
CELL_FRACTION, TAU_FRACTION = 1.0 / 64.0, 0.08


#: States tried per hinge hypothesis (coarse), then around the best one (fine); search rounds
#: where a category has several joints (with one, a second round would repeat the first).
COARSE_STATES, FINE_STATES, ROUNDS = 32, 9, 2


#: Observed points the search's costs run on (an even subset of them; all get labels).
SEARCH_POINTS = 512


#: Root refinement (where the calibration keeps it): rounds of ICP then search again, ICP steps
#: per round, and the width of the ICP's weights as a multiple of tau. A second round changed
#: the cross-validated rotation errors of the shipped models by 0.5 degrees at most.
ROOT_ROUNDS, ROOT_STEPS, ROOT_WIDTH = 1, 5, 1.5


#: A template's units (:class:`PartTemplate`).
UNITS = ("metres", "scan")


def metres_per_unit(units: str, scan_scale: float) -> float:
    """Metres per unit of a template in ``units`` (:data:`UNITS`) on a scan whose normalisation
    scale is ``scan_scale``."""
    return float(scan_scale) if units == "scan" else 1.0


def part_grid(points: np.ndarray, extent: float) -> NearestGrid:
    """The search's :class:`NearestGrid` of one part's points (M, 3), for a template whose
    largest extent is ``extent`` (metres): cells of CELL_FRACTION of it, reaching 2 tau past the
    part (beyond that the cost is within 2 % of its cap)."""
    return NearestGrid(points, CELL_FRACTION * extent, 2.0 * TAU_FRACTION * extent)


#: The calibration's figures a template keeps (:class:`PartTemplate`'s cross_validated).
CROSS_VALIDATED = ("iou", "rotation_deg", "labels_rotation_deg", "chosen", "trials", "second_mode_trials")


@dataclass
class PartTemplate:
    """What the articulation search needs of a category, in its canonical frame and ``units``.

    parts: P arrays (M_p, 3) float32, each part's points at rest. axes[k] (H_k, 3) unit and
    pivots[k] (H_k, 3) float64: joint k's hinge hypotheses in its parent's frame (the axis signed
    like the category's nominal one; a prismatic joint's pivot is unused). states[k] (H_k, 2)
    float64: the range of states searched at each hinge (radians or metres, signed like the
    axes): a door hinged on the left opens the other way from one hinged on the right, and
    searched over both ways at both hinges it could be found swung into its box.
    use_labels, use_poses, use_root: whether predict takes the search's labels, its child poses
    and joint states, and its refined root pose with them (the calibration keeps each only where
    cross-validation says it helps; without the child poses, the labels are those of the
    template posed at the parts predict outputs, :func:`posed_sqdist`). cross_validated: the
    calibration's figures behind those choices, {"iou": [network, search, search with the root
    refined, template posed at the network's parts, search with the root shifted],
    "rotation_deg": [network, search, search with the root refined, with the root shifted, each
    with the labels it would take], "labels_rotation_deg": [the
    parts output under the network's labels, under the template's], "chosen": [IoU, rotation of
    what predict outputs], "trials": [each template build's IoU points less rotation degrees,
    the calibration's ways of building it in order], "second_mode_trials": [the same score with
    the second frame mode told by the geometry alone, and by the views too, where both were
    tried]} (mean part IoU and rotation error, the latter under the part correspondence the
    labels give), or None. label_bias: the margin of :func:`part_labels` (in tau^2 of squared
    distance; positive favours the root part). search_bias (>= 0, tau^2): in the search's cost,
    a moving part explains a point only where it lies nearer to it than the other parts by this
    margin. units: of the parts, pivots
    and a prismatic joint's states, one of :data:`UNITS`: "metres", or "scan": each scan's
    normalisation scale (the network's, :class:`opalign.data.normalise.Normalisation`), so that
    instances of different sizes pool into one sharper template (:meth:`unit`). cell_share: the
    share of :func:`build_template` its parts were kept at (a record; 0 keeps every cell).
    state_prior (>= 0): the weight, in the search's cost per observed point, of each joint's
    squared state off the middle of its hinge's range, as a fraction of half the range: a part
    that shows few points (a handle seen end on, or behind the basket) is held near the middle
    rather than at any state that hides it. root_turns: whether the root refinement turns the
    root part as well as shifting it, or only
    shifts it: a thin moving part (a basket's handle, a door) is searched about hinges placed by
    the root's translation, which the network's calibrated parts leave centimetres off where
    their rotation is already within a few degrees.
    """

    parts: list
    axes: list
    pivots: list
    states: list
    use_labels: bool = True
    use_poses: bool = True
    use_root: bool = False
    cross_validated: dict | None = None
    label_bias: float = 0.0
    search_bias: float = 0.0
    units: str = "metres"
    cell_share: float = 0.0
    root_turns: bool = True
    state_prior: float = 0.0
    _setup: tuple | None = field(default=None, repr=False, compare=False)
    # Built at first use, per stretch; not an init field, so that a copy made by replace (whose
    # biases may differ) starts without them.
    _stretched: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def extent(self) -> float:
        """Largest side (metres) of the box around all parts."""
        allpts = np.concatenate(self.parts)
        return float((allpts.max(axis=0) - allpts.min(axis=0)).max())

    def unit(self, scan_scale: float) -> float:
        """Metres per template unit on a scan whose normalisation scale is ``scan_scale``."""
        return metres_per_unit(self.units, scan_scale)

    def search_setup(self, category: Category) -> tuple[list[NearestGrid], float, list]:
        """(one :class:`NearestGrid` per part, tau, per joint and hinge the child -> parent
        motions (R (G, 3, 3), t (G, 3)) at the coarse states), built at first use (tens of ms)."""
        if self._setup is None:
            extent = self.extent
            tau = TAU_FRACTION * extent
            grids = [part_grid(p, extent) for p in self.parts]
            coarse = [[_motion(spec.type, a, c, np.linspace(*span, COARSE_STATES))
                       for a, c, span in zip(self.axes[k], self.pivots[k], self.states[k])]
                      for k, spec in enumerate(category.joints)]
            self._setup = grids, tau, coarse
        return self._setup

    def stretched(self, stretch: tuple[float, float, float]) -> "PartTemplate":
        """This template with its canonical frame scaled by ``stretch`` (x, y, z factors, > 0):
        parts and pivots scaled, axes turned with them; built once per stretch and kept."""
        key = tuple(float(v) for v in stretch)
        if key not in self._stretched:
            scale = np.array(key)
            axes = [a * scale / np.linalg.norm(a * scale, axis=1, keepdims=True) for a in self.axes]
            self._stretched[key] = replace(self, parts=[(p * scale).astype(np.float32) for p in self.parts],
                                           axes=axes, pivots=[c * scale for c in self.pivots], _setup=None)
        return self._stretched[key]

    def plain(self, category: Category) -> "PartTemplate":
        """This template with the search's margin and state prior off (the plain search, which
        the turn costs use), itself where both are off already; a copy shares its search setup."""
        if not (self.search_bias or self.state_prior):
            return self
        self.search_setup(category)  # built before the copy, which then shares it
        return replace(self, search_bias=0.0, state_prior=0.0)

    def to_dict(self) -> dict:
        return {"parts": [np.asarray(p, dtype=np.float64).round(5).tolist() for p in self.parts],
                "axes": [np.asarray(a).tolist() for a in self.axes],
                "pivots": [np.asarray(c).tolist() for c in self.pivots],
                "states": [np.asarray(s).tolist() for s in self.states],
                "use_labels": bool(self.use_labels), "use_poses": bool(self.use_poses),
                "use_root": bool(self.use_root),
                "cross_validated": self.cross_validated, "label_bias": float(self.label_bias),
                "search_bias": float(self.search_bias), "units": self.units,
                "cell_share": float(self.cell_share), "root_turns": bool(self.root_turns),
                "state_prior": float(self.state_prior)}

    @classmethod
    def from_dict(cls, obj: dict, category: Category) -> "PartTemplate":
        """Inverse of :meth:`to_dict`, checked against ``category``; BadInputError if malformed."""
        P, J = category.num_parts, category.num_joints
        try:
            parts = [np.asarray(p, dtype=np.float32).reshape(-1, 3) for p in obj["parts"]]
            axes = [np.asarray(a, dtype=np.float64).reshape(-1, 3) for a in obj["axes"]]
            pivots = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in obj["pivots"]]
            states = [np.asarray(s, dtype=np.float64).reshape(-1, 2) for s in obj["states"]]
            flags = bool(obj["use_labels"]), bool(obj["use_poses"]), bool(obj["use_root"])
            figures = obj["cross_validated"]
            figures = None if figures is None else {k: [float(v) for v in figures[k]] for k in CROSS_VALIDATED
                                                     if k in figures}
            biases = float(obj["label_bias"]), float(obj["search_bias"])
            units, share = str(obj["units"]), float(obj["cell_share"])
            turns, state_prior = bool(obj["root_turns"]), float(obj["state_prior"])
        except (KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a part template ({err})") from None
        arrays = parts + axes + pivots + states
        if (len(parts) != P or len(axes) != J or len(pivots) != J or len(states) != J
                or any(len(p) == 0 for p in parts) or any(len(a) == 0 or a.shape != c.shape or s.shape != (len(a), 2)
                                                          for a, c, s in zip(axes, pivots, states))
                or not all(np.isfinite(a).all() for a in arrays) or not np.isfinite(biases).all()
                or biases[1] < 0 or not (np.isfinite(state_prior) and state_prior >= 0)
                or units not in UNITS or not 0.0 <= share <= 1.0
                or not all(np.allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-6) for a in axes)):
            raise BadInputError(f"the part template does not fit category {category.name!r} "
                                f"({P} parts, {J} joints)")
        return cls(parts, axes, pivots, states, *flags, figures, *biases, units, share, turns, state_prior)


def _motion(joint_type: str, axis: np.ndarray, pivot: np.ndarray, states: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """(R (K, 3, 3), t (K, 3)): the child-to-parent motion x = R q + t at each state (K,)."""
    if joint_type == PRISMATIC:
        return np.broadcast_to(np.eye(3), (len(states), 3, 3)).copy(), states[:, None] * axis
    R = rodrigues(axis, states)
    return R, pivot - R @ pivot


def _inverse(R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R^T, -R^T t) of motions R (K, 3, 3), t (K, 3)."""
    R_inv = np.swapaxes(R, -1, -2)
    return R_inv, -np.einsum("kij,kj->ki", R_inv, t)


@dataclass
class Articulation:
    """What the search found, scan frame. R (P, 3, 3), t (P, 3): part poses (the root's as
    given, or as refined); pivots, directions (J, 3), states (J,): the joints, direction signed
    like the template's axis; sqdist (P, n) float32: each observed point's squared distance to
    each posed part (the grid's answers, squared template units); labels (n,) int64:
    :func:`part_labels` of them with the template's margin; cost: how badly the posed template
    explains the observed points, the mean over them of 1 - exp(-d^2 / tau^2), d the distance to
    the nearest posed part (0 all explained, 1 none)."""

    R: np.ndarray
    t: np.ndarray
    pivots: np.ndarray
    directions: np.ndarray
    states: np.ndarray
    sqdist: np.ndarray
    labels: np.ndarray
    cost: float


def part_labels(sqdist: np.ndarray, tau: float, bias: float) -> np.ndarray:
    """(n,) int64: for each observed point, the part p minimising sqdist[p] / tau^2, plus
    ``bias`` for every part but the root (part 0); ties go to the lower part. sqdist (P, n)
    squared distances to the posed parts, tau > 0 the search's length scale."""
    scaled = np.asarray(sqdist, dtype=np.float64) / tau ** 2
    scaled[1:] += bias
    return np.argmin(scaled, axis=0).astype(np.int64)


def posed_sqdist(template: PartTemplate, category: Category, R: np.ndarray, t: np.ndarray, points: np.ndarray,
                 scan_scale: float = 1.0) -> np.ndarray:
    """(P, n) float32: each observed point's (n, 3) squared distance to each template part posed
    at R[p] (3, 3), t[p] (3,) (canonical -> scan frame; the grid's answers, in squared template
    units), for :func:`part_labels` of parts posed otherwise than by the search. scan_scale:
    the scan's normalisation scale (:meth:`PartTemplate.unit`)."""
    grids = template.search_setup(category)[0]
    x = np.asarray(points, dtype=np.float64)
    unit = template.unit(scan_scale)
    return np.stack([grid.query((((x - t[p]) / unit) @ R[p]).astype(np.float32))[1] for p, grid in enumerate(grids)])


def _search_rows(n: int) -> np.ndarray:
    """(<= SEARCH_POINTS,) int64: the even subset of n observed points the costs run on."""
    return np.unique(np.linspace(0, n - 1, min(n, SEARCH_POINTS)).astype(np.int64))


def _search(template: PartTemplate, category: Category, R_root: np.ndarray, t_root: np.ndarray,
            points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, list]:
    """The joint search from a fixed root pose: (M_R (P, 3, 3), M_t (P, 3): each part's motion
    into the root's canonical frame, x_root = M_R[p] q_p + M_t[p]; sqd (P, n) float32: each
    observed point's squared distance to each posed part; found: per joint (axis, pivot, state))."""
    grids, tau, coarse = template.search_setup(category)
    P, J = category.num_parts, category.num_joints
    q = ((np.asarray(points, dtype=np.float64) - t_root) @ R_root).astype(np.float32)
    rows = _search_rows(len(q))
    q_search = np.ascontiguousarray(q[rows])
    M_R = np.broadcast_to(np.eye(3), (P, 3, 3)).copy()
    M_t = np.zeros((P, 3))
    sqd = np.full((P, len(q)), np.inf, dtype=np.float32)
    sqd[0] = grids[0].query(q)[1]
    found = [None] * J

    def moved(k: int, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        # Joint k's child motions (R, t) into its parent's frame, then the root's, inverted: what
        # carries the observed points into the child's frame.
        spec = category.joints[k]
        return _inverse(M_R[spec.parent] @ R, t @ M_R[spec.parent].T + M_t[spec.parent])

    def costs(k: int, h: int, floor: np.ndarray, states: np.ndarray) -> np.ndarray:
        motions = coarse[k][h] if states is None else _motion(category.joints[k].type, template.axes[k][h],
                                                               template.pivots[k][h], states)
        return (grids[category.joints[k].child].motion_costs(q_search, floor, *moved(k, *motions), tau)
                + prior(k, h, coarse_states(k, h) if states is None else states))

    def prior(k: int, h: int, states: np.ndarray) -> np.ndarray:
        # The state prior, in the cost's units (a sum over the search rows): a part that shows
        # few points is held near the middle of its range rather than anywhere they allow.
        lo, hi = template.states[k][h]
        return template.state_prior * len(rows) * ((states - (lo + hi) / 2) / ((hi - lo) / 2)) ** 2

    def lowered(floor: np.ndarray) -> np.ndarray:
        # The margin's cost, sum 1 - exp(-min(floor, d^2 + b tau^2) / tau^2), is the plain cost
        # with the floor lowered by b tau^2 (clipped at zero), times exp(-b), plus a constant.
        return np.maximum(floor - np.float32(template.search_bias * tau ** 2), np.float32(0.0))

    def place(k: int, axis: np.ndarray, pivot: np.ndarray, state: float) -> None:
        spec = category.joints[k]
        found[k] = (axis, pivot, state)
        R, t = _motion(spec.type, axis, pivot, np.array([state]))
        M_R[spec.child] = M_R[spec.parent] @ R[0]
        M_t[spec.child] = M_R[spec.parent] @ t[0] + M_t[spec.parent]
        R_inv, t_inv = _inverse(M_R[spec.child][None], M_t[spec.child][None])
        sqd[spec.child] = grids[spec.child].query(q @ R_inv[0].T + t_inv[0])[1]

    def coarse_states(k: int, h: int) -> np.ndarray:
        return np.linspace(*template.states[k][h], COARSE_STATES)

    # Two moving parts on the root start from the best pair of their coarse states: searched in
    # turn, the first would take the second's points where they fit it (a basket's front handle
    # folded onto the back one) and the second settle wherever is left.
    start = None
    if J == 2 and all(spec.parent == 0 for spec in category.joints):
        sqdists = []
        for k, spec in enumerate(category.joints):
            R_inv, t_inv = zip(*(moved(k, *motions) for motions in coarse[k]))
            at = np.einsum("kij,nj->kni", np.concatenate(R_inv), q_search) + np.concatenate(t_inv)[:, None]
            sqdists.append(grids[spec.child].query(at.reshape(-1, 3).astype(np.float32))[1].reshape(len(at), -1))
        held = [np.concatenate([prior(k, h, coarse_states(k, h)) for h in range(len(coarse[k]))]) for k in range(J)]
        pairs = pair_costs(lowered(sqd[0, rows]), *sqdists, tau) + held[0][:, None] + held[1][None, :]
        best = np.unravel_index(int(np.argmin(pairs)), pairs.shape)
        start = [divmod(int(b), COARSE_STATES) for b in best]
        for k, (h, i) in enumerate(start):
            place(k, template.axes[k][h], template.pivots[k][h], float(coarse_states(k, h)[i]))

    for r in range(ROUNDS if J > 1 else 1):
        for k, spec in enumerate(category.joints):
            floor = lowered(np.delete(sqd[:, rows], spec.child, axis=0).min(axis=0))
            if r == 0 and start is not None:
                h, i = start[k]
            else:
                tried = [costs(k, h, floor, None) for h in range(len(coarse[k]))]
                h, i = np.unravel_index(int(np.argmin(tried)), (len(tried), COARSE_STATES))
            step = np.ptp(template.states[k][h]) / (COARSE_STATES - 1)
            fine = coarse_states(k, h)[i] + np.linspace(-step, step, FINE_STATES)
            place(k, template.axes[k][h], template.pivots[k][h], float(fine[int(np.argmin(costs(k, h, floor, fine)))]))
    return M_R, M_t, sqd, found


def _rigid_fit(x: np.ndarray, y: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R (3, 3), t (3,)) minimising sum_i w_i |R y_i + t - x_i|^2: x, y (n, 3), w (n,) >= 0 with a
    positive sum (the weighted Kabsch solution, a proper rotation)."""
    w = w / w.sum()
    mx, my = w @ x, w @ y
    u, _, vt = np.linalg.svd(((y - my) * w[:, None]).T @ (x - mx))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    R = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return R, mx - R @ my


def _refine_root(template: PartTemplate, category: Category, R_root: np.ndarray, t_root: np.ndarray,
                 points: np.ndarray, M_R: np.ndarray, M_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The root pose after ROOT_STEPS weighted ICP steps, the parts held at their found motions
    M_R, M_t: each observed point (of the search's even subset) pairs with the nearest point of
    the part nearest to it, and those nearest to the root pull, weighted by
    exp(-d^2 / (ROOT_WIDTH tau)^2); the rotation held too unless ``template.root_turns``."""
    grids, tau, _ = template.search_setup(category)
    x = np.asarray(points, dtype=np.float64)
    x = x[_search_rows(len(x))]
    for _ in range(ROOT_STEPS):
        R_parts, t_parts = R_root @ M_R, M_t @ R_root.T + t_root
        pairs, sqd = [], []
        for p, grid in enumerate(grids):
            idx, d2 = grid.query((x - t_parts[p]) @ R_parts[p])
            pairs.append(grid.points[idx].astype(np.float64) @ M_R[p].T + M_t[p])
            sqd.append(d2)
        nearest = np.argmin(sqd, axis=0)
        y = np.stack(pairs)[nearest, np.arange(len(x))]
        # Only the root's own points pull: a moving part found in the wrong state would drag the
        # root after it (cross-validated: laptop 8.9 -> 5.2 degrees, suitcase 17.5 -> 15.9).
        w = np.exp(-np.min(sqd, axis=0).astype(np.float64) / (ROOT_WIDTH * tau) ** 2) * (nearest == 0)
        if w.sum() <= 0:
            break
        if template.root_turns:
            R_root, t_root = _rigid_fit(x, y, w)
        else:
            # The translation minimising sum w_i |R y_i + t - x_i|^2 at the held rotation.
            t_root = (w / w.sum()) @ (x - y @ R_root.T)
    return R_root, t_root


def fit_articulation(template: PartTemplate, category: Category, R_root: np.ndarray, t_root: np.ndarray,
                     points: np.ndarray, refine_root: bool = False, searched: Articulation | None = None,
                     scan_scale: float = 1.0) -> Articulation:
    """The search of the module docstring: points (n, 3) scan frame, metres; R_root (3, 3),
    t_root (3,): the root part's pose (canonical -> scan). Every joint's parent must come before
    its child in the category's joint order, the root being part 0. ``refine_root``: then
    ROOT_ROUNDS times, move the root by ICP of the posed template (:func:`_refine_root`) and
    search again from there. ``searched``: what this call without ``refine_root`` returned for
    the same template, pose, points and scale, whose search is then not run again. scan_scale:
    the scan's normalisation scale; the search runs in template units (:meth:`PartTemplate.unit`)
    and what it returns is in metres, but for sqdist."""
    rounds = ROOT_ROUNDS if refine_root else 0
    if searched is not None and rounds == 0:
        return searched
    scale = template.unit(scan_scale)
    points = np.asarray(points, dtype=np.float64) / scale
    t_root = np.asarray(t_root, dtype=np.float64) / scale
    if searched is None:
        M_R, M_t, sqd, found = _search(template, category, R_root, t_root, points)
    else:
        # The parts' motions into the root's frame, read back off their scan frame poses.
        M_R, M_t = R_root.T @ searched.R, (searched.t / scale - t_root) @ R_root
    for _ in range(rounds):
        R_root, t_root = _refine_root(template, category, R_root, t_root, points, M_R, M_t)
        M_R, M_t, sqd, found = _search(template, category, R_root, t_root, points)
    J = category.num_joints
    pivots, directions, states = np.zeros((J, 3)), np.zeros((J, 3)), np.zeros(J)
    for k, (spec, (axis, pivot, state)) in enumerate(zip(category.joints, found)):
        pivots[k] = scale * (R_root @ (M_R[spec.parent] @ pivot + M_t[spec.parent]) + t_root)
        directions[k] = R_root @ (M_R[spec.parent] @ axis)
        states[k] = scale * state if spec.type == PRISMATIC else state
    tau = template.search_setup(category)[1]
    cost = float(np.mean(-np.expm1(-sqd.min(axis=0).astype(np.float64) / tau ** 2)))
    return Articulation(R_root @ M_R, scale * (M_t @ R_root.T + t_root), pivots, directions, states, sqd,
                        part_labels(sqd, tau, template.label_bias), cost)
