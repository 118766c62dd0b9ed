"""Shared fixtures: small generated datasets, made once per test session."""

from __future__ import annotations

import pytest

from opalign.runtime import quiet_runtime

# As the command line does, before torch or numba loads (the tests share two cores).
quiet_runtime()


def generated_scans(category: str, num: int, split: str, seed: int = 0):
    from opalign.data.generate.dataset import generate_scans
    from opalign.data.io import scan_from_arrays

    return [scan_from_arrays(r) for r in generate_scans(category, num, seed=seed, split=split)]


@pytest.fixture(scope="session")
def laptop_train():
    return generated_scans("laptop", 8, "train")


@pytest.fixture(scope="session")
def laptop_test():
    return generated_scans("laptop", 3, "test")


@pytest.fixture(scope="session")
def laptop_test_dir(tmp_path_factory):
    """A folder of 3 generated laptop test scans in the OP-Align layout."""
    from opalign.data.generate.dataset import generate_dataset

    root = tmp_path_factory.mktemp("laptop_test")
    generate_dataset("laptop", 3, root, seed=0, split="test")
    return root


@pytest.fixture(scope="session")
def icp_laptop(laptop_train, tmp_path_factory):
    """An icp model fitted on the small laptop training set, saved to a file."""
    from opalign.methods.icp import ICPMethod

    path = tmp_path_factory.mktemp("models") / "laptop.icp.npz"
    ICPMethod("laptop").fit(laptop_train).save(str(path))
    return path


def pytest_terminal_summary(terminalreporter):
    """The run log of the example notebooks (tests/test_notebooks.py), one line per notebook."""
    lines = [
        value
        for reports in terminalreporter.stats.values()
        for report in reports
        if getattr(report, "when", None) == "call"
        for key, value in getattr(report, "user_properties", ())
        if key == "notebook_log"
    ]
    if lines:
        terminalreporter.write_sep("-", "example notebooks")
        for line in sorted(lines, key=lambda text: text.split()[1]):
            terminalreporter.write_line(line)
