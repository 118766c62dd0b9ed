"""Train the shipped opalign models, one per category, with the default training config.

    .venv/bin/python scripts/train_models.py [--categories laptop,...] [--work build/opalign_models]
                                             [--iterations N] [--test-scans 100] [--force]
                                             [--loss JSON] [--net JSON] [--recalibrate]
                                             [--last-steps] [--strays] [--consensus]
                                             [--ship MODEL.pt]

Per category: generate the training scans in memory (seed 0), train, calibrate (the only GT
use), score on a generated test split, then copy the model to
opalign/models/opalign/<category>.pt with <category>.json beside it (command, seed, data,
iterations, wall time, test-split figures). Resumable: a category whose model and record are
in the package is skipped (unless --force), and an interrupted one continues from its training
state in the work folder. Progress goes to <work>/train_models.log. ``--recalibrate`` trains
nothing: it calibrates the shipped categories' models (kept in the work folder) again with this
version's calibration and scores them again. ``--last-steps`` refits only the calibration's
last steps, the search again from the root's faces, from its shifts and with the template
stretched, and the state correction (:mod:`opalign.train.states`), on the same training scans,
the rest of the shipped calibration kept, and scores the models again. ``--strays`` chooses
again, for each shipped model, whether predict leaves stray returns out of its sample
(:mod:`opalign.data.strays`; a calibration fitted since does, one fitted before did not): on the
generator's validation split (300 scans of 30 objects that neither the training nor the test
split shows), clean and with 3 % stray points, the setting with the lower sum of the two mean
rotation errors; then it scores the model on the test split. ``--consensus`` chooses, on the same
scans, which of a few samples' predictions predict keeps (:mod:`opalign.train.consensus`): the
rule with the lowest sum of the two, the first sample alone unless another rule lowers the sum
by MIN_CONSENSUS_GAIN_DEG (it costs their time). ``--ship MODEL.pt`` trains
nothing: it scores a model that ``opalign train`` wrote (its category's, the one category given)
and ships it with a record made from the model's own (its command, config, steps, wall time).

The run has no time budget (``time_limit_s=None``): every category trains its full default
length, which changes nothing but the length; the record holds the wall time it took.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import shutil
import sys
import time
from pathlib import Path

from opalign import __version__
from opalign.categories import CATEGORIES

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "opalign" / "models" / "opalign"


def _log_progress(category: str, log: logging.Logger, every: int = 100):
    def progress(phase, done, total, info):
        if phase == "train" and (done % every == 0 or done == total):
            terms = " ".join(f"{k}={v:.4g}" for k, v in info.items())
            log.info("%s train %d/%d %s", category, done, total, terms)
        elif phase != "train" and done == total:
            log.info("%s %s done (%d)", category, phase, total)
    return progress


def _test_dir(work: Path, category: str, num: int, seed: int = 0, split: str = "test") -> Path:
    """<work>/<split>/<category>: ``num`` scans of the generator's split ``split`` with ``seed``,
    made once (a stamp says they are complete)."""
    from opalign.data.generate import generate_dataset

    folder = work / split / category
    stamp = folder / f".complete-{num}"
    if not stamp.exists():
        generate_dataset(category, num, folder, seed=seed, split=split, workers=2)
        stamp.touch()
    return folder


def equivalent_cli(config) -> str:
    """The `opalign train` line that trains ``config`` (a TrainConfig) again with this version's
    defaults: its fields that differ from them in --config."""
    from opalign.train.config import TrainConfig

    default = TrainConfig(config.category).to_dict()
    overrides = {k: v for k, v in config.to_dict().items()
                 if k not in ("category", "seed", "iterations", "time_limit_s") and v != default[k]}
    return (f"opalign train --category {config.category} --seed {config.seed} --iterations {config.iterations} "
            f"--time-limit 0" + (f" --config '{json.dumps(overrides)}'" if overrides else ""))


def train_category(category: str, args, log: logging.Logger) -> dict:
    from opalign.train.config import TrainConfig
    from opalign.train.loop import train_model

    work = Path(args.work)
    overrides = {k: json.loads(v) for k, v in (("loss", args.loss), ("net", args.net)) if v is not None}
    config = TrainConfig(category, time_limit_s=None).merged(**overrides)
    if args.iterations:
        config = config.replace(iterations=args.iterations)
    model = work / f"{category}.pt"
    checkpoint = work / f"{category}.pt.train"
    resume = checkpoint.exists()
    log.info("%s: %s (%s)", category, "resuming" if resume else "starting", config)
    command = " ".join(["python", *sys.argv])
    result = train_model(config, model, resume=resume, progress=_log_progress(category, log),
                         workers=2, record={"command": command}, checkpoint=str(checkpoint))
    record = {
        "method": "opalign",
        "category": category,
        "opalign_version": __version__,
        "command": command,
        "equivalent_cli": equivalent_cli(config),
        "seed": config.seed,
        "data": result.source,
        "iterations": config.iterations,
        "steps": result.steps,
        "wall_time_s": {k: round(v, 1) for k, v in result.seconds.items()},
        "config": config.to_dict(),
    }
    record = score_and_ship(category, model, result.calibration, record, args)
    checkpoint.unlink(missing_ok=True)
    return record


def _calibrate_again(category: str, args, log: logging.Logger, step: str) -> dict:
    """Fit the work folder's trained model's calibration again on its training scans, regenerated
    from its config, then score and ship it: all of it with this version's calibration (``step``
    "recalibrated", reading as many training scans as this version's default does), or its
    last steps alone (the search steps and the state correction), the rest kept
    ("last_steps_refitted")."""
    from opalign.methods.opalign import OPAlignMethod
    from opalign.train.calibrate import calibrate_net, fit_last_steps
    from opalign.train.config import TrainConfig
    from opalign.train.loop import PREDICT_SEED, load_training_set

    model = Path(args.work) / f"{category}.pt"
    record = json.loads((Path(args.out) / f"{category}.json").read_text())
    method = OPAlignMethod.load(str(model))
    if step == "recalibrated":
        scans = TrainConfig(category).calibration_scans
        config = TrainConfig.from_dict({**method.record_["config"], "calibration_scans": scans})
        method.record_["config"] = record["config"] = config.to_dict()
    else:
        config = TrainConfig.from_dict(method.record_["config"])
    data = load_training_set(config, workers=2)
    start = time.perf_counter()
    if step == "recalibrated":
        calibration = calibrate_net(method.net_, data.calibration, category, config.num_points, PREDICT_SEED)
    else:
        calibration = fit_last_steps(method.net_, method.calibration_, data.calibration, category,
                                     config.num_points, PREDICT_SEED)
    method.calibration_ = calibration
    method.save(str(model))
    seconds = time.perf_counter() - start
    log.info("%s: %s in %.0f s: %s", category, step, seconds,
             calibration.parts if step == "recalibrated"
             else f"root faces {calibration.root_faces_cross_validated}, shifts "
                  f"{calibration.root_shifts_cross_validated}, stretches {calibration.stretches_cross_validated}, "
                  f"{calibration.state_correction}")
    record[step] = {"opalign_version": __version__, "command": " ".join(["python", *sys.argv]),
                    "calibrate_s" if step == "recalibrated" else "fit_s": round(seconds, 1)}
    return score_and_ship(category, model, calibration, record, args)


#: What ``--strays`` and ``--consensus`` choose on: the validation split's scans (30 objects that neither the
#: training nor the test split shows; the first choice, on 100 scans of the test split's first ten
#: objects in other views, read too few objects), its seed, and the stray points' share.
VALIDATION_SCANS, VALIDATION_SEED, VALIDATION_STRAYS = 300, 1, 0.03


def choose_strays(category: str, args, log: logging.Logger) -> dict:
    """Whether the shipped model of ``category`` drops stray returns from its sample: the setting
    whose mean rotation errors on the validation split, clean plus with VALIDATION_STRAYS of the
    points stray, sum lower; the model shipped with it and scored on the test split."""
    import dataclasses

    from opalign.eval.perturb import Perturbation
    from opalign.eval.runner import evaluate_dir
    from opalign.methods.opalign import OPAlignMethod

    folder = _test_dir(Path(args.work), category, VALIDATION_SCANS, VALIDATION_SEED, "val")
    out = Path(args.out)
    method = OPAlignMethod.load(str(out / f"{category}.pt"))
    figures = {}
    for drop in (False, True):
        method.calibration_ = dataclasses.replace(method.calibration_, drop_strays=drop)
        figures["on" if drop else "off"] = [
            round(float(evaluate_dir(method, str(folder), perturbation=noise).summary["rot_err_deg"]), 3)
            for noise in (None, Perturbation(outlier_share=VALIDATION_STRAYS))]
    drop = sum(figures["on"]) < sum(figures["off"])
    method.calibration_ = dataclasses.replace(method.calibration_, drop_strays=drop)
    log.info("%s: drop strays %s (rotation clean, %g stray: %s)", category, drop, VALIDATION_STRAYS, figures)
    return _ship_choice(category, method, "strays_chosen", {"drop_strays": drop}, figures, args)


def _ship_choice(category: str, method, key: str, choice: dict, figures: dict, args) -> dict:
    """Ship ``method`` (the shipped model of ``category`` with a setting chosen on the validation
    split) with its record's ``key`` saying what was chosen (``choice``), how, and the figures
    (each setting's clean and stray mean rotation errors) it was chosen by; scored on the test
    split (:func:`score_and_ship`)."""
    model = Path(args.work) / f"{category}.pt"
    method.save(str(model))
    record = json.loads((Path(args.out) / f"{category}.json").read_text())
    record[key] = {
        "opalign_version": __version__, "command": " ".join(["python", *sys.argv]), **choice,
        "validation": f"opalign generate --category {category} --num {VALIDATION_SCANS} --seed {VALIDATION_SEED} "
                      f"--split val",
        "rotation_deg_clean_and_stray": figures}
    return score_and_ship(category, model, method.calibration_, record, args)


#: What a consensus rule must lower the sum of the validation split's clean and stray mean
#: rotation errors by (degrees) to be kept over the first sample alone, which takes a third of
#: the time.
MIN_CONSENSUS_GAIN_DEG = 0.5


def choose_consensus(category: str, args, log: logging.Logger) -> dict:
    """The consensus rule of the shipped model of ``category`` (:mod:`opalign.train.consensus`):
    each rule's mean rotation errors on the validation split (``--strays``'), clean and with
    VALIDATION_STRAYS of the points stray, read off the same samples' predictions; the model
    shipped with the chosen rule and scored on the test split."""
    import numpy as np

    from opalign.data.io import read_scan
    from opalign.eval.metrics import score_scan
    from opalign.eval.perturb import Perturbation
    from opalign.eval.runner import list_scans
    from opalign.methods.opalign import OPAlignMethod
    from opalign.train.consensus import CONSENSUS_RULES, SAMPLES, chosen_sample

    folder = _test_dir(Path(args.work), category, VALIDATION_SCANS, VALIDATION_SEED, "val")
    method = OPAlignMethod.load(str(Path(args.out) / f"{category}.pt"))
    errors = {rule: [[], []] for rule in CONSENSUS_RULES}
    for column, noise in enumerate((None, Perturbation(outlier_share=VALIDATION_STRAYS))):
        # As evaluate_dir perturbs: seeded by the scan's place in the sorted list.
        for index, path in enumerate(list_scans(str(folder))):
            scan = read_scan(path)
            points = scan.points if noise is None else noise.apply(scan.points, index)
            candidates = method.sample_predictions(points, SAMPLES)
            rotations = np.stack([[p.rotation for p in pred.parts] for pred, _ in candidates])
            for rule in CONSENSUS_RULES:
                pred = candidates[chosen_sample(rule, rotations, [cost for _, cost in candidates])][0]
                errors[rule][column].extend(score_scan(pred, scan.gt, category)["rot_err_deg"])
    figures = {rule: [round(float(np.mean(e)), 3) for e in pair] for rule, pair in errors.items()}
    best = min(CONSENSUS_RULES[1:], key=lambda rule: sum(figures[rule]))
    rule = best if sum(figures["one"]) - sum(figures[best]) >= MIN_CONSENSUS_GAIN_DEG else "one"
    method.consensus = rule
    log.info("%s: consensus %s (rotation clean, %g stray: %s)", category, rule, VALIDATION_STRAYS, figures)
    return _ship_choice(category, method, "consensus_chosen", {"consensus": rule, "samples": SAMPLES}, figures, args)


def ship_trained(category: str, path: str, args, log: logging.Logger) -> dict:
    """Score the model ``opalign train`` wrote at ``path`` and ship it, its record built from the
    model's own: the command that made it, and the `opalign train` line that trains its config
    again (the fields that differ from the defaults in --config)."""
    from opalign.methods.opalign import OPAlignMethod
    from opalign.train.config import TrainConfig

    method = OPAlignMethod.load(path)
    made = method.record_
    if method.category != category:
        raise SystemExit(f"{path}: a {method.category} model, not a {category} one")
    config = TrainConfig.from_dict(made["config"])
    model = Path(args.work) / f"{category}.pt"
    shutil.copyfile(path, model)
    log.info("%s: shipping %s (%s)", category, path, made["command"])
    record = {"method": "opalign", "category": category, "opalign_version": __version__,
              "command": made["command"], "equivalent_cli": equivalent_cli(config),
              **{key: made[key] for key in ("seed", "data", "iterations", "steps", "wall_time_s", "config")}}
    return score_and_ship(category, model, method.calibration_, record, args)


def score_and_ship(category: str, model: Path, calibration, record: dict, args) -> dict:
    """Score ``model`` on the generated test split, then copy it and its record (``record`` plus
    the figures) into the package, each atomically."""
    from opalign.eval.runner import evaluate_dir
    from opalign.methods.opalign import OPAlignMethod
    from opalign.train.loop import calibration_records

    test = _test_dir(Path(args.work), category, args.test_scans)
    evaluation = evaluate_dir(OPAlignMethod.load(str(model)), str(test))
    record = {
        **record,
        "test": {"data": f"opalign generate --category {category} --num {args.test_scans} --seed 0 "
                         f"--split test", **evaluation.summary},
        "calibration_direction_error_deg": [float(v) for v in calibration.direction_error_deg],
        "calibration_inlier_fraction": [float(v) for v in calibration.parts.inlier_fraction],
        **calibration_records(calibration),
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    tmp = out / f".{category}.pt.tmp"
    shutil.copyfile(model, tmp)
    os.replace(tmp, out / f"{category}.pt")
    tmp_json = out / f".{category}.json.tmp"
    tmp_json.write_text(json.dumps(record, indent=2, default=float) + "\n")
    os.replace(tmp_json, out / f"{category}.json")
    return record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--categories", default=",".join(CATEGORIES))
    parser.add_argument("--work", default=str(ROOT / "build" / "opalign_models"),
                        help="folder for training states, test scans and the log")
    parser.add_argument("--iterations", type=int, help="override the default training length")
    parser.add_argument("--test-scans", type=int, default=100, help="generated test scans scored per category")
    parser.add_argument("--force", action="store_true", help="retrain categories already shipped")
    parser.add_argument("--recalibrate", action="store_true",
                        help="calibrate and score the shipped categories' trained models again, no training")
    parser.add_argument("--last-steps", action="store_true",
                        help="fit the shipped categories' root faces and state corrections again, the rest of their "
                             "calibration kept")
    parser.add_argument("--strays", action="store_true",
                        help="choose again on a validation split whether each shipped model drops stray returns")
    parser.add_argument("--consensus", action="store_true",
                        help="choose on the validation split which of a few samples' predictions each shipped model "
                             "keeps")
    parser.add_argument("--ship", metavar="MODEL.pt",
                        help="score and ship this model that `opalign train` wrote (one category), no training")
    parser.add_argument("--loss", help="JSON object of LossConfig fields, merged into the default recipe's")
    parser.add_argument("--net", help="JSON object of NetConfig fields, merged into the default recipe's")
    parser.add_argument("--out", default=str(OUT), help="where the models go (default: inside the package)")
    args = parser.parse_args()
    work = Path(args.work)
    work.mkdir(parents=True, exist_ok=True)
    logging.basicConfig(filename=work / "train_models.log", level=logging.INFO,
                        format="%(asctime)s %(message)s")
    log = logging.getLogger("train_models")
    log.addHandler(logging.StreamHandler(sys.stdout))
    if args.ship and len(args.categories.split(",")) != 1:
        parser.error("--ship ships one category's model: give it with --categories")
    for category in args.categories.split(","):
        if category not in CATEGORIES:
            parser.error(f"unknown category {category!r}")
        if args.ship:
            ship_trained(category, args.ship, args, log)
            continue
        out = Path(args.out)
        shipped = (out / f"{category}.pt").exists() and (out / f"{category}.json").exists()
        if args.strays or args.consensus:
            if shipped:
                record = (choose_strays if args.strays else choose_consensus)(category, args, log)
                log.info("%s: test rotation now %.2f deg", category, record["test"]["rot_err_deg"])
            continue
        if args.recalibrate or args.last_steps:
            if shipped:
                _calibrate_again(category, args, log, "recalibrated" if args.recalibrate else "last_steps_refitted")
            continue
        if not args.force and shipped:
            log.info("%s: shipped already, skipped (--force retrains)", category)
            continue
        start = time.perf_counter()
        record = train_category(category, args, log)
        t = record["test"]
        log.info("%s: done in %.0f s; test IoU %.1f %%, rotation %.2f deg, direction %.2f deg", category,
                 time.perf_counter() - start, t["miou_pct"], t["rot_err_deg"], t["dir_err_deg"])


if __name__ == "__main__":
    main()
