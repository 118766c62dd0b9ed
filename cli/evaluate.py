"""`opalign evaluate`: a method run on every scan of a folder and scored (SPEC section 4 metrics)."""

from __future__ import annotations

import click

from .common import METHOD_HELP, consensus_option, fail, handle_errors, progress, set_consensus


@click.command()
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
