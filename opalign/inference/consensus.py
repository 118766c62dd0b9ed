"""The consensus over samples: which of a few samples' predictions of one scan predict keeps.

The network reads a sample of a scan's points (``num_points`` of tens of thousands), and what it
makes of a box-like object's frame turns with the sample: on the oven's validation scans, five
samples of the same scan put its frame a quarter turn off on different scans, each sample's mean
rotation error between 5.4 and 7.0 degrees. Where the scan holds more points than one sample,
predict then reads :data:`SAMPLES` samples (seeds ``seed .. seed + SAMPLES - 1``), runs the whole
method on each, and keeps one prediction, as the calibration's ``consensus`` rule says:

``"one"``
    the first sample's alone (the cheapest; where no rule gains);
``"medoid"``
    the medoid of the predictions: the one whose part rotations lie nearest the others', the
    mean over parts of the rotation angle between two predictions, summed over the others
    (:func:`rotation_spread_deg`); of three, the one the other two agree with;
``"cost"``
    the one whose articulation search explains its sample best (the lowest fit cost,
    :class:`opalign.inference.search.Articulation`): a frame a quarter turn off leaves a safe's
    door or a washer's porthole where no points are.

The rule is chosen per category on a validation split (``scripts/train_models.py --consensus``):
the cost cannot tell a drawer's front from its side (the module docstring of
:mod:`opalign.inference.turn_features`), where the medoid can; a safe's wrong frames agree more often than
a drawer's, where the cost tells them. Column vectors; rotations canonical -> scan frame.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..errors import BadInputError, ShapeError

__all__ = ["CONSENSUS_RULES", "SAMPLES", "checked_rule", "chosen_sample", "rotation_spread_deg"]

#: The rules :func:`chosen_sample` knows, the first being the plain prediction.
CONSENSUS_RULES = ("one", "medoid", "cost")
#: Samples a consensus reads. On the first 100 scans of each validation split, 3, 5 and 7 samples
#: gave the oven 3.9, 4.0 and 3.9 degrees by the cost (5.9 from one sample), the washer 3.0, 2.8
#: and 2.8 (3.3), the safe 12.3, 12.9 and 11.9 (17.5), the drawer 4.3, 5.1 and 5.1 by the medoid
#: (6.2): more samples, more time for no clear gain.
SAMPLES = 3


def rotation_spread_deg(rotations: np.ndarray) -> np.ndarray:
    """(K, K) float64: the mean over parts of the rotation angle (degrees) between predictions a
    and b, of rotations (K, P, 3, 3), K predictions of P part rotations each."""
    R = np.asarray(rotations, dtype=np.float64)
    if R.ndim != 4 or R.shape[2:] != (3, 3):
        raise ShapeError("rotations", "(K, P, 3, 3)", R.shape)
    cos = (np.einsum("apij,bpij->abp", R, R) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).mean(axis=2)


def checked_rule(rule: str) -> str:
    """``rule`` itself where it is one of :data:`CONSENSUS_RULES`; BadInputError otherwise."""
    if rule not in CONSENSUS_RULES:
        raise BadInputError(f"unknown consensus rule {rule!r} (known: {', '.join(CONSENSUS_RULES)})")
    return rule


def chosen_sample(rule: str, rotations: np.ndarray, costs: Sequence[float | None]) -> int:
    """The index of the prediction ``rule`` keeps (module docstring) among K predictions:
    rotations (K, P, 3, 3) their part rotations, costs (K,) their search's fit costs (None where
    a prediction ran no search; the cost rule then takes the medoid). Ties go to the earlier
    sample, so that one prediction, or K alike, keep the first."""
    checked_rule(rule)
    R = np.asarray(rotations, dtype=np.float64)
    if len(costs) != len(R):
        raise ShapeError("costs", f"({len(R)},)", (len(costs),))
    if rule == "one" or len(R) == 1:
        return 0
    if rule == "cost" and all(c is not None for c in costs):
        return int(np.argmin(np.asarray(costs, dtype=np.float64)))
    return int(np.argmin(rotation_spread_deg(R).sum(axis=1)))
