"""The package's imports form no cycle, function-level imports included, and the layers import
only downward: hjreach -> core -> evaders -> learning (world -> agents -> training, eval) ->
studies, with benchmarks beside studies (neither imports the other). Every ordered pair of
top-level packages has its rule: ALLOWED says which a package may import, all others it may not.

Every module is parsed (not imported): an `import a.b` or `from a.b import c` anywhere in a file,
at module level or inside a function, is an edge to a.b, and to a.b.c where that is a module.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("hjreach", "core", "evaders", "learning", "studies", "benchmarks")


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def imports_of(path: Path, name: str, known) -> set[str]:
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: resolved against the importing package
                up = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*up, base] if base else up)
            targets = [base] + [f"{base}.{a.name}" for a in node.names]
        else:
            continue
        out.update(t for t in targets if t in known)
    out.discard(name)
    return out


def graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: imports_of(path, name, mods) for name, path in mods.items()}


def find_cycle(edges: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}  # 1: on the stack, 2: done
    stack: list[str] = []

    def visit(n: str) -> list[str] | None:
        state[n] = 1
        stack.append(n)
        for m in sorted(edges.get(n, ())):
            if state.get(m) == 1:
                return stack[stack.index(m) :] + [m]
            if m not in state and (found := visit(m)):
                return found
        stack.pop()
        state[n] = 2
        return None

    for n in sorted(edges):
        if n not in state and (found := visit(n)):
            return found
    return None


def test_the_cycle_finder_finds_a_cycle_and_passes_a_tree():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b", "c"}, "b": {"c"}, "c": set()}) is None


def test_relative_and_function_level_imports_are_edges(tmp_path):
    pkg = tmp_path / "p"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("def f():\n    from . import b\n")
    (pkg / "b.py").write_text("import p.a\n")
    known = {"p", "p.a", "p.b"}
    assert imports_of(pkg / "a.py", "p.a", known) == {"p", "p.b"}
    assert imports_of(pkg / "b.py", "p.b", known) == {"p.a"}


def test_no_import_cycle_anywhere():
    edges = graph()
    assert "learning.training.loop" in edges and "learning.agents.learned" in edges
    cycle = find_cycle(edges)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


# what each top-level package may import; every other package is forbidden to it
ALLOWED = {
    "hjreach": set(),
    "core": {"hjreach"},
    "evaders": {"hjreach", "core"},
    "learning": {"hjreach", "core", "evaders"},
    "studies": {"hjreach", "core", "evaders", "learning"},
    "benchmarks": {"hjreach", "core", "evaders", "learning"},
}
# (importer prefix, prefixes it must never import) within learning
LAYERS = [
    ("learning.world", ("learning.agents", "learning.training", "learning.eval")),
    ("learning.agents", ("learning.training", "learning.eval")),
    ("learning.training", ("learning.eval",)),
    ("learning.eval", ("learning.training",)),
]
LAYERS += [(a, tuple(sorted(set(PACKAGES) - ALLOWED[a] - {a}))) for a in PACKAGES]


def test_every_pair_of_top_level_packages_has_a_rule():
    assert set(ALLOWED) == set(PACKAGES)
    for a in PACKAGES:
        forbidden = dict(LAYERS)[a]
        assert set(forbidden) | ALLOWED[a] | {a} == set(PACKAGES)
        assert not set(forbidden) & ALLOWED[a]
    assert "benchmarks" in dict(LAYERS)["studies"] and "studies" in dict(LAYERS)["benchmarks"]


def test_the_rules_find_an_upward_import():
    edges = {"core.atomic": {"evaders.base"}, "studies.x": {"benchmarks.report"}}
    assert violations(edges, "core", dict(LAYERS)["core"]) == ["core.atomic -> evaders.base"]
    assert violations(edges, "studies", dict(LAYERS)["studies"]) == [
        "studies.x -> benchmarks.report"
    ]


def violations(edges, importer, forbidden) -> list[str]:
    return [
        f"{a} -> {b}"
        for a, targets in edges.items()
        if a == importer or a.startswith(importer + ".")
        for b in sorted(targets)
        if any(b == f or b.startswith(f + ".") for f in forbidden)
    ]


@pytest.mark.parametrize(("importer", "forbidden"), LAYERS)
def test_imports_flow_one_way(importer, forbidden):
    bad = violations(graph(), importer, forbidden)
    assert not bad, bad
