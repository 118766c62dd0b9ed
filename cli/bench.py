"""`opalign bench`: speed and memory, as ratios against peers measured in the same run."""

from __future__ import annotations

import click

from .common import handle_errors


@click.command()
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
