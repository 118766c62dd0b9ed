"""`opalign`: the command line (SPEC section 5). Heavy imports live inside the callbacks so
that `--help` stays fast."""

from __future__ import annotations

import json
import sys

import click

from opalign import __version__

from opalign.files import atomic_output

from .common import fail, handle_errors, progress
from .generate import generate


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="opalign")
def cli():
    """Articulated object pose estimation from one single-view point cloud.

    Each part's segmentation and 6D pose, and each joint's pivot, direction and state, for an
    object of a known category (OP-Align, ECCV 2024), with an Open3D ICP baseline beside it.
    """


METHOD_HELP = "Method to use (registered plugins: see `opalign models`)."
CONSENSUS_HELP = ("opalign only: which of three samples' predictions of a full scan to keep: one (a single sample, "
                  "the fastest), medoid or cost [default: the model's own rule].")


def consensus_option(func):
    return click.option("--consensus", type=click.Choice(["one", "medoid", "cost"]), help=CONSENSUS_HELP)(func)


def set_consensus(estimator, consensus: str | None, method: str) -> None:
    """The opalign method's consensus rule set to ``consensus`` where given; BadInputError for a
    method without one."""
    from opalign.errors import BadInputError

    if consensus is None:
        return
    if not hasattr(type(estimator), "consensus"):
        raise BadInputError(f"--consensus is the opalign method's; the {method} method reads no samples to choose among")
    estimator.consensus = consensus


# Written out so that --help needs no numpy; tests/cli/test_cli_camera.py pins them to the library's.
CROP_CLUSTERS = ("centre", "largest", "nearest")
CROP_HELP = ("Cut the object out of a scene first: auto (remove the large planes, cluster, keep a cluster) or "
             "box:xmin,ymin,zmin,xmax,ymax,zmax (camera frame, metres). An .npz with a detection mask keeps it.")


@cli.command()
@click.argument("scans", nargs=-1, type=click.Path())
@click.option("--model", required=True, help="A category name (shipped model) or a checkpoint file.")
@click.option("--method", default="opalign", show_default=True, help=METHOD_HELP)
@click.option("--out", type=click.Path(), help="Write FILE.json (object, or array for several scans) or FILE.jsonl.")
@click.option("--save-ply", "save_ply", type=click.Path(),
              help="Write the points coloured by part and the joint axes as edges (one scan only).")
@click.option("--plot", type=click.Path(), help="Write three views of the prediction as a PNG (one scan only).")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@consensus_option
@click.option("--depth", type=click.Path(), metavar="D.png",
              help="An RGB-D frame's depth image (16-bit PNG) to predict, instead of SCAN files.")
@click.option("--intrinsics", type=click.Path(), metavar="CAM.json",
              help="The camera of --depth: JSON with fx, fy, cx, cy, width, height, or Open3D's intrinsic JSON.")
@click.option("--mask", type=click.Path(), metavar="M.png", help="The object's pixels in --depth: an 8-bit PNG, "
                                                                   "nonzero = object.")
@click.option("--mask-id", "mask_id", type=int, metavar="K",
              help="--mask is an instance-id PNG (8 or 16-bit): its pixels equal to K are the object.")
@click.option("--rgb", type=click.Path(), metavar="C.png", help="The colour image of --depth (8-bit RGB PNG).")
@click.option("--depth-scale", "depth_scale", type=float, metavar="UNITS",
              help="Depth units per metre in --depth [default: 1000, millimetres].")
@click.option("--crop", metavar="auto|box:...", help=CROP_HELP)
@click.option("--crop-cluster", "crop_cluster", type=click.Choice(CROP_CLUSTERS),
              help="Which cluster --crop auto keeps: centre (nearest the image centre), largest, or nearest the "
                   "camera [default: centre].")
@handle_errors
def predict(scans, model, method, out, save_ply, plot, device, consensus, depth, intrinsics, mask, mask_id, rgb,
            depth_scale, crop, crop_cluster):
    """Predict parts, joints and per-point labels of each SCAN, or of one RGB-D frame (--depth).

    With no --out, prints a table per scan. A scan that cannot be read is reported (and gets
    {"scan", "error"} in --out), the others are still predicted, and the exit status is 2.
    Outputs are in the camera frame of the scan (OpenCV: x right, y down, z forward; metres).
    """
    import functools

    from opalign.errors import BadInputError
    from opalign.methods.registry import load_model
    from opalign.pipeline import predict_file, predict_frame

    crop_config = _crop_config(scans, depth, intrinsics, mask, mask_id, rgb, depth_scale, crop, crop_cluster)
    if out is not None and not out.endswith((".json", ".jsonl")):
        raise BadInputError("--out must end in .json or .jsonl", out)
    from pathlib import Path

    for target in (out, save_ply, plot):
        if target is not None and not Path(target).resolve().parent.is_dir():
            raise BadInputError("the folder to write into does not exist", target)
    if (save_ply or plot) and len(scans) > 1:
        raise BadInputError("--save-ply and --plot take one scan; several were given")
    estimator = load_model(method, model)
    set_consensus(estimator, consensus, method)
    if hasattr(estimator, "to_device"):
        estimator.to_device(device)
    if depth is not None:
        from opalign.data.rgbd import DEPTH_SCALE

        scale = DEPTH_SCALE if depth_scale is None else depth_scale
        calls = [(depth, functools.partial(predict_frame, estimator, depth, intrinsics, mask, mask_id, rgb, scale,
                                           with_points=True, crop=crop_config))]
    else:
        calls = [(path, functools.partial(predict_file, estimator, path, with_points=True, crop=crop_config))
                 for path in scans]
    results, failed = [], 0
    for path, call in progress(calls, total=len(calls), desc="predict", unit="scan"):
        try:
            pred, points = call()
            results.append(pred.to_dict())
            if save_ply:
                from opalign.viz import save_prediction_ply

                save_prediction_ply(save_ply, points, pred)
            if plot:
                from opalign.viz import plot_prediction

                plot_prediction(plot, points, pred)
        except BadInputError as err:
            failed += 1
            click.echo(f"error: {err}", err=True)
            results.append({"scan": path, "error": err.problem})
    if out is not None:
        with atomic_output(out, "w") as fh:
            if out.endswith(".jsonl"):
                fh.writelines(json.dumps(r) + "\n" for r in results)
            else:
                json.dump(results[0] if len(results) == 1 else results, fh)
    else:
        from .tables import prediction_table

        click.echo(prediction_table(results))
    if failed:
        sys.exit(2)


def _crop_config(scans, depth, intrinsics, mask, mask_id, rgb, depth_scale, crop, crop_cluster):
    """The CropConfig of --crop (or None), once the inputs of a predict call are known to fit together."""
    import math

    from opalign.errors import BadInputError

    if scans and depth is not None:
        raise BadInputError("give SCAN files or one frame with --depth, not both")
    if not scans and depth is None:
        raise BadInputError("give SCAN files to predict, or one RGB-D frame with --depth and --intrinsics")
    frame_options = {"--intrinsics": intrinsics, "--mask": mask, "--mask-id": mask_id, "--rgb": rgb,
                     "--depth-scale": depth_scale}
    if depth is None:
        given = [name for name, value in frame_options.items() if value is not None]
        if given:
            raise BadInputError(f"{given[0]} describes an RGB-D frame: give it with --depth")
    elif intrinsics is None:
        raise BadInputError("--depth needs --intrinsics CAM.json, the camera that took it")
    if mask_id is not None and mask is None:
        raise BadInputError("--mask-id chooses an instance in a mask: give --mask too")
    if depth_scale is not None and not (math.isfinite(depth_scale) and depth_scale > 0):
        raise BadInputError(f"--depth-scale must be a number > 0, got {depth_scale:g}")
    if crop is None:
        if crop_cluster is not None:
            raise BadInputError("--crop-cluster chooses among the clusters of --crop auto: give --crop auto")
        return None
    if mask is not None:
        raise BadInputError("give --mask or --crop, not both: the mask already chose the object's pixels")
    if crop_cluster is not None and crop != "auto":
        raise BadInputError("--crop-cluster chooses among the clusters of --crop auto, not of a box")
    from opalign.data.crop import parse_crop

    return parse_crop(crop, crop_cluster or "centre")


@cli.command()
@click.option("--model", required=True, help="A category name (shipped model) or a checkpoint file.")
@click.option("--data", required=True, type=click.Path(), help="Folder of test scans with ground truth.")
@click.option("--method", default="opalign", show_default=True, help=METHOD_HELP)
@click.option("--out", type=click.Path(), help="Folder for the per-scan CSV and the summary JSON.")
@click.option("--jitter", default=0.0, show_default=True, metavar="METRES",
              help="Gaussian noise added to every coordinate the method sees (a sensor's depth noise).")
@click.option("--outliers", default=0.0, show_default=True, metavar="SHARE",
              help="Share of points moved off by a further Gaussian offset (stray returns).")
@click.option("--outlier-spread", default=0.1, show_default=True, metavar="METRES",
              help="Standard deviation, per coordinate, of the outliers' offset.")
@click.option("--noise-seed", default=0, show_default=True, help="Seed of the noise draws (with each scan's place).")
@consensus_option
@handle_errors
def evaluate(model, data, method, out, jitter, outliers, outlier_spread, noise_seed, consensus):
    """Run a method on every scan of DATA and score it (SPEC section 4 metrics).

    Prints the summary as the paper's Table 2 (IoU, rotation, translation, pivot, direction,
    FPS) and Table 3 (rates); with --out, writes per_scan.csv and summary.json there. A scan
    that cannot be read is reported and counted, and the others are still scored. --jitter and
    --outliers perturb the points the method sees (the ground truth stays), seeded, to measure
    how it holds up on noisier data than it was trained on; the summary records them.
    """
    from opalign.eval.perturb import Perturbation
    from opalign.eval.runner import evaluate_dir, format_summary, write_evaluation
    from opalign.methods.registry import load_model

    perturbation = Perturbation(jitter, outliers, outlier_spread, noise_seed)
    estimator = load_model(method, model)
    set_consensus(estimator, consensus, method)
    result = evaluate_dir(
        estimator, data, wrap=lambda it, n: progress(it, total=n, desc="evaluate", unit="scan"),
        perturbation=perturbation,
    )
    if consensus is not None:
        result.summary["consensus"] = consensus
    for path, problem in result.failures:
        click.echo(f"skipped: {path}: {problem}", err=True)
    if out is not None:
        csv_path, json_path = write_evaluation(result, out)
        click.echo(f"wrote {csv_path} and {json_path}", err=True)
    click.echo(format_summary([result.summary]))
    if not result.rows:
        fail(f"{data}: no scan could be scored ({len(result.failures)} failed)")


def _config_fields(text: str) -> dict:
    """The TrainConfig fields of ``--config``: a JSON object given inline or as a file's path."""
    import json
    from pathlib import Path

    from opalign.errors import BadInputError

    source = text if Path(text).is_file() else None
    try:
        fields = json.loads(Path(text).read_text(encoding="utf-8") if source else text)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as err:
        what = "not valid JSON" if source else "neither a file nor a JSON object"
        raise BadInputError(f"--config: {what} ({err})", source) from None
    if not isinstance(fields, dict):
        raise BadInputError(f"--config: expected a JSON object, got {type(fields).__name__}", source)
    for key in ("category", "seed"):
        if key in fields:
            raise BadInputError(f"--config: give {key} with --{key}, not in the config", source)
    return fields


@cli.command()
@click.option("--category", help="A built-in category to train (see `opalign models`).")
@click.option("--category-file", type=click.Path(),
              help="A category of your own, declared in a .json or .toml file (docs/categories.md).")
@click.option("--data", type=click.Path(), help="Folder of training scans; generated in memory when not given.")
@click.option("--iterations", type=int, help="Training steps (default: the default config's).")
@click.option("--batch", type=int, help="Clouds per step, over all processes (default 16).")
@click.option("--seed", type=int, default=0, show_default=True, help="Data, sampling and weights seed.")
@click.option("--device", type=click.Choice(["cpu", "cuda"]), default="cpu", show_default=True)
@click.option("--out", type=click.Path(), help="The model file to write [default: <category>.pt].")
@click.option("--resume", is_flag=True, help="Continue from the training state <out>.train of an earlier run.")
@click.option("--checkpoint-every", type=int, help="Steps between training-state checkpoints (default 100).")
@click.option("--time-limit", type=float, help="Minutes the whole run may take (default 40; 0: no limit).")
@click.option("--labelled", type=int, metavar="N",
              help="Labelled scans the final calibration reads (default 20; 0: none, the model keeps its own "
                   "learned frame and names its parts part0, part1...). Scans without GT are never read for it.")
@click.option("--stages", type=click.Choice(["paper", "default", "supervised"]),
              help="The calibration's stages (see `opalign calibrate`) [default: default].")
@click.option("--workers", type=int, default=2, show_default=True, help="Processes generating the data.")
@click.option("--threads", type=int, help="Torch CPU threads per process (default: torch's).")
@click.option("--config", "config_json", metavar="JSON|FILE",
              help="Training config fields as a JSON object, inline or in a file, e.g. "
                   "'{\"loss\": {\"off\": [\"regJ\"]}, \"lr\": 1e-4}'; its loss and net fields are "
                   "merged into the default recipe's; the options above win over it.")
@handle_errors
def train(category, category_file, data, iterations, batch, seed, device, out, resume, checkpoint_every, time_limit,
          labelled, stages, workers, threads, config_json):
    """Train the OP-Align method on one category, self-supervised, and calibrate it.

    Training reads points only: the scans of --data may hold no GT (plain .ply or .npy files).
    Only the final calibration reads GT, of at most --labelled scans; without any, the model
    predicts in its own learned frame. Run under `torchrun --nproc_per_node N` to train in N
    processes (gloo on CPU, NCCL on CUDA).
    """
    import os

    from opalign.errors import BadInputError
    from opalign.train.config import TrainConfig
    from opalign.train.loop import train_model

    if (category is None) == (category_file is None):
        raise BadInputError("give one of --category (a built-in one) and --category-file (your own)")
    if category_file is not None:
        from opalign.categories import read_category_file, register_category

        declared = read_category_file(category_file)
        try:
            category = register_category(declared).name
        except BadInputError as err:
            raise BadInputError(err.problem, category_file) from None
    changes = _config_fields(config_json) if config_json is not None else {}
    changes["seed"] = seed
    for key, value in (("iterations", iterations), ("batch_size", batch), ("checkpoint_every", checkpoint_every),
                       ("calibration_scans", labelled), ("calibration_stages", stages)):
        if value is not None:
            changes[key] = value
    if time_limit is not None:
        changes["time_limit_s"] = time_limit * 60.0 if time_limit > 0 else None
    if data is not None and not os.path.isdir(data):
        raise BadInputError("no such folder of training scans", data)
    if threads is not None:
        if threads < 1:
            raise BadInputError(f"--threads must be >= 1, got {threads}")
        import torch

        torch.set_num_threads(threads)
    config = TrainConfig(category).merged(**changes)
    out = out or f"{category}.pt"
    rank = int(os.environ.get("RANK", "0"))
    bars = {}

    def show(phase, done, total, info):
        if rank != 0:
            return
        if phase not in bars:
            from tqdm import tqdm

            disable = not (sys.stderr.isatty() or os.environ.get("OPALIGN_PROGRESS"))
            bars[phase] = tqdm(total=total, desc=phase, unit="scan" if phase != "train" else "step",
                               disable=disable, file=sys.stderr, initial=done - 1 if phase == "train" else 0)
        bar = bars[phase]
        bar.update(done - bar.n)
        if info:
            bar.set_postfix({k: f"{v:.3g}" for k, v in info.items() if k != "lr"}, refresh=False)
        if done >= total:
            bar.close()

    command = "opalign train " + " ".join(sys.argv[2:]) if len(sys.argv) > 1 else "opalign train"
    result = train_model(config, out, data_dir=data, resume=resume, device=device, progress=show,
                         workers=workers, record={"command": command})
    for bar in bars.values():
        bar.close()
    if rank == 0:
        s = result.seconds
        click.echo(f"wrote {out}: {result.steps} steps on {result.world} process(es), data {s['data']:.0f} s, "
                   f"training {s['train']:.0f} s, calibration {s['calibrate']:.0f} s", err=True)
    if result.world > 1:
        # The run is done and written. Gloo's background threads now and then abort the
        # interpreter's teardown ("terminate called without an active exception", SIGABRT),
        # which torchrun reports as a failed run: leave without the teardown.
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(0)


@cli.command()
@click.option("--model", required=True, help="A category name (shipped model) or an opalign checkpoint file.")
@click.option("--data", required=True, type=click.Path(), help="Folder of scans of the category; GT is read from "
                                                                 "the first N that hold it.")
@click.option("--labelled", type=int, default=20, show_default=True, metavar="N",
              help="How many labelled scans the calibration may read.")
@click.option("--stages", type=click.Choice(["paper", "default", "supervised"]), default="default",
              show_default=True, help="paper: the OP-Align paper's calibration alone; default: what ships; "
                                      "supervised: every stage fitted on the labelled scans' GT (opt-in).")
@click.option("--out", required=True, type=click.Path(), help="The calibrated model file to write.")
@handle_errors
def calibrate(model, data, labelled, stages, out):
    """Fit a trained opalign model's calibration from a few labelled scans: the only step that reads GT.

    The calibration maps the network's own learned frame and part labels to the category's
    conventions (SPEC section 1). Nothing else of the model changes.
    """
    import os

    from opalign.errors import BadInputError
    from opalign.data.io import list_scans
    from opalign.data.io import read_scan
    from opalign.methods.registry import load_model

    if not os.path.isdir(data):
        raise BadInputError("no such folder of scans", data)
    if labelled < 1:
        raise BadInputError(f"--labelled must be >= 1, got {labelled}")
    if not os.path.isdir(os.path.dirname(os.path.abspath(out))):
        raise BadInputError("the folder to write into does not exist", out)
    method = load_model("opalign", model)
    scans = []
    for path in list_scans(data):
        scan = read_scan(path)
        if scan.category is not None and scan.category != method.category:
            raise BadInputError(f"is a {scan.category!r} scan, the model is for {method.category!r}", path)
        if scan.gt is not None:
            scans.append(scan)
        if len(scans) == labelled:
            break
    command = "opalign calibrate " + " ".join(sys.argv[2:])
    calibrated = method.recalibrated(scans, labelled, stages, command=command)
    calibrated.save(out)
    click.echo(f"wrote {out}: calibrated ({stages}) on {calibrated.record['calibration']['labelled_scans']} "
               f"labelled scans", err=True)


@cli.command()
@handle_errors
def models():
    """List the shipped pretrained models and the registered methods."""
    from opalign.methods.registry import available_methods, shipped_models

    click.echo("methods:")
    for entry in available_methods():
        state = f"broken: {entry.error}" if entry.error else entry.target
        click.echo(f"  {entry.name:<10} {state}")
    click.echo("shipped models:")
    found = shipped_models()
    for method, category, path in found:
        click.echo(f"  {method:<10} {category:<12} {path}{_test_figures(path)}")
    if not found:
        click.echo("  (none)")


def _test_figures(model_path: str) -> str:
    """The test-split figures recorded beside a shipped model, as a short suffix."""
    from pathlib import Path

    record = Path(model_path).with_suffix(".json")
    if not record.is_file():
        return ""
    t = json.loads(record.read_text()).get("test_split")
    if not t:
        return ""
    return (f"  (test split: IoU {t['miou_pct']:.1f} %, rotation {t['rot_err_deg']:.1f} deg, "
            f"direction {t['dir_err_deg']:.1f} deg)")


@cli.command()
@click.option("--model", required=True, help="A category name (shipped model) or an opalign checkpoint file.")
@handle_errors
def info(model):
    """Describe an opalign model: its category, its calibration, the stages predict runs, and how
    it was made."""
    from opalign.inference.stages import active_stages
    from opalign.methods.registry import load_model

    method = load_model("opalign", model)
    cat, cal, record = method.category_spec, method.calibration_, method.record
    joints = ", ".join(f"{cat.parts[j.parent]} -> {cat.parts[j.child]} ({j.type})" for j in cat.joints)
    labelled = "unknown" if cal.labelled_scans is None else str(cal.labelled_scans)
    made = record.get("command") or "not recorded"
    recalibrated = (record.get("calibration") or {}).get("command")
    if recalibrated:
        made += f"; then {recalibrated}"
    agreement = record.get("frame_agreement") or {}
    rows = [("category", f"{cat.name}: parts {', '.join(cat.parts)}; joints {joints or 'none'}"),
            ("calibration", f"{labelled} labelled scans, stages {(record.get('calibration') or {}).get('stages', 'unknown')}"
                            + ("; parts named part0, part1... (the learned frame)" if cal.learned_frame else "")),
            ("predict stages", ", ".join(active_stages(cal))),
            ("predict sampling", f"{method.num_points_} points, seed {method.seed_}, consensus {cal.consensus}"),
            ("made by", f"{made} (opalign {record.get('opalign_version', 'before 0.3')})"),
            ("frame agreement", ", ".join(f"{k} {v}" for k, v in agreement.items() if k != "steps") or "not recorded")]
    for name, value in rows:
        click.echo(f"{name + ':':<18}{value}")


@cli.command()
@click.argument("what", type=click.Choice(["all", "kernels", "predict", "generate"]), default="all")
@click.option("--repeats", type=int, default=30, show_default=True, help="Timed repeats per kernel.")
@handle_errors
def bench(what, repeats):
    """Speed and memory report, as ratios against peers measured in the same run.

    kernels: the Numba kernels against scipy cKDTree, Open3D and torch.cdist on the same data;
    predict: latency, throughput (in one process, and in 2 at once) and peak memory of each
    method's shipped suitcase model, on 1024-point samples and on full scans (file reading
    excluded); generate: synthetic scans written per second with 2 workers.
    """
    if what in ("all", "kernels"):
        from opalign.benchmarks.kernels import format_kernel_table, run_kernel_bench

        click.echo(format_kernel_table(run_kernel_bench(repeats=repeats)))
    if what in ("all", "predict"):
        from opalign.benchmarks.predict import format_predict_table, run_predict_bench

        click.echo("\n" + format_predict_table(run_predict_bench()))
    if what in ("all", "generate"):
        from opalign.benchmarks.generate import run_generate_bench

        r = run_generate_bench()
        click.echo(
            f"\ngenerate: {r['num']} {r['category']} scans with {r['workers']} workers in "
            f"{r['seconds']:.1f} s: {r['scans_per_second']:.1f} scans/s "
            f"({r['steady_scans_per_second']:.1f} after start-up), "
            f"{r['cpu_seconds_per_scan']:.3f} CPU s and {r['mb_per_scan']:.1f} MB per scan"
        )


cli.add_command(generate)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    click.echo(f"warning: {message}", err=True)


def main():
    import warnings

    from opalign.runtime import quiet_runtime

    quiet_runtime()
    warnings.showwarning = _show_warning
    cli(prog_name="opalign")
