"""The layout's rules, checked on the source (issue 11): a house that stays easy to extend.

* imports point one way: no cycle among rnecli's modules, counting imports inside functions (a lazy
  import hides a cycle from Python, not from the design);
* no private name (``_x``, or a module whose name starts with ``_``) imported across modules;
* every equation number "(3.xx)" cited in the code resolves in ``docs/method.md``, the repository's
  own account of the formulation (a user's clone has nothing else);
* each command-line option is declared once, in ``rnecli/cli/``;
* ``rnecli --help`` stays fast (nothing heavy imported to print help).
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
import time
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "rnecli"


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


MODULES = {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _under_type_checking(node: ast.AST, parents: dict) -> bool:
    while node in parents:
        node = parents[node]
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            return True
    return False


def _imports(name: str):
    """(imported module, imported names, line) for every rnecli import in module ``name``, wherever
    it stands (module level or inside a function), except under ``if TYPE_CHECKING:``."""
    tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
    parents = {child: node for node in ast.walk(tree) for child in ast.iter_child_nodes(node)}
    package = name if _is_package(name) else name.rpartition(".")[0]
    for node in ast.walk(tree):
        if _under_type_checking(node, parents):
            continue
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name == "rnecli" or alias.name.startswith("rnecli."):
                    yield alias.name, (), node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target == "rnecli" or target.startswith("rnecli."):
                yield target, tuple(a.name for a in node.names), node.lineno


def _edges(name: str):
    """Modules that ``name`` needs loaded: ``from pkg import sub`` needs pkg.sub (a submodule), not
    pkg's __init__ beyond what Python loads anyway."""
    for target, names, line in _imports(name):
        submodules = [f"{target}.{n}" for n in names if f"{target}.{n}" in MODULES]
        if submodules and len(submodules) == len(names):
            for sub in submodules:
                yield sub, line
        elif target in MODULES:
            yield target, line


def test_no_import_cycle():
    graph = {name: sorted({t for t, _ in _edges(name) if t != name}) for name in MODULES}
    index: dict = {}
    low: dict = {}
    stack: list = []
    on_stack: set = set()
    cycles = []
    counter = [0]

    def visit(v):  # Tarjan's strongly connected components
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    assert not cycles, "modules that import each other (directly or in a ring): " + "; ".join(
        " ↔ ".join(c) for c in cycles)


def _private(part: str) -> bool:
    return part.startswith("_") and not (part.startswith("__") and part.endswith("__"))


def test_no_private_name_crosses_modules():
    problems = []
    for name in MODULES:
        for target, names, line in _imports(name):
            where = f"{MODULES[name].relative_to(ROOT)}:{line}"
            if any(_private(p) for p in target.split(".")):
                problems.append(f"{where} imports the private module {target}")
            for n in names:
                if _private(n):
                    problems.append(f"{where} imports the private name {n} from {target}")
        # module._private on a module imported from rnecli
        tree = ast.parse(MODULES[name].read_text(encoding="utf-8"))
        imported = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and (node.level or (node.module or "").startswith("rnecli")):
                imported.update(a.asname or a.name for a in node.names)
            elif isinstance(node, ast.Import):
                imported.update((a.asname or a.name).split(".")[0] for a in node.names if a.name.startswith("rnecli"))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in imported
                    and _private(node.attr)):
                problems.append(f"{MODULES[name].relative_to(ROOT)}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert not problems, "\n".join(problems)


_CITED = re.compile(r"\(3\.(\d+)\)")
_RANGE = re.compile(r"\b3\.(\d+)\)?\s*–\s*\(?3\.(\d+)\b")  # "3.13–3.26", "(3.13)–(3.26)"


def _method_text() -> str:
    path = ROOT / "docs" / "method.md"
    assert path.is_file(), "docs/method.md is missing: the code's equation numbers must resolve in the repository"
    return path.read_text(encoding="utf-8")


def test_every_cited_equation_is_in_the_method():
    defined = {int(n) for n in _CITED.findall(_method_text())}
    missing = []
    for path in sorted([*PACKAGE.rglob("*.py"), *(ROOT / "tests").glob("*.py"), *(ROOT / "bench").glob("*.py")]):
        text = path.read_text(encoding="utf-8")
        cited = {int(n) for n in _CITED.findall(text)}
        for a, b in _RANGE.findall(text):
            cited.update({int(a), int(b)})
        for n in sorted(cited - defined):
            missing.append(f"{path.relative_to(ROOT)} cites (3.{n})")
    assert not missing, "cited but not in docs/method.md: " + "; ".join(missing)


def test_the_method_has_every_equation_of_the_formulation():
    defined = {int(n) for n in _CITED.findall(_method_text())}
    assert set(range(1, 27)) <= defined, f"docs/method.md lacks (3.{sorted(set(range(1, 27)) - defined)})"


def test_code_cites_the_repository_not_the_seed():
    """The formulation's text outside the repository is not something a user has."""
    stray = [str(p.relative_to(ROOT)) for p in PACKAGE.rglob("*.py") if "newton-euler.md" in p.read_text("utf-8")]
    assert not stray, f"cite docs/method.md instead of newton-euler.md in: {', '.join(stray)}"


def _declared_options():
    """(option name, file:line) of every click option declaration in rnecli/."""
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) and node.func.attr == "option"
                    and isinstance(node.func.value, ast.Name) and node.func.value.id == "click"):
                for arg in node.args:
                    if isinstance(arg, ast.Constant) and isinstance(arg.value, str) and arg.value.startswith("-"):
                        for flag in arg.value.split("/"):
                            yield flag.strip(), f"{path.relative_to(ROOT)}:{node.lineno}"


def test_each_option_declared_once_in_the_cli_package():
    seen: dict = {}
    for flag, where in _declared_options():
        seen.setdefault(flag, []).append(where)
    assert seen, "no click options found"
    twice = {flag: places for flag, places in seen.items() if len(places) > 1}
    assert not twice, "declared more than once: " + "; ".join(f"{f} at {', '.join(p)}" for f, p in twice.items())
    outside = [w for places in seen.values() for w in places if not w.startswith(os.path.join("rnecli", "cli", ""))]
    assert not outside, f"options declared outside rnecli/cli/: {', '.join(outside)}"


def test_help_is_fast():
    """`rnecli --help` under 0.3 s (best of 5 whole processes, so a busy machine does not fail it)."""
    rnecli = Path(sys.executable).parent / "rnecli"
    command = [str(rnecli)] if rnecli.exists() else [sys.executable, "-m", "rnecli.cli"]
    best = float("inf")
    for _ in range(5):
        start = time.perf_counter()
        subprocess.run([*command, "--help"], check=True, capture_output=True)
        best = min(best, time.perf_counter() - start)
    assert best < 0.3, f"rnecli --help took {best:.3f} s (limit 0.3 s)"
