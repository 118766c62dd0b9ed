"""The command line as a user runs it: help, version, and errors as SPEC section 5 says."""

import pytest

from opalign import __version__

COMMANDS = ["predict", "evaluate", "train", "calibrate", "generate", "models", "bench"]


def one_error_line(proc):
    lines = [l for l in proc.stderr.splitlines() if l.strip()]
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1, f"expected one stderr line, got: {proc.stderr!r}"
    assert "Traceback" not in proc.stderr
    return lines[0]


def test_version(cli):
    proc = cli("--version")
    assert proc.returncode == 0 and __version__ in proc.stdout


@pytest.mark.parametrize("command", COMMANDS)
def test_every_spec_command_has_help(cli, command):
    proc = cli(command, "--help")
    assert proc.returncode == 0, proc.stderr
    assert "Usage: opalign " + command in proc.stdout


def test_missing_scan_is_one_line_naming_it(cli, tmp_path):
    line = one_error_line(cli("predict", tmp_path / "nope.ply", "--model", "laptop", "--method", "icp"))
    assert "nope.ply" in line


def test_unknown_method_lists_installed(cli, tmp_path):
    line = one_error_line(cli("predict", tmp_path / "a.ply", "--model", "laptop", "--method", "nosuch"))
    assert "unknown method 'nosuch'" in line and "icp" in line


def test_unknown_model_name(cli, tmp_path):
    line = one_error_line(cli("predict", tmp_path / "a.ply", "--model", "toaster", "--method", "icp"))
    assert "toaster" in line and "not a category name" in line


def test_out_must_be_json(cli, tmp_path):
    line = one_error_line(cli("predict", tmp_path / "a.ply", "--model", "laptop", "--method", "icp",
                              "--out", tmp_path / "x.csv"))
    assert "x.csv" in line and not (tmp_path / "x.csv").exists()


def test_models_lists_methods(cli):
    proc = cli("models")
    assert proc.returncode == 0 and "icp" in proc.stdout
