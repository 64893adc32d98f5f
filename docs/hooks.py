"""MkDocs hooks for the regq site (``hooks:`` in mkdocs.yml; not a page, see ``exclude_docs``).

- The results pages (``docs/results/*.md``) link to the plots and data they read in the
  repository's ``results/`` folder, outside ``docs/``, with paths that work on GitHub
  (``../../results/<name>``). :func:`on_files` adds each file a page links to there as
  ``results/<name>`` in the site, and :func:`on_page_markdown` rewrites each such link to
  point at that copy (:func:`site_link`).
- An API page holds a marker ``<!-- api: PACKAGE -->``; :func:`on_page_markdown` replaces it
  with one mkdocstrings block per public module of that package (not its sub-packages), so a
  module added, moved or renamed needs no edit of the pages.
- Docstrings use Sphinx roles (``:func:`x```), which Markdown shows as ``:func:`` before the
  code; :func:`on_page_content` drops the role and keeps the code.
- Docstrings hold doctests (``>>>`` lines and their output) outside an ``Examples:`` section,
  which Markdown reads as nested quotes; :class:`DoctestFences` (a griffe extension, named in
  mkdocs.yml's mkdocstrings options) fences each such block as ``pycon`` code.
"""

from __future__ import annotations

import posixpath
import re
from pathlib import Path
from typing import Any

import griffe
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "results"

_LINK = re.compile(r"\]\(([^)\s]+)\)")
_API_MARKER = re.compile(r"^<!-- api: ([\w.]+) -->$", re.MULTILINE)
_ROLE = re.compile(r":(?:func|class|meth|mod|data|attr|exc|obj):(?=<code>)")
_FENCE = re.compile(r"^\s*(```|~~~)")


def fence_doctests(text: str) -> str:
    """``text`` with each doctest block (``>>>`` lines, then output up to a blank line) fenced.

    Blocks already inside a code fence are left alone; a fence keeps the block's indentation.
    """
    out: list[str] = []
    in_fence = in_doctest = False
    indent = ""
    for line in text.splitlines():
        if in_doctest and not line.strip():
            out += [indent + "```", line]
            in_doctest = False
            continue
        if not in_doctest:
            if _FENCE.match(line):
                in_fence = not in_fence
            elif not in_fence and line.lstrip().startswith(">>>"):
                indent = line[: len(line) - len(line.lstrip())]
                out.append(indent + "```pycon")
                in_doctest = True
        out.append(line)
    if in_doctest:
        out.append(indent + "```")
    return "\n".join(out)


class DoctestFences(griffe.Extension):
    """Fence the doctests of every docstring (see :func:`fence_doctests`)."""

    def on_object(self, *, obj: griffe.Object, **kwargs: Any) -> None:
        """Rewrite ``obj``'s docstring in place, before mkdocstrings parses it."""
        if obj.docstring is not None:
            obj.docstring.value = fence_doctests(obj.docstring.value)


def relative_links(markdown: str) -> list[str]:
    """The relative link targets of ``markdown`` (no scheme, no pure anchor), anchors cut off."""
    targets = []
    for target in _LINK.findall(markdown):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            continue
        targets.append(target.split("#", 1)[0])
    return targets


def public_modules(package: str, root: Path = ROOT) -> list[str]:
    """Dotted names of ``package`` and its public modules, sub-packages excluded.

    A module is public when no part of its name starts with ``_``; ``__main__`` is left out.
    Raises ``ValueError`` when ``package`` is not a package folder under ``root``.
    """
    folder = root.joinpath(*package.split("."))
    if not (folder / "__init__.py").is_file():
        raise ValueError(f"API marker names {package!r}, which is not a package under {root}")
    modules = sorted(p.stem for p in folder.glob("*.py") if not p.stem.startswith("_"))
    return [package, *(f"{package}.{m}" for m in modules)]


def results_file(page: Path, target: str) -> Path | None:
    """The file inside ``results/`` that the relative link ``target`` of ``page`` (a path
    under ``docs/``) names, or None when it names none (a page, or a missing file)."""
    path = (page.parent / target.split("#", 1)[0]).resolve()
    if path.is_file() and RESULTS in path.parents and path.suffix != ".md":
        return path
    return None


def site_link(page_uri: str, path: Path) -> str:
    """The link from the page at ``page_uri`` (relative to ``docs/``) to the site's copy of
    ``path``, a file inside ``results/`` (:func:`on_files` puts it at ``results/<name>``)."""
    uri = f"results/{path.relative_to(RESULTS).as_posix()}"
    return posixpath.relpath(uri, posixpath.dirname(page_uri) or ".")


def on_files(files: Files, config: Any) -> Files:
    """Add every file inside ``results/`` that a docs page links to, as ``results/<name>``."""
    docs = Path(config["docs_dir"])
    wanted = {path for page in sorted(docs.rglob("*.md"))
              for target in relative_links(page.read_text())
              if (path := results_file(page, target)) is not None}
    for path in sorted(wanted):
        uri = f"results/{path.relative_to(RESULTS).as_posix()}"
        if files.get_file_from_path(uri) is None:
            files.append(File.generated(config, uri, abs_src_path=str(path)))
    return files


def on_page_markdown(markdown: str, page: Any, config: Any, files: Files) -> str:
    """Expand each ``<!-- api: PACKAGE -->`` marker into mkdocstrings blocks, and point each
    link into ``results/`` at the site's copy of that file."""
    def blocks(match: re.Match[str]) -> str:
        return "\n\n".join(f"::: {name}" for name in public_modules(match.group(1)))

    source = Path(config["docs_dir"]) / page.file.src_uri

    def link(match: re.Match[str]) -> str:
        target = match.group(1)
        if re.match(r"^[a-z][a-z0-9+.-]*:", target) or target.startswith("#"):
            return match.group(0)
        path = results_file(source, target)
        return match.group(0) if path is None else f"]({site_link(page.file.src_uri, path)})"

    return _LINK.sub(link, _API_MARKER.sub(blocks, markdown))


def on_page_content(html: str, page: Any, config: Any, files: Files) -> str:
    """Drop Sphinx roles left before inline code by the docstrings."""
    return _ROLE.sub("", html)
