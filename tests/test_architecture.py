"""The package's import graph against the layer table of docs/ARCHITECTURE.md: no import
circle, no import of a higher layer or of another package of the same layer.

The graph is built from the source with ``ast`` (every ``import``, also those inside
functions, which Python resolves at run time just the same), so it needs no import of the
package and can be pointed at another checkout: ``python tests/test_architecture.py DIR``
prints the violations of the tree at ``DIR`` (``... DIR DOC``: against the table of ``DOC``).
"""

from __future__ import annotations

import ast
import re
import sys
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "runmad_drake"


def module_files(root: Path) -> dict[str, Path]:
    """``{dotted module name: file}`` of every module of the package under ``root``."""
    out = {}
    for path in sorted((root / PACKAGE).rglob("*.py")):
        parts = list(path.relative_to(root).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def import_graph(root: Path) -> dict[str, set[str]]:
    """``{module: modules of the package it imports}`` (``from pkg import mod`` counts as an
    import of ``pkg.mod`` when that is a module, else of ``pkg``)."""
    modules = module_files(root)

    def owner(name: str) -> str | None:
        while name and name not in modules:
            name = name.rpartition(".")[0]
        return name or None

    graph: dict[str, set[str]] = {m: set() for m in modules}
    for name, path in modules.items():
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                targets = [f"{source}.{a.name}" for a in node.names] + [source]
                # ``from pkg import mod`` imports pkg.mod; ``from mod import name`` only mod
                targets = [t for t in targets[:-1] if t in modules] or [source]
            for target in targets:
                if target == PACKAGE or target.startswith(PACKAGE + "."):
                    found = owner(target)
                    if found is not None and found != name:
                        graph[name].add(found)
    return graph


def layer_table(doc: Path) -> dict[str, int]:
    """``{package or module (dotted, without the package prefix): layer}`` from the table
    under "## Layers" of ``doc`` (names in backticks; ``runmad_drake`` is the root)."""
    text = doc.read_text()
    section = text.split("## Layers", 1)[1].split("\n## ", 1)[0]
    layers: dict[str, int] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 2 or not cells[0].isdigit():
            continue
        for name in re.findall(r"`([\w.]+)`", cells[1]):
            layers[name] = int(cells[0])
    return layers


def unit_of(module: str, layers: dict[str, int]) -> str | None:
    """The longest entry of the layer table that ``module`` belongs to."""
    rest = module.removeprefix(PACKAGE).removeprefix(".")
    if not rest:
        return PACKAGE if PACKAGE in layers else None
    parts = rest.split(".")
    for k in range(len(parts), 0, -1):
        if ".".join(parts[:k]) in layers:
            return ".".join(parts[:k])
    return None


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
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
                out.append(sorted(component))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(graph) + 100))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def violations(root: Path, doc: Path | None = None) -> list[str]:
    """Every breach by ``root``'s package of the rules of ``doc`` (default: ``root``'s
    docs/ARCHITECTURE.md; a document without a layer table puts no module in a layer)."""
    graph = import_graph(root)
    doc = doc or root / "docs" / "ARCHITECTURE.md"
    layers = layer_table(doc) if doc.is_file() and "## Layers" in doc.read_text() else {}
    out = [f"import circle: {' <-> '.join(c)}" for c in cycles(graph)]
    for module in sorted(graph):
        unit = unit_of(module, layers)
        if unit is None:
            out.append(f"{module} is in no layer of docs/ARCHITECTURE.md")
            continue
        for target in sorted(graph[module]):
            other = unit_of(target, layers)
            if other is None or other == unit:
                continue
            if layers[other] > layers[unit]:
                out.append(f"{module} (layer {layers[unit]}) imports the higher {target} "
                           f"(layer {layers[other]})")  # fmt: skip
            elif layers[other] == layers[unit]:
                out.append(f"{module} imports {target} of another package of layer "
                           f"{layers[unit]}")  # fmt: skip
    return out


def _report(lines: Iterable[str]) -> str:
    return "\n".join(lines)


def test_the_package_has_no_import_circle_and_keeps_the_layers():
    found = violations(ROOT)
    assert not found, _report(found)


def test_every_layer_entry_names_a_real_package_or_module():
    """The table does not drift from the tree: each entry exists."""
    modules = set(module_files(ROOT))
    for name in layer_table(ROOT / "docs" / "ARCHITECTURE.md"):
        full = PACKAGE if name == PACKAGE else f"{PACKAGE}.{name}"
        assert full in modules, f"docs/ARCHITECTURE.md names {name!r}, which is not in the tree"


def test_the_checks_catch_a_circle_and_an_upward_import(tmp_path):
    """The checker itself, on a made-up tree: a circle between two modules and an import
    of a higher layer are both reported."""
    pkg = tmp_path / PACKAGE
    (pkg / "low").mkdir(parents=True)
    (pkg / "high").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "low" / "__init__.py").write_text("")
    (pkg / "high" / "__init__.py").write_text("")
    (pkg / "low" / "a.py").write_text("def f():\n    from runmad_drake.high import b\n")
    (pkg / "high" / "b.py").write_text("from runmad_drake.low import a\n")
    (pkg / "low" / "c.py").write_text("from . import d\n")
    (pkg / "low" / "d.py").write_text("from runmad_drake.low.c import x\n")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "ARCHITECTURE.md").write_text(
        "## Layers\n\n| layer | packages |\n|---|---|\n| 0 | `runmad_drake` |\n"
        "| 1 | `low` |\n| 2 | `high` |\n"
    )
    found = _report(violations(tmp_path))
    assert "import circle: runmad_drake.high.b <-> runmad_drake.low.a" in found
    assert "import circle: runmad_drake.low.c <-> runmad_drake.low.d" in found
    assert "runmad_drake.low.a (layer 1) imports the higher runmad_drake.high.b" in found


if __name__ == "__main__":  # pragma: no cover
    tree = Path(sys.argv[1]).resolve() if len(sys.argv) > 1 else ROOT
    found = violations(tree, Path(sys.argv[2]).resolve() if len(sys.argv) > 2 else None)
    print(_report(found) or "no violations")
    sys.exit(1 if found else 0)
