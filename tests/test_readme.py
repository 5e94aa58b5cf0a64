"""The README stays a five-minute read, names the commands that exist, and every relative link in it and in
docs/ resolves (files and #anchors)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from .conftest import ROOT

README = ROOT / "README.md"
PAGES = sorted([README, *(ROOT / "docs").glob("*.md"), *(ROOT / "docs").glob("*/*.md")])
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _prose(text: str) -> str:
    """The text outside fenced code blocks (a link-like string in code is not a link)."""
    return re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)


def anchors(page: Path) -> set[str]:
    """The #anchors a Markdown renderer gives the page's headings (lower case, punctuation dropped)."""
    found = set()
    for line in _prose(page.read_text()).splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            found.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return found


def test_readme_is_a_five_minute_read():
    text = README.read_text()
    assert len(text) <= 12_000, f"README.md has {len(text)} characters; move detail into docs/"
    for command in ("./run.sh\n", "./run.sh test\n"):
        assert command in text, f"the README's main commands: {command!r}"


def test_readme_commands_exist_in_run_sh():
    script = (ROOT / "run.sh").read_text()
    cases = set(re.findall(r"^  ([a-z]+)\)$", script, flags=re.M))
    for page in PAGES:
        for used in re.findall(r"\./run\.sh ([a-z]+)", page.read_text()):
            assert used in cases, f"{page.relative_to(ROOT)} mentions ./run.sh {used}, which run.sh lacks"
    assert "./run.sh test" in (ROOT / ".ci" / "run").read_text(), "CI runs the README's test command"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: str(p.relative_to(ROOT)))
def test_readme_and_docs_links_resolve(page):
    for target in LINK.findall(_prose(page.read_text())):
        if re.match(r"[a-z]+:", target):  # a URL, not a path in the repository
            continue
        path, _, anchor = target.partition("#")
        resolved = (page.parent / path).resolve() if path else page
        assert resolved.exists(), f"{page.relative_to(ROOT)}: {target} does not exist"
        if anchor and resolved.suffix == ".md":
            assert anchor in anchors(resolved), f"{page.relative_to(ROOT)}: no heading for #{anchor} in {path}"


def test_benchmarks_page_lists_every_report():
    index = (ROOT / "docs" / "benchmarks.md").read_text()
    for report in sorted((ROOT / "docs" / "benchmarks").glob("*.md")):
        assert f"(benchmarks/{report.name})" in index, f"docs/benchmarks.md does not link {report.name}"
