"""The house's size rules, read from the source: no module over 500 lines, no function over 80,
in the packages and in ``studies/`` alike."""

from __future__ import annotations

import ast
from pathlib import Path

from tests.test_imports import PACKAGES, package_modules

#: what the rules read: the shipped packages and the one-off studies
RULED = (*PACKAGES, "studies")

MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80


def long_functions(source: str, limit: int = MAX_FUNCTION_LINES) -> list[tuple[str, int]]:
    """``(name, lines)`` of every function or method in ``source`` longer than ``limit`` lines,
    its decorators left out and its docstring counted."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            lines = (node.end_lineno or node.lineno) - node.lineno + 1
            if lines > limit:
                found.append((node.name, lines))
    return found


def test_the_function_finder_counts_the_lines_of_nested_and_async_functions():
    body = "\n".join(f"    x{i} = {i}" for i in range(80))
    source = (f"def long():\n{body}\n\ndef short():\n    return 1\n\n"
              f"class C:\n    async def method(self):\n"
              + "\n".join(f"        y{i} = {i}" for i in range(80)) + "\n")
    assert long_functions(source) == [("long", 81), ("method", 81)]
    assert long_functions(source, limit=81) == []


def test_no_module_is_over_500_lines_and_no_function_over_80():
    too_long, functions = [], []
    for name, path in package_modules(RULED).items():
        text = path.read_text()
        if len(text.splitlines()) > MAX_MODULE_LINES:
            too_long.append(f"{name}: {len(text.splitlines())} lines")
        functions += [f"{name}.{f}: {n} lines" for f, n in long_functions(text)]
    assert not too_long, f"modules over {MAX_MODULE_LINES} lines: {too_long}"
    assert not functions, f"functions over {MAX_FUNCTION_LINES} lines: {functions}"


def test_the_rules_read_every_package_module_and_every_study():
    modules = package_modules(RULED)
    assert "regq_envs.racing.env" in modules and "regq_agent.run" in modules
    assert "studies.recheck" in modules
    assert all(Path(p).suffix == ".py" for p in modules.values())
