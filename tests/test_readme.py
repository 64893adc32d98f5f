"""The README's Python snippets run as pasted (a newcomer's first lines must not fail)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

README = Path(__file__).resolve().parents[1] / "README.md"
SNIPPETS = re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_the_readme_has_the_racing_and_the_labels_snippets():
    assert len(SNIPPETS) == 2
    assert 'gym.make("RegQRacing-v1", reference="novice", control="steer_pedals")' in SNIPPETS[0]
    assert "LabelWrapper" in SNIPPETS[1]


@pytest.mark.parametrize("index", range(len(SNIPPETS)), ids=["racing", "labels"])
def test_each_readme_snippet_runs_as_written_without_a_deprecation_warning(index, recwarn):
    exec(compile(SNIPPETS[index], f"README.md python block {index}", "exec"), {})
    assert not [w for w in recwarn if "out of date" in str(w.message)]
