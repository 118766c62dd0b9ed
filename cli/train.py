"""`opalign train` and `opalign calibrate`: a model trained and calibrated, or calibrated again."""

from __future__ import annotations

import sys

import click

from .common import handle_errors


def _json_object(text: str) -> dict:
    """The JSON object of a ``--config`` option, given inline or as a file's path."""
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
    return fields


def _config_fields(text: str) -> dict:
    """The TrainConfig fields of ``--config``: a JSON object given inline or as a file's path."""
    from pathlib import Path

    from opalign.errors import BadInputError

    fields = _json_object(text)
    for key in ("category", "seed"):
        if key in fields:
            raise BadInputError(f"--config: give {key} with --{key}, not in the config",
                                text if Path(text).is_file() else None)
    return fields


@click.command()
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
                   "'{\"loss\": {\"off\": [\"regJ\"]}, \"lr\": 1e-4}'; its loss, net and calibration "
                   "fields are merged into the default recipe's; the options above win over it.")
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


@click.command()
@click.option("--model", required=True, help="A category name (shipped model) or an opalign checkpoint file.")
@click.option("--data", required=True, type=click.Path(), help="Folder of scans of the category; GT is read from "
                                                                 "the first N that hold it.")
@click.option("--labelled", type=int, default=20, show_default=True, metavar="N",
              help="How many labelled scans the calibration may read.")
@click.option("--stages", type=click.Choice(["paper", "default", "supervised"]), default="default",
              show_default=True, help="paper: the OP-Align paper's calibration alone; default: what ships; "
                                      "supervised: every stage fitted on the labelled scans' GT (opt-in).")
@click.option("--config", "config_json", metavar="JSON|FILE",
              help="Calibration settings to change from the defaults, as a JSON object, inline or in a "
                   "file, e.g. '{\"consensus\": \"one\"}' (docs/settings.md lists them); without it, "
                   "the settings the model was calibrated with.")
@click.option("--out", required=True, type=click.Path(), help="The calibrated model file to write.")
@handle_errors
def calibrate(model, data, labelled, stages, config_json, out):
    """Fit a trained opalign model's calibration from a few labelled scans: the only step that reads GT.

    The calibration maps the network's own learned frame and part labels to the category's
    conventions (SPEC section 1). Nothing else of the model changes.
    """
    import os

    from opalign.calibrate import calibration_config
    from opalign.errors import BadInputError
    from opalign.data.io import list_scans
    from opalign.data.io import read_scan
    from opalign.methods.registry import load_model

    settings = None if config_json is None else calibration_config(_json_object(config_json), "--config")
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
    calibrated = method.recalibrated(scans, labelled, stages, command=command, config=settings)
    calibrated.save(out)
    click.echo(f"wrote {out}: calibrated ({stages}) on {calibrated.record['calibration']['labelled_scans']} "
               f"labelled scans", err=True)
