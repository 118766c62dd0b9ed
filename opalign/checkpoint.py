"""Checkpoint files: the model a method loads, and the training state a run resumes from.

Both are ``torch.save`` of a plain dict (tensors, numbers, strings, lists, dicts), written
atomically (temporary file beside the target, then rename), and read with
``torch.load(weights_only=True)``: a checkpoint is data, never code. Any failure to read one
becomes a :class:`BadInputError` naming the file.

Model (``kind`` "model"): category, net_config (:meth:`opalign.nn.NetConfig.to_dict`), state
(the network's state dict, including the assignment counts), calibration
(:meth:`opalign.inference.calibration.NetCalibration.to_dict`), predict ({"num_points", "seed"}),
record (how it was made: command, seed, data, iterations, wall time, ...).
Training state (``kind`` "training"): config (:meth:`TrainConfig.to_dict`), step (steps done),
net_config, state, optimizer (Adam's state dict), history (per-step loss terms), elapsed_s.
"""

from __future__ import annotations

import os
import pickle
import zipfile

from .errors import BadInputError, one_line
from .files import atomic_output

FORMAT = "opalign"
VERSION = 1


def save_checkpoint(path: str | os.PathLike, kind: str, payload: dict) -> None:
    """Write ``payload`` (a plain dict) as a checkpoint of ``kind`` to ``path``, atomically."""
    import torch

    with atomic_output(path) as fh:
        torch.save({"format": FORMAT, "version": VERSION, "kind": kind, **payload}, fh)


def load_checkpoint(path: str | os.PathLike, kind: str, keys: tuple[str, ...]) -> dict:
    """The dict saved by :func:`save_checkpoint` with this ``kind``; it must hold ``keys``."""
    import torch

    path = os.fspath(path)
    if os.path.isdir(path):
        raise BadInputError("is a directory, expected a checkpoint file", path)
    try:
        data = torch.load(path, map_location="cpu", weights_only=True)
    except FileNotFoundError:
        raise BadInputError("no such checkpoint file", path) from None
    except (OSError, RuntimeError, EOFError, ValueError, TypeError, KeyError, AttributeError,
            pickle.UnpicklingError, zipfile.BadZipFile, UnicodeDecodeError) as err:
        raise BadInputError(f"not a readable checkpoint ({type(err).__name__}: {one_line(err)})",
                            path) from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise BadInputError("is not an opalign checkpoint", path)
    if data.get("version") != VERSION:
        raise BadInputError(f"checkpoint format version {data.get('version')!r}, this opalign reads "
                            f"{VERSION}", path)
    if data.get("kind") != kind:
        raise BadInputError(f"is an opalign {data.get('kind')!r} checkpoint, expected a {kind!r} one", path)
    missing = [k for k in keys if k not in data]
    if missing:
        raise BadInputError(f"checkpoint lacks {', '.join(missing)}", path)
    return data


__all__ = ["load_checkpoint", "save_checkpoint"]
