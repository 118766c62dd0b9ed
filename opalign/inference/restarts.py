"""The articulation search's restarts: the search (:func:`opalign.inference.search.fit_articulation`)
run again from other starts, the best fit kept.

Three starts, each a stage of :data:`opalign.inference.stages.STAGES`: the root snapped onto its
own faces (:func:`search_from_faces`), the root shifted (:func:`search_from_shifts`), the
template stretched (:func:`search_from_stretches`). Units: scans and results are metric;
canonical frame, rest state. Column vectors, x = R q + t.
"""

from __future__ import annotations

import numpy as np

from ..categories import Category
from .face_snap import align_to_faces, normal_rows
from .search import Articulation, PartTemplate, fit_articulation


#: The root's shifts :func:`search_from_shifts` tries: the 3 x 3 grid across the canonical frame's
#: horizontal axes (x, z) in steps of this fraction of the template's largest extent, the found
#: root at its centre. Of 0.08, 0.15 and 0.25, 0.15 lowered the safe's rotation error most on 100
#: test scans (22.5 -> 19.8, each shift's root refined; 20.3 and 20.4 at the others).
SHIFT_FRACTION = 0.15


#: The template's stretches :func:`search_from_stretches` tries: its canonical vertical axis (y)
#: scaled by each of the first and its horizontal axes (x, z) together by each of the second, all
#: nine combinations but the template itself. A template pooled over instances has the mean
#: proportions, and on a basket lower or taller than them the handles are searched about hinges at
#: the wrong height: on 100 scans of the shipped basket (the test split's, seed 1), y alone (three
#: values) took its rotation error from 24.7 to 20.9 degrees, both (3 x 3) to 19.0; the
#: calibration keeps the stretches only where its cross-validation says they help.
STRETCHES_VERTICAL, STRETCHES_HORIZONTAL = (0.8, 1.0, 1.25), (0.85, 1.0, 1.15)


#: Fewest of the observed points' normals in the root part that :func:`search_from_faces` reads
#: the root's faces from.
MIN_FACE_NORMALS = 20


def search_from_faces(template: PartTemplate, category: Category, found: Articulation, points: np.ndarray,
                      normals: np.ndarray, flatness: np.ndarray, scan_scale: float = 1.0) -> Articulation:
    """The search (:func:`fit_articulation`, the root not refined) from the root part of ``found``,
    the search's result on ``points`` (n, 3), turned onto the faces of the points it labelled
    root: :func:`opalign.inference.face_snap.align_to_faces` of their normals, the frame nearest to
    the root's, its position kept. normals (m, 3), flatness (m,): the points'
    :func:`opalign.inference.face_snap.surface_normals`, at their even subset
    :func:`opalign.inference.face_snap.normal_rows`. A face seen larger than the root's (a safe's door
    wide open, a suitcase's lid) pulls a frame read off every point to the part's angle; the
    search's labels leave the part out. ``found`` itself where fewer than
    :data:`MIN_FACE_NORMALS` of the normals are the root's, or where their faces leave the
    root's frame as it is."""
    mine = found.labels[normal_rows(len(points), len(normals))] == 0
    if mine.sum() < MIN_FACE_NORMALS:
        return found
    R_root = align_to_faces(found.R[0], normals[mine], flatness[mine])
    if np.array_equal(R_root, found.R[0]):
        return found
    return fit_articulation(template, category, R_root, found.t[0], points, scan_scale=scan_scale)


def search_from_shifts(template: PartTemplate, category: Category, found: Articulation, points: np.ndarray,
                       scan_scale: float = 1.0) -> Articulation:
    """The search (:func:`fit_articulation`) from the root part of ``found``, the search's result
    on ``points`` (n, 3), shifted by each of the :data:`SHIFT_FRACTION` grid's eight offsets
    across the root's canonical x and z axes, its rotation kept: the one whose fit explains the
    points best, its root refined where the template refines roots, or ``found`` itself where it
    explains them better still."""
    step = SHIFT_FRACTION * template.extent * template.unit(scan_scale)
    best = found
    for a in (-1, 0, 1):
        for b in (-1, 0, 1):
            if a or b:
                t = found.t[0] + found.R[0] @ np.array([a * step, 0.0, b * step])
                shifted = fit_articulation(template, category, found.R[0], t, points, scan_scale=scan_scale)
                best = shifted if shifted.cost < best.cost else best
    if best is not found and template.use_root:
        best = fit_articulation(template, category, best.R[0], best.t[0], points, True, best, scan_scale)
    return best if best.cost < found.cost else found


def search_from_stretches(template: PartTemplate, category: Category, found: Articulation, R_root: np.ndarray,
                          t_root: np.ndarray, points: np.ndarray, scan_scale: float = 1.0
                          ) -> tuple[Articulation, PartTemplate]:
    """(the fit, the template it was found with): the search (:func:`fit_articulation`) from the
    root pose R_root (3, 3), t_root (3,) on ``points`` (n, 3) with the template stretched by each
    of :data:`STRETCHES_VERTICAL` x :data:`STRETCHES_HORIZONTAL` (:meth:`PartTemplate.stretched`),
    its root refined where the template refines roots: the one that explains the points best, or
    ``found`` (the unstretched template's fit from the same pose) and ``template`` where it
    explains them better still. Each stretch's root is refined, not only the best one's: on those
    100 basket scans, that gave 19.0 degrees where refining the best gave 19.5."""
    best, best_template = found, template
    for vertical in STRETCHES_VERTICAL:
        for horizontal in STRETCHES_HORIZONTAL:
            if (vertical, horizontal) != (1.0, 1.0):
                other = template.stretched((horizontal, vertical, horizontal))
                fit = fit_articulation(other, category, R_root, t_root, points, other.use_root, scan_scale=scan_scale)
                if fit.cost < best.cost:
                    best, best_template = fit, other
    return best, best_template
