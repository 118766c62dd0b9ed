"""The example notebooks: committed without outputs (the .ipynb files are their source), and
each executed end to end, in an empty folder, by a kernel running this interpreter with no
activated environment (its PATH does not hold the venv's scripts).

The run log (one line per notebook: time, cells, where the executed copy lies) is printed at
the end of the session by the terminal-summary hook of tests/conftest.py, with or without -s.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path

import nbformat
import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"
NOTEBOOKS = sorted(p.name for p in EXAMPLES.glob("*.ipynb"))
KERNEL = "opalign-examples"
CELL_TIMEOUT_S = 300


@pytest.fixture(scope="session")
def kernel_name(tmp_path_factory):
    """A kernelspec that runs this interpreter, with the venv's scripts off PATH (as a kernel
    started without activating the venv), and figures shown inline as in Jupyter (the test
    suite itself runs with MPLBACKEND=Agg)."""
    root = tmp_path_factory.mktemp("jupyter")
    spec_dir = root / "kernels" / KERNEL
    spec_dir.mkdir(parents=True)
    env = {
        "PATH": os.pathsep.join(p for p in os.environ.get("PATH", "").split(os.pathsep)
                                if p != os.path.dirname(sys.executable)),
        "MPLBACKEND": "module://matplotlib_inline.backend_inline",
    }
    spec = {"argv": [sys.executable, "-m", "ipykernel_launcher", "-f", "{connection_file}"],
            "display_name": "opalign examples", "language": "python", "env": env}
    (spec_dir / "kernel.json").write_text(json.dumps(spec))
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JUPYTER_PATH", str(root))
        yield KERNEL


def test_there_are_the_six_example_notebooks():
    assert [name[:2] for name in NOTEBOOKS] == ["01", "02", "03", "04", "05", "06"]


def test_committed_notebooks_hold_no_outputs():
    for name in NOTEBOOKS:
        cells = nbformat.read(EXAMPLES / name, as_version=4).cells
        assert all(not c.outputs and c.execution_count is None for c in cells if c.cell_type == "code"), name


@pytest.mark.parametrize("name", NOTEBOOKS)
def test_notebook_runs_end_to_end(name, kernel_name, tmp_path, record_property):
    from nbclient import NotebookClient

    notebook = nbformat.read(EXAMPLES / name, as_version=4)
    code_cells = [c for c in notebook.cells if c.cell_type == "code"]
    client = NotebookClient(notebook, kernel_name=kernel_name, timeout=CELL_TIMEOUT_S,
                            resources={"metadata": {"path": str(tmp_path)}})
    start = time.perf_counter()
    status = "FAILED"
    try:
        client.execute()
        status = "executed"
    finally:
        elapsed = time.perf_counter() - start
        # the executed copy sits beside the files it wrote: what to open when a cell fails
        nbformat.write(notebook, tmp_path / name)
        record_property("notebook_log", f"{status} {name} in {elapsed:.1f} s, {len(code_cells)} code cells "
                                        f"({tmp_path / name})")
    assert all(c.execution_count is not None for c in code_cells)
    # every cell that shows a figure did show one (the inline backend and IPython.display work)
    drawing = [c for c in code_cells if "plt.show()" in c.source or "display(Image" in c.source]
    for cell in drawing:
        assert any("image/png" in out.get("data", {}) for out in cell.outputs), cell.source[:80]
