"""Layering: command modules (a Hydra or argparse `main` run as python -m bookrl.<command>) sit on top.

No library module, no other command, no script and no test helper imports a command module; what a
command does lives in a library module (bookrl.training, bookrl.evaluation, bookrl.episodes, ...)
that they all import instead. Test files (tests/test_*.py) test the commands themselves and may
import the command they exercise (or run it as a subprocess, which imports nothing).
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
COMMANDS = ("train", "evaluate", "protocol", "report", "rollout", "bench", "export")
SCANNED = ("bookrl", "scripts", "tests")


def python_files():
    for top in SCANNED:
        yield from sorted((REPO / top).rglob("*.py"))


def module_name(path: Path) -> str | None:
    """Dotted name of a file inside the bookrl package (None elsewhere)."""
    rel = path.relative_to(REPO).with_suffix("")
    return ".".join(rel.parts) if rel.parts[0] == "bookrl" else None


def imported(node, this: str | None) -> list[str]:
    """The modules (or `package.name`s) an import statement names, relative imports resolved."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = node.module or ""
    if node.level:
        package = (this or "").split(".")[: -node.level]
        base = ".".join(package + ([base] if base else []))
    return [base] + [f"{base}.{a.name}" for a in node.names]


def command_of(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) >= 2 and parts[0] == "bookrl" and parts[1] in COMMANDS else None


def command_imports(path: Path, text: str | None = None) -> list[str]:
    """'file:line imports bookrl.<command>' for every import of a command module other than the file's own
    (`text`: the file's source, read from `path` when not given)."""
    this = module_name(path)
    own = command_of(this) if this else None
    found = []
    source = path.read_text() if text is None else text
    for node in ast.walk(ast.parse(source, filename=str(path))):
        if not isinstance(node, (ast.Import, ast.ImportFrom)):
            continue
        for cmd in sorted({command_of(n) for n in imported(node, this)} - {None, own}):
            found.append(f"{path.relative_to(REPO)}:{node.lineno} imports bookrl.{cmd}")
    return found


def is_test_file(path: Path) -> bool:
    return path.parts[-2] == "tests" and path.name.startswith("test_")


def test_no_library_command_script_or_test_helper_imports_a_command_module():
    offences = [o for f in python_files() if not is_test_file(f) for o in command_imports(f)]
    assert not offences, "command modules imported (move what is needed into a library module):\n" + "\n".join(offences)


def test_the_command_list_is_every_hydra_main_of_the_package():
    for c in COMMANDS:
        assert (REPO / "bookrl" / f"{c}.py").is_file(), c
    mains = set()
    for f in (REPO / "bookrl").rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.FunctionDef) and any("hydra.main" in ast.unparse(d) for d in node.decorator_list):
                mains.add(module_name(f))
    assert mains and mains <= {f"bookrl.{c}" for c in COMMANDS}, sorted(mains)


def test_the_layering_check_sees_every_form_of_import():
    source = (
        "import bookrl.train\nfrom bookrl import evaluate, episodes\nfrom bookrl.protocol import main\n"
        "from . import rollout\nfrom .bench import bench\nimport bookrl.training\n"
        "from bookrl.evaluation import evaluate\nfrom bookrl.analysis import report\n"
    )
    found = command_imports(REPO / "bookrl" / "export.py", source)
    assert found == [
        f"bookrl/export.py:{line} imports bookrl.{cmd}"
        for line, cmd in [(1, "train"), (2, "evaluate"), (3, "protocol"), (4, "rollout"), (5, "bench")]
    ]
    assert command_imports(REPO / "bookrl" / "export.py", "from bookrl.export import main\n") == []  # its own
