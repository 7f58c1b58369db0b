"""The package's imports: no cycle, and no import from a lower layer into a higher one.

The layers are read from the table in docs/architecture.md (its ``layers``
block), so the documentation and the code cannot drift apart.  Every import
counts, also those inside functions.
"""

import ast
import re
from pathlib import Path

import pytest

from conftest import REPO

PKG = REPO / "spectral_relief"


def module_name(path: Path) -> str:
    rel = path.relative_to(REPO).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def imports_of(path: Path) -> set[str]:
    """Every spectral_relief module that ``path`` imports (anywhere in the file)."""
    mod = module_name(path)
    is_pkg = path.name == "__init__.py"
    base = mod.split(".") if is_pkg else mod.split(".")[:-1]
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name.startswith("spectral_relief")}
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                anchor = base[:len(base) - node.level + 1]
                target = ".".join(anchor + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            if not target.startswith("spectral_relief"):
                continue
            names_module = False
            for a in node.names:  # "from . import metrics" imports a module
                cand = f"{target}.{a.name}"
                if (REPO / (cand.replace(".", "/") + ".py")).is_file() or \
                        (REPO / cand.replace(".", "/") / "__init__.py").is_file():
                    out.add(cand)
                    names_module = True
            if not (names_module and node.module is None):
                out.add(target)
    out.discard(mod)
    return out


def graph() -> dict[str, set[str]]:
    mods = {module_name(p): p for p in PKG.rglob("*.py")}
    return {m: {t for t in imports_of(p) if t in mods} for m, p in mods.items()}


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
    best = None
    for num, names in table:
        for n in names:
            key = n.removesuffix(".py").rstrip("/").replace("/", ".")
            if rel == key or rel.startswith(key + "."):
                if best is None or len(key) > best[0]:
                    best = (len(key), num)
    if rel == "":
        return -1  # the package's own __init__: a thin namespace, imports lazily
    assert best is not None, f"{mod} is in no layer of docs/architecture.md"
    return best[1]


def test_no_import_cycle():
    g = graph()
    seen, stack, on, cycles = {}, [], set(), []

    def visit(m):  # Tarjan's strongly connected components
        seen[m] = low = len(seen)
        stack.append(m)
        on.add(m)
        lows = [low]
        for t in g[m]:
            if t not in seen:
                lows.append(visit(t))
            elif t in on:
                lows.append(seen[t])
        low = min(lows)
        if low == seen[m]:
            comp = []
            while True:
                x = stack.pop()
                on.discard(x)
                comp.append(x)
                if x == m:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))
        seen[m] = low if low < seen[m] else seen[m]
        return low

    import sys
    sys.setrecursionlimit(10000)
    for m in sorted(g):
        if m not in seen:
            visit(m)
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


def test_the_checker_sees_imports_inside_functions(tmp_path):
    # The walk must see an import inside a function body, or it could not fail.
    p = PKG / "relief" / "session.py"
    assert "spectral_relief.relief.spectral_solver" in imports_of(p)


@pytest.mark.parametrize("path", sorted(PKG.rglob("*.py")), ids=lambda p: str(p.relative_to(REPO)))
def test_no_module_over_500_lines(path):
    assert len(path.read_text().splitlines()) <= 500
