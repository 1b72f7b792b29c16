"""README's Python examples run as pasted (slow: the first evaluates 36 falls at 1 kHz)."""

import re

import pytest

from conftest import ROOT


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)


def test_readme_has_the_api_and_gymnasium_examples():
    blocks = _python_blocks()
    assert any("safefall.load_controller" in b and "safefall.evaluate" in b for b in blocks)
    assert any('gymnasium.make("safefall/ExoFall-v0"' in b for b in blocks)


@pytest.mark.slow
@pytest.mark.parametrize("index", [0, 1])
def test_a_readme_example_runs(index, monkeypatch):
    monkeypatch.chdir(ROOT)
    exec(compile(_python_blocks()[index], f"README.md python block {index}", "exec"), {})
