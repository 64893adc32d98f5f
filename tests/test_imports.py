"""No import circles in regq_agent and regq_envs, and no package module imports a study: read
from the source, not by importing it. Each study (``studies/``) still imports and starts."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("regq_agent", "regq_envs")
#: the one-off studies, each ``python -m studies.<name>`` from the repository root
STUDIES = ("action_gain", "output_gain", "precision_check", "recheck", "sensitivity",
           "state_defaults", "wrong_way")


def package_modules(packages: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    """Dotted module name -> source file, for every module of ``packages`` (folders under the
    repository root; default the two shipped packages)."""
    modules = {}
    for package in packages:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            modules[".".join(parts)] = path
    return modules


def _import_nodes(body: list[ast.stmt], deferred: bool) -> list[ast.Import | ast.ImportFrom]:
    """The import statements run when the module loads (inside ``try``/``if`` too, not under
    ``if TYPE_CHECKING``); with ``deferred`` also those inside functions and classes."""
    found: list[ast.Import | ast.ImportFrom] = []
    for node in body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        if isinstance(node, ast.Import | ast.ImportFrom):
            found.append(node)
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            if deferred:
                found += _import_nodes(node.body, deferred)
        else:
            for name in ("body", "orelse", "finalbody", "handlers"):
                found += _import_nodes(getattr(node, name, None) or [], deferred)
    return found


def import_graph(deferred: bool) -> dict[str, set[str]]:
    """Module -> the package modules it imports (``from a import b`` counts ``a.b`` when that
    is a module, else ``a``; importing ``a.b`` is not counted as importing the package ``a``)."""
    modules = package_modules()
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        here = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
        deps: set[str] = set()
        for node in _import_nodes(ast.parse(path.read_text()).body, deferred):
            if isinstance(node, ast.Import):
                deps |= {a.name for a in node.names if a.name in modules}
                continue
            base = node.module or ""
            if node.level:
                prefix = here[: len(here) - node.level + 1]
                base = ".".join(prefix + ([node.module] if node.module else []))
            for alias in node.names:
                if f"{base}.{alias.name}" in modules:
                    deps.add(f"{base}.{alias.name}")
                elif base in modules:
                    deps.add(base)
        graph[name] = deps - {name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_cycle_finder_finds_a_circle_of_three_and_nothing_in_a_chain():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": {"c"}, "c": set()}) == []


def test_the_graph_sees_the_imports_of_the_trainers():
    graph = import_graph(deferred=False)
    assert "regq_agent.experiments.plots" in graph["regq_agent.mujoco.ddpg"]
    assert "regq_envs.atomic" in graph["regq_envs.video"]


@pytest.mark.parametrize("deferred", [False, True], ids=["module level", "with deferred"])
def test_no_module_of_the_packages_imports_itself_through_others(deferred):
    assert cycles(import_graph(deferred)) == []


def study_imports(source: str) -> list[str]:
    """The modules of ``studies`` that ``source`` imports anywhere (module level, inside
    functions, under ``if TYPE_CHECKING``), as written: ``"studies"``, ``"studies.recheck"``."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level:
            names = [node.module or ""]
        else:
            continue
        found += [n for n in names if n == "studies" or n.startswith("studies.")]
    return found


def test_the_study_import_finder_sees_every_spelling_and_nothing_else():
    source = ("import studies\nimport os, studies.recheck as r\nfrom studies import wrong_way\n"
              "def f():\n    from studies.sensitivity import main\n"
              "import studies_extra\nfrom regq_agent import studies\nfrom .studies import x\n")
    assert study_imports(source) == ["studies", "studies.recheck", "studies",
                                     "studies.sensitivity"]


def test_no_module_of_the_packages_imports_a_study():
    offenders = {name: found for name, path in package_modules().items()
                 if (found := study_imports(path.read_text()))}
    assert not offenders, f"package modules that import studies: {offenders}"


def test_the_studies_folder_holds_the_studies_and_the_package_none_of_them():
    assert sorted(package_modules(("studies",))) == ["studies"] + [f"studies.{name}"
                                                                   for name in STUDIES]
    assert not [n for n in package_modules() if n.rsplit(".", 1)[-1] in STUDIES]


def test_every_study_imports_and_its_help_exits_zero():
    # one interpreter for all six (torch loads once), each run as ``python -m`` runs it
    script = ("import runpy, sys\n"
              "for name in sys.argv[1:]:\n"
              "    sys.argv = [name, '--help']\n"
              "    try:\n"
              "        runpy.run_module(f'studies.{name}', run_name='__main__', alter_sys=True)\n"
              "    except SystemExit as e:\n"
              "        if e.code not in (0, None):\n"
              "            sys.exit(f'studies.{name} --help exited {e.code}')\n"
              "    else:\n"
              "        sys.exit(f'studies.{name} --help did not exit')\n")
    done = subprocess.run([sys.executable, "-c", script, *STUDIES], capture_output=True,
                          text=True, timeout=120, cwd=ROOT)
    assert done.returncode == 0, done.stderr
    assert done.stdout.count("usage: python -m studies.") == len(STUDIES), done.stdout
