"""`opalign models` and `opalign info`: what is installed, and what one model holds."""

from __future__ import annotations

import json

import click

from .common import handle_errors


@click.command()
@handle_errors
def models():
    """List the shipped pretrained models and the registered methods."""
    from opalign.methods.registry import available_methods, shipped_models

    click.echo("methods:")
    for entry in available_methods():
        state = f"broken: {entry.error}" if entry.error else entry.target
        click.echo(f"  {entry.name:<10} {state}")
    click.echo("shipped models:")
    found = shipped_models()
    for method, category, path in found:
        click.echo(f"  {method:<10} {category:<12} {path}{_test_figures(path)}")
    if not found:
        click.echo("  (none)")


def _test_figures(model_path: str) -> str:
    """The test-split figures recorded beside a shipped model, as a short suffix."""
    from pathlib import Path

    record = Path(model_path).with_suffix(".json")
    if not record.is_file():
        return ""
    t = json.loads(record.read_text()).get("test_split")
    if not t:
        return ""
    return (f"  (test split: IoU {t['miou_pct']:.1f} %, rotation {t['rot_err_deg']:.1f} deg, "
            f"direction {t['dir_err_deg']:.1f} deg)")


@click.command()
@click.option("--model", required=True, help="A category name (shipped model) or an opalign checkpoint file.")
@handle_errors
def info(model):
    """Describe an opalign model: its category, its calibration and the settings it changed, the
    stages predict runs, and how it was made."""
    from opalign.inference.stages import active_stages
    from opalign.methods.registry import load_model

    method = load_model("opalign", model)
    cat, cal, record = method.category_spec, method.calibration_, method.record
    joints = ", ".join(f"{cat.parts[j.parent]} -> {cat.parts[j.child]} ({j.type})" for j in cat.joints)
    labelled = "unknown" if cal.labelled_scans is None else str(cal.labelled_scans)
    made = record.get("command") or "not recorded"
    recalibrated = (record.get("calibration") or {}).get("command")
    if recalibrated:
        made += f"; then {recalibrated}"
    agreement = record.get("frame_agreement") or {}
    settings = (record.get("calibration") or {}).get("config") or {}
    rows = [("category", f"{cat.name}: parts {', '.join(cat.parts)}; joints {joints or 'none'}"),
            ("calibration", f"{labelled} labelled scans, stages {(record.get('calibration') or {}).get('stages', 'unknown')}"
                            + ("; parts named part0, part1... (the learned frame)" if cal.learned_frame else "")),
            ("settings", ", ".join(f"{k} {v}" for k, v in settings.items()) or "the defaults (docs/settings.md)"),
            ("predict stages", ", ".join(active_stages(cal))),
            ("predict sampling", f"{method.num_points_} points, seed {method.seed_}, consensus {cal.consensus}"),
            ("made by", f"{made} (opalign {record.get('opalign_version', 'before 0.3')})"),
            ("frame agreement", ", ".join(f"{k} {v}" for k, v in agreement.items() if k != "steps") or "not recorded")]
    for name, value in rows:
        click.echo(f"{name + ':':<18}{value}")
