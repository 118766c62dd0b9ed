"""The training configuration: every number a run depends on, in one record saved with it.

Units: points are in the network frame (centred, mean radius 0.5); times in seconds. Defaults
are sized for the CPU budget of DESIGN.md (one category within 45 minutes on 2 cores, data
generation and calibration included); see :data:`DEFAULT_ITERATIONS` for how.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ..calibrate import CALIBRATION_STAGES, calibration_config
from ..categories import FROM_ABOVE, UPRIGHT, get_category
from ..errors import BadInputError, check_fields
from ..nn import NetConfig
from .losses import LossConfig

#: Steps of a default run, the most it takes. Measured on the 2-core machine (batch 16, 1024
#: points, torch's 2 threads): 0.46-0.54 s a step with the paper's network, 0.66 s with the
#: default recipe's (800 suitcase steps in 527 s, the other core free), 0.70-0.90 s on a machine
#: half as fast. ``time_limit_s`` ends the loop early where it would overrun, keeping back time
#: for the calibration (3 s per calibration scan, :mod:`opalign.train.loop`), whose deadline is
#: the budget's end, so the run fits its 45 minutes: the default eyeglasses run took 39 min 23 s
#: (data 34 s, 1,089 steps in 854 s, calibration 1,469 s with 5 of its 9 template builds).
DEFAULT_ITERATIONS = 4000

#: The default recipe's three departures from the paper, each measured with
#: scripts/diagnose_training.py (docs/dev/diagnostics/) on suitcases and then on the test splits
#: (docs/results.md):
#: - a per-instance stretch of Y_base (NetConfig.recon_stretch, bound 0.2): without it, a Y
#:   pinned to the template's proportions makes the part level fit each instance's proportions
#:   instead of the joint (24 suitcase instances segment at IoU 0.38 in 600 steps, one instance
#:   at 0.89); with it, at 0.89 again (w_regS = 30), and the shipped-setting suitcase goes from
#:   37 % to 89 % on its test split;
#: - 3 times the paper's L_regS weight (our plain-distance L_regS pulls about 6 times less near
#:   zero than the authors' saturating form; with the paper's weight the object frame's spread
#:   across instances wanders, at 48-95 degrees in 300 steps even with the stretch; 100, the
#:   previous recipe, holds the frame but leaves the stretched run at 0.70);
#: - segmentation logits centred per cloud (without, every cloud collapses into one part within
#:   100 steps of the part terms).
#: The loss and network records themselves (LossConfig, NetConfig) keep the paper's values as
#: defaults.
RECIPE_LOSS = {"w_regS": 30.0}
RECIPE_NET = {"part_centre_logits": True, "recon_stretch": 0.2}

#: The sensor-cue prior of the anchor selection (NetConfig.up_cone_deg, view_cone_deg) by how a
#: category is seen (:data:`opalign.categories.VIEWINGS`). Upright objects: a camera pitched down
#: by up to 60 degrees and rolled by a few keeps its up axis within about 61 degrees of the
#: network's up axis (the cone admits 60 around the mean image, which sits about halfway); a camera
#: on the front side sees the object from within 83 degrees of the front (the cone: 90). This
#: rules out a box turned upside down, on its side, or back to front. Objects lying flat and seen
#: from above at any heading: the camera's up axis says nothing, and the direction to the camera
#: stays within 55 degrees of the object's up (the cone: 60), which rules out the object
#: turned over. Measured on the validation split (docs/results.md): the laptop's mean part
#: rotation under the paper's calibration, 118.8 degrees without the prior, 19.8 with it.
CUE_CONES = {UPRIGHT: {"up_cone_deg": 60.0, "view_cone_deg": 90.0},
             FROM_ABOVE: {"up_cone_deg": None, "view_cone_deg": 60.0}}


def recipe_net(category: str) -> dict:
    """The default recipe's network overrides for ``category``: :data:`RECIPE_NET` and the
    category's :data:`CUE_CONES`."""
    return {**RECIPE_NET, **CUE_CONES[get_category(category).viewed]}


@dataclass(frozen=True)
class TrainConfig:
    """One training run of the OP-Align network on one category.

    category:        the category trained (SPEC section 1).
    iterations:      optimiser steps.
    batch_size:      clouds per step, summed over every process of a distributed run (it must
                     divide by their number): the same global batch whatever the process count.
    num_points:      points per cloud fed to the network (the paper: 1024).
    lr:              Adam's learning rate at step 0; halved every ``lr_halve_every`` steps (the
                     paper: 1e-4 halved every 5,000 of 20,000; a run 5 times shorter starts
                     higher, as the short runs that found a consistent frame did, and halves at
                     the same fractions of its length). The schedule counts absolute steps, so
                     a run resumed with more iterations continues the same curve.
    seed:            data generation, per-step sampling and augmentation, weight initialisation:
                     the same seed gives the same loss curve.
    num_scans / num_instances: the data generated when no folder is given (instances = distinct
                     objects; the rest are other views and joint states of them).
    pool_points:     points kept per training scan (a seeded sample); each step draws
                     ``num_points`` of them without replacement.
    noise:           standard deviation of the Gaussian jitter added after the random rotation.
    outliers / outlier_spread: the share of each cloud's points moved off by a further Gaussian
                     offset of ``outlier_spread`` metres per coordinate, as a sensor's stray
                     returns (0: none; the generated scans hold flying pixels already). 3 % by
                     default: on the 200-scan test split with 3 % stray points, the suitcase's
                     part rotation error went from 5.68 to 3.59 degrees, the washer's from 11.20
                     to 8.97, the laptop's from 23.38 to 9.89, and on clean scans the suitcase's
                     from 4.26 to 3.45 and the drawer's from 6.05 to 5.00, where the laptop's
                     rose from 3.78 to 4.59 (docs/dev/limitations-0.1.md). A config written before the
                     field had none.
    checkpoint_every: steps between training checkpoints (0: none until the end).
    time_limit_s:    wall-clock budget of the whole run (data, training, calibration); the
                     training loop stops early when it would overrun it (None: no limit).
    calibration_scans: the labelled scans the calibration reads: the training scans numbered
                     below this that hold GT (the only GT any step reads; 20 by default; 0:
                     none, and the model predicts in its own learned frame).
    calibration_stages: which stages the calibration fits on them
                     (:data:`opalign.calibrate.stages.CALIBRATION_STAGES`: "paper", "default",
                     or the opt-in "supervised"). A config written before the field was
                     calibrated the supervised way.
    calibration:     overrides of :class:`opalign.calibrate.CalibrationConfig` fields (plain
                     JSON values): the calibration's thresholds, gains and grids.
    net / loss:      overrides of :class:`opalign.nn.NetConfig` and
                     :class:`opalign.train.LossConfig` fields (plain JSON values); by default
                     the recipe's (:func:`recipe_net`, :data:`RECIPE_LOSS`); ``{}`` trains with
                     the paper's values throughout.
    """

    category: str
    iterations: int = DEFAULT_ITERATIONS
    batch_size: int = 16
    num_points: int = 1024
    lr: float = 5e-4
    lr_halve_every: int = 1000
    seed: int = 0
    num_scans: int = 500
    num_instances: int = 50
    pool_points: int = 2048
    noise: float = 1e-3
    outliers: float = 0.03
    outlier_spread: float = 0.1
    checkpoint_every: int = 100
    time_limit_s: float | None = 40 * 60.0
    calibration_scans: int = 20
    calibration_stages: str = "default"
    calibration: dict = field(default_factory=dict)
    net: dict | None = None
    loss: dict = field(default_factory=lambda: dict(RECIPE_LOSS))

    def __post_init__(self):
        get_category(self.category)
        if self.net is None:
            object.__setattr__(self, "net", recipe_net(self.category))
        positive = ("iterations", "batch_size", "num_points", "lr_halve_every", "num_scans",
                    "num_instances", "pool_points")
        for name in positive:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise BadInputError(f"training config: {name} must be an integer >= 1, got {value!r}")
        if not isinstance(self.calibration_scans, int) or isinstance(self.calibration_scans, bool) \
                or self.calibration_scans < 0:
            raise BadInputError(f"training config: calibration_scans must be an integer >= 0, "
                                f"got {self.calibration_scans!r}")
        if self.num_points > self.pool_points:
            raise BadInputError(
                f"training config: num_points ({self.num_points}) exceeds pool_points ({self.pool_points})"
            )
        if self.num_instances > self.num_scans:
            raise BadInputError(
                f"training config: num_instances ({self.num_instances}) exceeds num_scans ({self.num_scans})"
            )
        if not (self.lr > 0 and self.noise >= 0 and self.seed >= 0 and self.checkpoint_every >= 0):
            raise BadInputError("training config: need lr > 0, noise >= 0, seed >= 0, checkpoint_every >= 0")
        if not (0.0 <= self.outliers <= 1.0 and self.outlier_spread > 0):
            raise BadInputError(f"training config: need outliers in 0..1 and outlier_spread > 0, got "
                                f"{self.outliers!r} and {self.outlier_spread!r}")
        if self.calibration_stages not in CALIBRATION_STAGES:
            raise BadInputError(f"training config: calibration_stages must be one of {', '.join(CALIBRATION_STAGES)}, "
                                f"got {self.calibration_stages!r}")
        if self.time_limit_s is not None and not self.time_limit_s > 0:
            raise BadInputError(f"training config: time_limit_s must be > 0 or None, got {self.time_limit_s}")
        # Unknown loss, network or calibration fields fail here, before minutes of data generation.
        if not (isinstance(self.loss, dict) and isinstance(self.net, dict) and isinstance(self.calibration, dict)):
            raise BadInputError("training config: loss, net and calibration must be JSON objects of field overrides")
        LossConfig.from_dict(self.loss)
        calibration_config(self.calibration, "training config: calibration")
        NetConfig.for_category(self.category, **self.net)

    def lr_at(self, step: int) -> float:
        """The learning rate of step ``step`` (0-based)."""
        return self.lr * 0.5 ** (step // self.lr_halve_every)

    def replace(self, **changes) -> "TrainConfig":
        check_fields(type(self), changes, "training config")
        return dataclasses.replace(self, **changes)

    def merged(self, **changes) -> "TrainConfig":
        """:meth:`replace`, except that ``loss``, ``net`` and ``calibration`` mappings join this
        config's own (the recipe's, by default) instead of replacing them."""
        for key in ("loss", "net", "calibration"):
            if isinstance(changes.get(key), dict):
                changes[key] = {**getattr(self, key), **changes[key]}
        return self.replace(**changes)

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> "TrainConfig":
        check_fields(cls, data, "training config")
        # A config written before the stray points existed trained without them; one written
        # before the stage sets was calibrated with every stage.
        return cls(**{"outliers": 0.0, "calibration_stages": "supervised", **data})

    def same_curve_as(self, other: "TrainConfig") -> list[str]:
        """Names of the fields that differ and change the loss curve (all but the run's length,
        checkpointing and time budget): what a resumed run must share with its checkpoint."""
        free = {"iterations", "checkpoint_every", "time_limit_s", "calibration_scans", "calibration_stages",
                "calibration"}
        mine, theirs = self.to_dict(), other.to_dict()
        return sorted(k for k in mine if k not in free and mine[k] != theirs[k])


__all__ = ["CUE_CONES", "DEFAULT_ITERATIONS", "RECIPE_LOSS", "RECIPE_NET", "TrainConfig", "recipe_net"]
