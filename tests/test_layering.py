"""Layering: command modules (a Hydra or argparse `main` run as python -m bookrl.<command>) sit on top.

No library module, no other command, no script (a tool of tools/ or an investigation of experiments/) and no
test helper imports a command module; what a command does lives in a library module (bookrl.training,
bookrl.evaluation, bookrl.episodes, ...) that they all import instead. Test files (tests/test_*.py) test the
commands themselves and may import the command they exercise (or run it as a subprocess, which imports nothing).
No test imports an investigation of experiments/: what a test needs of one lives in the library.

bookrl.cli is the commands' plumbing (override checks, cli_guard, run_main): only a command, a script (a
command of its own) or a test file imports it; what everything else needs lives below it (bookrl.factory
builds the task and env, bookrl.config composes the config, bookrl.errors has the one-line errors). And
bookrl's modules import one another without a cycle, counting the imports inside functions too.

Code under `if __name__ == "__main__":` runs when the file is the program, never when it is imported: it is
the file's command stub (bookrl/banks.py hands `python -m bookrl.banks` to bookrl.banks_command) and
none of these checks counts its imports.
"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
# banks_command: the argparse command run as python -m bookrl.banks
COMMANDS = ("train", "evaluate", "protocol", "report", "rollout", "bench", "export", "banks_command", "jobs")
CLI = "bookrl.cli"
SCRIPTS = ("tools", "experiments")  # the supported tools and the one-off investigations
SCANNED = ("bookrl", *SCRIPTS, "tests")


def python_files():
    for top in SCANNED:
        yield from sorted((REPO / top).rglob("*.py"))


def module_name(path: Path, root: Path = REPO) -> str | None:
    """Dotted name of a file inside the bookrl package (None elsewhere; a package's file is `pkg.__init__`)."""
    rel = path.relative_to(root).with_suffix("")
    return ".".join(rel.parts) if rel.parts[0] == "bookrl" else None


def is_main_stub(node) -> bool:
    return isinstance(node, ast.If) and ast.unparse(node.test) in ("__name__ == '__main__'", "'__main__' == __name__")


def import_statements(node):
    """Every import statement under `node` in source order, in functions and classes too; not those of an
    `if __name__ == "__main__":` block (its `else:` counts: that runs on import)."""
    for child in node.orelse if is_main_stub(node) else ast.iter_child_nodes(node):
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child
        else:
            yield from import_statements(child)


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
    for node in import_statements(ast.parse(source, filename=str(path))):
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


def test_no_test_imports_an_investigation():
    """experiments/ holds one-off investigations; what a test needs of one lives in the library (bookrl)."""
    offences = [
        f"{f.relative_to(REPO)}:{node.lineno} imports {name}"
        for f in sorted((REPO / "tests").rglob("*.py"))
        for node in import_statements(ast.parse(f.read_text(), filename=str(f)))
        for name in imported(node, None)
        if name.split(".")[0] in ("experiments", "scripts")
    ]
    assert not offences, "tests importing an investigation (move what they need into bookrl):\n" + "\n".join(offences)


# ------------------------------------------------------------------ bookrl.cli and import cycles


def bookrl_modules(root: Path = REPO) -> dict[str, Path]:
    """Every module of the package under `root` by its dotted name (a package by its own name)."""
    return {module_name(f, root).removesuffix(".__init__"): f for f in sorted((root / "bookrl").rglob("*.py"))}


def module_imports(path: Path, modules, root: Path = REPO) -> dict[str, int]:
    """The bookrl modules a file imports (name -> line of its first import) as Python loads them, relative imports
    resolved: `from a import b` imports a.b where that is a module (`from bookrl import banks`), a otherwise."""
    this = module_name(path, root)
    found: dict[str, int] = {}
    for node in import_statements(ast.parse(path.read_text(), filename=str(path))):
        names = imported(node, this)
        if isinstance(node, ast.ImportFrom):
            names = [n if n in modules else names[0] for n in names[1:]]
        for n in names:
            if n in modules:
                found.setdefault(n, node.lineno)
    return found


def import_graph(modules, root: Path = REPO) -> dict[str, dict[str, int]]:
    """module -> {module it imports: line}, a module's imports of itself left out."""
    return {
        name: {m: line for m, line in module_imports(path, modules, root).items() if m != name} for name, path in modules.items()
    }


def import_cycles(graph) -> list[list[str]]:
    """Every module on an import cycle, one shortest cycle through it, as [a, b, ..., a] (each cycle once)."""
    cycles, seen = [], set()
    for start in sorted(graph):
        way = {start: [start]}
        queue = [start]
        for here in queue:  # breadth first, so the first way back to start is a shortest one
            if start in graph[here]:
                cycle = way[here] + [start]
                if frozenset(cycle) not in seen:
                    seen.add(frozenset(cycle))
                    cycles.append(cycle)
                break
            for there in sorted(graph[here]):
                if there not in way:
                    way[there] = way[here] + [there]
                    queue.append(there)
    return cycles


def cycle_offences(root: Path = REPO) -> list[str]:
    modules = bookrl_modules(root)
    graph = import_graph(modules, root)
    return [
        " -> ".join(c) + "".join(f"\n    {modules[a].relative_to(root)}:{graph[a][b]} imports {b}" for a, b in zip(c, c[1:]))
        for c in import_cycles(graph)
    ]


def test_bookrl_modules_import_one_another_without_a_cycle():
    offences = cycle_offences()
    assert not offences, "import cycles (move what both sides need into a module below them):\n" + "\n".join(offences)


def test_the_cycle_check_sees_imports_in_functions_relative_and_from_the_package(tmp_path):
    files = {
        "__init__.py": "",
        "a.py": "def f():\n    from bookrl import b\n",  # in a function; `from bookrl import <submodule>`
        "b.py": "from .pkg import c\n",  # relative, from a package
        "pkg/__init__.py": "",
        "pkg/c.py": "from .. import a\nimport bookrl.pkg.d\n",
        "pkg/d.py": "from . import c\n",  # relative, within the package
        "e.py": "from bookrl import __version__\n",  # a name of the package, not a module: imports bookrl
        "f.py": 'import bookrl.e\nif __name__ == "__main__":\n    import bookrl.f2\n',  # a command stub: not counted
        "f2.py": "import bookrl.f\n",
    }
    for name, text in files.items():
        (tmp_path / "bookrl" / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / "bookrl" / name).write_text(text)
    assert cycle_offences(tmp_path) == [
        "bookrl.a -> bookrl.b -> bookrl.pkg.c -> bookrl.a"
        "\n    bookrl/a.py:2 imports bookrl.b\n    bookrl/b.py:1 imports bookrl.pkg.c\n    bookrl/pkg/c.py:1 imports bookrl.a",
        "bookrl.pkg.c -> bookrl.pkg.d -> bookrl.pkg.c"
        "\n    bookrl/pkg/c.py:2 imports bookrl.pkg.d\n    bookrl/pkg/d.py:1 imports bookrl.pkg.c",
    ]
    assert import_graph(bookrl_modules(tmp_path), tmp_path)["bookrl.e"] == {"bookrl": 1}


def may_import_cli(path: Path) -> bool:
    """bookrl.cli itself, a command module, a script (a command of its own) or a test file."""
    name = module_name(path)
    if name is not None:
        return name == CLI or command_of(name) is not None
    return path.relative_to(REPO).parts[0] in SCRIPTS or is_test_file(path)


def test_nothing_below_the_commands_imports_bookrl_cli():
    modules = bookrl_modules()
    offences = [
        f"{f.relative_to(REPO)}:{line} imports {CLI}"
        for f in python_files()
        if not may_import_cli(f)
        for m, line in module_imports(f, modules).items()
        if m == CLI
    ]
    why = "bookrl.factory builds the task and env, bookrl.config composes the config"
    assert not offences, f"{CLI} imported below the commands ({why}):\n" + "\n".join(offences)
