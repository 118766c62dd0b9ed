"""The OP-Align method as a plugin: a trained, calibrated network behind the Method interface.

``fit`` trains the network on the scans self-supervised and calibrates it on their GT
(:mod:`opalign.train.loop`); ``predict`` samples ``num_points`` of the input points (seeded, so
deterministic; stray returns left out where the calibration says, :mod:`opalign.data.strays`),
normalises them, runs the network, applies the calibration
(:mod:`opalign.train.calibrate`), maps the result back to the scan's frame and units, and gives
every input point the label of its nearest sampled point. Where the calibration keeps a
consensus rule (:mod:`opalign.train.consensus`), it does so for a few samples and keeps one
prediction. A model file is a checkpoint of
:mod:`opalign.train.checkpoint` (kind "model").
"""

from __future__ import annotations

import time
from typing import NamedTuple, Sequence

import numpy as np

from ..data.scan import Scan
from ..errors import BadInputError, one_line
from .base import Method, NotFittedError, Prediction

_MODEL_KEYS = ("category", "net_config", "state", "calibration", "predict", "record")


class _SampleRun(NamedTuple):
    """The method run on one sample: its observation, parts, joints, the sample's labels (n,),
    the articulation search's fit cost (None without a search), timing_ms of its stages."""

    obs: object
    parts: list
    joints: list
    labels: np.ndarray
    cost: float | None
    timing_ms: dict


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
        from ..train.config import TrainConfig

        config = self.config or TrainConfig(self.category)
        if config.category != self.category:
            raise BadInputError(f"training config is for {config.category!r}, the method for {self.category!r}")
        if self.iterations is not None:
            config = config.replace(iterations=int(self.iterations))
        return config

    def fit(self, scans: Sequence[Scan]) -> "OPAlignMethod":
        """Train on the scans' points and calibrate on their GT (at least one must have GT)."""
        from ..train.data import build_training_set, reduce_scan
        from ..train.loop import PREDICT_SEED, run_record, train_on_set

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
        from ..train.loop import PREDICT_SEED, run_record

        if result.calibration is None:
            raise BadInputError("this training result holds no calibration (not rank 0)")
        method = cls(result.config.category, config=result.config)
        method._set_fitted(result.net, result.calibration, run_record(result, record),
                           result.config.num_points, PREDICT_SEED)
        return method

    def recalibrated(self, scans: Sequence[Scan], labelled: int = 20, stages: str = "default",
                     command: str | None = None) -> "OPAlignMethod":
        """A copy of this fitted method with its calibration fitted again, the one door for GT.

        scans: scans of the category; the first ``labelled`` of them that hold GT are read (and
        nothing of the others). stages: :data:`opalign.train.calibrate.CALIBRATION_STAGES`.
        The record keeps how many labelled scans the calibration read and its stages.
        """
        import copy

        from ..train.calibrate import calibrate_stages, check_stages
        from ..train.config import TrainConfig
        from ..train.data import reduce_scan
        from ..train.loop import calibration_records

        self._check_fitted()
        check_stages(stages)
        if not isinstance(labelled, int) or isinstance(labelled, bool) or labelled < 1:
            raise BadInputError(f"the calibration needs --labelled >= 1, got {labelled!r}")
        config = TrainConfig(self.category, calibration_scans=len(scans) or 1)
        records = []
        for index, scan in enumerate(scans):
            if scan.gt is None:
                continue
            records.append(reduce_scan(scan, index, config).record)
            if len(records) == labelled:
                break
        if not records:
            raise BadInputError("none of the scans holds ground truth, which the calibration reads")
        calibration = calibrate_stages(self.net_, records, self.category, self.num_points_, stages, self.seed_)
        method = copy.copy(self)
        record = {k: v for k, v in self.record_.items() if not k.startswith("calibration_")}
        record.update(calibration_records(calibration))
        record["calibration"] = {"labelled_scans": len(records), "stages": stages,
                                 **({"command": command} if command else {})}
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
        """The consensus rule predict keeps a prediction by (:mod:`opalign.train.consensus`):
        the model's calibration's, unless set: "one" reads a single sample, the fastest."""
        self._check_fitted()
        return self.calibration_.consensus

    @consensus.setter
    def consensus(self, rule: str) -> None:
        import dataclasses

        from ..train.consensus import checked_rule

        self._check_fitted()
        self.calibration_ = dataclasses.replace(self.calibration_, consensus=checked_rule(rule))

    def predict(self, points: np.ndarray) -> Prediction:
        """The prediction the calibration's consensus rule keeps among those of
        :meth:`sample_predictions` (:mod:`opalign.train.consensus`); its timing is the whole
        run's, each stage summed over the samples."""
        from ..train.consensus import SAMPLES, chosen_sample

        self._check_fitted()
        rule = self.calibration_.consensus
        runs = self._sample_runs(points, 1 if rule == "one" else SAMPLES)
        kept = runs[chosen_sample(rule, np.stack([[p.rotation for p in run.parts] for run in runs]),
                                  [run.cost for run in runs])]
        pred = self._prediction(points, kept)
        for stage in ("sample", "network", "calibrate"):
            pred.timing_ms[stage] = sum(run.timing_ms[stage] for run in runs)
        pred.timing_ms["total"] = sum(v for k, v in pred.timing_ms.items() if k != "total")
        return pred

    def sample_predictions(self, points: np.ndarray, samples: int) -> list[tuple[Prediction, float | None]]:
        """[(prediction, the articulation search's fit cost or None)]: the method run on each of
        ``samples`` samples of the points (seeds ``seed_ ..``), or on one where the points are no
        more than a sample (every sample would hold them all); what a consensus rule chooses
        among."""
        self._check_fitted()
        return [(self._prediction(points, run), run.cost) for run in self._sample_runs(points, samples)]

    def _sample_runs(self, points: np.ndarray, samples: int) -> list["_SampleRun"]:
        """The runs of :meth:`sample_predictions`, the labels not yet given to every point."""
        from ..data.io import validate_points
        from ..runtime import single_threaded
        from ..train.calibrate import assemble, observe

        validate_points(points, self.min_points)
        points = np.asarray(points, dtype=np.float64)
        runs = []
        for seed in range(self.seed_, self.seed_ + (1 if len(points) <= self.num_points_ else samples)):
            # One cloud is too small work for two threads (opalign.runtime), for the network and
            # for the articulation search's kernels alike; a CUDA network is unaffected.
            with single_threaded():
                obs = observe(self.net_, points, self.num_points_, seed, self.calibration_.drop_strays,
                              self.calibration_.part_icp, self.calibration_.template_frame)
                start = time.perf_counter()
                parts, joints, labels, cost = assemble(self.calibration_, self.category_spec, obs)
            runs.append(_SampleRun(obs, parts, joints, labels, cost,
                                   {**obs.timing_ms, "calibrate": (time.perf_counter() - start) * 1e3}))
        return runs

    def _prediction(self, points: np.ndarray, run: "_SampleRun") -> Prediction:
        """The prediction of one of :meth:`_sample_runs`, every point given its nearest sampled
        point's label; timing_ms: the run's stages, "segment" and their "total"."""
        from ..data.normalise import propagate_labels

        start = time.perf_counter()
        labels = propagate_labels(run.obs.sample, run.labels, np.asarray(points, dtype=np.float64), run.obs.rows)
        timing = {**run.timing_ms, "segment": (time.perf_counter() - start) * 1e3}
        timing["total"] = sum(timing.values())
        return Prediction(self.category, self.name, run.parts, run.joints, labels, timing)

    # ------------------------------------------------------------ save/load
    def save(self, path: str) -> None:
        if not hasattr(self, "net_"):
            raise NotFittedError("cannot save an opalign method that was neither fitted nor loaded")
        from ..train.checkpoint import save_checkpoint

        state = {k: v.detach().cpu() for k, v in self.net_.state_dict().items()}
        save_checkpoint(path, "model", {
            "category": self.category,
            "net_config": self.net_.config.to_dict(),
            "state": state,
            "calibration": self.calibration_.to_dict(),
            "predict": {"num_points": self.num_points_, "seed": self.seed_},
            "record": self.record_,
        })

    @classmethod
    def load(cls, path: str) -> "OPAlignMethod":
        from ..categories import CATEGORIES
        from ..nn import NetConfig, OPAlignNet
        from ..train.calibrate import NetCalibration
        from ..train.checkpoint import load_checkpoint

        data = load_checkpoint(path, "model", _MODEL_KEYS)
        try:
            category = str(data["category"])
            if category not in CATEGORIES:
                raise BadInputError(f"unknown category {category!r}")
            method = cls(category)
            num_points, seed = int(data["predict"]["num_points"]), int(data["predict"]["seed"])
            if num_points < 2 or seed < 0:
                raise BadInputError(f"predict sampling of {num_points} points, seed {seed}")
            config = NetConfig.from_dict(dict(data["net_config"]))
            expected = NetConfig.for_category(category)
            if (config.num_parts, config.joints, config.joint_types) != (
                    expected.num_parts, expected.joints, expected.joint_types):
                raise BadInputError(f"the network's parts and joints do not fit category {category!r}")
            net = OPAlignNet(config)
            net.load_state_dict(data["state"])
            calibration = NetCalibration.from_dict(data["calibration"], method.category_spec)
        except BadInputError as err:
            raise BadInputError(err.problem, path) from None
        except (RuntimeError, KeyError, TypeError, ValueError) as err:
            raise BadInputError(f"not a usable opalign model ({type(err).__name__}: {one_line(err)})",
                                path) from None
        if not all(bool(v.isfinite().all()) for v in data["state"].values() if v.is_floating_point()):
            raise BadInputError("the opalign model holds non-finite weights", path)
        method._set_fitted(net, calibration, dict(data["record"]), num_points, seed)
        return method

    @property
    def record(self) -> dict:
        """How the fitted or loaded model was made (command, seed, data, steps, wall time...)."""
        if not hasattr(self, "record_"):
            raise NotFittedError("the opalign method is neither fitted nor loaded")
        return self.record_

    def __repr__(self) -> str:
        return f"OPAlignMethod(category={self.category!r}, iterations={self.iterations!r})"


__all__ = ["OPAlignMethod"]
