"""Run an ``opalign`` command line from Python, as a shell would: for notebooks and scripts."""

from __future__ import annotations

import os
import shlex
import subprocess
import sys


def run_command(command: str, env: dict | None = None) -> str:
    """Run ``opalign <command>`` (split as a shell splits it) with this interpreter, in a new
    process; print and return what it wrote to stdout and stderr. ``env`` adds variables to the
    process's environment. A non-zero exit status raises :class:`subprocess.CalledProcessError`.

    It needs no activated environment: ``sys.executable -m opalign_cli`` is the command the
    environment's ``opalign`` script runs.
    """
    done = subprocess.run([sys.executable, "-m", "opalign_cli", *shlex.split(command)], capture_output=True,
                          text=True, env={**os.environ, **(env or {})})
    output = done.stdout + done.stderr
    print(output, end="")
    done.check_returncode()
    return output


__all__ = ["run_command"]
