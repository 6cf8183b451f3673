"""The documentation holds together: README stays short enough to read in ten minutes, every
page in docs/ is linked from it, and every relative link in README and docs/ leads to a file."""

import re

from helpers import REPO

LINK = re.compile(r"\]\(([^)#\s]+)(#[^)]*)?\)")


def links(path):
    return [m.group(1) for m in LINK.finditer(path.read_text(encoding="utf-8"))
            if not m.group(1).startswith(("http://", "https://"))]


def test_readme_is_at_most_300_lines_and_links_every_docs_page():
    readme = REPO / "README.md"
    assert len(readme.read_text(encoding="utf-8").splitlines()) <= 300
    linked = {(REPO / t).resolve() for t in links(readme)}
    pages = sorted((REPO / "docs").glob("*.md"))
    assert pages
    unlinked = [p.name for p in pages if p.resolve() not in linked]
    assert not unlinked, f"docs pages README does not link: {unlinked}"


def test_every_relative_link_leads_to_a_file():
    broken = [f"{page.relative_to(REPO)} -> {target}"
              for page in [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
              for target in links(page) if not (page.parent / target).exists()]
    assert not broken, "\n".join(broken)
