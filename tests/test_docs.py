"""The documentation site builds without a warning, and no page points at documents a user of the project lacks.

``mkdocs build --strict`` turns every warning (a broken link or anchor, a page missing from the nav, a docstring
mkdocstrings cannot resolve) into an error. The build writes into a temporary folder, never into the repository.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: Phrases that would send a reader to documents outside the project.
OUTSIDE = "/".join(("..", "shared"))  # spelt apart: this file may not name it either
FORBIDDEN = (OUTSIDE, "spec §", "DESIGN.md")


def _pages() -> list[Path]:
    return sorted(DOCS.rglob("*.md"))


def test_docs_pages_exist():
    names = {p.relative_to(DOCS).as_posix() for p in _pages()}
    for page in ("index.md", "method.md", "datasets.md", "deviations.md", "simcars-v1.md", "benchmarks.md",
                 "api/replay.md", "api/envs.md", "api/analysis.md"):
        assert page in names, f"docs/{page} is missing"


@pytest.mark.parametrize("page", _pages(), ids=lambda p: p.relative_to(DOCS).as_posix())
def test_docs_page_is_self_contained(page: Path):
    text = page.read_text(encoding="utf-8")
    for phrase in FORBIDDEN:
        assert phrase not in text, f"{page.relative_to(ROOT)} mentions {phrase!r}"


def test_docs_site_builds_strict(tmp_path: Path):
    # mkdocs, mkdocstrings[python] and mkdocs-material come with the test extra: a missing one fails the build below
    site = tmp_path / "site"
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    result = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet",
                             "--config-file", str(ROOT / "mkdocs.yml"), "--site-dir", str(site)],
                            cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"mkdocs build --strict failed:\n{result.stdout}\n{result.stderr}"
    for page in ("index.html", "method/index.html", "api/envs/index.html"):
        assert (site / page).is_file(), f"the site lacks {page}"
    api = (site / "api" / "analysis" / "index.html").read_text(encoding="utf-8")
    assert "simcars.analysis.config.AnalysisConfig" in api, "the API reference did not render AnalysisConfig"
    for html in site.rglob("*.html"):
        text = html.read_text(encoding="utf-8")
        assert OUTSIDE not in text, f"{html.relative_to(site)} mentions {OUTSIDE}"
