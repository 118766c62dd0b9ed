"""`--consensus` of `opalign predict` and `opalign evaluate`: the opalign method keeps the rule
given rather than its model's, the summary says so, and a method without samples refuses it."""

import json

import numpy as np

from opalign.inference.consensus import CONSENSUS_RULES


def test_the_options_choices_are_the_known_rules():
    from cli.evaluate import evaluate
    from cli.predict import predict

    for command in (predict, evaluate):
        option = next(p for p in command.params if p.name == "consensus")
        assert tuple(option.type.choices) == CONSENSUS_RULES


def test_predict_keeps_the_rule_given(cli, tmp_path):
    """The shipped suitcase's sample scan with --consensus one: the first sample's prediction,
    as the Python API gives it with that rule."""
    from opalign.data import sample_scan
    from opalign.data.io import read_scan
    from opalign.methods.registry import load_model

    out = tmp_path / "one.json"
    done = cli("predict", sample_scan("suitcase"), "--model", "suitcase", "--consensus", "one", "--out", out)
    assert done.returncode == 0, done.stderr
    method = load_model("opalign", "suitcase")
    assert method.consensus != "one"
    method.consensus = "one"
    expected = method.predict(read_scan(sample_scan("suitcase")).points)
    got = json.loads(out.read_text())
    for part, want in zip(got["parts"], expected.parts):
        np.testing.assert_allclose(part["rotation"], want.rotation, atol=1e-6)


def test_evaluate_records_the_rule_and_icp_refuses_it(cli, tmp_path, icp_laptop, laptop_test_dir):
    done = cli("evaluate", "--model", "laptop", "--data", laptop_test_dir, "--consensus", "medoid", "--out", tmp_path)
    assert done.returncode == 0, done.stderr
    assert json.loads((tmp_path / "summary.json").read_text())["consensus"] == "medoid"
    bad = cli("evaluate", "--model", icp_laptop, "--data", laptop_test_dir, "--method", "icp", "--consensus", "one")
    assert bad.returncode == 2
    assert bad.stderr.strip().splitlines()[-1] == (
        "error: --consensus is the opalign method's; the icp method reads no samples to choose among")
    unknown = cli("predict", "x.ply", "--model", "laptop", "--consensus", "vote")
    assert unknown.returncode == 2 and "vote" in unknown.stderr
