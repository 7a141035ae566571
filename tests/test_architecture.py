"""The layers of docs/architecture.md hold: every module's imports (read with ``ast``, at the
top and inside functions) against the table of packages in that document, which is the rule.

A failure names the file, the line and the import, and what the table allows.
"""

from __future__ import annotations

import ast
import fnmatch
import re
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PKG_DIR = REPO / "rotor_twin"
DOC = REPO / "docs" / "architecture.md"
SECTION = "## Packages and what each may import"
ROOT = "rotor_twin"  # the root package itself (``from rotor_twin import __version__``)

#: Calls that are argparse code wherever they appear (the rule: only in cli/).
ARGPARSE_CALLS = {
    "ArgumentParser",
    "add_argument",
    "add_argument_group",
    "add_mutually_exclusive_group",
    "add_parser",
    "add_subparsers",
    "parse_args",
    "parse_known_args",
}


# ----------------------------------------------------------------------------- the table
@dataclass(frozen=True)
class Row:
    package: str
    may_import: frozenset[str]
    never: tuple[str, ...]  # third-party module patterns (fnmatch on the top-level name)
    not_at_import_time: tuple[str, ...]


def _ticked(cell: str) -> list[str]:
    return re.findall(r"`([^`]+)`", cell)


def parse_rules(text: str) -> dict[str, Row]:
    """The package table of docs/architecture.md as ``{package: Row}``."""
    if SECTION not in text:
        raise AssertionError(f"docs/architecture.md has no section {SECTION!r}")
    body = text.split(SECTION, 1)[1].split("\n## ", 1)[0]
    groups = {
        m[1]: tuple(_ticked(m[2]))
        for m in re.finditer(r"\*\*([\w-]+)\*\* = ((?:`[^`]+`(?:,\s*)?)+)", body)
    }
    lines = [ln.strip() for ln in body.splitlines() if ln.strip().startswith("|")]
    header = [c.strip() for c in lines[0].strip("|").split("|")]
    need = ["package", "may import", "never imports", "not at import time"]
    missing = [h for h in need if h not in header]
    assert not missing, f"architecture table lacks the columns {missing}: {header}"

    def modules(cell: str) -> tuple[str, ...]:
        out: list[str] = []
        for item in (i.strip() for i in cell.split(",")):
            if not item:
                continue
            if item.startswith("`"):
                out += _ticked(item)
            elif item in groups:
                out += groups[item]
            else:
                raise AssertionError(
                    f"architecture table: unknown group {item!r} (known: {groups})"
                )
        return tuple(out)

    rules: dict[str, Row] = {}
    for ln in lines[2:]:
        cells = [c.strip() for c in ln.strip("|").split("|")]
        cell = dict(zip(header, cells, strict=False))
        (pkg,) = _ticked(cell["package"])
        pkg = pkg.rstrip("/")
        rules[pkg] = Row(
            pkg,
            frozenset(x.rstrip("/") for x in _ticked(cell["may import"])),
            modules(cell["never imports"]),
            modules(cell["not at import time"]),
        )
    return rules


@cache
def rules() -> dict[str, Row]:
    return parse_rules(DOC.read_text(encoding="utf-8"))


# ----------------------------------------------------------------------------- the imports
@dataclass(frozen=True)
class Import:
    where: str  # "rotor_twin/x/y.py:12"
    target: str  # dotted module name as imported ("rotor_twin.ros.viewer", "rclpy.qos")
    at_import_time: bool  # False inside a function or under `if TYPE_CHECKING:`
    names: tuple[str, ...] = ()  # the names of a ``from X import a, b``


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _is_submodule(name: str) -> bool:
    return (PKG_DIR / name).is_dir() or (PKG_DIR / f"{name}.py").is_file()


def scan(source: str, module: str, is_package: bool, where: str) -> tuple[list[Import], list[str]]:
    """Imports of one module, and the places of its argparse code (``where:line call``).

    ``module`` is its dotted name (``rotor_twin.ros.viewer``); relative imports are resolved
    against it; ``from rotor_twin import x`` counts as importing ``rotor_twin.x`` when ``x`` is
    a subpackage or module, else as importing the root package.
    """
    tree = ast.parse(source)
    imports: list[Import] = []
    argparse_code: list[str] = []
    here = module.split(".") if is_package else module.split(".")[:-1]

    def visit(node: ast.AST, deferred: bool) -> None:
        if isinstance(node, ast.Import):
            for a in node.names:
                imports.append(Import(f"{where}:{node.lineno}", a.name, not deferred))
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            names = tuple(a.name for a in node.names)
            if mod == ROOT:
                for a in names:
                    t, n = (f"{ROOT}.{a}", ()) if _is_submodule(a) else (ROOT, (a,))
                    imports.append(Import(f"{where}:{node.lineno}", t, not deferred, n))
            else:
                imports.append(Import(f"{where}:{node.lineno}", mod, not deferred, names))
        elif isinstance(node, ast.Call):
            f = node.func
            name = (
                f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            )
            if name in ARGPARSE_CALLS:
                argparse_code.append(f"{where}:{node.lineno} {name}()")
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda)):
            deferred = True
        if isinstance(node, ast.If) and _is_type_checking(node.test):
            visit(node.test, deferred)
            for child in node.body:
                visit(child, True)
            for child in node.orelse:
                visit(child, deferred)
            return
        for child in ast.iter_child_nodes(node):
            visit(child, deferred)

    visit(tree, False)
    return imports, argparse_code


def package_of(module: str) -> str:
    """``rotor_twin.ros.viewer`` -> ``ros``, ``rotor_twin.errors`` -> ``errors``, root -> ROOT."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ROOT


@dataclass(frozen=True)
class Module:
    name: str
    package: str
    imports: tuple[Import, ...]
    argparse_code: tuple[str, ...]


@cache
def modules() -> tuple[Module, ...]:
    out = []
    for path in sorted(PKG_DIR.rglob("*.py")):
        rel = path.relative_to(REPO)
        parts = list(path.relative_to(PKG_DIR).with_suffix("").parts)
        is_package = parts[-1] == "__init__"
        if is_package:
            parts = parts[:-1]
        name = ".".join([ROOT, *parts])
        imps, argp = scan(path.read_text(encoding="utf-8"), name, is_package, rel.as_posix())
        out.append(Module(name, package_of(name), tuple(imps), tuple(argp)))
    return tuple(out)


@cache
def root_reexports() -> dict[str, str]:
    """``{name: package}`` of what ``rotor_twin/__init__.py`` imports (lazily, in its
    ``__getattr__``): ``from rotor_twin import Rotor`` really imports ``physics``."""
    (root,) = [m for m in modules() if m.name == ROOT]
    out = {}
    for imp in root.imports:
        if imp.target.startswith(ROOT + "."):
            for n in imp.names or (imp.target.split(".")[-1],):
                out[n] = package_of(imp.target)
    return out


def internal_edges(m: Module) -> list[tuple[str, Import]]:
    """``(package imported, import)`` for the rotor_twin imports of ``m`` outside its package."""
    out = []
    for imp in m.imports:
        if imp.target == ROOT:
            # the root's own names (__version__) are fine; the others are re-exports
            for n in imp.names:
                p = root_reexports().get(n)
                if p is not None and p != m.package:
                    out.append((p, imp))
        elif imp.target.startswith(ROOT + "."):
            p = package_of(imp.target)
            if p != m.package:
                out.append((p, imp))
    return out


def _third_party_top(imp: Import) -> str | None:
    if imp.target == ROOT or imp.target.startswith(ROOT + ".") or not imp.target:
        return None
    return imp.target.split(".")[0]


def existing_packages() -> list[str]:
    return sorted({m.package for m in modules()} - {ROOT})


# ----------------------------------------------------------------------------- the tests
def test_every_package_and_top_level_module_has_a_row() -> None:
    missing = [p for p in existing_packages() if p not in rules()]
    assert not missing, f"add a row to the table in docs/architecture.md for: {missing}"
    unknown = {
        (row.package, x)
        for row in rules().values()
        for x in row.may_import
        if x not in rules() and x != ROOT
    }
    assert not unknown, f"'may import' names a package without a row: {sorted(unknown)}"


def row_of(package: str) -> Row:
    row = rules().get(package)
    if row is None:
        pytest.fail(f"no row for {package!r} in the table of docs/architecture.md", pytrace=False)
    return row


@pytest.mark.parametrize("package", existing_packages())
def test_rotor_twin_imports_follow_the_table(package: str) -> None:
    row = row_of(package)
    bad = [
        f"{imp.where}: imports {imp.target}"
        for m in modules()
        if m.package == package
        for p, imp in internal_edges(m)
        if p not in row.may_import
    ]
    allowed = ", ".join(sorted(row.may_import)) or "no other rotor_twin package"
    assert not bad, f"{package} may import only {allowed}:\n" + "\n".join(bad)


@pytest.mark.parametrize("package", existing_packages())
def test_third_party_imports_follow_the_table(package: str) -> None:
    row = row_of(package)
    bad = []
    for m in (m for m in modules() if m.package == package):
        for imp in m.imports:
            top = _third_party_top(imp)
            if top is None:
                continue
            if any(fnmatch.fnmatchcase(top, pat) for pat in row.never):
                bad.append(f"{imp.where}: imports {imp.target} (never in {package})")
            elif imp.at_import_time and any(
                fnmatch.fnmatchcase(top, pat) for pat in row.not_at_import_time
            ):
                bad.append(f"{imp.where}: imports {imp.target} at import time (only in a function)")
    assert not bad, "\n".join(bad)


def test_argparse_code_only_in_cli() -> None:
    bad = [f"{where}" for m in modules() if m.package != "cli" for where in m.argparse_code] + [
        f"{imp.where}: imports argparse"
        for m in modules()
        if m.package != "cli"
        for imp in m.imports
        if imp.target.split(".")[0] == "argparse"
    ]
    assert not bad, "argparse code outside cli/ (move it to cli/):\n" + "\n".join(sorted(bad))


def find_cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one node (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def strong(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(edges.get(v, ())):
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
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            strong(v)
    return out


#: the house rule of issue 15: a module a newcomer can read; the integrator kernel is the one
#: exception (one compiled function per contact regime, kept together on purpose)
MAX_MODULE_LINES = 600
LONG_MODULES_ALLOWED = {"physics/kernel.py"}


def test_no_module_over_600_lines_but_the_kernel() -> None:
    long: dict[str, int] = {}
    for f in sorted(PKG_DIR.rglob("*.py")):
        n = len(f.read_text(encoding="utf-8").splitlines())
        rel = f.relative_to(PKG_DIR).as_posix()
        if n > MAX_MODULE_LINES and rel not in LONG_MODULES_ALLOWED:
            long[rel] = n
    assert not long, f"modules over {MAX_MODULE_LINES} lines (split them): {long}"


def test_no_import_cycles_between_packages() -> None:
    edges: dict[str, set[str]] = {}
    where: dict[tuple[str, str], str] = {}
    for m in modules():
        if m.package == ROOT:
            continue
        for p, imp in internal_edges(m):
            edges.setdefault(m.package, set()).add(p)
            where.setdefault((m.package, p), f"{imp.where}: imports {imp.target}")
    cycles = find_cycles(edges)
    msg = []
    for comp in cycles:
        msg.append(" <-> ".join(comp))
        msg += [f"  {where[a, b]}" for a in comp for b in comp if (a, b) in where]
    assert not cycles, "import cycles between packages:\n" + "\n".join(msg)


# ----------------------------------------------------------------------------- the checker itself
def test_the_scanner_sees_imports_everywhere_and_resolves_relative_ones() -> None:
    src = '''
import numpy as np
from typing import TYPE_CHECKING
from . import sibling
from ..errors import InputError
from rotor_twin import contract, __version__
if TYPE_CHECKING:
    import rclpy
try:
    import sensor_msgs.msg
except ImportError:
    pass
class A:
    import yaml
def f():
    from rotor_twin.cli import main
    import argparse
    p = argparse.ArgumentParser()
    p.add_argument("--x")
g = lambda: __import__("x")
'''
    imps, argp = scan(src, "rotor_twin.viz.feed", False, "rotor_twin/viz/feed.py")
    got = {(i.target, i.at_import_time) for i in imps}
    assert got == {
        ("numpy", True),
        ("typing", True),
        ("rotor_twin.viz", True),
        ("rotor_twin.errors", True),
        ("rotor_twin.contract", True),
        (ROOT, True),
        ("rclpy", False),
        ("sensor_msgs.msg", True),
        ("yaml", True),
        ("rotor_twin.cli", False),
        ("argparse", False),
    }
    assert [a.split(" ")[1] for a in argp] == ["ArgumentParser()", "add_argument()"]
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []


def test_the_table_parses_into_rules_that_can_fail() -> None:
    r = rules()
    assert {"errors", "validate"} <= r["physics"].may_import
    assert not {"analysis", "monitor", "io", "bag", "cli", "ros"} & r["physics"].may_import
    assert "rclpy" in r["analysis"].never and "rerun" in r["monitor"].never
    assert "rclpy" in r["contract"].not_at_import_time and "rclpy" not in r["contract"].never
    assert "ros" not in r["viz"].may_import and "cli" not in r["ros"].may_import
    with pytest.raises(AssertionError, match="unknown group"):
        parse_rules(
            SECTION
            + "\n| package | what | may import | never imports | not at import time |\n"
            + "|---|---|---|---|---|\n| `x/` | x | - | ROSS | |\n"
        )
