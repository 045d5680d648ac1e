"""The guides' complete examples run as written: every Python block of a guide that
starts with an import (the others are excerpts of the package's own modules)."""

import re
from pathlib import Path

import pytest

GUIDES = sorted((Path(__file__).resolve().parents[2] / "docs" / "guides").glob("*.md"))


def _examples(path: Path) -> list[str]:
    blocks = re.findall(r"```python\n(.*?)```", path.read_text(), flags=re.S)
    return [b for b in blocks if b.lstrip().startswith(("import", "from"))]


def test_every_guide_has_a_complete_example():
    assert GUIDES, "docs/guides/ has no guide"
    for guide in GUIDES:
        assert _examples(guide), f"{guide.name} has no complete example"


@pytest.mark.parametrize("guide", GUIDES, ids=lambda p: p.stem)
def test_guide_examples_run(guide):
    for block in _examples(guide):
        exec(compile(block, str(guide), "exec"), {"__name__": guide.stem})
