"""The README's Python examples run as written."""

import os
import re

import ferret

README = os.path.join(os.path.dirname(__file__), "..", "..", "README.md")


def python_blocks():
    text = open(README, encoding="utf-8").read()
    section = text[text.index("## Python"):]
    section = section[: section.index("\n## ", 1)] if "\n## " in section[1:] else section
    return re.findall(r"```python\n(.*?)```", section, re.S)


def test_the_readme_examples_run_as_written(tmp_path, monkeypatch):
    blocks = python_blocks()
    assert len(blocks) >= 2
    assert len(blocks[0].strip().splitlines()) == 5
    monkeypatch.chdir(tmp_path)
    scope = {}
    for b in blocks:
        exec(compile(b, "README.md", "exec"), scope)
    env = scope["env"]
    assert env.finished and len(env.episodes_done) == 4
