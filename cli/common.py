"""What the commands share: error handling, progress bars, and the --method help and --consensus
option of predict and evaluate."""

from __future__ import annotations

import functools
import os
import sys
import traceback

import click

from opalign.errors import OpalignError

EXIT_BAD_INPUT = 2
EXIT_INTERNAL = 1


def fail(message: str) -> "NoReturn":  # noqa: F821
    """One line on stderr, exit status 2 (SPEC section 5)."""
    click.echo(f"error: {message}", err=True)
    sys.exit(EXIT_BAD_INPUT)


def handle_errors(func):
    """Map the library's bad-input errors to exit 2 and anything unexpected to exit 1.

    A traceback is printed only for internal errors, and only with OPALIGN_DEBUG=1.
    """

    @functools.wraps(func)
    def wrapper(*args, **kwargs):
        try:
            return func(*args, **kwargs)
        except OpalignError as err:  # bad input, unknown or broken method
            fail(str(err))
        except (click.exceptions.Exit, click.ClickException, click.Abort, SystemExit):
            raise
        except BrokenPipeError:
            # The reader went away (`opalign models | head`): stop quietly, as Unix tools do.
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
            sys.exit(EXIT_INTERNAL)
        except KeyboardInterrupt:
            click.echo("interrupted", err=True)
            sys.exit(130)
        except Exception as err:  # an internal error: say so, exit 1
            if os.environ.get("OPALIGN_DEBUG"):
                traceback.print_exc()
            click.echo(f"internal error: {type(err).__name__}: {err}", err=True)
            sys.exit(EXIT_INTERNAL)

    return wrapper


def progress(iterable, total: int | None = None, desc: str = "", unit: str = "it"):
    """A tqdm bar on stderr, silent when stderr is not a terminal unless OPALIGN_PROGRESS=1."""
    from tqdm import tqdm

    disable = not (sys.stderr.isatty() or os.environ.get("OPALIGN_PROGRESS"))
    return tqdm(iterable, total=total, desc=desc, unit=unit, disable=disable, file=sys.stderr)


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
