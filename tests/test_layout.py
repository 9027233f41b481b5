"""The shape of the package: the library never imports a CLI module or the build script, there is no
import cycle (each package reads top-down: lazy, function-level and TYPE_CHECKING imports count), and
nothing ties it to Linux (it must import on Windows and macOS too)."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("tailsitter_fmu", "viewer", "fmubuild")
POSIX_ONLY = {"fcntl", "termios", "tty", "pty", "pwd", "grp", "resource", "posix", "crypt", "spwd"}


def _module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _modules(root: Path = ROOT, packages: tuple[str, ...] = PACKAGES) -> dict[str, Path]:
    return {_module_name(p, root): p for pkg in packages for p in (root / pkg).rglob("*.py")}


def _type_checking_lines(tree: ast.AST) -> set[int]:
    lines: set[int] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.If) and isinstance(node.test, ast.Name) and node.test.id == "TYPE_CHECKING":
            for sub in node.body:
                lines.update(range(sub.lineno, (sub.end_lineno or sub.lineno) + 1))
    return lines


def _imports(name: str, path: Path, type_checking: bool = False) -> list[tuple[str, int, bool]]:
    """(imported module, line, at module level) for every import of ``path``; those under
    ``if TYPE_CHECKING:`` only with ``type_checking``."""
    tree = ast.parse(path.read_text(), str(path))
    skip = set() if type_checking else _type_checking_lines(tree)
    top = {id(n) for n in tree.body}
    is_pkg = path.name == "__init__.py"
    out: list[tuple[str, int, bool]] = []
    for node in ast.walk(tree):
        if getattr(node, "lineno", None) in skip:
            continue
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno, id(node) in top) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = name.split(".")
                base = base if is_pkg else base[:-1]
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((mod, node.lineno, id(node) in top))
            out += [(f"{mod}.{a.name}", node.lineno, id(node) in top) for a in node.names]
    return out


def _resolve(mod: str, modules: dict[str, Path]) -> str | None:
    """The project module an import refers to (``a.b.c`` -> ``a.b`` when ``c`` is a name in it)."""
    while mod:
        if mod in modules:
            return mod
        mod = mod.rpartition(".")[0]
    return None


def _is_cli(mod: str) -> bool:
    return mod == "tailsitter_fmu.cli" or mod.startswith("tailsitter_fmu.cli.") or mod == "viewer.cli"


def test_the_library_never_imports_a_cli_module_or_build_py() -> None:
    modules = _modules()
    bad = []
    for name, path in modules.items():
        if _is_cli(name) or name.endswith("__main__"):
            continue
        for mod, line, _ in _imports(name, path):
            if _is_cli(mod) or mod.split(".")[0] in ("build", "setup", "tests", "bench", "_tailsitter_build"):
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod}")
    assert not bad, "\n".join(bad)


def _import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the project modules it imports, anywhere in it: at module level, in a function (a lazy
    import), under TYPE_CHECKING (a type is a dependency too).  A package's __init__ is not an edge
    target from its own submodules (it is only the namespace of what they import)."""
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        for mod, _, _ in _imports(name, path, type_checking=True):
            target = _resolve(mod, modules)
            if target and target != name and not (name.startswith(target + ".") and modules[target].name == "__init__.py"):
                graph[name].add(target)
    return graph


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every import cycle: the strongly connected components of more than one module (Tarjan), each
    sorted, with one cycle through it spelt out as its last element's path back to the first."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                strong(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            strong(v)
    return comps


def _describe(comp: list[str], graph: dict[str, set[str]]) -> str:
    return "; ".join(f"{m} -> {', '.join(sorted(graph[m] & set(comp)))}" for m in comp)


def test_no_import_cycle() -> None:
    """Among the project's modules (tailsitter_fmu, viewer, fmubuild), every import counted: a module
    only uses modules below it."""
    modules = _modules()
    assert any(m.startswith("fmubuild.") for m in modules)
    graph = _import_graph(modules)
    cycles = _cycles(graph)
    assert not cycles, "import cycles:\n" + "\n".join(_describe(c, graph) for c in cycles)


def test_nothing_linux_only() -> None:
    """No POSIX-only module at module level, no ``ctypes.CDLL(None)`` (the process's own symbols exist
    on Linux and macOS only): the package must import on Windows."""
    bad = []
    for name, path in _modules().items():
        for mod, line, top in _imports(name, path):
            if top and mod.split(".")[0] in POSIX_ONLY:
                bad.append(f"{path.relative_to(ROOT)}:{line} imports {mod} at module level")
        for node in ast.walk(ast.parse(path.read_text())):
            if (isinstance(node, ast.Call) and getattr(node.func, "attr", getattr(node.func, "id", "")) in ("CDLL", "LoadLibrary")
                    and node.args and isinstance(node.args[0], ast.Constant) and node.args[0].value is None):
                bad.append(f"{path.relative_to(ROOT)}:{node.lineno} loads the process's own symbols (CDLL(None))")
    assert not bad, "\n".join(bad)


def test_no_module_holds_everything() -> None:
    """Small modules with one job each: none reaches 1,000 lines."""
    big = {str(p.relative_to(ROOT)): n for p in _modules().values() if (n := len(p.read_text().splitlines())) >= 1000}
    assert not big, big


def test_the_layout_test_sees_a_violation(tmp_path: Path) -> None:
    """Negative control: the import scanner finds a CLI import, a POSIX-only import, and the cycles
    that a lazy (function-level) import and a TYPE_CHECKING import close."""
    lib = ROOT / "tailsitter_fmu" / "trim.py"
    found = _imports("tailsitter_fmu.trim", lib)
    assert any(m == "tailsitter_fmu.parameters" for m, _, _ in found)  # relative imports resolve
    fake = tmp_path / "x.py"
    fake.write_text("from .cli import main\nimport fcntl\n")
    got = _imports("tailsitter_fmu.x", fake)
    assert any(_is_cli(m) for m, _, _ in got) and any(m == "fcntl" and top for m, _, top in got)
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("from .a import A\n")
    (pkg / "a.py").write_text("from .b import B\nA = 1\n")
    (pkg / "b.py").write_text("B = 2\n\ndef f():\n    from .a import A\n    return A\n")  # lazy: a <-> b
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "sub" / "c.py").write_text("from typing import TYPE_CHECKING\nfrom ..d import D\n"
                                      "if TYPE_CHECKING:\n    from .e import E\n")
    (pkg / "sub" / "e.py").write_text("from . import c\n")  # e -> c, c -> e (type only)
    (pkg / "d.py").write_text("import pkg.b\nD = 3\n")  # no cycle through d
    graph = _import_graph(_modules(tmp_path, ("pkg",)))
    assert sorted(_cycles(graph)) == [["pkg.a", "pkg.b"], ["pkg.sub.c", "pkg.sub.e"]], graph
