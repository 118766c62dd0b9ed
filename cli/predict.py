"""`opalign predict`: parts, joints and per-point labels of scan files or of one RGB-D frame."""

from __future__ import annotations

import json
import sys

import click

from opalign.files import atomic_output

from .common import METHOD_HELP, consensus_option, handle_errors, progress, set_consensus


# Written out so that --help needs no numpy; tests/cli/test_cli_camera.py pins them to the library's.
CROP_CLUSTERS = ("centre", "largest", "nearest")
CROP_HELP = ("Cut the object out of a scene first: auto (remove the large planes, cluster, keep a cluster) or "
             "box:xmin,ymin,zmin,xmax,ymax,zmax (camera frame, metres). An .npz with a detection mask keeps it.")


@click.command()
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
