"""Stray returns left out of the network's sample.

A depth sensor returns points that lie on no surface: flying pixels strewn along the rays past
a part's edges, multipath and dust (:func:`opalign.data.noise.add_stray_returns` draws them for
training and for the robustness tables). Each is far from the surface points around it. Fed to
the network and the articulation search, a few per cent of them shift the normalisation and pull
thin parts towards them. :func:`sample_without_strays` therefore scores each point of the
network's sample by its mean distance to its :data:`NEIGHBOURS` nearest points among
:data:`REFERENCE` further points of the scan, and replaces those over :data:`FACTOR` times the
median score by reference points that pass: on a surface the scores vary by well under that (a
face seen at a grazing angle is sampled sparsely), and a stray point's is its distance to the
surface, many spacings. A sample without strays is left as it is, and so is a cloud with no room
for the reference (one of 1024 points, say): there the network sees what it saw before the
filter.

Every input point still gets a label (:func:`opalign.data.normalise.propagate_labels`): a stray
one takes its nearest sampled point's.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from .normalise import sample_indices

__all__ = ["FACTOR", "NEIGHBOURS", "REFERENCE", "sample_without_strays", "stray_scores"]

#: Neighbours a point's score averages over: two strays landing near each other still score
#: by the distance to the surface.
NEIGHBOURS = 8
#: Further points of the scan a sampled point is scored against: a patch of the table that a
#: detector's mask leaks in (SPEC section 2's outliers) is a surface at the scan's density, though
#: its points fall far apart in the sample, and the models read it (scored against the sample
#: alone, such patches went, and the laptop's rotation error on 100 clean test scans rose from
#: 4.1 to 6.2 deg); a stray return lies alone at any density.
REFERENCE = 4096
#: A sampled point is a stray where its score exceeds this many times the sample's median score.
#: At 3, a box's side seen at a grazing angle, sampled sparsely, went too: the safe's rotation
#: error on 100 clean test scans rose from 19.7 to 21.8 deg; at 6 it read 20.0.
FACTOR = 6.0


def stray_scores(points: np.ndarray, reference: np.ndarray, k: int = NEIGHBOURS, own: bool = False) -> np.ndarray:
    """(n,) float64: each of ``points`` (n, 3)'s mean distance to its ``k`` nearest points of
    ``reference`` (m, 3), m >= k; where ``own`` (the points are rows of the reference), the
    nearest, itself, left out (m > k)."""
    return _mean_distances(cKDTree(np.asarray(reference, dtype=np.float64)), points, k, own)


def _mean_distances(tree: cKDTree, points: np.ndarray, k: int, own: bool) -> np.ndarray:
    """:func:`stray_scores` against the reference ``tree`` holds."""
    distances = tree.query(np.asarray(points, dtype=np.float64), k=k + int(own), workers=1)[0]
    return distances.reshape(len(points), -1)[:, int(own):].mean(axis=1)


def sample_without_strays(points: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """(n,) int64, ascending: the rows of ``points`` (N, 3) the network takes. The plain sample
    (:func:`opalign.data.normalise.sample_indices`, ``seed``), each of its points scored
    (:func:`stray_scores`) against REFERENCE further points of the scan drawn at random
    (seeded), and those over FACTOR times the median replaced by reference points that pass
    the same bound among the others, or by the lowest-scored strays where too few do. The plain
    sample itself where it holds no stray, or where the scan holds fewer than n + REFERENCE
    points (the scores would say little)."""
    rows = sample_indices(len(points), n, seed)
    if len(points) < n + REFERENCE:
        return rows
    points = np.asarray(points)
    reference = sample_indices(len(points) - n, REFERENCE, seed + 1)
    # The reference's rows among those not sampled: the k-th unsampled row is k plus the number of
    # sampled rows at or below it.
    reference = reference + np.searchsorted(rows - np.arange(n), reference, side="right")
    tree = cKDTree(np.asarray(points[reference], dtype=np.float64))
    scores = _mean_distances(tree, points[rows], NEIGHBOURS, False)
    bound = FACTOR * np.median(scores)
    stray = scores > bound
    if not stray.any():
        return rows
    candidates = reference[np.random.default_rng(seed).permutation(REFERENCE)[:2 * int(stray.sum()) + NEIGHBOURS]]
    passed = candidates[_mean_distances(tree, points[candidates], NEIGHBOURS, True) <= bound]
    others = rows[stray][np.argsort(scores[stray], kind="stable")]
    return np.sort(np.concatenate([rows[~stray], passed, others])[:n])
