"""One-off studies: each asks one question about a result and writes or checks a file in results/.

A study is not part of the ``regq`` package (``pyproject.toml`` does not ship it): it imports
the package, the package never imports it (``tests/test_imports.py`` checks), and it runs
from the repository root as ``python -m studies.<name>``. ``studies/README.md`` lists them.
"""
