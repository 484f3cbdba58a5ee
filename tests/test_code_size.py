"""House rules a reader relies on: no class longer than 200 lines, no function longer than 60 (docstrings
and comments included), in the library, the supported tools (tools/) and the generators. The one-off investigations
of experiments/ are not held to it."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MAX_CLASS_LINES, MAX_FUNCTION_LINES = 200, 60


def _too_long():
    over = []
    for folder in ("bookrl", "tools", "urdf"):
        for path in sorted((REPO / folder).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text())):
                limit = (
                    MAX_CLASS_LINES
                    if isinstance(node, ast.ClassDef)
                    else MAX_FUNCTION_LINES
                    if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef))
                    else None
                )
                if limit is not None and node.end_lineno - node.lineno + 1 > limit:
                    over.append(
                        f"{path.relative_to(REPO)}:{node.lineno} {node.name} "
                        f"({node.end_lineno - node.lineno + 1} lines > {limit})"
                    )
    return over


def test_no_class_over_200_lines_and_no_function_over_60():
    assert not _too_long(), "\n".join(_too_long())


def test_the_size_rule_sees_a_long_function(tmp_path, monkeypatch):
    """Positive control: a 61-line function in a scanned folder is reported."""
    import tests.test_code_size as mod

    (tmp_path / "bookrl").mkdir()
    (tmp_path / "bookrl" / "long.py").write_text("def f():\n" + "    x = 1\n" * 60)
    monkeypatch.setattr(mod, "REPO", tmp_path)
    assert mod._too_long() == ["bookrl/long.py:1 f (61 lines > 60)"]
