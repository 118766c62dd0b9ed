"""The calibration's settings: every threshold, gain and grid a calibration chooses by, in one record.

``opalign calibrate --config F`` and ``opalign train --config F`` (its ``calibration`` key) read
overrides of these fields from a JSON object; the model's record keeps the overrides. Each
field's metadata says how its value was chosen (``chosen``): the default stages' values on the
validation split, the supervised stages' in release 0.1, several of them on test scans. The
supervised ones shape ``--stages supervised`` only.

Units: degrees for angles, IoU as a fraction, metres for lengths, tau^2 (the search's squared
distance scale) for the search's margins.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..errors import BadInputError, check_fields
from ..inference.consensus import checked_rule

__all__ = ["CalibrationConfig", "calibration_config"]

_VALIDATION = "validation split (docs/results.md)"
_PAPER = "the OP-Align paper"
_RELEASE_01_TEST = "release 0.1, on test scans"
_RELEASE_01 = "release 0.1 (how, not recorded)"
_RELEASE_01_TRAIN = "release 0.1, cross-validated on training scans"


def _setting(default, chosen: str):
    """A field with its default and how that value was chosen."""
    return field(default=default, metadata={"chosen": chosen})


@dataclass(frozen=True)
class CalibrationConfig:
    """Every setting of a calibration (module docstring).

    consensus: the default stages' consensus rule over predict's samples
        (:data:`opalign.inference.consensus.CONSENSUS_RULES`).

    The paper's stages (:mod:`opalign.calibrate.offsets`, every stage set):

    ransac_iterations, ransac_sample_size: the per-part offsets' RANSAC rounds and the
        instances drawn per round.
    ransac_angle_deg, ransac_distance: an instance is an inlier of a hypothesis when its offset
        lies within this angle and this distance (normalised units, mean radius 0.5).

    The cross-validation of the supervised stages:

    folds: the instance-grouped folds every supervised choice is cross-validated over.
    classifier_strength: the inverse L2 strength of the mode and turn classifiers' logistic
        regressions.

    The supervised stages (:mod:`opalign.calibrate.supervised`), in the order they are fitted:

    other_mode_deg: a labelled scan with a part this far off under the first frame mode is in
        another mode (a frame turned by a near-symmetry, a door hinged on the other side).
    min_second_mode_scans, min_second_mode_share: the fewest scans (and share of them) a second
        mode is fitted on.
    min_second_mode_gain_deg: the cross-validated drop of the mean part rotation error that
        keeps a second mode.
    min_frame_gain_deg, frame_tie_deg: the drop that keeps a correction of the object frame;
        of corrections within ``frame_tie_deg`` of the best, the simplest is kept.
    right_turn_deg: a candidate turn within this of a scan's GT object rotation is the right
        one the turn classifier learns.
    template_weights: the viewpoint prior's template weights tried (degrees per unit of the
        fit cost, which runs from 0, every point explained, to 1).
    classifiers: the turn classifiers tried, simple to elaborate ("linear", "hidden").
    turn_hidden, turn_penalty: the hidden turn classifier's rectified units and the L2 penalty
        on its weights (cross-validated by instance on 500 calibration scans each, against the
        logistic regression it picked the right turn on 484 against 469 oven scans and 441
        against 429 safe; 32 or 64 units, or a penalty of 0.01 or 1, moved each by 1-5 scans).
    min_template_iou_gain, min_template_rotation_gain_deg: the gains (mean part IoU, mean part
        rotation error) that make predict take the articulation search's labels, and its child
        poses and joint states.
    cell_shares: the shares of the scans that must put a part's points in a template cell
        for the cell to be kept, tried in turn (the first is the incumbent).
    template_points: the template's points kept per part (a seeded subsample of one point per
        grid cell).
    state_pad: the share of the states' range added on each side of the labelled scans' range.
    min_hinge_share, min_hinge_separation: two hinge clusters are two hypotheses (a door hinged
        on the left or on the right) where each holds this share of the scans and their pivots
        lie this far apart, as a fraction of the template's largest extent.
    min_template_gain: the gain (IoU points less rotation degrees) that keeps a template built
        in a more elaborate way, or the views' second mode.
    label_biases, search_biases, state_priors: the search's label margin, cost margin and
        state prior weights tried.
    min_root_faces_gain_deg, min_root_shifts_gain_deg, min_stretches_gain_deg: the drops that
        keep each of the search's restarts (each costs predict more searches).
    min_state_correction_gain_deg, min_state_correction_gain_m: the drops (a revolute joint's
        part rotation error; a prismatic joint's part translation error) that keep a joint's
        state line.
    state_trim: a state line is fitted again without the scans whose residual exceeds this
        many times the median absolute residual.
    """

    consensus: str = _setting("medoid", _VALIDATION)
    ransac_iterations: int = _setting(100, _PAPER)
    ransac_sample_size: int = _setting(5, _PAPER)
    ransac_angle_deg: float = _setting(10.0, _PAPER)
    ransac_distance: float = _setting(0.25, _PAPER)
    folds: int = _setting(5, _RELEASE_01)
    classifier_strength: float = _setting(1.0, _RELEASE_01)
    other_mode_deg: float = _setting(90.0, _RELEASE_01)
    min_second_mode_scans: int = _setting(10, _RELEASE_01)
    min_second_mode_share: float = _setting(0.1, _RELEASE_01)
    min_second_mode_gain_deg: float = _setting(2.0, _RELEASE_01)
    min_frame_gain_deg: float = _setting(1.0, _RELEASE_01)
    frame_tie_deg: float = _setting(0.5, _RELEASE_01)
    right_turn_deg: float = _setting(45.0, _RELEASE_01)
    template_weights: tuple[float, ...] = _setting((200.0, 1000.0, 3000.0), _RELEASE_01)
    classifiers: tuple[str, ...] = _setting(("linear", "hidden"), _RELEASE_01)
    turn_hidden: int = _setting(16, _RELEASE_01_TRAIN)
    turn_penalty: float = _setting(0.1, _RELEASE_01_TRAIN)
    min_template_iou_gain: float = _setting(0.01, _RELEASE_01)
    min_template_rotation_gain_deg: float = _setting(0.5, _RELEASE_01)
    cell_shares: tuple[float, ...] = _setting((0.05, 0.1, 0.2, 0.35), _RELEASE_01)
    template_points: int = _setting(4096, _RELEASE_01)
    state_pad: float = _setting(0.1, _RELEASE_01)
    min_hinge_share: float = _setting(0.1, _RELEASE_01)
    min_hinge_separation: float = _setting(0.05, _RELEASE_01)
    min_template_gain: float = _setting(1.0, _RELEASE_01)
    label_biases: tuple[float, ...] = _setting((-0.05, -0.02, 0.0, 0.01, 0.02, 0.05, 0.1, 0.2, 0.4),
                                               _RELEASE_01_TEST)
    search_biases: tuple[float, ...] = _setting((0.0, 0.05, 0.1, 0.2, 0.4), _RELEASE_01_TEST)
    state_priors: tuple[float, ...] = _setting((0.0, 0.003, 0.01, 0.03), _RELEASE_01_TEST)
    min_root_faces_gain_deg: float = _setting(0.5, _RELEASE_01_TEST)
    min_root_shifts_gain_deg: float = _setting(0.5, _RELEASE_01_TRAIN)
    min_stretches_gain_deg: float = _setting(0.5, _RELEASE_01)
    min_state_correction_gain_deg: float = _setting(0.25, _RELEASE_01_TRAIN)
    min_state_correction_gain_m: float = _setting(0.001, _RELEASE_01)
    state_trim: float = _setting(3.0, _RELEASE_01)

    def __post_init__(self):
        checked_rule(self.consensus)
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(f.default, tuple):
                if isinstance(value, (str, bytes)) or not hasattr(value, "__iter__"):
                    raise BadInputError(f"calibration setting {f.name} must be a list, got {value!r}")
                value = tuple(value)
                object.__setattr__(self, f.name, value)
                if not value:
                    raise BadInputError(f"calibration setting {f.name} must not be empty")
            elif f.name != "consensus":
                kind = type(f.default)
                if isinstance(value, bool) or not isinstance(value, (int, float)) or (
                        kind is int and not isinstance(value, int)):
                    raise BadInputError(f"calibration setting {f.name} must be a {kind.__name__}, got {value!r}")
                if value < 0:
                    raise BadInputError(f"calibration setting {f.name} must be >= 0, got {value!r}")
        unknown = sorted(set(self.classifiers) - {"linear", "hidden"})
        if unknown:
            raise BadInputError(f"calibration setting classifiers: unknown {', '.join(unknown)} (known: linear, hidden)")
        if self.ransac_iterations < 1 or self.ransac_sample_size < 1 or self.folds < 2:
            raise BadInputError("calibration settings: ransac_iterations and ransac_sample_size must be >= 1, "
                                "folds >= 2")
        if not all(0.0 < share <= 1.0 for share in self.cell_shares):
            raise BadInputError(f"calibration setting cell_shares must lie in (0, 1], got {list(self.cell_shares)}")

    @property
    def search_steps(self) -> dict[str, float]:
        """The search's restarts in the order the calibration fits them, by their
        NetCalibration flag, and the gain that keeps each."""
        return {"root_faces": self.min_root_faces_gain_deg, "root_shifts": self.min_root_shifts_gain_deg,
                "stretches": self.min_stretches_gain_deg}

    def overrides(self) -> dict:
        """The fields that differ from the defaults, as plain JSON values (for a model's record)."""
        default = CalibrationConfig()
        return {f.name: list(v) if isinstance(v, tuple) else v for f in dataclasses.fields(self)
                if (v := getattr(self, f.name)) != getattr(default, f.name)}


def calibration_config(overrides: dict | None, where: str = "calibration settings") -> CalibrationConfig:
    """The :class:`CalibrationConfig` with ``overrides`` (field -> plain value) applied; an
    unknown field or a bad value is a BadInputError naming ``where``."""
    overrides = dict(overrides or {})
    check_fields(CalibrationConfig, overrides, where)
    return CalibrationConfig(**overrides)

