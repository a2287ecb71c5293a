"""The user documentation against the code: every scene field the parser accepts and every
CLI option appears in its reference page, the README stays a page for users, and the Python
examples of the README and docs/ run."""

from __future__ import annotations

import argparse
import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def scene_fields() -> set:
    """Every field name the scene parser accepts (renderer/scene.py, scene_observer.py): the
    key lists given to `scene_fields.known`."""
    names = set()
    for name in ("scene.py", "scene_observer.py"):
        tree = ast.parse((ROOT / "renderer" / name).read_text())
        for node in ast.walk(tree):
            if (isinstance(node, ast.Call) and getattr(node.func, "id", None) == "known"
                    and len(node.args) >= 2 and isinstance(node.args[1], ast.Tuple)):
                names |= {e.value for e in node.args[1].elts if isinstance(e, ast.Constant)}
    return names


def test_every_scene_field_is_in_the_reference():
    page = (ROOT / "docs" / "scene-format.md").read_text()
    fields = scene_fields()
    assert len(fields) > 40, fields          # the parse found the parser's lists
    missing = sorted(f for f in fields if f"`{f}`" not in page)
    assert not missing, missing


def test_every_cli_option_is_in_the_reference():
    from bhlut import cli

    page = (ROOT / "docs" / "cli.md").read_text()
    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    missing = []
    for name, sp in sub.choices.items():
        if f"`bhlut {name}`" not in page:
            missing.append(name)
        for a in sp._actions:
            if a.help == argparse.SUPPRESS or isinstance(a, argparse._HelpAction):
                continue
            for opt in a.option_strings:
                if f"`{opt}`" not in page:
                    missing.append(f"{name} {opt}")
    assert not missing, missing


def test_the_readme_is_for_users():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 300
    assert "../shared" not in text
    for page in re.findall(r"\]\(((?:docs|benchmarks)/[^)#]+)\)", text):
        assert (ROOT / page).exists(), page


def _python_examples():
    out = []
    for path in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for i, block in enumerate(re.findall(r"```python\n(.*?)```", path.read_text(), re.S)):
            out.append(pytest.param(block, id=f"{path.name}-{i}"))
    return out


@pytest.mark.parametrize("code", _python_examples())
def test_documented_python_examples_run(code, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "<example>", "exec"), {})
