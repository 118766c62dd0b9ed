"""The package's imports run one way: kernels/ops and data, then nn, inference, calibrate, train,
methods, cli. Every import counts, at module level or inside a function.

Also: predict-time code (opalign.inference) reads no ground truth, and nothing outside
opalign.calibrate fits on it.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "opalign"

#: Each room's rank; a module may import only from rooms of its rank or below. The bottom room
#: holds what every stage needs: errors, files, categories, the prediction types, the kernels and
#: ops, the scan formats and the generator, and the metrics.
RANKS = [
    ("opalign.errors", 0), ("opalign.files", 0), ("opalign.categories", 0), ("opalign.runtime", 0),
    ("opalign.checkpoint", 0), ("opalign.prediction", 0), ("opalign.kernels", 0), ("opalign.ops", 0),
    ("opalign.data", 0), ("opalign.eval.metrics", 0), ("opalign.eval.perturb", 0),
    ("opalign.nn", 1),
    ("opalign.inference", 2),
    ("opalign.calibrate", 3),
    ("opalign.train", 4),
    ("opalign.methods", 5), ("opalign.pipeline", 5), ("opalign.eval", 5), ("opalign.viz", 5),
    ("opalign.benchmarks", 5), ("opalign.testing", 5), ("opalign.models", 5),
]
NAMES = {0: "kernels/ops/data", 1: "nn", 2: "inference", 3: "calibrate", 4: "train", 5: "methods"}


def rank(module: str) -> int:
    """The rank of the longest prefix of :data:`RANKS` that names ``module`` or a package above it;
    the package's own ``__init__`` (its version, nothing imported) is at the bottom."""
    if module == "opalign":
        return 0
    for prefix, value in sorted(RANKS, key=lambda item: -len(item[0])):
        if module == prefix or module.startswith(prefix + "."):
            return value
    raise AssertionError(f"{module} is in no room of the layering")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imported(path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import of an opalign module in the file, relative ones resolved."""
    return imports_of(path.read_text(), module_name(path), path.name == "__init__.py")


def imports_of(source: str, module: str, is_package: bool) -> list[tuple[int, str]]:
    """:func:`imported` of the ``source`` of ``module``."""
    tree = ast.parse(source)
    here = module.split(".")
    package = here if is_package else here[:-1]
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module
            # "from . import x" names submodules, or names the package itself defines.
            if node.module is None:
                found += [(node.lineno, f"{target}.{alias.name}" if _is_module(f"{target}.{alias.name}") else target)
                          for alias in node.names]
            else:
                found.append((node.lineno, target))
    return [(line, name) for line, name in found if name == "opalign" or name.startswith("opalign.")]


def _is_module(name: str) -> bool:
    path = ROOT.joinpath(*name.split("."))
    return path.with_suffix(".py").is_file() or (path / "__init__.py").is_file()


SOURCES = sorted(PACKAGE.rglob("*.py"))


def test_every_module_lies_in_a_room():
    for path in SOURCES:
        rank(module_name(path))


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_run_one_way(path):
    mine = rank(module_name(path))
    upward = [f"line {line}: {name} ({NAMES[rank(name)]})" for line, name in imported(path)
              if rank(name) > mine and not name.startswith(module_name(path))]
    assert not upward, f"{module_name(path)} ({NAMES[mine]}) imports upward: {upward}"


def test_the_check_resolves_relative_imports_and_sees_inside_functions():
    source = ("from ..calibrate import paper\nfrom . import stages\nfrom .. import __version__\n"
              "def f():\n    import opalign.train.loop\n")
    found = imports_of(source, "opalign.inference.probe", is_package=False)
    assert found == [(1, "opalign.calibrate"), (2, "opalign.inference.stages"), (3, "opalign"),
                     (5, "opalign.train.loop")]
    assert [rank(name) for _, name in found] == [3, 2, 0, 4]


def _attribute_names(path: Path) -> set[str]:
    return {node.attr for node in ast.walk(ast.parse(path.read_text())) if isinstance(node, ast.Attribute)}


@pytest.mark.parametrize("path", sorted((PACKAGE / "inference").rglob("*.py")), ids=lambda p: p.name)
def test_predict_time_code_reads_no_ground_truth(path):
    # A scan's GT is its ``gt`` attribute (opalign.data.scan.Scan.gt).
    assert "gt" not in _attribute_names(path)


def test_only_the_calibration_reads_ground_truth_among_the_method_rooms():
    readers = {module_name(p) for room in ("nn", "inference", "train", "methods")
               for p in (PACKAGE / room).rglob("*.py") if "gt" in _attribute_names(p)}
    # Training and the opalign method read a scan's GT only to hand the labelled ones to the
    # calibration; the ICP baseline fits its template on labelled scans (a supervised baseline).
    assert readers <= {"opalign.train.data", "opalign.methods.opalign", "opalign.methods.icp"}, readers
