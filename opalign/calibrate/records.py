"""A calibration's entries in a model's record: what each supervised stage chose, and its
cross-validated figures (None where a stage was not fitted)."""

from __future__ import annotations

from ..inference.calibration import SEARCH_RESTARTS
from ..inference.search import CROSS_VALIDATED


def calibration_records(calibration) -> dict:
    """The record entries of a calibration's second frame mode, frame corrections, part template,
    search steps (``calibration_<step>`` for each of :data:`opalign.inference.calibration.SEARCH_RESTARTS`:
    whether used, and the cross-validated mean part rotation error without and with it) and state
    correction (each None where it has none), and whether predict drops stray returns from its
    sample."""
    states = None if calibration is None else calibration.state_correction
    steps = {}
    for step in SEARCH_RESTARTS:
        figures = None if calibration is None else getattr(calibration, f"{step}_cross_validated")
        steps[f"calibration_{step}"] = None if figures is None else {"used": bool(getattr(calibration, step)),
                                                                      "cross_validated": figures}
    return {"calibration_second_mode": second_mode_record(calibration),
            "calibration_frames": frames_record(calibration),
            "calibration_template": template_record(calibration),
            **steps,
            "calibration_state_correction": None if states is None else states.to_dict(),
            "calibration_drop_strays": None if calibration is None else bool(calibration.drop_strays)}


def second_mode_record(calibration) -> dict | None:
    """The calibration's second frame mode for a model's record: the share of training scans in
    it and their mean part rotation error (degrees) under the first mode alone and with the
    classifier's choice, and whether the classifier reads the views; None without one."""
    second = None if calibration is None else calibration.second
    if second is None:
        return None
    return {"share": round(second.share, 3), "error_first_deg": round(second.error_first_deg, 2),
            "error_chosen_deg": round(second.error_chosen_deg, 2), "views": second.views is not None}


def frames_record(calibration) -> dict | None:
    """The calibration's object frame corrections for a model's record: the box frame, the view
    prior's template weight (None: no view prior), which turn classifier chooses ("linear",
    "hidden"; None: none) among the turns of how many side directions' frames, and the
    cross-validated mean part rotation error (degrees) of each way tried; None where none was
    tried."""
    figures = None if calibration is None else calibration.frames_cross_validated
    if figures is None:
        return None
    prior = calibration.view_prior
    return {"box_frame": bool(calibration.box_frame),
            "view_prior_template_weight": None if prior is None else float(prior.template_weight),
            "view_prior_classifier": None if prior is None or prior.classifier is None else (
                "linear" if prior.classifier.hidden is None else "hidden"),
            "view_prior_sides": None if prior is None else prior.sides,
            "cross_validated_rotation_deg": {k: round(v, 2) for k, v in figures.items()}}


def template_record(calibration) -> dict | None:
    """The calibration's part template for a model's record: what predict takes of the search,
    the margins of its labels and of its cost, its units, and the cross-validated figures behind them
    (:data:`opalign.inference.search.CROSS_VALIDATED`: mean part IoU and rotation error, degrees);
    None without one."""
    template = None if calibration is None else calibration.template
    if template is None:
        return None
    figures = template.cross_validated or {}
    return {"use_labels": template.use_labels, "use_poses": template.use_poses, "use_root": template.use_root,
            "root_turns": template.root_turns,
            "label_bias": template.label_bias, "search_bias": template.search_bias,
            "state_prior": template.state_prior, "units": template.units,
            "cell_share": template.cell_share,
            **{f"cross_validated_{k}": [round(v, 3) for v in figures[k]] for k in CROSS_VALIDATED if k in figures}}


__all__ = ["calibration_records", "frames_record", "second_mode_record", "template_record"]
