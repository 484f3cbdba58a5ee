"""House rules a reader relies on: no class longer than 200 lines, no function longer than 60 (docstrings
and comments included), in the library, the supported tools (tools/) and the generators. The one-off investigations
of experiments/ are not held to it. No module of the package is longer than 400 lines, and a command module
(tests/test_layering.COMMANDS) is at most 150: it parses and calls, its engine lives in library modules."""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
MAX_CLASS_LINES, MAX_FUNCTION_LINES = 200, 60
MAX_MODULE_LINES, MAX_COMMAND_LINES = 400, 150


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


def _lines(path: Path) -> int:
    return len(path.read_text().splitlines())


def _long_modules():
    """Every module of the package over MAX_MODULE_LINES."""
    over = []
    for path in sorted((REPO / "bookrl").rglob("*.py")):
        rel, n = path.relative_to(REPO).as_posix(), _lines(path)
        if n > MAX_MODULE_LINES:
            over.append(f"{rel} ({n} lines > {MAX_MODULE_LINES})")
    return over


def _long_commands():
    """Every command module over MAX_COMMAND_LINES (a missing one is tests/test_layering's to report)."""
    from tests.test_layering import COMMANDS

    paths = [REPO / "bookrl" / f"{c}.py" for c in COMMANDS]
    return [
        f"{p.relative_to(REPO).as_posix()} ({_lines(p)} lines > {MAX_COMMAND_LINES})"
        for p in paths
        if p.is_file() and _lines(p) > MAX_COMMAND_LINES
    ]


def test_no_module_over_400_lines():
    assert not _long_modules(), "split these by responsibility:\n" + "\n".join(_long_modules())


def test_every_command_module_is_at_most_150_lines():
    assert not _long_commands(), "move the engine into library modules:\n" + "\n".join(_long_commands())


def test_the_module_rule_sees_a_long_module(tmp_path, monkeypatch):
    """Positive control: a 401-line module (in a subpackage too) is reported, a 400-line one is not."""
    import tests.test_code_size as mod

    (tmp_path / "bookrl" / "sub").mkdir(parents=True)
    (tmp_path / "bookrl" / "sub" / "long.py").write_text("x = 1\n" * 401)
    (tmp_path / "bookrl" / "short.py").write_text("x = 1\n" * 400)
    monkeypatch.setattr(mod, "REPO", tmp_path)
    assert mod._long_modules() == ["bookrl/sub/long.py (401 lines > 400)"]


def test_the_command_rule_sees_a_long_command_module(tmp_path, monkeypatch):
    """Positive control: a 151-line command module is reported, a 150-line one and a long library module are not."""
    import tests.test_code_size as mod

    (tmp_path / "bookrl").mkdir()
    (tmp_path / "bookrl" / "report.py").write_text("x = 1\n" * 151)
    (tmp_path / "bookrl" / "export.py").write_text("x = 1\n" * 150)
    (tmp_path / "bookrl" / "reporting.py").write_text("x = 1\n" * 300)
    monkeypatch.setattr(mod, "REPO", tmp_path)
    assert mod._long_commands() == ["bookrl/report.py (151 lines > 150)"]
