# SPDX-License-Identifier: GPL-3.0-or-later
"""Imports run one way (docs/architecture.md): the graph of the package's own imports, those
inside functions included, has no cycle; the Blender-free folders never import Blender; and a
module imports only modules of its own layer or of a lower one."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "jewel_mirror"
BLENDER_MODULES = ("bpy", "bpy_extras", "mathutils", "bmesh", "gpu", "io_scene_gltf2")
NOT_PACKAGE = ("tests", "benchmarks", "tools", "runtime", "node_modules", "out", "dist", "build", "wheels")

# The layers, lowest first: a module may import its own layer and those below it. The first
# prefix a module's name starts with (longest first) gives its layer.
LAYERS = {
    "domain": ["domain"],
    "Blender-free": [
        "tracking",
        "turntable",
        "export.mapping",
        "preview.media",
        "preview.passes",
        "mirror.server",
        "mirror.page",
        "mirror.chromium",
    ],
    "Blender glue": ["addon", "nodes", "export", "preview", "mirror", "turntable.blender"],
    "user interface": ["operators", "addon.panels", "addon.preferences", "addon.registration", ""],
    "entry points": [
        "cli",
        "__main__",
        "session",
        "export.cli",
        "export.batch",
        "preview.cli",
        "mirror.cli",
        "turntable.mirror_views",  # drives the headless mirror (mirror.cli's Session)
        "turntable.blender.preview",
        "turntable.blender.render_capture",
        "turntable.blender.views",  # renders an imported reconstruction in a child process
    ],
}
BLENDER_FREE = ("domain", "Blender-free")

# Known exceptions; each must still be true (the test fails once it is not, so that the entry
# is removed with it).
KNOWN_CYCLES: dict[frozenset, str] = {}
KNOWN_BLENDER = {
    "tracking.blender_sequence": "renders test sequences with Cycles, importing bpy inside its two render functions"
}


def module_files(root: Path) -> dict[str, Path]:
    """{dotted name relative to the package ('' for the package itself): file}."""
    out = {}
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root)
        if rel.parts[0] in NOT_PACKAGE or any(p.startswith(".") for p in rel.parts):
            continue
        parts = list(rel.with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def imports_of(name: str, path: Path, modules) -> tuple[set[str], set[str]]:
    """(the package's modules that ``name`` imports anywhere in its file, the Blender modules
    it imports), relative imports resolved."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    here = name.split(".") if name else []
    if path.name != "__init__.py":
        here = here[:-1]
    ours, blender = set(), set()

    def add(target: str) -> None:
        if target in modules and target != name:
            ours.add(target)

    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                top = alias.name.split(".")[0]
                if top in BLENDER_MODULES:
                    blender.add(top)
                elif top == PACKAGE:
                    add(alias.name[len(PACKAGE) + 1 :])
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here[: len(here) - node.level + 1] if node.level > 1 else here
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                top = (node.module or "").split(".")[0]
                if top in BLENDER_MODULES:
                    blender.add(top)
                    continue
                if top != PACKAGE:
                    continue
                target = node.module[len(PACKAGE) + 1 :]
            for alias in node.names:
                sub = f"{target}.{alias.name}" if target else alias.name
                add(sub if sub in modules else target)
    return ours, blender


def import_graph(root: Path):
    modules = module_files(root)
    graph, blender = {}, {}
    for name, path in modules.items():
        graph[name], blender[name] = imports_of(name, path, modules)
    return graph, blender


def cycles(graph) -> list[frozenset]:
    """The strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(frozenset(comp))

    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 10000))
    try:
        for v in sorted(graph):
            if v not in index:
                visit(v)
    finally:
        sys.setrecursionlimit(limit)
    return out


def layer_of(name: str) -> int:
    best, layer = -1, None
    for k, (_title, prefixes) in enumerate(LAYERS.items()):
        for prefix in prefixes:
            if (name == prefix or name.startswith(prefix + ".") or prefix == "") and len(prefix) > best:
                best, layer = len(prefix), k
    return layer


def is_blender_free(name: str) -> bool:
    return list(LAYERS)[layer_of(name)] in BLENDER_FREE


GRAPH, BLENDER = import_graph(ROOT)


def test_the_graph_is_the_package():
    """The analysis sees the package: its entry points and the imports they are known to make."""
    assert {"", "cli", "session", "domain.config", "tracking.cli", "turntable.blender.model"} <= set(GRAPH)
    assert "export.cli" in GRAPH["cli"] and "addon.registration" in GRAPH["session"]
    assert BLENDER["addon.scene"] == {"bpy", "mathutils"}


def test_no_import_cycles():
    found = {c for c in cycles(GRAPH)}
    unexpected = [sorted(c) for c in found if c not in KNOWN_CYCLES]
    assert not unexpected, f"import cycles: {unexpected}"
    gone = [sorted(c) for c in KNOWN_CYCLES if c not in found]
    assert not gone, f"no longer cycles, remove them from KNOWN_CYCLES: {gone}"


def test_a_cycle_is_found(tmp_path):
    """The same analysis on a package whose two modules import each other inside functions."""
    (tmp_path / "a").mkdir()
    (tmp_path / "a" / "__init__.py").write_text("")
    (tmp_path / "a" / "x.py").write_text("def f():\n    from .y import g\n")
    (tmp_path / "a" / "y.py").write_text("def g():\n    from . import x\n")
    (tmp_path / "z.py").write_text("from .a.x import f\nimport jewel_mirror.a.y\n")
    graph, _ = import_graph(tmp_path)
    assert graph["z"] == {"a.x", "a.y"}
    assert cycles(graph) == [frozenset({"a.x", "a.y"})]


def test_every_module_has_a_layer():
    assert all(layer_of(name) is not None for name in GRAPH)
    assert not is_blender_free("turntable.blender.model") and is_blender_free("turntable.hull")
    assert is_blender_free("export.mapping") and not is_blender_free("export.gltf")


def test_imports_run_downward():
    titles = list(LAYERS)
    wrong = [
        f"{a} ({titles[layer_of(a)]}) imports {b} ({titles[layer_of(b)]})"
        for a, targets in sorted(GRAPH.items())
        for b in sorted(targets)
        if layer_of(b) > layer_of(a)
    ]
    assert not wrong, "\n".join(wrong)


def test_blender_free_modules_never_import_blender():
    free = [n for n in GRAPH if is_blender_free(n)]
    assert {"domain.passgraph", "tracking.rigid", "turntable.pipeline", "export.mapping"} <= set(free)
    wrong = [f"{n} imports {sorted(BLENDER[n])}" for n in free if BLENDER[n] and n not in KNOWN_BLENDER]
    assert not wrong, wrong
    assert all(BLENDER[n] for n in KNOWN_BLENDER), "no longer imports Blender: remove it from KNOWN_BLENDER"


@pytest.mark.timeout(300)
def test_importing_the_blender_free_modules_loads_no_blender():
    """At run time too: every Blender-free module, the command line and the package imported
    in one fresh interpreter, and no Blender module is loaded."""
    names = sorted(f"{PACKAGE}.{n}" if n else PACKAGE for n in GRAPH if is_blender_free(n))
    code = textwrap.dedent(f"""
        import importlib, sys
        for name in {names + [PACKAGE + ".cli"]!r}:
            importlib.import_module(name)
        print(sorted(m for m in {BLENDER_MODULES!r} if m in sys.modules))
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=280)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
