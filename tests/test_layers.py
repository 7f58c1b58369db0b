"""The package's shape: no import cycle, no import from a lower layer into a higher
one, no private name imported across packages, and small modules.

The layers are read from the table in docs/architecture.md (its ``layers``
block), so the documentation and the code cannot drift apart.  Every import
counts, also those inside functions, and so does a string that names a module
of the package (what ``importlib.import_module`` and the CLI's registry use).
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

import pytest

from conftest import REPO

PKG = REPO / "spectral_relief"


def module_name(path: Path, root: Path) -> str:
    rel = path.relative_to(root).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_module(root: Path, dotted: str) -> bool:
    p = root / dotted.replace(".", "/")
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def import_statements(path: Path, root: Path):
    """``(target module, imported names)`` for every import in ``path``, anywhere in
    the file; a string constant naming a module of the package counts as an import."""
    top = path.relative_to(root).parts[0]
    mod = module_name(path, root)
    base = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == top:
                    yield a.name, []
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[:len(base) - node.level + 1]
                target = ".".join(anchor + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if target.split(".")[0] != top:
                continue
            names = []
            for a in node.names:  # "from . import metrics" imports a module
                if _is_module(root, f"{target}.{a.name}"):
                    yield f"{target}.{a.name}", []
                else:
                    names.append(a.name)
            if names or node.module is not None:
                yield target, names
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            s = node.value
            if s.startswith(top + ".") and re.fullmatch(r"[\w.]+", s) and _is_module(root, s):
                yield s, []


def imports_of(path: Path, root: Path = REPO) -> set[str]:
    """Every module of the package that ``path`` imports."""
    out = {t for t, _ in import_statements(path, root)}
    out.discard(module_name(path, root))
    return out


def graph(pkg: Path = PKG, root: Path = REPO) -> dict[str, set[str]]:
    mods = {module_name(p, root): p for p in pkg.rglob("*.py")}
    return {m: {t for t in imports_of(p, root) if t in mods} for m, p in mods.items()}


def cycles_of(g: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(m: str) -> None:
        index[m] = low[m] = len(index)
        stack.append(m)
        on.add(m)
        for t in g[m]:
            if t not in index:
                visit(t)
                low[m] = min(low[m], low[t])
            elif t in on:
                low[m] = min(low[m], index[t])
        if low[m] == index[m]:
            comp = []
            while True:
                x = stack.pop()
                on.discard(x)
                comp.append(x)
                if x == m:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    old = sys.getrecursionlimit()
    sys.setrecursionlimit(max(old, 10000))
    try:
        for m in sorted(g):
            if m not in index:
                visit(m)
    finally:
        sys.setrecursionlimit(old)
    return out


def layer_table() -> list[tuple[int, list[str]]]:
    text = (REPO / "docs" / "architecture.md").read_text()
    block = re.search(r"```layers\n(.*?)```", text, re.S)
    assert block, "docs/architecture.md has no ```layers block"
    rows = []
    for line in block.group(1).splitlines():
        if not line.strip():
            continue
        num, names, *_ = [c.strip() for c in line.split("|")]
        rows.append((int(num), [n.strip() for n in names.split(",") if n.strip()]))
    return rows


def layer_of(mod: str, table) -> int:
    rel = mod[len("spectral_relief"):].lstrip(".")
    if rel == "":
        return -1  # the package's own __init__: a thin namespace, imports lazily
    best = None
    for num, names in table:
        for n in names:
            key = n.removesuffix(".py").rstrip("/").replace("/", ".")
            if rel == key or rel.startswith(key + "."):
                if best is None or len(key) > best[0]:
                    best = (len(key), num)
    assert best is not None, f"{mod} is in no layer of docs/architecture.md"
    return best[1]


def package_of(mod: str) -> str:
    """``spectral_relief.relief.session`` -> ``spectral_relief.relief``; a top-level
    module is its own package."""
    parts = mod.split(".")
    return ".".join(parts[:2])


def test_no_import_cycle():
    cycles = cycles_of(graph())
    assert not cycles, f"import cycles: {cycles}"


def test_imports_go_down_the_layers():
    table = layer_table()
    bad = []
    for m, targets in graph().items():
        lm = layer_of(m, table)
        for t in targets:
            lt = layer_of(t, table)
            if lm >= 0 and lt > lm:
                bad.append(f"{m} (layer {lm}) imports {t} (layer {lt})")
    assert not bad, "\n".join(sorted(bad))


def test_every_layer_entry_exists():
    for _, names in layer_table():
        for n in names:
            key = n.removesuffix(".py").rstrip("/")
            assert (PKG / f"{key}.py").is_file() or (PKG / key).is_dir(), n


def test_no_private_name_across_packages():
    bad = []
    for p in PKG.rglob("*.py"):
        me = package_of(module_name(p, REPO))
        for target, names in import_statements(p, REPO):
            if package_of(target) == me:
                continue
            private = [n for n in names if n.startswith("_") and not n.startswith("__")]
            if any(part.startswith("_") and not part.startswith("__") for part in target.split(".")):
                private.append(target)
            bad += [f"{module_name(p, REPO)} imports {n} from {target}" for n in private]
    assert not bad, "\n".join(sorted(bad))


def test_the_checker_sees_imports_inside_functions():
    # The walk must see an import inside a function body, or it could not fail.
    p = PKG / "relief" / "session.py"
    assert "spectral_relief.relief.spectral_solver" in imports_of(p)


def test_the_checker_sees_an_importlib_cycle(tmp_path):
    # Two modules that import each other, one of them only through importlib:
    # the cycle the batch and the CLI once had, which an AST walk of import
    # statements alone cannot see.
    pkg = tmp_path / "toy"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def run():\n    from . import b\n    return b\n")
    (pkg / "b.py").write_text(
        "import importlib\n\ndef steps():\n    return importlib.import_module('toy.a')\n")
    g = graph(pkg, tmp_path)
    assert g["toy.b"] == {"toy.a"}
    assert cycles_of(g) == [["toy.a", "toy.b"]]


def test_at_most_four_top_level_modules():
    top = sorted(p.name for p in PKG.glob("*.py"))
    assert len(top) <= 4, top


@pytest.mark.parametrize("path", sorted(PKG.rglob("*.py")), ids=lambda p: str(p.relative_to(REPO)))
def test_no_module_over_400_lines(path):
    assert len(path.read_text().splitlines()) <= 400
