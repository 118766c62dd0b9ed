"""`opalign`: the command line (SPEC section 5), its group and the commands added from their
modules. Heavy imports live inside the callbacks so that `--help` stays fast."""

from __future__ import annotations

import click

from opalign import __version__

from .bench import bench
from .evaluate import evaluate
from .generate import generate
from .models import info, models
from .predict import predict
from .train import calibrate, train


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, "--version", prog_name="opalign")
def cli():
    """Articulated object pose estimation from one single-view point cloud.

    Each part's segmentation and 6D pose, and each joint's pivot, direction and state, for an
    object of a known category (OP-Align, ECCV 2024), with an Open3D ICP baseline beside it.
    """


for command in (predict, evaluate, train, calibrate, models, info, bench, generate):
    cli.add_command(command)


def _show_warning(message, category, filename, lineno, file=None, line=None):
    click.echo(f"warning: {message}", err=True)


def main():
    import warnings

    from opalign.runtime import quiet_runtime

    quiet_runtime()
    warnings.showwarning = _show_warning
    cli(prog_name="opalign")
