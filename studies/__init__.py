"""One-off studies: each answers one question about regq's results and writes one results table.

A study is not part of the ``regq`` package (``pyproject.toml`` does not ship it): it imports
the package, the package never imports it (``tests/test_imports.py`` checks), and it runs
from the repository root as ``python -m studies.<name>``. ``studies/README.md`` lists them.
"""
