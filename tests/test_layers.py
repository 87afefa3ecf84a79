"""The house's layers, declared once (``LAYERS`` below) and checked on the import graph of every
module of ``obman_gen``, ``grasp_planner`` and ``render``, imports inside functions included:

- a module imports only from its own layer or below (docs/architecture.md, "Layers");
- no circle between modules;
- no private name (``_x``) imported from another module, nor read off an imported module;
- ``bpy`` only in the renderer's engine modules;
- nothing imports the CLI;
- importing the loader loads no generator package.

Run ``python tests/test_layers.py`` to print the graph's violations without pytest.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("obman_gen", "grasp_planner", "render")

#: Lowest first. A module belongs to the layer of its longest matching prefix.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("base", ("obman_gen", "obman_gen.errors", "obman_gen.seeding", "obman_gen.atomic", "obman_gen.locks",
              "obman_gen.config", "obman_gen.geometry", "obman_gen.safe_pickle", "obman_gen.spatial",
              "obman_gen.extras", "obman_gen.orphans", "obman_gen.executor", "obman_gen.checksums", "obman_gen.toml",
              "obman_gen.confined",
              # configuration's own tables: the object categories and the schema of a mesh-folder source
              "obman_gen.objects.categories", "obman_gen.objects.sources",
              # the on-disk contract (paths, keypoint order, labels): every layer reads it
              "obman_gen.dataset.layout")),
    ("models", ("obman_gen.hand", "obman_gen.body", "obman_gen.objects", "obman_gen.textures",
                "obman_gen.backgrounds", "obman_gen.assets", "obman_gen.scene")),
    ("format", ("obman_gen.dataset", "obman_gen.data", "obman_gen.loader", "obman_gen.export")),
    ("planner", ("grasp_planner",)),
    ("renderer", ("render",)),
    ("top", ("obman_gen.launch", "obman_gen.reference", "obman_gen.viz", "obman_gen.cli", "obman_gen.__main__")),
)
#: The renderer's engine: the only modules that import bpy.
BPY_MODULES = frozenset({"render.engine", "render.blender_scene", "render.scheduler", "render.lighting",
                         "render.meshes", "render.materials"})
#: What a dataset reader must not pull in (the generators' packages).
GENERATOR_PACKAGES = ("bpy", "trimesh", "networkx", "matplotlib", "skimage", "pybullet", "manifold3d",
                      "fast_simplification", "rtree", "pykdtree", "embreex", "grasp_planner", "render")


@dataclass(frozen=True)
class Import:
    source: str  # importing module
    target: str  # imported project module (longest known prefix) or a third-party top-level name
    name: str  # the imported name ('' for `import x`)
    line: int


def modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for p in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(p.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = p
    return out


def _known(name: str, mods: dict[str, Path]) -> str | None:
    while name:
        if name in mods:
            return name
        name = name.rpartition(".")[0]
    return None


def imports(mods: dict[str, Path]) -> tuple[list[Import], list[Import]]:
    """(project imports, private names read) of every module."""
    edges, private = [], []
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(), str(path))
        package = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        aliases: dict[str, str] = {}  # local name -> project module
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                for a in node.names:
                    tgt = _known(a.name, mods)
                    edges.append(Import(mod, tgt or a.name.split(".")[0], "", node.lineno))
                    if tgt:
                        aliases[a.asname or a.name.split(".")[0]] = tgt if a.asname else a.name.split(".")[0]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    origin = ".".join(base + ([node.module] if node.module else []))
                else:
                    origin = node.module or ""
                for a in node.names:
                    sub = _known(f"{origin}.{a.name}", mods)
                    tgt = sub if sub == f"{origin}.{a.name}" else _known(origin, mods)
                    edges.append(Import(mod, tgt or origin.split(".")[0], a.name, node.lineno))
                    if tgt and sub == f"{origin}.{a.name}":
                        aliases[a.asname or a.name] = sub
                    if (tgt and tgt != mod and a.name.startswith("_") and not a.name.startswith("__")):
                        private.append(Import(mod, tgt, a.name, node.lineno))
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id in aliases
                    and node.attr.startswith("_") and not node.attr.startswith("__")
                    and aliases[node.value.id] != mod):
                private.append(Import(mod, aliases[node.value.id], node.attr, node.lineno))
    return [e for e in edges if e.target != e.source], private


def layer_of(mod: str) -> int:
    best = None
    for i, (_, prefixes) in enumerate(LAYERS):
        for p in prefixes:
            if (mod == p or mod.startswith(p + ".")) and (best is None or len(p) > best[1]):
                best = (i, len(p))
    if best is None:
        raise AssertionError(f"{mod} belongs to no layer: add it to LAYERS in {__file__}")
    return best[0]


def cycles(mods: dict[str, Path], edges: list[Import]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for e in edges:
        if e.target in mods:
            graph[e.source].add(e.target)
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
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
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10 * len(mods)))
    for m in sorted(mods):
        if m not in index:
            visit(m)
    return out


def violations() -> dict[str, list[str]]:
    mods = modules()
    edges, private = imports(mods)
    where = {m: str(p.relative_to(ROOT)) for m, p in mods.items()}
    up = [f"{where[e.source]}:{e.line}: {e.source} [{LAYERS[layer_of(e.source)][0]}] imports {e.target} "
          f"[{LAYERS[layer_of(e.target)][0]}]" for e in edges
          if e.target in mods and layer_of(e.target) > layer_of(e.source)]
    private_lines = list(dict.fromkeys(f"{where[p.source]}:{p.line}: {p.target}.{p.name}" for p in private))
    return {
        "upward imports": list(dict.fromkeys(up)),
        "circles": [" -> ".join(c) for c in cycles(mods, edges)],
        "private names imported": private_lines,
        "bpy outside the engine": [f"{where[e.source]}:{e.line}: {e.source}" for e in edges
                                   if e.target == "bpy" and e.source not in BPY_MODULES],
        "CLI imported": [f"{where[e.source]}:{e.line}: {e.source}" for e in edges
                         if e.target in ("obman_gen.cli", "obman_gen.__main__") and e.source != "obman_gen.__main__"],
    }


def test_every_module_has_a_layer():
    for m in modules():
        layer_of(m)


def test_no_upward_import():
    assert not violations()["upward imports"]


def test_no_circle():
    assert not violations()["circles"]


def test_no_private_name_imported_from_another_module():
    assert not violations()["private names imported"]


def test_bpy_only_in_the_engine():
    assert not violations()["bpy outside the engine"]


def test_nothing_imports_the_cli():
    assert not violations()["CLI imported"]


def test_the_loader_loads_no_generator_package_nor_torch():
    """The base install's readers (numpy reader, verify, report, the CLI's parser) import neither the
    generators' packages nor torch; ``ObManDataset`` imports torch when it is asked for."""
    code = ("import sys, obman_gen.data, obman_gen.loader, obman_gen.dataset.verify, obman_gen.viz.report, "
            "obman_gen.cli; obman_gen.cli.build_parser(); "
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({GENERATOR_PACKAGES + ('torch',)!r})))")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]", out


def test_the_checker_sees_a_planted_violation(tmp_path, monkeypatch):
    """The checks can fail: a module of the base layer that imports the renderer, privately, in a
    function, is an upward import, a circle (render imports obman_gen) and a private import."""
    tree = tmp_path / "tree"
    for pkg in PACKAGES:
        for p in (ROOT / pkg).rglob("*.py"):
            dst = tree / p.relative_to(ROOT)
            dst.parent.mkdir(parents=True, exist_ok=True)
            dst.write_text(p.read_text())
    (tree / "obman_gen" / "planted.py").write_text("def f():\n    from render.sample import _private\n")
    (tree / "render" / "sample.py").write_text((tree / "render" / "sample.py").read_text()
                                               + "\n\ndef g():\n    from obman_gen import planted\n")
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tree)
    v = violations()
    assert any("obman_gen.planted" in x and "render.sample" in x for x in v["upward imports"])
    assert any("obman_gen.planted" in x and "render.sample" in x for x in v["circles"])
    assert any("render.sample._private" in x for x in v["private names imported"])



def test_the_distribution_holds_exactly_the_three_packages():
    """What ``pip wheel .`` packs: pyproject's package selection finds obman_gen, grasp_planner, render."""
    import tomllib

    from setuptools import find_packages

    find = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["packages"]["find"]
    top = {p.split(".")[0] for p in find_packages(str(ROOT), include=find["include"])}
    assert top == set(PACKAGES)


if __name__ == "__main__":
    for kind, items in violations().items():
        print(f"{kind}: {len(items) or 'none'}")
        for x in items:
            print(f"  {x}")
