"""docs/README.md is the start page: it must lead to every page of docs/.

A page nobody links is a page nobody reads; the test fails when a new page is added to
docs/ without a line on the start page, or when the start page links a page that is gone.
"""

from __future__ import annotations

import re
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _links(page: Path) -> set[str]:
    return set(re.findall(r"\]\(([^)#]+)", page.read_text(encoding="utf-8")))


def test_the_start_page_links_every_page_of_docs() -> None:
    pages = {p.name for p in DOCS.glob("*.md")} - {"README.md"}
    linked = _links(DOCS / "README.md")
    assert pages <= linked, sorted(pages - linked)


def test_every_link_of_the_start_page_exists() -> None:
    for target in _links(DOCS / "README.md"):
        assert (DOCS / target).exists(), target


def test_the_project_readme_points_to_the_start_page() -> None:
    assert "docs/README.md" in _links(DOCS.parent / "README.md")


def test_no_page_cites_an_issue_number() -> None:
    """A reader of docs/ cannot follow "issue 14": the pages say what was asked instead."""
    pattern = re.compile(r"\b[Ii]ssues? #?\d+")
    pages = [DOCS.parent / "README.md", *DOCS.rglob("*.md")]
    cited = [f"{p.relative_to(DOCS.parent)}: {m.group()}" for p in pages
             for m in pattern.finditer(p.read_text(encoding="utf-8"))]
    assert not cited, cited
