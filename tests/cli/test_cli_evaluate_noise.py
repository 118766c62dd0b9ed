"""`opalign evaluate --jitter/--outliers`: the method sees perturbed points, the summary says so."""

import json


def test_evaluate_scores_the_perturbed_points_and_says_so(cli, tmp_path, icp_laptop, laptop_test_dir):
    args = ["evaluate", "--model", icp_laptop, "--data", laptop_test_dir, "--method", "icp"]
    plain, noisy = tmp_path / "plain", tmp_path / "noisy"
    assert cli(*args, "--out", plain).returncode == 0
    done = cli(*args, "--out", noisy, "--jitter", "0.02", "--outliers", "0.2", "--noise-seed", "5")
    assert done.returncode == 0, done.stderr
    plain, noisy = (json.loads((d / "summary.json").read_text()) for d in (plain, noisy))
    assert "perturbation" not in plain
    assert noisy["perturbation"] == {"jitter_m": 0.02, "outlier_share": 0.2, "outlier_spread_m": 0.1, "seed": 5}
    assert noisy["num_scans"] == plain["num_scans"] == 3
    assert noisy["rot_err_deg"] != plain["rot_err_deg"]
    bad = cli(*args, "--outliers", "2")
    assert bad.returncode == 2 and bad.stderr.strip().splitlines()[-1] == "error: the outlier share must lie in 0..1, got 2.0"
