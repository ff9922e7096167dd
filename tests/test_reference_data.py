"""The golden data of the reference run live in the repository (``tests/data/reference``), so that the tests run from
any clone: nothing may read them from beside it (issue 15, "First")."""

from __future__ import annotations

import re
from pathlib import Path

from reference_data import REFERENCE

ROOT = Path(__file__).resolve().parents[1]


def test_the_reference_data_are_inside_the_repository():
    assert REFERENCE.is_relative_to(ROOT / "tests")
    assert (REFERENCE / "synthetic_scene" / "meta.json").is_file()
    assert sorted(p.name for p in (REFERENCE / "cpp_outputs").iterdir())


def test_no_test_or_document_reaches_outside_the_repository():
    outside = re.compile(r"\.\./shared|parents\[2\]|[\"']shared[\"']\s*/")
    texts = [*ROOT.glob("tests/**/*.py"), ROOT / "README.md", *ROOT.glob("notebooks/*.ipynb")]
    offenders = [str(p.relative_to(ROOT)) for p in texts if outside.search(p.read_text(encoding="utf-8"))]
    assert offenders == []
