"""The documentation stays true: the CLI reference is what scripts/write_cli_docs.py makes from
the click commands, every relative link and anchor resolves, and every name docs/api.md gives
exists."""

from __future__ import annotations

import importlib
import importlib.util
import re
from pathlib import Path

import click
import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
PAGES = sorted(DOCS.glob("*.md")) + [ROOT / "README.md"]
# Pages that scripts write from measurements; a checkout may not have run them yet.

_LINK = re.compile(r"\]\(([^)\s]+)\)")
_API_NAME = re.compile(r"`(opalign(?:\.[A-Za-z_]\w*)+)")


def _cli_docs():
    spec = importlib.util.spec_from_file_location("write_cli_docs", ROOT / "scripts" / "write_cli_docs.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_cli_reference_is_current():
    assert (DOCS / "cli.md").read_text() == _cli_docs().render(), "run scripts/write_cli_docs.py"


def test_cli_reference_names_every_command_and_option():
    from opalign_cli.main import cli

    text = _cli_docs().render()
    ctx = click.Context(cli, info_name="opalign")
    for name in cli.list_commands(ctx):
        assert f"## opalign {name}\n" in text
        section = text.split(f"## opalign {name}\n", 1)[1].split("\n## ", 1)[0]
        for param in cli.get_command(ctx, name).params:
            for opt in getattr(param, "opts", []):
                shown = opt if opt.startswith("-") else opt.upper()
                assert f"`{shown}" in section, f"opalign {name}: {opt} missing"


def _slug(heading: str) -> str:
    """GitHub's anchor of a markdown heading."""
    text = heading.strip().lower().replace("`", "")
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def _anchors(page: Path) -> set[str]:
    return {_slug(line.lstrip("#")) for line in page.read_text().splitlines() if line.startswith("#")}


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_relative_links_resolve(page):
    for target in _LINK.findall(page.read_text()):
        if re.match(r"[a-z]+:", target):
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        assert file.exists(), f"{page.name}: link to missing {target}"
        if anchor and file.suffix == ".md":
            assert anchor in _anchors(file), f"{page.name}: no heading for #{anchor} in {file.name}"


def test_the_slug_follows_github():
    assert _slug(" What `opalign predict` writes") == "what-opalign-predict-writes"
    assert _slug("Reading scans: ours, the OP-Align real-world dataset") == "reading-scans-ours-the-op-align-real-world-dataset"


def test_every_page_is_reachable_from_the_index():
    index = (DOCS / "index.md").read_text()
    linked = {target.partition("#")[0] for target in _LINK.findall(index)}
    assert {p.name for p in DOCS.glob("*.md")} - {"index.md"} <= linked


def _resolve(dotted: str):
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:cut]))
        except ModuleNotFoundError:
            continue
        for attr in parts[cut:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_every_name_in_the_api_page_exists():
    names = sorted(set(_API_NAME.findall((DOCS / "api.md").read_text())))
    assert len(names) > 30
    missing = []
    for name in names:
        try:
            _resolve(name)
        except (ImportError, AttributeError):
            missing.append(name)
    assert not missing, f"docs/api.md names what does not exist: {missing}"


def test_the_settings_page_is_current():
    import subprocess
    import sys

    done = subprocess.run([sys.executable, str(ROOT / "scripts" / "write_settings.py"), "--check"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
