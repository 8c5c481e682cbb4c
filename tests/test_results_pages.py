"""The results pages: an index whose first table is the main table, one page per topic, an archive,
links that land, and figures beside the pages that show them."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
PAGES = sorted([DOCS / "RESULTS.md", *(DOCS / "results").glob("*.md")])
LINK = re.compile(r"\]\(([^)\s]+)\)")
HASH_IN_TITLE = re.compile(r"<!-- foci:section [^>]*\b[0-9a-f]{7}\b[^>]* -->")


def _anchors(page: Path) -> set[str]:
    """GitHub's anchors of the page's headings."""
    heads = [line.lstrip("#").strip() for line in page.read_text(encoding="utf-8").splitlines() if line.startswith("#")]
    return {re.sub(r"[^\w\- ]", "", h.lower()).replace(" ", "-") for h in heads}


@pytest.mark.parametrize("page", [*PAGES, *sorted(DOCS.glob("*.md"))], ids=lambda p: str(p.relative_to(DOCS)))
def test_every_relative_link_of_a_docs_page_lands(page):
    for target in LINK.findall(page.read_text(encoding="utf-8")):
        if re.match(r"[a-z]+:", target):
            continue  # a web address
        path, _, anchor = target.partition("#")
        landed = (page.parent / path).resolve() if path else page
        assert landed.exists(), f"{page.name}: link to {target} finds no file"
        if anchor and landed.suffix == ".md":
            assert anchor in _anchors(landed), f"{page.name}: link to {target} finds no heading of that anchor"


def test_the_index_opens_with_the_main_table_and_names_every_topic_page():
    text = (DOCS / "RESULTS.md").read_text(encoding="utf-8")
    first_section = re.search(r"^## (.*)$", text, re.M).group(1)
    assert first_section.startswith("Main table")
    linked = set(re.findall(r"\(results/([a-z\-]+\.md)", text))
    assert linked == {p.name for p in (DOCS / "results").glob("*.md")}


def test_section_titles_carry_no_commit_hash():
    for page in PAGES:
        hits = HASH_IN_TITLE.findall(page.read_text(encoding="utf-8"))
        assert not hits, f"{page.name}: a section title names a commit (it belongs in the body): {hits[0]}"


def test_a_topic_page_gets_its_figure_beside_it(tmp_path):
    from foci_core.results.ablation_tables import ablation_section

    run = tmp_path / "ablate"
    run.mkdir()
    row = {
        "variant": "base",
        "folder": "base",
        "eval_only": False,
        "changes": [],
        "results": {"tasks": {"a": {"episodes": 3, "success_mean": 1.0, "success_std": 0.0}}},
    }
    (run / "ablation.json").write_text(json.dumps({"tasks": ["a"], "variants": [row], "grounding": {"a": "easy"}}))
    (run / "ablation.png").write_bytes(b"\x89PNG fake but copied as it is")
    topic = tmp_path / "docs" / "results" / "topic.md"
    body = ablation_section(run, "A study", topic, "foci report ...")
    assert "![A study](a-study.png)" in body and (topic.parent / "a-study.png").is_file()
    index = tmp_path / "docs" / "RESULTS.md"
    body = ablation_section(run, "Main table", index, "foci report ...")
    assert "![Main table](results/main-table.png)" in body and (index.parent / "results" / "main-table.png").is_file()
