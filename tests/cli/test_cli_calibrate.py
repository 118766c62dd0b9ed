"""Training on scans without GT and `opalign calibrate`, through the real command line."""

import json

import numpy as np
import pytest

from opalign.data.io import read_scan
from opalign.data.io import list_scans

TINY = {"batch_size": 2, "num_points": 128, "pool_points": 256,
        "net": {"num_centres": 16, "scales": [8], "recon_points": 128, "recon_hidden": [64],
                "backbone_widths": [32, 64]}}


def one_error_line(proc):
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


@pytest.fixture(scope="module")
def plain_dir(laptop_test_dir, tmp_path_factory):
    """The laptop test scans as plain .npy point files: no GT, no category."""
    folder = tmp_path_factory.mktemp("plain")
    for i, path in enumerate(list_scans(str(laptop_test_dir))):
        np.save(folder / f"scan{i}.npy", read_scan(path).points)
    return folder


@pytest.fixture(scope="module")
def unlabelled_model(plain_dir, tmp_path_factory):
    from tests.cli.conftest import run_cli

    root = tmp_path_factory.mktemp("unlabelled")
    (root / "tiny.json").write_text(json.dumps(TINY))
    out = root / "mine.pt"
    proc = run_cli("train", "--category", "laptop", "--data", plain_dir, "--iterations", "2", "--time-limit", "0",
                   "--config", root / "tiny.json", "--out", out)
    assert proc.returncode == 0, proc.stderr
    return out


def test_a_model_trained_on_plain_files_predicts_in_its_learned_frame(cli, unlabelled_model, plain_dir, tmp_path):
    out = tmp_path / "pred.json"
    proc = cli("predict", plain_dir / "scan0.npy", "--model", unlabelled_model, "--out", out)
    assert proc.returncode == 0, proc.stderr
    pred = json.loads(out.read_text())
    assert [p["name"] for p in pred["parts"]] == ["part0", "part1"]
    from opalign.methods.opalign import OPAlignMethod

    assert OPAlignMethod.load(str(unlabelled_model)).record["calibration"]["labelled_scans"] == 0


def test_calibrate_reads_at_most_n_labelled_scans(cli, unlabelled_model, laptop_test_dir, tmp_path):
    from opalign.methods.opalign import OPAlignMethod

    out = tmp_path / "calibrated.pt"
    settings = tmp_path / "cal.json"
    settings.write_text('{"consensus": "one", "min_frame_gain_deg": 2.0}')
    proc = cli("calibrate", "--model", unlabelled_model, "--data", laptop_test_dir, "--labelled", "2",
               "--stages", "default", "--config", settings, "--out", out)
    assert proc.returncode == 0, proc.stderr
    method = OPAlignMethod.load(str(out))
    assert method.record["calibration"]["labelled_scans"] == 2 and method.record["calibration"]["stages"] == "default"
    # The settings' consensus rule is the one predict keeps; the record keeps what was changed.
    assert method.consensus == "one"
    assert method.record["calibration"]["config"] == {"consensus": "one", "min_frame_gain_deg": 2.0}
    # Calibrated again without --config, the model keeps the settings it was calibrated with.
    again = tmp_path / "again.pt"
    assert cli("calibrate", "--model", out, "--data", laptop_test_dir, "--labelled", "2",
               "--out", again).returncode == 0
    assert OPAlignMethod.load(str(again)).record["calibration"]["config"] == method.record["calibration"]["config"]
    shown = cli("info", "--model", again)
    assert "settings:         consensus one, min_frame_gain_deg 2.0" in shown.stdout.splitlines()
    assert method.calibration_.labelled_scans == 2 and not method.calibration_.learned_frame
    assert "opalign calibrate" in method.record["calibration"]["command"]
    pred_out = tmp_path / "pred.json"
    scan = list_scans(str(laptop_test_dir))[0]
    assert cli("predict", scan, "--model", out, "--out", pred_out).returncode == 0
    assert [p["name"] for p in json.loads(pred_out.read_text())["parts"]] == ["base", "lid"]


def test_calibrate_bad_input(cli, unlabelled_model, plain_dir, laptop_test_dir, tmp_path):
    out = tmp_path / "never.pt"
    line = one_error_line(cli("calibrate", "--model", unlabelled_model, "--data", plain_dir, "--out", out))
    assert "ground truth" in line
    line = one_error_line(cli("calibrate", "--model", unlabelled_model, "--data", tmp_path / "absent", "--out", out))
    assert "absent" in line
    line = one_error_line(cli("calibrate", "--model", unlabelled_model, "--data", laptop_test_dir, "--labelled", "0",
                              "--out", out))
    assert "--labelled" in line
    line = one_error_line(cli("calibrate", "--model", "oven", "--data", laptop_test_dir, "--out", out))
    assert "laptop" in line and "oven" in line
    line = one_error_line(cli("calibrate", "--model", unlabelled_model, "--data", laptop_test_dir,
                              "--config", '{"label_bias": [0.1]}', "--out", out))
    assert "--config: unknown fields ['label_bias']" in line
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    line = one_error_line(cli("calibrate", "--model", unlabelled_model, "--data", laptop_test_dir,
                              "--config", bad, "--out", out))
    assert str(bad) in line and "not valid JSON" in line
    assert not out.exists()


def test_the_stage_choices_are_the_library_s():
    """The CLI writes its --stages choices out (importing the training package would load torch
    at every start); they must stay the library's."""
    from opalign.calibrate import CALIBRATION_STAGES
    from opalign_cli.main import cli

    for name in ("train", "calibrate"):
        option = next(p for p in cli.commands[name].params if p.name == "stages")
        assert tuple(option.type.choices) == CALIBRATION_STAGES
