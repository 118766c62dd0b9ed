"""``python -m opalign_cli``: the ``opalign`` command of this interpreter's environment."""

from .main import main

main()
