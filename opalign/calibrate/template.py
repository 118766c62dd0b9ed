"""The part template of the articulation search, built from labelled scans' GT parts at rest.

The template pools only the cells that a share of the labelled scans put points of a part in
(``CalibrationConfig.cell_shares``), in metres or in each scan's normalisation scale
(:data:`opalign.inference.search.UNITS`). A supervised stage: it reads GT part poses and labels.
"""

from __future__ import annotations

import numpy as np

from ..categories import PRISMATIC, Category
from ..errors import BadInputError
from ..inference.search import PartTemplate, CELL_FRACTION
from .config import CalibrationConfig


def template_points(cat: Category, scans, R_gt: np.ndarray, scales: np.ndarray) -> list:
    """Each scan's P arrays (m_p, 3) of its GT parts' points at rest, canonical frame, in units of
    scales[i] metres (S,)."""
    points = []
    for scan, R, scale in zip(scans, R_gt, scales):
        labels = np.asarray(scan.gt.labels)[scan.rows]
        t = np.asarray(scan.gt.part_translations, dtype=np.float64)
        points.append([(scan.points[labels == p] - t[p]) @ R[p] / scale for p in range(cat.num_parts)])
    return points


def joints_in(cat: Category, joints: tuple, scales: np.ndarray) -> tuple:
    """:func:`canonical_joints` (axes, pivots, states) in units of scales[i] metres (S,): pivots
    and prismatic states scale, axes and angles do not."""
    axes, pivots, states = joints
    prismatic = np.array([spec.type == PRISMATIC for spec in cat.joints])
    return axes, pivots / scales[:, None, None], np.where(prismatic, states / scales[:, None], states)


def template_of(cat: Category, points: list, joints: tuple, rows: np.ndarray, seed: int, units: str,
                 cell_share: float, config: CalibrationConfig) -> PartTemplate:
    """The part template of the scans ``rows`` (:func:`build_template`): points,
    :func:`template_points`; joints, :func:`canonical_joints` of all the scans, both in
    ``units`` (:class:`PartTemplate`)."""
    axes, pivots, states = joints
    per_part = [[points[i][p] for i in rows] for p in range(cat.num_parts)]
    return build_template(cat, per_part, axes[rows], pivots[rows], states[rows], seed, units, cell_share, config)


def _thin(chunks: list, cell: float, n: int, rng: np.random.Generator, share: float) -> np.ndarray:
    """(<= n, 3) float32: one point per cell of side ``cell`` that at least ``share`` of the
    chunks (each scan's points of one part, (m, 3)) put points in, or as many as the most shared
    cell where none reaches that, then at most n of them (seeded)."""
    points = np.concatenate(chunks)
    cells = np.floor(points / cell).astype(np.int64)
    # One integer per cell, so that cells are counted and looked up as numbers.
    low, span = cells.min(axis=0), np.ptp(cells, axis=0) + 1
    keys = (cells[:, 0] - low[0]) * (span[1] * span[2]) + (cells[:, 1] - low[1]) * span[2] + cells[:, 2] - low[2]
    bounds = np.cumsum([0] + [len(c) for c in chunks])
    # Both in the order of the sorted cell keys: each cell's first point, and how many chunks hit it.
    _, first = np.unique(keys, return_index=True)
    scans = np.unique(np.concatenate([np.unique(keys[a:b]) for a, b in zip(bounds[:-1], bounds[1:])]),
                      return_counts=True)[1]
    kept = points[np.sort(first[scans >= min(share * len(chunks), scans.max())])]
    if len(kept) > n:
        kept = kept[np.sort(rng.choice(len(kept), n, replace=False))]
    return kept.astype(np.float32)


def _hinges(axes: np.ndarray, pivots: np.ndarray, extent: float, seed: int, config: CalibrationConfig,
            one: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(axes (H, 3), pivots (H, 3), hinge (S,) int64: each scan's): one or two hinge hypotheses
    from the scans' canonical axes (S, 3) unit and pivots (S, 3): two where the pivots (across
    the mean axis) form two clusters of at least ``config.min_hinge_share`` each,
    ``config.min_hinge_separation`` * extent apart (a door hinged on the left or on the right). ``one``: the mean hinge only (a
    prismatic joint's pivot means nothing)."""
    from sklearn.cluster import KMeans

    mean_axis = axes.mean(axis=0) / np.linalg.norm(axes.mean(axis=0))
    across = pivots - np.outer(pivots @ mean_axis, mean_axis)

    def summary(rows):
        a = axes[rows].mean(axis=0)
        return a / np.linalg.norm(a), pivots[rows].mean(axis=0)

    whole = summary(np.arange(len(axes)))
    if not one and len(axes) >= 2 and np.ptp(across, axis=0).max() > 0:
        split = KMeans(2, n_init=5, random_state=seed).fit(across).labels_
        share = min(split.mean(), 1.0 - split.mean())
        a0, c0 = summary(split == 0)
        a1, c1 = summary(split == 1)
        gap = np.linalg.norm(across[split == 0].mean(axis=0) - across[split == 1].mean(axis=0))
        if share >= config.min_hinge_share and gap >= config.min_hinge_separation * extent:
            return np.stack([a0, a1]), np.stack([c0, c1]), split.astype(np.int64)
    return whole[0][None], whole[1][None], np.zeros(len(axes), dtype=np.int64)


def build_template(category: Category, part_points: list, axes: np.ndarray, pivots: np.ndarray,
                   states: np.ndarray, seed: int = 0, units: str = "metres", cell_share: float = 0.0,
                   config: CalibrationConfig = CalibrationConfig()) -> PartTemplate:
    """The template of training scans' GT, canonical frame, in ``units`` (:class:`PartTemplate`),
    each part's points those of the cells that at least ``cell_share`` of the scans put points of
    it in (or as many as its most shared cell, where none reaches that; ``CalibrationConfig.cell_shares``:
    a depth camera's flying pixels and the outskirts of a part that varies between instances fall
    in cells few scans share).

    part_points: P lists of (m, 3) arrays, each scan's points of that part at rest; axes
    (S, J, 3) unit, signed like the nominal axes; pivots (S, J, 3) in the parent's frame; states
    (S, J) signed like the axes. config: the template's sizes (``template_points``,
    ``state_pad``, ``min_hinge_*``).
    """
    rng = np.random.default_rng(seed)
    pooled = [np.concatenate(chunks) if chunks else np.zeros((0, 3)) for chunks in part_points]
    if any(len(p) == 0 for p in pooled):
        raise BadInputError("a part template needs training points of every part")
    allpts = np.concatenate(pooled)
    extent = float((allpts.max(axis=0) - allpts.min(axis=0)).max())
    parts = [_thin([c for c in chunks if len(c)], CELL_FRACTION * extent, config.template_points, rng, cell_share)
             for chunks in part_points]
    hinge_axes, hinge_pivots, ranges = [], [], []
    for k in range(category.num_joints):
        a, c, hinge = _hinges(axes[:, k], pivots[:, k], extent, seed, config,
                              one=category.joints[k].type == PRISMATIC)
        hinge_axes.append(a)
        hinge_pivots.append(c)
        span = np.zeros((len(a), 2))
        for h in range(len(a)):
            at = states[hinge == h, k]
            lo, hi = float(at.min()), float(at.max())
            pad = config.state_pad * max(hi - lo, 1e-6)
            span[h] = lo - pad, hi + pad
        ranges.append(span)
    return PartTemplate(parts, hinge_axes, hinge_pivots, ranges, units=units, cell_share=cell_share)
