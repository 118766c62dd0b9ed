"""The thin click layer: parse arguments, make one library call, write outputs atomically,
turn :class:`opalign.errors.BadInputError` into one stderr line and exit status 2.

:func:`run_command` runs a command line from Python (a notebook, a script)."""

from .shell import run_command

__all__ = ["run_command"]
