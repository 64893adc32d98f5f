"""The docs site's pages and links hold together, checked without mkdocs.

``mkdocs build --strict`` (in .ci/run) catches the same faults with the docs extra installed;
these checks make a missing page or a broken link fail the fast tier on any machine.
"""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
RESULTS = ROOT / "results"
PACKAGES = ("regq_envs", "regq_agent")

_FENCED = re.compile(r"^(```|~~~).*?^\1", re.MULTILINE | re.DOTALL)
_INLINE_CODE = re.compile(r"`[^`\n]*`")
_LINK = re.compile(r"\]\(([^)\s]+)")
_SNIPPET = re.compile(r'^--8<-- "([^"]+)"$', re.MULTILINE)
_HEADING = re.compile(r"^#{1,6} +(.+?) *#*$", re.MULTILINE)
_NAV_PAGE = re.compile(r"^\s*- (?:[^:\n]+: )?([\w./-]+\.md)\s*$")


def expanded(path: Path) -> str:
    """The text of a page as mkdocs renders it: each snippet line replaced by its file."""
    return _SNIPPET.sub(lambda m: (ROOT / m.group(1)).read_text(), path.read_text())


def prose(text: str) -> str:
    """``text`` without code blocks and inline code, where brackets are not links."""
    return _INLINE_CODE.sub("", _FENCED.sub("", text))


def slug(heading: str) -> str:
    """GitHub's anchor for a heading (mkdocs.yml's toc slugify makes the same)."""
    text = re.sub(r"<[^>]*>", "", heading).strip().lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(path: Path) -> set[str]:
    return {slug(h) for h in _HEADING.findall(_FENCED.sub("", expanded(path)))}


def nav_pages() -> list[str]:
    lines = (ROOT / "mkdocs.yml").read_text().splitlines()
    start = lines.index("nav:")
    pages = []
    for line in lines[start + 1:]:
        if line and not line.startswith(" "):
            break  # the next top-level key
        if match := _NAV_PAGE.match(line):
            pages.append(match.group(1))
    return pages


def markdown_files() -> list[Path]:
    return [ROOT / "README.md", ROOT / "results" / "README.md", *sorted(DOCS.rglob("*.md"))]


def relative_links(path: Path) -> list[str]:
    return [t for t in _LINK.findall(prose(path.read_text()))
            if not re.match(r"^[a-z][a-z0-9+.-]*:", t)]


def test_every_page_in_the_nav_exists_and_every_page_is_in_the_nav():
    pages = nav_pages()
    assert "index.md" in pages and len(pages) >= 10
    assert [p for p in pages if not (DOCS / p).is_file()] == []
    on_disk = {p.relative_to(DOCS).as_posix() for p in DOCS.rglob("*.md")}
    assert sorted(on_disk - set(pages)) == []


@pytest.mark.parametrize("path", markdown_files(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_resolves_to_a_file_and_heading(path):
    broken = []
    for target in relative_links(path):
        file_part, _, anchor = target.partition("#")
        linked = (path.parent / file_part).resolve() if file_part else path
        if not linked.is_file():
            broken.append(f"{target}: no such file")
        elif path.is_relative_to(DOCS) and not linked.is_relative_to(DOCS) and not (
                linked.is_relative_to(RESULTS) and linked.suffix != ".md"):
            broken.append(f"{target}: outside docs/ and not a results/ file docs/hooks.py copies")
        elif anchor and linked.suffix == ".md" and anchor not in anchors(linked):
            broken.append(f"{target}: no heading with that anchor")
    assert broken == [], f"{path.relative_to(ROOT)}"


def results_pages() -> list[Path]:
    return sorted((DOCS / "results").glob("*.md"))


def linked_pages(path: Path) -> set[Path]:
    return {(path.parent / t.partition("#")[0]).resolve() for t in relative_links(path)
            if t.partition("#")[0].endswith(".md")}


def test_the_results_index_and_results_readme_link_every_results_page_which_the_nav_lists():
    pages = [p for p in results_pages() if p.name != "index.md"]
    assert len(pages) >= 8
    for index in (DOCS / "results" / "index.md", RESULTS / "README.md"):
        assert sorted(set(pages) - linked_pages(index)) == [], index.relative_to(ROOT)
    nav = nav_pages()
    assert [f"results/{p.name}" for p in results_pages()] == sorted(
        p for p in nav if p.startswith("results/"))
    assert nav.index("results/benchmark.md") == nav.index("results/index.md") + 1, \
        "the section leads with the benchmark"


@pytest.mark.parametrize("path", results_pages(), ids=lambda p: p.name)
def test_a_results_page_is_150_lines_or_fewer_before_its_folded_history(path):
    text = path.read_text()
    main, *folds = text.split('<details markdown="1">')
    assert len(main.splitlines()) <= 150
    assert all("</details>" in f and f.lstrip().startswith("<summary>") for f in folds)
    assert text.count("<details") == text.count("</details>") == len(folds)
    if folds:
        assert text.rstrip().endswith("</details>"), "the history is folded at the page's end"


def headlines(text: str) -> list[str]:
    """The items of a page's ``## Headlines`` list (numbered or bulleted), link targets cut."""
    section = text.split("## Headlines", 1)[1].split("\n## ", 1)[0]
    items = re.split(r"\n(?=(?:\d+\.|-) )", section)
    return [re.sub(r"\]\([^)]*\)", "]", i.split(" ", 1)[1]) for i in items
            if re.match(r"(?:\d+\.|-) ", i)]


@pytest.mark.parametrize("page", ["results/index.md", "index.md"])
def test_every_headline_is_60_words_or_fewer(page):
    items = headlines((DOCS / page).read_text())
    assert len(items) >= 5
    assert [i[:40] for i in items if len(i.split()) > 60] == []


def test_the_readme_shows_the_results_figure_with_at_most_five_lines_beneath_it():
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Results\n", 1)[1].split("\n## ", 1)[0]
    figure = "results/racing_benchmark_gains.png"
    assert f"]({figure})" in section and (ROOT / figure).is_file()
    beneath = section.split(f"]({figure})", 1)[1].strip().splitlines()
    assert 1 <= len(beneath) <= 5
    assert "docs/results/index.md" in section


def test_the_api_reference_has_a_page_for_every_package():
    marked = {m for p in (DOCS / "api").glob("*.md")
              for m in re.findall(r"^<!-- api: ([\w.]+) -->$", p.read_text(), re.MULTILINE)}
    packages = {init.parent.relative_to(ROOT).as_posix().replace("/", ".")
                for name in PACKAGES for init in (ROOT / name).rglob("__init__.py")}
    assert marked == packages


def test_the_readme_is_a_landing_page_with_the_set_up_commands_and_the_citation():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 150
    setup = text.split("## Set up", 1)[1].split("```bash\n", 1)[1].split("```", 1)[0]
    commands = [line.split("#", 1)[0].rstrip() for line in setup.splitlines()]
    assert commands == ["python3 -m venv .venv && . .venv/bin/activate && pip install "
                        'torch==2.13.0 -e ".[test]" && python -m regq_agent.run',
                        "python -m pytest"]
    # command 1 says beside it how long it takes, on which machine
    assert re.search(r"# about \d+ min on the 2-core AMD EPYC", setup.splitlines()[0])
    assert "python -m pytest\n" in (ROOT / ".ci" / "run").read_text()
    assert ('Kangin, D. and Pugeault, N., "Continuous Control with a Combination of Supervised and'
            '\nReinforcement Learning", IJCNN 2018 (University of Exeter)') in text


def test_slug_matches_githubs_anchors():
    assert slug("Racing: the `paper` preset (Table I exactly), seed 0") == \
        "racing-the-paper-preset-table-i-exactly-seed-0"
    assert slug("The ablation (`racing_ablation/` -> `racing_ablation.csv`)") == \
        "the-ablation-racing_ablation---racing_ablationcsv"
