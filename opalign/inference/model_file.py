"""The opalign model file: the network, its calibration, predict's sampling, and how it was made.

A model file is a checkpoint of kind "model" (:mod:`opalign.checkpoint`). It carries its
category's declaration (:func:`opalign.categories.category_from_dict`), which loading registers.
Its ``schema`` says which calibration fields it holds. Schema 1 (opalign 0.1 and 0.2) left out the fields added
after a model was made; :func:`migrate` gives them what those models did without them, so that
the readers (``from_dict``) need every field.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..categories import BUILTIN, category_from_dict, get_category, register_category
from ..checkpoint import load_checkpoint, save_checkpoint
from ..errors import BadInputError, one_line
from ..nn import NetConfig, OPAlignNet
from .calibration import SEARCH_RESTARTS, NetCalibration

#: The model file schema this opalign writes.
SCHEMA = 2
MODEL_KEYS = ("category", "net_config", "state", "calibration", "predict", "record")

#: What a schema-1 calibration without a field did: each stage it lacks was off, predict read
#: one plain sample, and the labelled scans it read went unrecorded.
_V1_CALIBRATION = {"second_mode": None, "template": None, "view_prior": None, "box_frame": False,
                   "frames_cross_validated": None, "state_correction": None, "drop_strays": False,
                   "consensus": "one", "labelled_scans": None, "part_icp": False, "template_frame": False,
                   **{step: False for step in SEARCH_RESTARTS},
                   **{f"{step}_cross_validated": None for step in SEARCH_RESTARTS}}
#: A schema-1 part template without a field: no root refinement, no margins, metric, every
#: cell kept, the root turned by its refinement, no state prior.
_V1_TEMPLATE = {"use_root": False, "cross_validated": None, "label_bias": 0.0, "search_bias": 0.0,
                "units": "metres", "cell_share": 0.0, "root_turns": True, "state_prior": 0.0}
_V1_VIEW_PRIOR = {"template_weight": 0.0, "classifier": None, "sides": 1}


def migrate(calibration: dict, schema: int) -> dict:
    """The calibration dict of a model file of ``schema``, in the current :data:`SCHEMA`."""
    if schema == SCHEMA:
        return calibration
    if schema != 1:
        raise BadInputError(f"model file schema {schema!r}, this opalign reads 1 to {SCHEMA}")
    out = {**_V1_CALIBRATION, **calibration}
    if out["second_mode"] is not None:
        out["second_mode"] = {"views": None, **out["second_mode"]}
    if out["view_prior"] is not None:
        out["view_prior"] = {**_V1_VIEW_PRIOR, **out["view_prior"]}
    if out["state_correction"] is not None:
        out["state_correction"] = {"cross_validated": None, **out["state_correction"]}
    template = out["template"]
    if template is not None:
        template = {**_V1_TEMPLATE, **template}
        # Early templates held one state range per joint, not one per hinge.
        template["states"] = [np.repeat(np.asarray(s, dtype=np.float64).reshape(-1, 2), len(a), axis=0).tolist()
                              if len(np.asarray(s).reshape(-1, 2)) == 1 else s
                              for s, a in zip(template["states"], template["axes"])]
        out["template"] = template
    return out


@dataclass
class Model:
    """A trained, calibrated opalign model.

    category: its category's name; net: the network (eval mode); calibration: what maps its
    frame to the category's; num_points, seed: predict's sampling (as many points as training
    fed the network, and the first seed); record: how it was made (JSON-able).
    """

    category: str
    net: OPAlignNet
    calibration: NetCalibration
    num_points: int
    seed: int
    record: dict


def save_model(path: str | os.PathLike, model: Model) -> None:
    """Write ``model`` to ``path`` atomically, in the current :data:`SCHEMA`."""
    state = {k: v.detach().cpu() for k, v in model.net.state_dict().items()}
    save_checkpoint(path, "model", {
        "schema": SCHEMA,
        "category": model.category,
        "category_spec": get_category(model.category).to_dict(),
        "net_config": model.net.config.to_dict(),
        "state": state,
        "calibration": model.calibration.to_dict(),
        "predict": {"num_points": model.num_points, "seed": model.seed},
        "record": model.record,
    })


def load_model_file(path: str | os.PathLike) -> Model:
    """The model saved at ``path`` (any schema up to :data:`SCHEMA`); BadInputError naming the
    file where it is not a usable opalign model."""
    path = os.fspath(path)
    data = load_checkpoint(path, "model", MODEL_KEYS)
    try:
        category = str(data["category"])
        # A model carries its category (schema 2); a schema-1 model's is a built-in one.
        spec = data.get("category_spec")
        if spec is not None:
            if spec.get("name") != category:
                raise BadInputError(f"the model's category {category!r} and its declaration disagree")
            register_category(category_from_dict(spec))
        elif category not in BUILTIN:
            raise BadInputError(f"unknown category {category!r}")
        num_points, seed = int(data["predict"]["num_points"]), int(data["predict"]["seed"])
        if num_points < 2 or seed < 0:
            raise BadInputError(f"predict sampling of {num_points} points, seed {seed}")
        config = NetConfig.from_dict(dict(data["net_config"]))
        expected = NetConfig.for_category(category)
        if (config.num_parts, config.joints, config.joint_types) != (
                expected.num_parts, expected.joints, expected.joint_types):
            raise BadInputError(f"the network's parts and joints do not fit category {category!r}")
        net = OPAlignNet(config)
        net.load_state_dict(data["state"])
        calibration = NetCalibration.from_dict(migrate(dict(data["calibration"]), data.get("schema", 1)),
                                               get_category(category))
    except BadInputError as err:
        raise BadInputError(err.problem, path) from None
    except (RuntimeError, KeyError, TypeError, ValueError) as err:
        raise BadInputError(f"not a usable opalign model ({type(err).__name__}: {one_line(err)})", path) from None
    if not all(bool(v.isfinite().all()) for v in data["state"].values() if v.is_floating_point()):
        raise BadInputError("the opalign model holds non-finite weights", path)
    net.eval()
    return Model(category, net, calibration, num_points, seed, dict(data["record"]))


__all__ = ["MODEL_KEYS", "Model", "SCHEMA", "load_model_file", "migrate", "save_model"]
