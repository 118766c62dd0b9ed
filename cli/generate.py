"""`opalign generate`: synthetic single-view scans with ground truth, in the SPEC npz layout."""

from __future__ import annotations

import time

import click

from .common import handle_errors, progress


@click.command()
@click.option("--category", required=True, help="One of the nine categories (SPEC section 1).")
@click.option("--num", required=True, type=int, help="Number of scans to write.")
@click.option("--out", required=True, type=click.Path(file_okay=False), help="Folder to write into (made if missing).")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of views, joint states and sensor noise.")
@click.option("--split", default="train", show_default=True,
              type=click.Choice(["train", "test", "val", "test-families"]),
              help="Train, test and val (validation) scans show disjoint objects of the training shape families; "
                   "test-families shows only the held-out families.")
@click.option("--instances", default=None, type=int, help="Distinct objects to show [default: one per 10 scans].")
@click.option("--workers", default=1, show_default=True, type=int, help="Processes; the files do not depend on it.")
@click.option("--pickled", is_flag=True, help="Write the pickled-dict form (as the OP-Align dataset ships).")
@handle_errors
def generate(category, num, out, seed, split, instances, workers, pickled):
    """Write NUM synthetic scans of CATEGORY under OUT.

    Files follow the OP-Align real-world layout,
    OUT/<category>_output/<split>/<instance>/0/input_2/<index>.npz (scissors:
    scissor_output, as in that dataset), one 640x480 view each with
    ground-truth part poses, joints and per-pixel segmentation. The same arguments give
    byte-identical files.
    """
    from opalign.data.generate import generate_dataset
    from opalign.errors import BadInputError

    if workers < 1:
        raise BadInputError(f"--workers must be >= 1, got {workers}")
    bar = progress(None, total=num, desc=f"generate {category}", unit="scan")
    start = time.perf_counter()
    try:
        paths = generate_dataset(category, num, out, seed=seed, split=split, instances=instances,
                                 workers=workers, pickled=pickled, on_progress=lambda _: bar.update(1))
    finally:
        bar.close()
    elapsed = time.perf_counter() - start
    folder = paths[0].parents[3] if paths else out
    click.echo(f"wrote {len(paths)} scans to {folder} in {elapsed:.1f} s ({len(paths) / max(elapsed, 1e-9):.1f} scans/s)")
