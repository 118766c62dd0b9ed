"""The OP-Align method as a plugin: a trained, calibrated network behind the Method interface.

``fit`` trains the network self-supervised and calibrates it on at most 20 labelled scans
(:mod:`opalign.train`, :mod:`opalign.calibrate`). ``predict`` runs the predict path of
:mod:`opalign.inference`: seeded samples, the network, the named stages, the consensus, and
every point's label. A model file is :mod:`opalign.inference.model_file`'s.
"""

from __future__ import annotations

import copy
import dataclasses
from typing import Sequence

import numpy as np

from .. import __version__
from ..calibrate import CalibrationConfig, calibrate_stages, calibration_config, check_stages
from ..calibrate.records import calibration_records
from ..data.io import validate_points
from ..data.scan import Scan
from ..errors import BadInputError
from ..inference.consensus import checked_rule
from ..inference.model_file import Model, load_model_file, save_model
from ..inference.predict import consensus_run, point_labels, sample_runs, samples_for
from ..prediction import Prediction
from ..train.config import TrainConfig
from ..train.data import build_training_set, reduce_scan
from ..train.loop import PREDICT_SEED, run_record, train_on_set
from .base import Method, NotFittedError

class OPAlignMethod(Method):
    """OP-Align (ECCV 2024): self-supervised object- and part-level alignment.

    category: the category; iterations: training steps of ``fit`` (None: the default config's);
    config: a :class:`opalign.train.config.TrainConfig` overriding the default (its category
    must agree). ``predict`` samples as many points as training fed the network
    (``num_points_``), seeded with :data:`opalign.train.loop.PREDICT_SEED` (and the seeds after
    it, where its consensus rule reads several samples: :attr:`consensus`).
    """

    name = "opalign"
    min_points = 16

    def __init__(self, category: str, iterations: int | None = None, config=None):
        super().__init__(category)
        self.iterations = iterations
        self.config = config

    # ------------------------------------------------------------------ fit
    def training_config(self):
        """The :class:`TrainConfig` ``fit`` uses."""

        config = self.config or TrainConfig(self.category)
        if config.category != self.category:
            raise BadInputError(f"training config is for {config.category!r}, the method for {self.category!r}")
        if self.iterations is not None:
            config = config.replace(iterations=int(self.iterations))
        return config

    def fit(self, scans: Sequence[Scan]) -> "OPAlignMethod":
        """Train on the scans' points and calibrate on their GT (at least one must have GT)."""

        config = self.training_config()
        scans = list(scans)
        reduced = [reduce_scan(scan, i, config) for i, scan in enumerate(scans)]
        data = build_training_set(reduced, config, f"{len(scans)} scans given to fit")
        result = train_on_set(config, data)
        self._set_fitted(result.net, result.calibration, run_record(result, {"command": "OPAlignMethod.fit"}),
                         config.num_points, PREDICT_SEED)
        return self

    @classmethod
    def from_training(cls, result, record: dict | None = None) -> "OPAlignMethod":
        """The method of a finished :func:`opalign.train.loop.train` run (rank 0)."""

        if result.calibration is None:
            raise BadInputError("this training result holds no calibration (not rank 0)")
        method = cls(result.config.category, config=result.config)
        method._set_fitted(result.net, result.calibration, run_record(result, record),
                           result.config.num_points, PREDICT_SEED)
        return method

    def recalibrated(self, scans: Sequence[Scan], labelled: int = 20, stages: str = "default",
                     command: str | None = None, config: CalibrationConfig | None = None) -> "OPAlignMethod":
        """A copy of this fitted method with its calibration fitted again, the one door for GT.

        scans: scans of the category; the first ``labelled`` of them that hold GT are read (and
        nothing of the others). stages: :data:`opalign.calibrate.stages.CALIBRATION_STAGES`;
        config: the calibration's settings (None: those this model was calibrated with, as its
        record keeps them; the defaults where it keeps none). The record keeps how many labelled
        scans the calibration read, its stages and the settings that differ from the defaults.
        """

        self._check_fitted()
        check_stages(stages)
        if not isinstance(labelled, int) or isinstance(labelled, bool) or labelled < 1:
            raise BadInputError(f"the calibration needs --labelled >= 1, got {labelled!r}")
        reduction = TrainConfig(self.category, calibration_scans=len(scans) or 1)
        records = []
        for index, scan in enumerate(scans):
            if scan.gt is None:
                continue
            records.append(reduce_scan(scan, index, reduction).record)
            if len(records) == labelled:
                break
        if not records:
            raise BadInputError("none of the scans holds ground truth, which the calibration reads")
        if config is None:
            config = calibration_config((self.record_.get("calibration") or {}).get("config"))
        calibration = calibrate_stages(self.net_, records, self.category, self.num_points_, stages, self.seed_,
                                       config=config)
        method = copy.copy(self)
        record = {k: v for k, v in self.record_.items() if not k.startswith("calibration_")}
        record.update(calibration_records(calibration))
        record["calibration"] = {"labelled_scans": len(records), "stages": stages, "config": config.overrides(),
                                 "opalign_version": __version__, **({"command": command} if command else {})}
        method._set_fitted(self.net_, calibration, record, self.num_points_, self.seed_)
        return method

    def _set_fitted(self, net, calibration, record: dict, num_points: int, seed: int) -> None:
        net.eval()
        self.net_ = net
        self.calibration_ = calibration
        self.record_ = record
        self.num_points_ = int(num_points)
        self.seed_ = int(seed)

    def to_device(self, device: str) -> "OPAlignMethod":
        """Move the network to "cpu" or "cuda" (predict inputs follow it)."""
        import torch

        if device == "cuda" and not torch.cuda.is_available():
            raise BadInputError("--device cuda: this torch sees no CUDA device")
        if hasattr(self, "net_"):
            self.net_.to(torch.device(device))
        return self

    # -------------------------------------------------------------- predict
    def _check_fitted(self) -> None:
        if not hasattr(self, "net_"):
            raise NotFittedError(f"the opalign method for {self.category!r} is neither fitted nor loaded")

    @property
    def consensus(self) -> str:
        """The consensus rule predict keeps a prediction by (:mod:`opalign.inference.consensus`):
        the model's calibration's, unless set: "one" reads a single sample, the fastest."""
        self._check_fitted()
        return self.calibration_.consensus

    @consensus.setter
    def consensus(self, rule: str) -> None:

        self._check_fitted()
        self.calibration_ = dataclasses.replace(self.calibration_, consensus=checked_rule(rule))

    def predict(self, points: np.ndarray) -> Prediction:
        """The prediction the calibration's consensus rule keeps among its samples'
        (:mod:`opalign.inference.predict`); its timing is the whole run's, each stage summed
        over the samples."""

        self._check_fitted()
        runs = self._sample_runs(points, samples_for(self.calibration_.consensus))
        pred = self._prediction(points, consensus_run(self.calibration_.consensus, runs))
        for stage in ("sample", "network", "calibrate"):
            pred.timing_ms[stage] = sum(run.timing_ms[stage] for run in runs)
        pred.timing_ms["total"] = sum(v for k, v in pred.timing_ms.items() if k != "total")
        return pred

    def sample_predictions(self, points: np.ndarray, samples: int) -> list[tuple[Prediction, float | None]]:
        """[(prediction, the articulation search's fit cost or None)]: the method run on each of
        ``samples`` samples of the points (seeds ``seed_ ..``), or on one where the points are no
        more than a sample; what a consensus rule chooses among."""
        self._check_fitted()
        return [(self._prediction(points, run), run.cost) for run in self._sample_runs(points, samples)]

    def _sample_runs(self, points: np.ndarray, samples: int) -> list:

        validate_points(points, self.min_points)
        return sample_runs(self.net_, self.calibration_, self.category_spec, np.asarray(points, dtype=np.float64),
                           self.num_points_, range(self.seed_, self.seed_ + samples))

    def _prediction(self, points: np.ndarray, run) -> Prediction:
        """The prediction of one :class:`opalign.inference.predict.SampleRun`, every point given
        its nearest sampled point's label; timing_ms: the run's stages, "segment", "total"."""

        labels, segment_ms = point_labels(run, points)
        timing = {**run.timing_ms, "segment": segment_ms}
        timing["total"] = sum(timing.values())
        return Prediction(self.category, self.name, run.parts, run.joints, labels, timing)

    # ------------------------------------------------------------ save/load
    def save(self, path: str) -> None:
        if not hasattr(self, "net_"):
            raise NotFittedError("cannot save an opalign method that was neither fitted nor loaded")

        save_model(path, self.model_)

    @classmethod
    def load(cls, path: str) -> "OPAlignMethod":

        model = load_model_file(path)
        method = cls(model.category)
        method._set_fitted(model.net, model.calibration, model.record, model.num_points, model.seed)
        return method

    @property
    def model_(self):
        """The fitted or loaded :class:`opalign.inference.model_file.Model`."""

        self._check_fitted()
        return Model(self.category, self.net_, self.calibration_, self.num_points_, self.seed_, self.record_)

    @property
    def record(self) -> dict:
        """How the fitted or loaded model was made (command, seed, data, steps, wall time...)."""
        if not hasattr(self, "record_"):
            raise NotFittedError("the opalign method is neither fitted nor loaded")
        return self.record_

    def __repr__(self) -> str:
        return f"OPAlignMethod(category={self.category!r}, iterations={self.iterations!r})"


__all__ = ["OPAlignMethod"]
