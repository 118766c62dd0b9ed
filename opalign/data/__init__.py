"""Data: scan files (io), the in-memory scan record (scan), normalisation, sensor noise (noise),
synthetic generation."""

from __future__ import annotations


def sample_scan(category: str) -> str:
    """Path of a sample scan shipped inside the package (``suitcase``, ``laptop``)."""
    from importlib.resources import files

    from ..errors import BadInputError

    path = files("opalign") / "data" / "samples" / f"{category}.npz"
    if not path.is_file():
        raise BadInputError(f"no shipped sample scan for {category!r}; there are: suitcase, laptop")
    return str(path)
